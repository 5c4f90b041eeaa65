//! What one round of training reports: its losses ([`TrainStats`]) and the encoder's health,
//! on the last episode's frames ([`EncoderHealth`]) and on the run's probe set ([`ProbeHealth`]).

use crate::probe::EncoderReport;

/// Losses and counters of one round of training.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct TrainStats {
    /// Mean VAE loss over the updates.
    pub vae_loss: Option<f64>,
    /// Mean dynamics loss over the updates.
    pub dynamics_loss: Option<f64>,
    /// Mean reward-model loss (discriminators / SMM densities).
    pub reward_loss: Option<f64>,
    /// Dynamics horizon used.
    pub horizon: usize,
    /// With the two-thread schedule: seconds the dynamics thread worked while the main thread
    /// ran (the overlap the pipeline bought).
    pub pipeline_overlap_s: Option<f64>,
    /// The encoder's health on the last episode's frames, after the updates.
    pub encoder: Option<EncoderHealth>,
    /// The encoder's health on the run's fixed probe set, after the updates.
    pub probe: Option<ProbeHealth>,
    /// For methods that score states (BEE's discriminators, SMM's densities): the ROC AUC of
    /// that state reward on held-out examples (never trained on) against the probe's frames,
    /// after the updates. `None` without held-out examples.
    pub relevance_auc: Option<f64>,
}

/// [`EncoderReport`] on the run's probe set, flattened for `metrics.csv`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ProbeHealth {
    /// Per ReLU layer (eight convolutions, then `enc_fc1`), the fraction of channels that fire
    /// on some probe image.
    pub channels: [f64; 9],
    /// The lowest fraction of positive outputs over the layers, on the probe set.
    pub min_element: f64,
    /// The posterior's mean σ on the probe set.
    pub mean_sigma: f64,
    /// The posterior mean's spread over the probe examples.
    pub example_spread: f64,
    /// The same over the probe frames.
    pub frame_spread: f64,
    /// Whether the report passes `EncoderReport::alive`.
    pub alive: bool,
}

impl From<&EncoderReport> for ProbeHealth {
    fn from(r: &EncoderReport) -> Self {
        let mut channels = [f64::NAN; 9];
        for (c, v) in channels.iter_mut().zip(&r.channel_fractions) {
            *c = *v;
        }
        Self {
            channels,
            min_element: r.min_element_fraction(),
            mean_sigma: r.mean_sigma,
            example_spread: r.example_spread,
            frame_spread: r.frame_spread,
            alive: r.alive(),
        }
    }
}

/// Whether the image encoder still depends on its input. Adam can drive a ReLU layer's
/// pre-activations negative for every input; the layer is then dead, the posterior mean is the
/// same for every frame, and every latent-space reward is constant (docs/results/README.md).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct EncoderHealth {
    /// The lowest fraction of positive outputs over the encoder's ReLU layers.
    pub min_relu_active: f64,
    /// The mean over latent dimensions of the posterior mean's standard deviation over the frames.
    pub latent_spread: f64,
}
