//! Every setting of the algorithm, with the paper's numbers as defaults (`paper` preset) and a
//! `tiny` preset small enough for tests. Where the authors' released code differs from the paper,
//! the released variant is an option.

use crate::device::{DeviceKind, Precision};
use crate::models::discriminator::EnsembleReward;
use crate::models::dynamics::DynamicsKind;
pub use crate::models::posterior::LatentInput;
use crate::models::posterior::{PosteriorHead, LOGVAR_MAX, LOGVAR_MIN, SIGMA_MIN};
use crate::models::vae::{VaeInit, VaeRecipe};
use crate::planner::cem::CemConfig;
use serde::{Deserialize, Serialize};

/// The exploration method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Batch Exploration with Examples: max of relevance discriminators.
    #[default]
    Bee,
    /// Variance of an ensemble of dynamics models (Plan2Explore-style).
    Disagreement,
    /// State marginal matching: log p*(z) − log p(z).
    Smm,
    /// Uniform random actions.
    Random,
}

impl Method {
    /// Every method, in the order `--help` lists them.
    pub const ALL: [Method; 4] = [
        Method::Bee,
        Method::Disagreement,
        Method::Smm,
        Method::Random,
    ];

    /// Whether the method learns anything (every method but Random): models, training,
    /// planning, the encoder's health.
    pub fn learns(self) -> bool {
        self != Method::Random
    }

    /// Whether the method needs example images (BEE's discriminators, SMM's target density).
    pub fn needs_examples(self) -> bool {
        matches!(self, Method::Bee | Method::Smm)
    }

    /// Whether its reward comes from relevance discriminators (their chance-level warning).
    pub fn has_discriminators(self) -> bool {
        self == Method::Bee
    }

    /// Whether its reward models train in every update rather than once per episode (SMM's
    /// densities, as the paper and the released code train them).
    pub fn reward_trains_every_update(self) -> bool {
        self == Method::Smm
    }

    /// How many latent dynamics models it keeps: Disagreement's ensemble, else one.
    pub fn dynamics_models(self, cfg: &BeeConfig) -> usize {
        if self == Method::Disagreement {
            cfg.disagreement_models
        } else {
            1
        }
    }

    /// Whether its reward models are trained on and score posterior samples when
    /// `latent_input = "sample"` (Disagreement's reward is the dynamics' spread: no).
    pub fn reward_reads_latent_input(self) -> bool {
        self != Method::Disagreement
    }

    /// What its reward models are, for benchmark output.
    pub fn reward_models(self, cfg: &BeeConfig) -> String {
        match self {
            Method::Bee => format!("{} discriminators", cfg.discriminators),
            Method::Disagreement => format!("{} dynamics models", cfg.disagreement_models),
            Method::Smm => "SMM densities".into(),
            Method::Random => "nothing".into(),
        }
    }

    /// The method's name as written in configs and datasets.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Bee => "bee",
            Method::Disagreement => "disagreement",
            Method::Smm => "smm",
            Method::Random => "random",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bee" => Ok(Self::Bee),
            "disagreement" => Ok(Self::Disagreement),
            "smm" => Ok(Self::Smm),
            "random" => Ok(Self::Random),
            o => Err(format!(
                "unknown method '{o}': use bee, disagreement, smm or random"
            )),
        }
    }
}

/// When the discriminators are updated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscriminatorSchedule {
    /// Once at the end of each episode (paper appendix, released code).
    #[default]
    PerEpisode,
    /// In every one of the U updates (the paper's Algorithm 1).
    EveryUpdate,
}

/// Which SMM the `smm` method runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SmmVariant {
    /// The paper's: both density VAEs train, reward `w · log p*(z) − log p(z)` (β-ELBOs).
    #[default]
    Paper,
    /// The released code's: the density VAEs stay at their seeded random initialisation (its
    /// optimizers are swapped), reward `1000 · SE_goal − SE_density` (summed squared
    /// reconstruction errors on a sampled code, i.e. the paper's sign inverted).
    Released,
}

/// The discriminators' loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DiscriminatorLoss {
    /// Mixup BCE (input and label mixed over a random pairing; `mixup_weight` can add clean BCE).
    #[default]
    Paper,
    /// The released code's: clean BCE + 0.1 × output-consistency mixup (each agent latent mixed
    /// with an example latent, the target is the mixed outputs), summed over the ensemble.
    Released,
}

/// The image VAE's loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VaeLossKind {
    /// Summed squared pixel error + β · summed KL per image, reconstructing the cropped input.
    #[default]
    Paper,
    /// The released code's: per-pixel mean squared error + β · per-dimension mean KL for the agent
    /// and the example batch each (summed), reconstructing the uncropped frame from the cropped one.
    Released,
    /// The paper's loss divided by the pixel values per image (3·64·64): the paper's balance of
    /// reconstruction and KL at the released loss's gradient scale (isolates Adam's ε).
    PaperPerPixel,
}

/// How the crop augmentation draws its offsets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CropOffsets {
    /// An offset per frame, each axis uniform in 0..=2·pad.
    #[default]
    PerFrame,
    /// One offset per batch (the agent frames and the examples each), each axis uniform in
    /// 0..2·pad, as the released code's `pix_augment` draws it.
    PerBatch,
}

/// The settings of one image-VAE training step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VaeStep {
    /// Crop padding in pixels.
    pub pad: i64,
    /// How crop offsets are drawn.
    pub crop: CropOffsets,
    /// KL weight.
    pub beta: f64,
    /// The loss.
    pub loss: VaeLossKind,
}

/// What the released code weights log p*(z) by in SMM's reward.
pub const RELEASED_SMM_EXAMPLE_WEIGHT: f64 = 1000.0;

/// The released code's weight of its mixup term.
pub const RELEASED_MIXUP_WEIGHT: f64 = 0.1;

/// Which presets exist.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Every number from the paper.
    #[default]
    Paper,
    /// Small models and samples for tests and the quickstart.
    Tiny,
}

/// All algorithm settings of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeeConfig {
    /// Exploration method.
    pub method: Method,
    /// Where tensors live.
    pub device: DeviceKind,
    /// What the networks compute in: `fp32` (default), `bf16`, or `auto` (bf16 where the CPU has
    /// `avx512_bf16` or AMX, else fp32). A run records the resolved value.
    pub precision: Precision,
    /// libtorch intra-op threads; 0 = every core.
    pub torch_threads: usize,
    /// With two or more intra-op threads, run the dynamics half of each update on a second
    /// thread while the VAE takes its next step (same result, about half the wall time).
    pub pipeline: bool,
    /// Latent size L.
    pub latent: i64,
    /// KL weight of the image VAE.
    pub vae_beta: f64,
    /// Adam learning rate (one optimizer per model).
    pub lr: f64,
    /// The image VAE's own learning rate; unset: `lr`. The paper preset sets 3e-4: with the
    /// paper's 1e-3 the encoder's ReLU layers thin out over an online run (encoder ablation,
    /// arm A10: docs/results/encoder/README.md).
    pub vae_lr: Option<f64>,
    /// Dynamics architecture.
    pub dynamics: DynamicsKind,
    /// Hidden width of dynamics networks.
    pub dynamics_hidden: i64,
    /// Discriminator ensemble size.
    pub discriminators: usize,
    /// How the ensemble's outputs become the reward.
    pub ensemble_reward: EnsembleReward,
    /// When the discriminators are trained.
    pub discriminator_schedule: DiscriminatorSchedule,
    /// Mixup α (λ ~ Beta(α, α)).
    pub mixup_alpha: f64,
    /// The discriminators' loss: the paper's mixup BCE or the released code's.
    pub discriminator_loss: DiscriminatorLoss,
    /// With the paper loss: `None` is the mixup BCE alone, `Some(w)` adds clean BCE, i.e. clean
    /// BCE + w · mixup BCE (not the released recipe, whose mixup term is a different loss).
    pub mixup_weight: Option<f64>,
    /// What the reward models are trained on and scored with (planning starts from the mean).
    pub latent_input: LatentInput,
    /// The image VAE's loss.
    pub vae_loss: VaeLossKind,
    /// How the VAE's posterior head parameterises σ: `log_var` (ours), `bounded_log_var`, or
    /// `sigma` (clamped at 1e-5, the released code).
    pub vae_posterior: PosteriorHead,
    /// The VAE's initialisation: `tch` (He-uniform, zero conv biases) or `torch` (PyTorch's
    /// defaults, the released code).
    pub vae_init: VaeInit,
    /// A ReLU after the decoder's third FC layer: the paper's text (`true`); the released
    /// code has none.
    pub vae_decoder_last_relu: bool,
    /// Crop offsets per frame (ours) or per batch (the released code).
    pub crop_offsets: CropOffsets,
    /// 0: the posterior's σ starts wherever the initialisation puts it (near 1 under tch's).
    /// `s > 0`: it starts at `s` for every input (zero weights and a matching bias in the spread
    /// half of `enc_fc2`). Neither the paper nor the released code sets it.
    pub vae_init_sigma: f64,
    /// Dynamics models in the Disagreement ensemble.
    pub disagreement_models: usize,
    /// SMM latent-VAE code size.
    pub smm_code: i64,
    /// SMM latent-VAE β.
    pub smm_beta: f64,
    /// Which SMM: the paper's or the released code's.
    pub smm_variant: SmmVariant,
    /// Weight of log p*(z) in the SMM reward; unset: 1 (paper variant) or 1000 (released).
    pub smm_example_weight: Option<f64>,
    /// Episodes of uniform random actions before planning starts.
    pub warmup_episodes: usize,
    /// Model updates after each episode (U).
    pub updates_per_episode: usize,
    /// Batch size of every update (frames or sequences).
    pub batch_size: usize,
    /// Sequences are drawn from this many most recent episodes.
    pub recent_episodes: usize,
    /// Dynamics horizon curriculum: `(episodes, H)` stages in order; after the last, `final_horizon`.
    pub horizon_curriculum: Vec<(usize, usize)>,
    /// Dynamics horizon after the curriculum.
    pub final_horizon: usize,
    /// Crop augmentation padding in pixels.
    pub crop_pad: i64,
    /// Train the VAE on a balanced batch of example frames too (sim: yes; the real robot: no).
    pub vae_examples: bool,
    /// The exploration planner.
    pub planner: CemConfig,
    /// Probability of replacing each planned action by a uniformly random one.
    pub random_action_prob: f64,
    /// Steps executed per plan before replanning.
    pub replan_every: usize,
}

impl Default for BeeConfig {
    fn default() -> Self {
        Self::preset(Preset::Paper)
    }
}

impl BeeConfig {
    /// The settings of a preset.
    pub fn preset(p: Preset) -> Self {
        let paper = Self {
            method: Method::Bee,
            device: DeviceKind::Cpu,
            precision: Precision::Fp32,
            torch_threads: 0,
            pipeline: true,
            latent: 256,
            vae_beta: 1e-3,
            lr: 1e-3,
            // Arm A10 of the encoder ablation (docs/results/encoder/README.md, Round 7): the
            // VAE alone at 3e-4 kept the encoder alive for 400 online door episodes, where at
            // the paper's 1e-3 its layers thin out. Every other model keeps `lr`.
            vae_lr: Some(3e-4),
            dynamics: DynamicsKind::Lstm,
            dynamics_hidden: 128,
            discriminators: 3,
            ensemble_reward: EnsembleReward::Max,
            discriminator_schedule: DiscriminatorSchedule::PerEpisode,
            mixup_alpha: 1.0,
            discriminator_loss: DiscriminatorLoss::Paper,
            mixup_weight: None,
            latent_input: LatentInput::Mean,
            // The encoder ablation's choice (docs/results/encoder/README.md, arm A9): the
            // paper's summed loss kills the encoder at lr 1e-3; per pixel, with σ starting at
            // 0.1, it keeps coding the scene in every domain and precision.
            vae_loss: VaeLossKind::PaperPerPixel,
            vae_posterior: PosteriorHead::LogVar,
            vae_init: VaeInit::Tch,
            vae_decoder_last_relu: true,
            crop_offsets: CropOffsets::PerFrame,
            vae_init_sigma: 0.1,
            disagreement_models: 5,
            smm_code: 100,
            smm_beta: 0.5,
            smm_variant: SmmVariant::Paper,
            smm_example_weight: None,
            warmup_episodes: 100,
            updates_per_episode: 20,
            batch_size: 32,
            recent_episodes: 500,
            horizon_curriculum: vec![(50, 2), (100, 4), (150, 8)],
            final_horizon: 10,
            crop_pad: 4,
            vae_examples: true,
            planner: CemConfig::default(),
            random_action_prob: 0.1,
            replan_every: 10,
        };
        match p {
            Preset::Paper => paper,
            Preset::Tiny => Self {
                latent: 32,
                dynamics_hidden: 32,
                warmup_episodes: 1,
                updates_per_episode: 2,
                batch_size: 8,
                horizon_curriculum: vec![(1, 2)],
                final_horizon: 4,
                planner: CemConfig {
                    samples: 64,
                    ..CemConfig::default()
                },
                ..paper
            },
        }
    }

    /// The dynamics horizon H for training after `episodes` collected episodes.
    pub fn horizon_at(&self, episodes: usize) -> usize {
        let mut start = 0;
        for &(len, h) in &self.horizon_curriculum {
            if episodes < start + len {
                return h;
            }
            start += len;
        }
        self.final_horizon
    }

    /// The image VAE's head and decoder.
    pub fn vae_recipe(&self) -> VaeRecipe {
        VaeRecipe {
            head: self.vae_posterior,
            decoder_last_relu: self.vae_decoder_last_relu,
        }
    }

    /// What one VAE training step needs of these settings.
    pub fn vae_step(&self) -> VaeStep {
        VaeStep {
            pad: self.crop_pad,
            crop: self.crop_offsets,
            beta: self.vae_beta,
            loss: self.vae_loss,
        }
    }

    /// The weight of log p*(z) in SMM's reward: the explicit setting, else the variant's.
    pub fn smm_weight(&self) -> f64 {
        self.smm_example_weight.unwrap_or(match self.smm_variant {
            SmmVariant::Paper => 1.0,
            SmmVariant::Released => RELEASED_SMM_EXAMPLE_WEIGHT,
        })
    }

    /// Checks the settings for values that cannot work, with a message that says which.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("latent", self.latent as f64),
            ("lr", self.lr),
            ("vae_lr", self.vae_lr.unwrap_or(self.lr)),
            ("batch_size", self.batch_size as f64),
            ("discriminators", self.discriminators as f64),
            ("disagreement_models", self.disagreement_models as f64),
            ("planner.samples", self.planner.samples as f64),
            ("planner.horizon", self.planner.horizon as f64),
            ("replan_every", self.replan_every as f64),
            ("final_horizon", self.final_horizon as f64),
        ];
        for (k, v) in pos {
            if v.is_nan() || v <= 0.0 {
                return Err(format!("{k} must be > 0 (got {v})"));
            }
        }
        if self.method == Method::Disagreement && self.disagreement_models < 2 {
            return Err("disagreement needs at least 2 dynamics models".into());
        }
        if !(0.0..=1.0).contains(&self.random_action_prob) {
            return Err(format!(
                "random_action_prob must be in [0, 1] (got {})",
                self.random_action_prob
            ));
        }
        if let (DiscriminatorLoss::Released, Some(w)) = (self.discriminator_loss, self.mixup_weight)
        {
            return Err(format!(
                "mixup_weight = {w} has no meaning with discriminator_loss = \"released\" (its \
                 mixup term is the released code's output-consistency loss, weighted \
                 {RELEASED_MIXUP_WEIGHT}): remove mixup_weight, or use discriminator_loss = \"paper\""
            ));
        }
        if let (SmmVariant::Released, Some(w)) = (self.smm_variant, self.smm_example_weight) {
            if w != RELEASED_SMM_EXAMPLE_WEIGHT {
                return Err(format!(
                    "smm_example_weight = {w} conflicts with smm_variant = \"released\", which \
                     weights its example term {RELEASED_SMM_EXAMPLE_WEIGHT}: remove \
                     smm_example_weight, or use smm_variant = \"paper\""
                ));
            }
        }
        let s = self.vae_init_sigma;
        if s != 0.0 {
            let (lo, hi) = match self.vae_posterior {
                PosteriorHead::LogVar => (0.0, f64::INFINITY),
                PosteriorHead::BoundedLogVar => {
                    ((0.5 * LOGVAR_MIN).exp(), (0.5 * LOGVAR_MAX).exp())
                }
                PosteriorHead::Sigma => (SIGMA_MIN, f64::INFINITY),
            };
            if s.is_nan() || s <= lo || s >= hi {
                return Err(format!(
                    "vae_init_sigma = {s} is outside the {:?} head's range ({lo:.3e}, {hi:.3e}); \
                     0 leaves σ as the initialisation puts it",
                    self.vae_posterior
                ));
            }
        }
        if self.replan_every > self.planner.horizon {
            return Err(format!(
                "replan_every ({}) cannot exceed the planning horizon ({})",
                self.replan_every, self.planner.horizon
            ));
        }
        Ok(())
    }
}
