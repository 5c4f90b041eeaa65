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
