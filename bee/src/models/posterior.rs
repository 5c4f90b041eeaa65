//! The image VAE's diagonal Gaussian posterior and the three ways its head can parameterise the
//! spread: a log-variance (ours), a log-variance held inside soft bounds (as PETS bounds its
//! dynamics' variance), or σ itself clamped at 1e-5 (the authors' released code,
//! `models/img_vae.py:28-31`). The paper's "[512, 2L] (mean and variance)" allows each.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// How the encoder's second half of `enc_fc2` becomes the posterior's σ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosteriorHead {
    /// A log-variance: σ = exp(½·lv), unbounded.
    #[default]
    LogVar,
    /// A log-variance held in [`LOGVAR_MIN`, `LOGVAR_MAX`] by softplus bounds, which are the
    /// identity well inside them and, unlike a clamp, pass a gradient just outside them.
    BoundedLogVar,
    /// σ itself, clamped at [`SIGMA_MIN`] (the released code; no gradient below the clamp).
    Sigma,
}

impl PosteriorHead {
    /// The raw head output that this head reads as σ = `sigma` (the inverse of
    /// [`Posterior::new`]'s mapping; `sigma` must lie inside the head's range).
    pub fn raw_for_sigma(self, sigma: f64) -> f64 {
        // ln(eˣ − 1), the inverse of softplus.
        let inv_softplus = |y: f64| y.exp_m1().ln();
        let lv = 2.0 * sigma.ln();
        match self {
            PosteriorHead::LogVar => lv,
            PosteriorHead::BoundedLogVar => {
                let u = LOGVAR_MIN + inv_softplus(lv - LOGVAR_MIN);
                LOGVAR_MAX - inv_softplus(LOGVAR_MAX - u)
            }
            PosteriorHead::Sigma => sigma,
        }
    }
}

/// The released code's lower clamp on σ.
pub const SIGMA_MIN: f64 = 1e-5;
/// Lower soft bound of the bounded log-variance (σ ≥ e⁻⁵ ≈ 0.0067).
pub const LOGVAR_MIN: f64 = -10.0;
/// Upper soft bound of the bounded log-variance (σ ≤ e ≈ 2.7): the PyTorch-initialised
/// log-variance head diverged upwards (loss 2·10⁸) before the bound existed.
pub const LOGVAR_MAX: f64 = 2.0;

/// The posterior's parameters, each `[N, L]` fp32.
pub struct Posterior {
    /// μ.
    pub mean: Tensor,
    /// σ.
    pub std: Tensor,
    /// σ².
    pub var: Tensor,
    /// ln σ², computed from the head's own output (never as the log of an underflowed σ²).
    pub log_var: Tensor,
}

impl Posterior {
    /// Reads the head's raw second half `raw` `[N, L]` as `head` says.
    pub fn new(mean: Tensor, raw: Tensor, head: PosteriorHead) -> Self {
        // The log-variance heads compute σ and σ² exactly as this crate always has, so the
        // default's runs stay bit-identical.
        let from_log_var = |lv: Tensor| Self {
            std: (&lv * 0.5).exp(),
            var: lv.exp(),
            log_var: lv,
            mean: mean.shallow_clone(),
        };
        match head {
            PosteriorHead::LogVar => from_log_var(raw),
            PosteriorHead::BoundedLogVar => {
                let lv = -(-&raw + LOGVAR_MAX).softplus() + LOGVAR_MAX;
                from_log_var((lv - LOGVAR_MIN).softplus() + LOGVAR_MIN)
            }
            PosteriorHead::Sigma => {
                let std = raw.clamp_min(SIGMA_MIN);
                Self {
                    var: std.square(),
                    log_var: std.log() * 2.0,
                    std,
                    mean,
                }
            }
        }
    }

    /// A reparameterised sample `μ + σ·ε` (libtorch's generator draws ε).
    pub fn sample(&self) -> Tensor {
        &self.mean + &self.std * self.std.randn_like()
    }

    /// KL(N(μ, σ²) ‖ N(0, 1)) of each dimension, `[N, L]`: ½(μ² + σ² − ln σ² − 1).
    pub fn kl_terms(&self) -> Tensor {
        (self.mean.square() + &self.var - &self.log_var - 1.0) * 0.5
    }

    /// The mean of σ over every dimension and row (a health gauge: σ near 1 everywhere means
    /// the decoder sees mostly noise).
    pub fn mean_std(&self) -> f64 {
        f64::try_from(self.std.mean(Kind::Float)).unwrap_or(f64::NAN)
    }
}

/// What the reward models (discriminators, SMM densities) are trained on and scored with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LatentInput {
    /// The posterior mean (the latent the dynamics and planner use).
    #[default]
    Mean,
    /// A sample from the posterior (the released code).
    Sample,
}
