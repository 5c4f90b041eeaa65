//! SV2P (Babaeizadeh et al. 2017): Finn et al.'s action-conditioned CDNA generator with seven
//! conv-LSTMs, plus a time-invariant latent `z` that an inference network infers from the whole
//! sequence during training and that is drawn from the unit-Gaussian prior at test time.
//!
//! Generator step (sizes for a 64×64 frame, paper channels [32,32,64,64,128,64,32]):
//! conv 5×5/2 → 32² → lstm1, lstm2 → conv 3×3/2 → 16² → lstm3, lstm4 → conv 3×3/2 → 8², then
//! `[features, tiled action, z]` → conv 1×1 → lstm5 (the bottleneck) → deconv → 16² → lstm6
//! (+ skip from 16²) → deconv → 32² → lstm7 (+ skip from 32²) → deconv → 64² → 1×1 → 11 mask
//! logits. CDNA kernels come from the flattened bottleneck. Inference network (tensor2tensor's
//! `conv_latent_tower`): all frames stacked on channels → convs (32,3,2) (64,3,2) (64,3,1) →
//! mean and log-variance convs (3,2) → `z` of `latent_channels`×(S/8)².

use super::cdna::Cdna;
use super::convlstm::{ConvLstm, LstmState};
use super::mixed::{Conv2d, Upsample};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Architecture and training settings of one SV2P model (saved in its checkpoint).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sv2pConfig {
    /// Preset it came from (`paper`, `cpu`).
    pub preset: String,
    /// Side of the frames the model sees; dataset frames are resized to it.
    pub image_size: i64,
    /// Context frames given (paper: 5).
    pub context: usize,
    /// Frames predicted after the context in training (paper: 15).
    pub predict: usize,
    /// Channels of the seven conv-LSTMs (paper: [32, 32, 64, 64, 128, 64, 32]).
    pub lstm: [i64; 7],
    /// Conv-LSTM kernel side (paper: 5).
    pub lstm_kernel: i64,
    /// CDNA transformations (paper: 10).
    pub masks: i64,
    /// CDNA kernel side (paper: 5).
    pub cdna_kernel: i64,
    /// Channels of the latent map (tensor2tensor: 1).
    pub latent_channels: i64,
    /// Channels of the inference network's convs (paper: [32, 64, 64]).
    pub posterior: [i64; 3],
    /// Action dimensions.
    pub action_dim: i64,
    /// Sequences per batch.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Total training iterations (paper appendix: 100k).
    pub iterations: usize,
    /// Phase 1 (deterministic, z = 0) lasts this many iterations.
    pub phase1: usize,
    /// Phase 2 (z from the posterior, no KL) lasts this many more.
    pub phase2: usize,
    /// The KL weight rises linearly from 0 at the end of phase 2 to `beta` at this iteration.
    pub anneal_end: usize,
    /// Final KL weight (tensor2tensor's `latent_loss_multiplier`: 1e-3).
    pub beta: f64,
    /// Scheduled sampling constant k: the ground-truth share is k / (k + exp(iter / k)).
    pub ss_k: f64,
}

impl Sv2pConfig {
    /// The paper's settings (5 → 15 frames at 64×64; schedule of tensor2tensor's sv2p).
    pub fn paper(action_dim: i64) -> Self {
        Sv2pConfig {
            preset: "paper".into(),
            image_size: 64,
            context: 5,
            predict: 15,
            lstm: [32, 32, 64, 64, 128, 64, 32],
            lstm_kernel: 5,
            masks: 10,
            cdna_kernel: 5,
            latent_channels: 1,
            posterior: [32, 64, 64],
            action_dim,
            batch: 16,
            lr: 1e-3,
            iterations: 100_000,
            phase1: 10_000,
            phase2: 10_000,
            anneal_end: 40_000,
            beta: 1e-3,
            ss_k: 900.0,
        }
    }

    /// Small enough to train in minutes on two cores: 32×32 frames, 2 → 10 frames (10 = the
    /// planning horizon), narrow 3×3 conv-LSTMs, same structure and schedule shape.
    pub fn cpu(action_dim: i64) -> Self {
        Sv2pConfig {
            preset: "cpu".into(),
            image_size: 32,
            context: 2,
            predict: 10,
            lstm: [8, 8, 16, 16, 32, 16, 8],
            lstm_kernel: 3,
            masks: 10,
            cdna_kernel: 5,
            latent_channels: 1,
            posterior: [8, 16, 16],
            action_dim,
            batch: 8,
            lr: 1e-3,
            iterations: 1500,
            phase1: 500,
            phase2: 250,
            anneal_end: 1000,
            beta: 1e-3,
            ss_k: 100.0,
        }
    }

    /// The preset of that name.
    pub fn preset(name: &str, action_dim: i64) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper(action_dim)),
            "cpu" => Some(Self::cpu(action_dim)),
            _ => None,
        }
    }

    /// Frames per training window (context + predicted).
    pub fn seq_len(&self) -> usize {
        self.context + self.predict
    }

    /// Side of the latent map.
    pub fn latent_size(&self) -> i64 {
        self.image_size / 8
    }

    /// Checks the settings fit together.
    pub fn validate(&self) -> Result<(), String> {
        if self.image_size < 16 || self.image_size % 8 != 0 {
            return Err(format!(
                "image_size {} must be a multiple of 8, ≥ 16",
                self.image_size
            ));
        }
        if self.context == 0 || self.predict == 0 {
            return Err("context and predict must be ≥ 1".into());
        }
        if self.phase1 + self.phase2 > self.anneal_end {
            return Err("phase1 + phase2 must not exceed anneal_end".into());
        }
        if self.batch == 0 || self.iterations == 0 {
            return Err("batch and iterations must be ≥ 1".into());
        }
        Ok(())
    }

    /// Training phase at iteration `it`: 1 deterministic, 2 latent without KL, 3 with KL.
    pub fn phase(&self, it: usize) -> u8 {
        if it < self.phase1 {
            1
        } else if it < self.phase1 + self.phase2 {
            2
        } else {
            3
        }
    }

    /// KL weight at iteration `it`.
    pub fn beta_at(&self, it: usize) -> f64 {
        let start = self.phase1 + self.phase2;
        if it < start {
            0.0
        } else if it >= self.anneal_end || self.anneal_end == start {
            self.beta
        } else {
            self.beta * (it - start) as f64 / (self.anneal_end - start) as f64
        }
    }

    /// Share of the batch fed ground truth (not its own predictions) at iteration `it`.
    pub fn ground_truth_share(&self, it: usize) -> f64 {
        self.ss_k / (self.ss_k + (it as f64 / self.ss_k).exp())
    }
}

fn ln(p: nn::Path, c: i64) -> nn::GroupNorm {
    nn::group_norm(p, 1, c, Default::default())
}

/// The recurrent state of the generator between steps.
pub struct GenState {
    lstm: Vec<Option<LstmState>>,
}

impl GenState {
    /// The state before the first frame.
    pub fn new() -> Self {
        GenState {
            lstm: (0..7).map(|_| None).collect(),
        }
    }
}

impl Default for GenState {
    fn default() -> Self {
        Self::new()
    }
}

/// The SV2P networks: generator, CDNA head and inference network.
pub struct Sv2p {
    /// Settings.
    pub cfg: Sv2pConfig,
    enc: [Conv2d; 4],
    enc_ln: [nn::GroupNorm; 4],
    dec: [Upsample; 3],
    dec_ln: [nn::GroupNorm; 3],
    lstm: Vec<ConvLstm>,
    mask: Conv2d,
    cdna: Cdna,
    post: [Conv2d; 3],
    post_ln: [nn::GroupNorm; 3],
    post_mean: Conv2d,
    post_logvar: Conv2d,
    kind: Kind,
}

impl Sv2p {
    /// Builds the model under `p`, computing in fp32.
    pub fn new(p: &nn::Path, cfg: &Sv2pConfig) -> Self {
        Self::with_kind(p, cfg, Kind::Float)
    }

    /// Builds the model under `p`, its convolutions computing in `kind` (`Float` or
    /// `BFloat16`; see [`super::mixed`]); the weights are fp32 either way.
    pub fn with_kind(p: &nn::Path, cfg: &Sv2pConfig, kind: Kind) -> Self {
        let conv = |p: nn::Path, cin, cout, k: i64, stride| {
            Conv2d::new(p, cin, cout, k, stride, k / 2, kind)
        };
        let deconv = |p: nn::Path, cin, cout| Upsample::new(p, cin, cout, kind);
        let l = cfg.lstm;
        let k = cfg.lstm_kernel;
        let a = cfg.action_dim;
        let lc = cfg.latent_channels;
        let s = cfg.image_size;
        let cells = [
            (l[0], l[0]),
            (l[0], l[1]),
            (l[1], l[2]),
            (l[2], l[3]),
            (l[3], l[4]),
            (l[4], l[5]),
            (l[5] + l[1], l[6]), // deconv from lstm6+skip keeps lstm6's width
        ];
        let lstm = cells
            .iter()
            .enumerate()
            .map(|(i, &(cin, ch))| ConvLstm::new(p / format!("lstm{}", i + 1), cin, ch, k, kind))
            .collect();
        let pc = cfg.posterior;
        let t = cfg.seq_len() as i64;
        Sv2p {
            cfg: cfg.clone(),
            enc: [
                conv(p / "enc0", 3, l[0], 5, 2),
                conv(p / "enc1", l[1], l[1], 3, 2),
                conv(p / "enc2", l[3], l[3], 3, 2),
                conv(p / "enc3", l[3] + a + lc, l[3], 1, 1),
            ],
            enc_ln: [
                ln(p / "enc0_ln", l[0]),
                ln(p / "enc1_ln", l[1]),
                ln(p / "enc2_ln", l[3]),
                ln(p / "enc3_ln", l[3]),
            ],
            dec: [
                deconv(p / "enc4", l[4], l[4]),
                deconv(p / "enc5", l[5] + l[1], l[5] + l[1]),
                deconv(p / "enc6", l[6] + l[0], l[6] + l[0]),
            ],
            dec_ln: [
                ln(p / "enc4_ln", l[4]),
                ln(p / "enc5_ln", l[5] + l[1]),
                ln(p / "enc6_ln", l[6] + l[0]),
            ],
            lstm,
            mask: conv(p / "masks", l[6] + l[0], cfg.masks + 1, 1, 1),
            cdna: Cdna::new(
                p / "cdna",
                l[4] * (s / 8) * (s / 8),
                cfg.masks,
                cfg.cdna_kernel,
            ),
            post: [
                conv(p / "post0", 3 * t, pc[0], 3, 2),
                conv(p / "post1", pc[0], pc[1], 3, 2),
                conv(p / "post2", pc[1], pc[2], 3, 1),
            ],
            post_ln: [
                ln(p / "post0_ln", pc[0]),
                ln(p / "post1_ln", pc[1]),
                ln(p / "post2_ln", pc[2]),
            ],
            post_mean: conv(p / "post_mean", pc[2], lc, 3, 2),
            post_logvar: conv(p / "post_logvar", pc[2], lc, 3, 2),
            kind,
        }
    }

    /// The kind the convolutions compute in.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// One generator step: frame `[B,3,S,S]`, action `[B,A]`, latent `[B,lc,S/8,S/8]` → the
    /// predicted next frame.
    pub fn step(&self, image: &Tensor, action: &Tensor, z: &Tensor, st: &mut GenState) -> Tensor {
        let mut run = |i: usize, x: &Tensor| {
            let (y, s) = self.lstm[i].forward(x, st.lstm[i].as_ref());
            st.lstm[i] = Some(s);
            y
        };
        let e0 = self.enc_ln[0].forward(&self.enc[0].forward(image)).relu();
        let h1 = run(0, &e0);
        let h2 = run(1, &h1);
        let e1 = self.enc_ln[1].forward(&self.enc[1].forward(&h2)).relu();
        let h3 = run(2, &e1);
        let h4 = run(3, &h3);
        let e2 = self.enc_ln[2].forward(&self.enc[2].forward(&h4)).relu();
        let sz = e2.size();
        let smear = action
            .view([sz[0], -1, 1, 1])
            .expand([sz[0], self.cfg.action_dim, sz[2], sz[3]], false);
        let e3 = Tensor::cat(&[&e2, &smear, z], 1);
        let e3 = self.enc_ln[3].forward(&self.enc[3].forward(&e3)).relu();
        let h5 = run(4, &e3);
        let e4 = self.dec_ln[0].forward(&self.dec[0].forward(&h5)).relu();
        let h6 = run(5, &e4);
        let h6 = Tensor::cat(&[&h6, &e1], 1);
        let e5 = self.dec_ln[1].forward(&self.dec[1].forward(&h6)).relu();
        let h7 = run(6, &e5);
        let h7 = Tensor::cat(&[&h7, &e0], 1);
        let e6 = self.dec_ln[2].forward(&self.dec[2].forward(&h7)).relu();
        let kernels = self.cdna.kernels(&h5);
        self.cdna.apply(image, &kernels, &self.mask.forward(&e6))
    }

    /// The inference network's posterior over `z` from whole sequences `[B,T,3,S,S]`
    /// (T = context + predict): mean and log-variance `[B,lc,S/8,S/8]`.
    pub fn posterior(&self, frames: &Tensor) -> (Tensor, Tensor) {
        let s = frames.size();
        let mut x = frames.reshape([s[0], s[1] * s[2], s[3], s[4]]);
        for (c, n) in self.post.iter().zip(&self.post_ln) {
            x = n.forward(&c.forward(&x)).relu();
        }
        (self.post_mean.forward(&x), self.post_logvar.forward(&x))
    }

    /// A latent from the prior N(0, I) for `b` sequences.
    pub fn prior_sample(&self, b: i64, device: tch::Device) -> Tensor {
        let ls = self.cfg.latent_size();
        Tensor::randn([b, self.cfg.latent_channels, ls, ls], (Kind::Float, device))
    }

    /// Unrolls over `frames` `[B,T,3,S,S]` with actions `[B,T,A]` (action t leads from frame t
    /// to t+1): returns the predictions of frames 1..T `[B,T-1,3,S,S]`. The first `context`
    /// inputs are ground truth; later ones are ground truth for the samples where `use_truth`
    /// `[B]` is true (scheduled sampling) and the model's own previous prediction otherwise.
    pub fn unroll(
        &self,
        frames: &Tensor,
        actions: &Tensor,
        z: &Tensor,
        use_truth: &Tensor,
    ) -> Tensor {
        let t = frames.size()[1];
        let mut st = GenState::new();
        let mut preds: Vec<Tensor> = Vec::new();
        let keep = use_truth.to_kind(Kind::Float).view([-1, 1, 1, 1]);
        for i in 0..t - 1 {
            let truth = frames.select(1, i);
            let input = if (i as usize) < self.cfg.context {
                truth
            } else {
                let prev = preds
                    .last()
                    .expect("a prediction precedes every non-context step");
                &truth * &keep + prev * (1.0 - &keep)
            };
            preds.push(self.step(&input, &actions.select(1, i), z, &mut st));
        }
        Tensor::stack(&preds, 1)
    }

    /// Predicts `future` `[B,H,A]` steps from `context` frames `[B,C,3,S,S]` and the `C-1`
    /// actions between them `[B,C-1,A]`, with `z` from the prior: returns `[B,H,3,S,S]`.
    pub fn predict(
        &self,
        context: &Tensor,
        context_actions: &Tensor,
        future: &Tensor,
        z: &Tensor,
    ) -> Tensor {
        let c = context.size()[1];
        let h = future.size()[1];
        let mut st = GenState::new();
        for i in 0..c - 1 {
            let _ = self.step(
                &context.select(1, i),
                &context_actions.select(1, i),
                z,
                &mut st,
            );
        }
        let mut img = context.select(1, c - 1);
        let mut out = Vec::with_capacity(h as usize);
        for i in 0..h {
            img = self.step(&img, &future.select(1, i), z, &mut st);
            out.push(img.shallow_clone());
        }
        Tensor::stack(&out, 1)
    }
}

/// KL(N(mean, exp(logvar)) ‖ N(0, I)) per sequence, summed over the latent's elements: `[B]`.
pub fn kl_to_prior(mean: &Tensor, logvar: &Tensor) -> Tensor {
    let b = mean.size()[0];
    ((mean.square() + logvar.exp() - 1.0 - logvar) * 0.5)
        .view([b, -1])
        .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

/// A reparameterised sample `mean + exp(logvar / 2) · ε`.
pub fn sample(mean: &Tensor, logvar: &Tensor) -> Tensor {
    mean + (logvar * 0.5).exp() * mean.randn_like()
}

impl Sv2p {
    /// Deterministic one-step prediction with z = 0 and zero actions (for shape checks).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let b = x.size()[0];
        let ls = self.cfg.latent_size();
        let z = Tensor::zeros(
            [b, self.cfg.latent_channels, ls, ls],
            (Kind::Float, x.device()),
        );
        let a = Tensor::zeros([b, self.cfg.action_dim], (Kind::Float, x.device()));
        self.step(x, &a, &z, &mut GenState::new())
    }
}
