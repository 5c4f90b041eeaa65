//! The relevance discriminators: an ensemble of MLPs on the latent, FC [128, 64, 64, 1] with
//! spectral normalisation on every layer, ReLU between, sigmoid at the end, trained with BCE
//! (examples = 1, agent data = 0) and mixup. Each member has its own initialisation.

use super::spectral::SnLinear;
use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

/// How the ensemble's outputs become the exploration reward.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnsembleReward {
    /// Max over members (the paper's default).
    #[default]
    Max,
    /// Mean plus variance over members (the paper's ablation).
    MeanVar,
    /// The first member only (the single-discriminator ablation).
    Single,
}

/// One discriminator.
pub struct Discriminator {
    layers: Vec<SnLinear>,
}

impl Discriminator {
    /// Builds one member under `p` for latents of size `latent`.
    pub fn new(p: nn::Path, latent: i64) -> Self {
        let sizes = [latent, 128, 64, 64, 1];
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| SnLinear::new(&p / format!("l{i}"), w[0], w[1]))
            .collect();
        Self { layers }
    }

    /// Logits `[N]` for latents `[N, L]`.
    pub fn logits(&self, z: &Tensor, train: bool) -> Tensor {
        let mut h = z.shallow_clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h, train);
            if i != last {
                h = h.relu();
            }
        }
        h.squeeze_dim(-1)
    }

    /// The spectrally normalised layers (for tests).
    pub fn layers(&self) -> &[SnLinear] {
        &self.layers
    }
}

impl EnsembleReward {
    /// The reward `[N]` from the members' probabilities `[D, N]`.
    pub fn aggregate(self, p: &Tensor) -> Tensor {
        match self {
            EnsembleReward::Single => p.select(0, 0),
            EnsembleReward::Max => p.amax([0i64].as_slice(), false),
            EnsembleReward::MeanVar => {
                p.mean_dim([0i64].as_slice(), false, Kind::Float)
                    + p.var_dim([0i64].as_slice(), false, false)
            }
        }
    }
}

/// BCE with logits on mixed-up inputs: `λ·x_a + (1−λ)·x_b` with soft label `λ·y_a + (1−λ)·y_b`,
/// pairs from a random permutation, `λ ~ Beta(α, α)` per sample (α = 1 gives uniform λ).
pub fn mixup_bce(member: &Discriminator, z: &Tensor, y: &Tensor, lam: &Tensor) -> Tensor {
    let perm = Tensor::randperm(z.size()[0], (Kind::Int64, z.device()));
    let lz = lam.unsqueeze(1);
    let zm = z * &lz + z.index_select(0, &perm) * (1.0 - &lz);
    let ym = y * lam + y.index_select(0, &perm) * (1.0 - lam);
    member
        .logits(&zm, true)
        .binary_cross_entropy_with_logits::<Tensor>(&ym, None, None, tch::Reduction::Mean)
}

/// Plain BCE with logits.
pub fn bce(member: &Discriminator, z: &Tensor, y: &Tensor) -> Tensor {
    member
        .logits(z, true)
        .binary_cross_entropy_with_logits::<Tensor>(y, None, None, tch::Reduction::Mean)
}

/// The released code's loss of one member (`models/train.py`, `train_classifiers`) on `n` agent
/// latents `neg` and `n` example latents `pos`: BCE on all 2n (agent 0, example 1), plus
/// `mixup_weight` × BCE between the logit of each mixed input `λᵢ·negᵢ + (1−λᵢ)·posᵢ` and the
/// mixed *outputs* `λᵢ·σ(D(negᵢ)) + (1−λᵢ)·σ(D(posᵢ))` (not detached, as there). `train` runs
/// the spectral-norm power iteration on the first forward pass only.
pub fn released_loss(
    member: &Discriminator,
    neg: &Tensor,
    pos: &Tensor,
    lam: &Tensor,
    mixup_weight: f64,
    train: bool,
) -> Tensor {
    let n = neg.size()[0];
    let dev = neg.device();
    let logits = member.logits(&Tensor::cat(&[neg, pos], 0), train);
    let y = Tensor::cat(
        &[
            Tensor::zeros([n], (Kind::Float, dev)),
            Tensor::ones([n], (Kind::Float, dev)),
        ],
        0,
    );
    let clean =
        logits.binary_cross_entropy_with_logits::<Tensor>(&y, None, None, tch::Reduction::Mean);
    let p = logits.sigmoid();
    let target = lam * p.narrow(0, 0, n) + (1.0 - lam) * p.narrow(0, n, n);
    let lz = lam.unsqueeze(1);
    let mixed = member.logits(&(neg * &lz + pos * (1.0 - &lz)), false);
    let mix =
        mixed.binary_cross_entropy_with_logits::<Tensor>(&target, None, None, tch::Reduction::Mean);
    clean + mix * mixup_weight
}
