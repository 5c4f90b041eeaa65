//! The image encoder's health on a fixed probe set (example images plus a fixed sample of
//! warm-up frames): what a dying encoder changes, measured so that one noisy number does not
//! decide. A ReLU channel that fires on no probe image passes no gradient for those inputs; a
//! posterior mean that no longer varies over the examples makes every latent-space reward
//! flat (docs/results/README.md, "The encoder dies").

use crate::models::vae::Encoder;
use crate::world::FrameFormat;
use tch::{Kind, Tensor};

/// An encoder passes when every convolution keeps at least this fraction of its channels
/// firing on some probe image (docs/results/encoder/README.md, the pass criterion).
pub const MIN_CONV_CHANNEL_FRACTION: f64 = 0.25;
/// An encoder passes when `enc_fc1` keeps at least this fraction of its units firing on some
/// probe image (at initialisation it reads 24–34% under tch's init).
pub const MIN_FC_UNIT_FRACTION: f64 = 0.10;
/// Criterion 1 (round 1 of the ablation): the posterior mean's std per dimension over the
/// examples, averaged over dimensions, at least this (a dying one measured 0.013–0.028, live
/// ones 0.07–0.40, all with σ ≈ 0.1–0.9).
pub const MIN_EXAMPLE_SPREAD: f64 = 0.05;
/// Criterion 2 (the one in force): the example spread at least this multiple of the mean
/// posterior σ, since the decoder reads μ + σ·ε and what it can tell apart is μ's spread
/// relative to σ (dead replays read ≤ 0.071, live ones ≥ 0.159; docs/results/encoder/README.md,
/// round 3).
pub const MIN_EXAMPLE_SNR: f64 = 0.15;
/// Criterion 2's floor on the example spread itself, for a posterior whose σ collapsed.
pub const MIN_EXAMPLE_SPREAD_FLOOR: f64 = 0.01;

/// A fixed set of probe images: the examples, then agent frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProbeSet {
    /// `n_examples + n_frames` HWC u8 frames, the examples first.
    pub bytes: Vec<u8>,
    /// How many of them are examples.
    pub n_examples: usize,
    /// How many are agent frames.
    pub n_frames: usize,
}

impl ProbeSet {
    /// The first `max_examples` of `examples` and every `stride`-th of `frames` (at most
    /// `max_frames`), frames of `frame_len` bytes.
    pub fn new(
        examples: &[u8],
        frames: &[u8],
        frame_len: usize,
        max_examples: usize,
        stride: usize,
        max_frames: usize,
    ) -> Self {
        let n_examples = (examples.len() / frame_len).min(max_examples);
        let mut bytes = examples[..n_examples * frame_len].to_vec();
        let picked: Vec<&[u8]> = frames
            .chunks_exact(frame_len)
            .step_by(stride.max(1))
            .take(max_frames)
            .collect();
        for f in &picked {
            bytes.extend_from_slice(f);
        }
        Self {
            bytes,
            n_examples,
            n_frames: picked.len(),
        }
    }
}

/// What the probe measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EncoderReport {
    /// Per ReLU layer (eight convolutions, then `enc_fc1`), the fraction of channels that fire
    /// on some probe image.
    pub channel_fractions: Vec<f64>,
    /// Per ReLU layer, the fraction of all outputs over the probe set that are positive.
    pub element_fractions: Vec<f64>,
    /// The posterior's σ, averaged over dimensions and probe images.
    pub mean_sigma: f64,
    /// The posterior mean's std per dimension over the examples, averaged over dimensions.
    pub example_spread: f64,
    /// The same over the agent frames.
    pub frame_spread: f64,
    /// The distance between the examples' and the frames' mean latents.
    pub centroid_gap: f64,
}

impl EncoderReport {
    /// Runs `enc` over `set` (no gradients; draws nothing random).
    pub fn measure(enc: &Encoder, format: &FrameFormat, set: &ProbeSet) -> Self {
        let n = set.n_examples + set.n_frames;
        let probe = enc.probe(&format.frames(&set.bytes, n));
        let z = &probe.posterior.mean;
        let spread = |t: &Tensor| -> f64 {
            if t.size()[0] < 2 {
                return f64::NAN;
            }
            f64::try_from(t.std_dim([0i64].as_slice(), false, false).mean(Kind::Float))
                .unwrap_or(f64::NAN)
        };
        let (ze, zf) = (
            z.narrow(0, 0, set.n_examples as i64),
            z.narrow(0, set.n_examples as i64, set.n_frames as i64),
        );
        let centroid = |t: &Tensor| t.mean_dim([0i64].as_slice(), false, Kind::Float);
        let centroid_gap = if set.n_examples > 0 && set.n_frames > 0 {
            f64::try_from((centroid(&ze) - centroid(&zf)).norm()).unwrap_or(f64::NAN)
        } else {
            f64::NAN
        };
        Self {
            channel_fractions: probe.channel_fractions(),
            element_fractions: probe.element_fractions(),
            mean_sigma: probe.posterior.mean_std(),
            example_spread: spread(&ze),
            frame_spread: spread(&zf),
            centroid_gap,
        }
    }

    /// The lowest element fraction over the layers (the old `encoder_active` gauge).
    pub fn min_element_fraction(&self) -> f64 {
        self.element_fractions
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the layers keep their channels: every convolution
    /// [`MIN_CONV_CHANNEL_FRACTION`] of them, `enc_fc1` [`MIN_FC_UNIT_FRACTION`] of its units.
    fn channels_alive(&self) -> bool {
        let (fc, convs) = self
            .channel_fractions
            .split_last()
            .expect("the encoder has ReLU layers");
        let lowest_conv = convs.iter().copied().fold(f64::INFINITY, f64::min);
        channels_alive(lowest_conv, *fc)
    }

    /// Whether this measurement passes the criterion in force (criterion 2): the channels
    /// live, and the example spread at least [`MIN_EXAMPLE_SNR`] × the mean σ and at least
    /// [`MIN_EXAMPLE_SPREAD_FLOOR`].
    pub fn alive(&self) -> bool {
        self.channels_alive() && latent_alive(self.example_spread, self.mean_sigma)
    }

    /// Criterion 1 (the ablation's round 1): the channels live and the example spread at
    /// least [`MIN_EXAMPLE_SPREAD`], whatever σ.
    pub fn alive_by_spread(&self) -> bool {
        self.channels_alive() && self.example_spread >= MIN_EXAMPLE_SPREAD
    }
}

/// Criterion 2's channel lines, from the lowest convolution's and `enc_fc1`'s fractions.
pub fn channels_alive(lowest_conv: f64, fc: f64) -> bool {
    lowest_conv >= MIN_CONV_CHANNEL_FRACTION && fc >= MIN_FC_UNIT_FRACTION
}

/// Criterion 2's latent lines: the example spread against the mean σ, and its floor.
pub fn latent_alive(example_spread: f64, mean_sigma: f64) -> bool {
    example_spread >= MIN_EXAMPLE_SNR * mean_sigma && example_spread >= MIN_EXAMPLE_SPREAD_FLOOR
}

/// The ROC AUC of scores that should rank `pos` above `neg`: the probability that a random
/// positive outscores a random negative, ties counting one half (the Mann–Whitney U over
/// |pos|·|neg|). 0.5 is chance, 1 a perfect ranking. `None` when either side is empty or a
/// score is NaN.
pub fn roc_auc(pos: &[f64], neg: &[f64]) -> Option<f64> {
    if pos.is_empty() || neg.is_empty() || pos.iter().chain(neg).any(|x| x.is_nan()) {
        return None;
    }
    // Rank all scores together (ties get their mean rank); U = rank sum of pos − n(n+1)/2.
    let mut all: Vec<(f64, bool)> = pos
        .iter()
        .map(|&x| (x, true))
        .chain(neg.iter().map(|&x| (x, false)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j < all.len() && all[j].0 == all[i].0 {
            j += 1;
        }
        // Ranks i+1 ..= j share their mean.
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * all[i..j].iter().filter(|e| e.1).count() as f64;
        i = j;
    }
    let (p, n) = (pos.len() as f64, neg.len() as f64);
    Some((rank_sum - p * (p + 1.0) / 2.0) / (p * n))
}
