//! The convolutional VAE of the paper's appendix: 64×64×3 frames ↔ a latent of size L (256).
//!
//! Encoder: convs (32,4,2) (32,3,1) (64,4,2) (64,3,1) (128,4,2) (128,3,1) (256,4,2) (256,3,1),
//! the stride-1 convs padded as in the released code so the last map is 2×2×256, then FC
//! 1024→512→2L (mean and a spread: log-variance or σ, see [`PosteriorHead`]). Decoder: FC [128,128,128], then transposed convs
//! (128,5,2) (64,5,2) (32,6,2) (3,6,2) from a 1×1 map to 64×64, ReLU between, sigmoid at the end.
//!
//! Frames flow in channels_last (NHWC) memory order end to end, so oneDNN never reorders
//! activations between layers. In bf16 the convolutions and matmuls run on bfloat16 casts of
//! the fp32 master weights (the cast's backward hands fp32 gradients to them); the latent head
//! (`enc_fc2`), the final sigmoid and the loss stay fp32.

use super::posterior::LatentInput;
use crate::models::cast;
use crate::models::posterior::{Posterior, PosteriorHead};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

/// What the VAE's architecture leaves open: the posterior head and the decoder's last ReLU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VaeRecipe {
    /// How the posterior's spread is parameterised.
    pub head: PosteriorHead,
    /// A ReLU after the decoder's third FC layer (`dec_fc2`): the paper's text; the released
    /// code has none there.
    pub decoder_last_relu: bool,
}

impl Default for VaeRecipe {
    fn default() -> Self {
        Self {
            head: PosteriorHead::LogVar,
            decoder_last_relu: true,
        }
    }
}

/// How the VAE's weights start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VaeInit {
    /// tch's defaults: He-uniform weights (bound √(6/fan_in), √6 times PyTorch's), zero conv biases.
    #[default]
    Tch,
    /// PyTorch's defaults (what the released code ran): weights and biases uniform in
    /// ±1/√fan_in.
    Torch,
}

/// Image side the architecture is built for.
pub const IMAGE_SIZE: i64 = 64;

/// Encoder convolutions: (out channels, kernel, stride).
const ENCODER: [(i64, i64, i64); 8] = [
    (32, 4, 2),
    (32, 3, 1),
    (64, 4, 2),
    (64, 3, 1),
    (128, 4, 2),
    (128, 3, 1),
    (256, 4, 2),
    (256, 3, 1),
];

/// Decoder transposed convolutions: (out channels, kernel), stride 2.
const DECODER: [(i64, i64); 4] = [(128, 5), (64, 5), (32, 6), (3, 6)];

/// The VAE's networks (fp32 master weights).
pub struct Vae {
    convs: Vec<nn::Conv2D>,
    fc1: nn::Linear,
    fc2: nn::Linear,
    dec_fc: Vec<nn::Linear>,
    deconvs: Vec<nn::ConvTranspose2D>,
    /// Latent size L.
    pub latent: i64,
    kind: Kind,
    recipe: VaeRecipe,
}

/// The encoder's weights in the compute precision: differentiable casts of the master weights
/// (a training step) or a detached snapshot (no-grad encodes, also on another thread).
pub struct Encoder {
    convs: Vec<(Tensor, Tensor)>,
    fc1: (Tensor, Tensor),
    fc2: (Tensor, Tensor),
    kind: Kind,
    head: PosteriorHead,
}

impl Encoder {
    /// The posterior of `[N,3,64,64]` frames in [0,1], its parameters `[N, L]` fp32.
    pub fn forward(&self, x: &Tensor) -> Posterior {
        self.forward_recording(x, None)
    }

    /// [`Encoder::forward`], pushing each ReLU layer's fraction of positive outputs onto
    /// `activity` when given (the eight convolutions, then `enc_fc1`).
    fn forward_recording(&self, x: &Tensor, mut activity: Option<&mut Vec<Tensor>>) -> Posterior {
        let mut record = |h: &Tensor| {
            if let Some(a) = activity.as_deref_mut() {
                a.push(h.gt(0.0));
            }
        };
        let mut h = cast(x, self.kind);
        for ((w, b), (_, _, s)) in self.convs.iter().zip(ENCODER) {
            let pad = if s == 1 { 1 } else { 0 };
            h = h.conv2d(w, Some(b), [s, s], [pad, pad], [1, 1], 1).relu_();
            record(&h);
        }
        // flatten follows the logical NCHW order (copying out of NHWC), as the released code.
        let h = h.flatten(1, -1);
        let h = h.linear(&self.fc1.0, Some(&self.fc1.1)).relu_();
        record(&h);
        let out = h
            .to_kind(Kind::Float)
            .linear(&self.fc2.0, Some(&self.fc2.1));
        let mut parts = out.chunk(2, 1).into_iter();
        let (mean, raw) = (parts.next().expect("mean"), parts.next().expect("spread"));
        Posterior::new(mean, raw, self.head)
    }

    /// The posterior mean, `[N, L]` fp32.
    pub fn embed(&self, x: &Tensor) -> Tensor {
        self.forward(x).mean
    }

    /// For each ReLU layer (the eight convolutions, then `enc_fc1`), the fraction of its
    /// outputs that are positive on `[N,3,64,64]` frames `x` (a layer near 0 is dead, and the
    /// latent no longer depends on the image), with the posterior mean `[N, L]` of that pass.
    pub fn relu_activity(&self, x: &Tensor) -> (Vec<f64>, Tensor) {
        let probe = self.probe(x);
        (probe.element_fractions(), probe.posterior.mean)
    }

    /// One no-grad pass over `x` that keeps, for each ReLU layer, which outputs were positive,
    /// with the posterior.
    pub fn probe(&self, x: &Tensor) -> ReluProbe {
        let mut fired = Vec::with_capacity(ENCODER.len() + 1);
        let posterior = tch::no_grad(|| self.forward_recording(x, Some(&mut fired)));
        ReluProbe { fired, posterior }
    }

    /// The posterior mean, or a reparameterised sample `μ + σ·ε` of the posterior (libtorch's
    /// generator draws ε), `[N, L]` fp32.
    pub fn latent(&self, x: &Tensor, input: LatentInput) -> Tensor {
        match input {
            LatentInput::Mean => self.embed(x),
            LatentInput::Sample => self.forward(x).sample(),
        }
    }
}

/// What one probe pass saw: per ReLU layer (the eight convolutions, then `enc_fc1`), a boolean
/// `[N, C, H, W]` or `[N, C]` mask of the outputs that were positive, and the posterior.
pub struct ReluProbe {
    /// Positive-output masks, one per ReLU layer.
    pub fired: Vec<Tensor>,
    /// The posterior of the probe frames.
    pub posterior: Posterior,
}

impl ReluProbe {
    /// Per layer, the fraction of all its outputs that are positive.
    pub fn element_fractions(&self) -> Vec<f64> {
        self.fired
            .iter()
            .map(|m| f64::try_from(m.to_kind(Kind::Float).mean(Kind::Float)).unwrap_or(f64::NAN))
            .collect()
    }

    /// Per layer, the fraction of its channels (FC units for `enc_fc1`) positive somewhere on
    /// some probe frame. A channel at 0 is dead for this input set: it passes no gradient.
    pub fn channel_fractions(&self) -> Vec<f64> {
        self.fired
            .iter()
            .map(|m| {
                // Reduce every axis but the channel one (1); the masks are logical NCHW.
                let any = match m.dim() {
                    4 => m.any_dims([0i64, 2, 3].as_slice(), false),
                    _ => m.any_dims([0i64].as_slice(), false),
                };
                f64::try_from(any.to_kind(Kind::Float).mean(Kind::Float)).unwrap_or(f64::NAN)
            })
            .collect()
    }
}

/// What one VAE loss evaluation produced.
pub struct VaeLoss {
    /// Reconstruction + β·KL, averaged over the batch (differentiable).
    pub total: Tensor,
    /// Sum of squared pixel errors per image, batch mean.
    pub recon: f64,
    /// KL to the unit Gaussian per image, batch mean.
    pub kl: f64,
}

impl VaeLoss {
    fn new(total: Tensor, recon: Tensor, kl: Tensor) -> Self {
        Self {
            recon: f64::try_from(&recon).unwrap_or(f64::NAN),
            kl: f64::try_from(&kl).unwrap_or(f64::NAN),
            total,
        }
    }
}

impl Vae {
    /// Builds the VAE under `p` with latent size `latent`, computing in fp32.
    pub fn new(p: nn::Path, latent: i64) -> Self {
        Self::with_kind(p, latent, Kind::Float)
    }

    /// Builds the VAE computing in `kind` (`Float` or `BFloat16`); weights are fp32 either way.
    pub fn with_kind(p: nn::Path, latent: i64, kind: Kind) -> Self {
        Self::build(p, latent, kind, VaeRecipe::default(), VaeInit::Tch)
    }

    /// Builds the VAE computing in `kind` with `recipe`'s head and decoder, initialised by `init`.
    pub fn build(p: nn::Path, latent: i64, kind: Kind, recipe: VaeRecipe, init: VaeInit) -> Self {
        let mut convs = Vec::new();
        let mut cin = 3;
        for (i, (cout, k, s)) in ENCODER.into_iter().enumerate() {
            let padding = if s == 1 { 1 } else { 0 };
            let cfg = nn::ConvConfig {
                stride: s,
                padding,
                ..Default::default()
            };
            convs.push(nn::conv2d(&p / format!("enc{i}"), cin, cout, k, cfg));
            cin = cout;
        }
        let fc1 = nn::linear(&p / "enc_fc1", 256 * 2 * 2, 512, Default::default());
        let fc2 = nn::linear(&p / "enc_fc2", 512, 2 * latent, Default::default());
        let dec_fc = vec![
            nn::linear(&p / "dec_fc0", latent, 128, Default::default()),
            nn::linear(&p / "dec_fc1", 128, 128, Default::default()),
            nn::linear(&p / "dec_fc2", 128, 128, Default::default()),
        ];
        let mut deconvs = Vec::new();
        let mut cin = 128;
        for (i, (cout, k)) in DECODER.into_iter().enumerate() {
            let cfg = nn::ConvTransposeConfig {
                stride: 2,
                ..Default::default()
            };
            deconvs.push(nn::conv_transpose2d(
                &p / format!("dec{i}"),
                cin,
                cout,
                k,
                cfg,
            ));
            cin = cout;
        }
        let mut vae = Self {
            convs,
            fc1,
            fc2,
            dec_fc,
            deconvs,
            latent,
            kind,
            recipe,
        };
        if init == VaeInit::Torch {
            vae.reset_torch_default();
        }
        vae
    }

    /// Re-initialises every layer as PyTorch does by default, which is what the released code
    /// ran: weights and biases uniform in ±1/√fan_in. tch's defaults differ (He-uniform weights,
    /// √6 times wider, and zero convolution biases).
    pub fn reset_torch_default(&mut self) {
        fn reset(ws: &mut Tensor, bs: &mut Option<Tensor>, fan_in: i64) {
            let b = 1.0 / (fan_in as f64).sqrt();
            tch::no_grad(|| {
                let _ = ws.uniform_(-b, b);
                if let Some(bs) = bs {
                    let _ = bs.uniform_(-b, b);
                }
            });
        }
        // fan_in as torch.nn.init computes it: size(1) × receptive field, for convs and
        // transposed convs alike.
        let fan = |w: &Tensor| w.size()[1..].iter().product::<i64>();
        for l in &mut self.convs {
            let f = fan(&l.ws);
            reset(&mut l.ws, &mut l.bs, f);
        }
        for l in self.dec_fc.iter_mut().chain([&mut self.fc1, &mut self.fc2]) {
            let f = fan(&l.ws);
            reset(&mut l.ws, &mut l.bs, f);
        }
        for l in &mut self.deconvs {
            let f = fan(&l.ws);
            reset(&mut l.ws, &mut l.bs, f);
        }
    }

    /// Starts the posterior at σ = `sigma` for every input: the spread half of `enc_fc2` gets
    /// zero weights and the bias its head reads as `sigma`. Under tch's init σ starts near 1
    /// against a μ spread of about 0.02, so the decoder first learns to ignore a latent that is
    /// mostly noise (docs/results/encoder/README.md, round 2).
    pub fn start_sigma(&mut self, sigma: f64) {
        let raw = self.recipe.head.raw_for_sigma(sigma);
        let l = self.latent;
        let bs = self.fc2.bs.as_mut().expect("enc_fc2 has a bias");
        tch::no_grad(|| {
            let _ = self.fc2.ws.narrow(0, l, l).zero_();
            let _ = bs.narrow(0, l, l).fill_(raw);
        });
    }

    /// The compute kind.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The encoder as differentiable casts of the master weights.
    pub fn encoder(&self) -> Encoder {
        let c = |t: &Tensor| cast(t, self.kind);
        fn bias(b: &Option<Tensor>) -> &Tensor {
            b.as_ref().expect("layers have biases")
        }
        Encoder {
            convs: self
                .convs
                .iter()
                .map(|l| (c(&l.ws), c(bias(&l.bs))))
                .collect(),
            fc1: (c(&self.fc1.ws), c(bias(&self.fc1.bs))),
            fc2: (
                self.fc2.ws.shallow_clone(),
                bias(&self.fc2.bs).shallow_clone(),
            ),
            kind: self.kind,
            head: self.recipe.head,
        }
    }

    /// A detached copy of the encoder as it is now: later optimizer steps do not change it.
    pub fn snapshot(&self) -> Encoder {
        tch::no_grad(|| {
            let e = self.encoder();
            let own = |t: Tensor| t.detach().copy();
            Encoder {
                convs: e.convs.into_iter().map(|(w, b)| (own(w), own(b))).collect(),
                fc1: (own(e.fc1.0), own(e.fc1.1)),
                fc2: (own(e.fc2.0), own(e.fc2.1)),
                kind: e.kind,
                head: e.head,
            }
        })
    }

    /// Encodes `[N,3,64,64]` frames in [0,1] into their posterior, parameters `[N, L]` each.
    pub fn encode(&self, x: &Tensor) -> Posterior {
        self.encoder().forward(x)
    }

    /// The latent used for dynamics and planning: the posterior mean.
    pub fn embed(&self, x: &Tensor) -> Tensor {
        self.encode(x).mean
    }

    /// The head and decoder this VAE was built with.
    pub fn recipe(&self) -> VaeRecipe {
        self.recipe
    }

    /// Decodes `[N, L]` latents into `[N,3,64,64]` fp32 frames in [0,1] (channels_last).
    pub fn decode(&self, z: &Tensor) -> Tensor {
        let k = self.kind;
        let mut h = cast(z, k);
        let last_fc = self.dec_fc.len() - 1;
        for (i, l) in self.dec_fc.iter().enumerate() {
            h = h.linear(&cast(&l.ws, k), l.bs.as_ref().map(|b| cast(b, k)));
            if i != last_fc || self.recipe.decoder_last_relu {
                h = h.relu_();
            }
        }
        // The first transposed conv sees a 1×1 map, so it is exactly a matmul: out[n, co, y, x]
        // = Σ_ci h[n, ci] · W[ci, co, y, x] + b[co]. As one (a fast GEMM, where oneDNN's
        // deconvolution kernels are slow on a 1×1 input), with the output laid out NHWC.
        let d0 = &self.deconvs[0];
        let (cout, kh, kw) = (d0.ws.size()[1], d0.ws.size()[2], d0.ws.size()[3]);
        let w0 = cast(&d0.ws.permute([0, 2, 3, 1]).reshape([128, -1]), k);
        let b0 = cast(d0.bs.as_ref().expect("bias"), k);
        let mut h = (h.mm(&w0).view([-1, kh, kw, cout]) + b0)
            .permute([0, 3, 1, 2])
            .relu_();
        let last = self.deconvs.len() - 1;
        for (i, d) in self.deconvs.iter().enumerate().skip(1) {
            let b = d.bs.as_ref().map(|b| cast(b, k));
            h = h.conv_transpose2d(&cast(&d.ws, k), b, [2, 2], [0, 0], [0, 0], 1, [1, 1]);
            h = if i == last {
                h.to_kind(Kind::Float).sigmoid()
            } else {
                h.relu_()
            };
        }
        h
    }

    /// Reconstruction (sum of squared errors per image) + β·KL, with a reparameterised sample.
    pub fn loss(&self, x: &Tensor, beta: f64) -> VaeLoss {
        let (recon_x, post) = self.reconstruct(x);
        let recon = (recon_x - x.to_kind(Kind::Float))
            .square()
            .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
            .mean(Kind::Float);
        let kl = (post
            .kl_terms()
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float))
        .mean(Kind::Float);
        VaeLoss::new(&recon + &kl * beta, recon, kl)
    }

    /// [`Vae::loss`] divided by the pixel values per image (3·64·64): the paper's balance of
    /// reconstruction and KL at the released loss's gradient scale, which isolates what Adam's
    /// ε does at each scale. `recon` and `kl` are reported unscaled.
    pub fn per_pixel_loss(&self, x: &Tensor, beta: f64) -> VaeLoss {
        let l = self.loss(x, beta);
        VaeLoss {
            total: l.total / (3 * IMAGE_SIZE * IMAGE_SIZE) as f64,
            ..l
        }
    }

    /// The released code's loss: for each part of the batch (`parts` sizes, e.g. the agent
    /// frames then the example frames), the per-pixel mean squared error between the decoding
    /// of `x` and `target` plus β · the per-dimension mean KL; summed over the parts. `x` is the
    /// cropped input and `target` the uncropped frame.
    pub fn released_loss(&self, x: &Tensor, target: &Tensor, parts: &[i64], beta: f64) -> VaeLoss {
        let (recon_x, post) = self.reconstruct(x);
        let se = (recon_x - target.to_kind(Kind::Float)).square();
        let kl = post.kl_terms();
        let (mut start, mut rec_sum, mut kl_sum) = (0, Vec::new(), Vec::new());
        for &n in parts {
            rec_sum.push(se.narrow(0, start, n).mean(Kind::Float));
            kl_sum.push(kl.narrow(0, start, n).mean(Kind::Float));
            start += n;
        }
        let recon = Tensor::stack(&rec_sum, 0).sum(Kind::Float);
        let kl = Tensor::stack(&kl_sum, 0).sum(Kind::Float);
        VaeLoss::new(&recon + &kl * beta, recon, kl)
    }

    /// Decoding of a reparameterised posterior sample of `x`, with the posterior.
    fn reconstruct(&self, x: &Tensor) -> (Tensor, Posterior) {
        let post = self.encode(x);
        let z = post.sample();
        (self.decode(&z), post)
    }
}
