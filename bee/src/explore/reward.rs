//! The reward a method plans for ([`RewardModel`]): the one part in which BEE and its
//! baselines differ, and what it may read while it trains ([`UpdateCtx`]).

use crate::config::BeeConfig;
use crate::replay::Replay;
use crate::world::ImageModel;
use rand::rngs::StdRng;
use rand::Rng;
use std::path::Path;
use tch::{Kind, Tensor};

use super::Contents;

/// The reward a method plans for.
pub trait RewardModel {
    /// State reward `[N]` of latents `[N, L]`, for methods that score states (BEE, SMM).
    fn latent_reward(&self, z: &Tensor) -> Option<Tensor>;

    /// Score `[M]` of predicted latents `[K, M, T, L]` (K dynamics models): by default the state
    /// reward summed over the predicted steps t+1..t+T of the ensemble-mean prediction.
    fn trajectory_score(&self, preds: &Tensor) -> Tensor {
        let p = if preds.size()[0] == 1 {
            preds.select(0, 0)
        } else {
            preds.mean_dim([0i64].as_slice(), false, Kind::Float)
        };
        let (m, t, l) = (p.size()[0], p.size()[1], p.size()[2]);
        let r = self
            .latent_reward(&p.view([m * t, l]))
            .expect("state-reward model");
        r.view([m, t])
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }

    /// Reward `[T]` of executed transitions: next latents `[T, L]`, one-step predictions `[K, T, L]`.
    fn transition_rewards(&self, next_z: &Tensor, _one_step: &Tensor) -> Tensor {
        self.latent_reward(next_z).expect("state-reward model")
    }

    /// Makes whatever planning reuses until the next update (frozen copies in `kind`); called
    /// before the plans of an episode. Updates and loads must drop it.
    fn prepare_plan(&mut self, _kind: Kind) {}

    /// Called in each of the U updates after an episode; returns a loss when it trained.
    fn update(&mut self, _ctx: &mut UpdateCtx) -> Option<f64> {
        None
    }

    /// Called once at the end of each episode's updates; returns a loss when it trained.
    fn update_per_episode(&mut self, _ctx: &mut UpdateCtx) -> Option<f64> {
        None
    }

    /// Saves the model's variables (and, for a checkpoint, its optimizer state) under `dir`.
    fn save(&self, dir: &Path, what: Contents) -> Result<(), tch::TchError>;

    /// Restores what [`RewardModel::save`] wrote with the same `what`.
    fn load(&mut self, dir: &Path, what: Contents) -> Result<(), tch::TchError>;
}

/// What a reward model may use while it trains.
pub struct UpdateCtx<'a> {
    /// The image model (frozen here: encode without grad).
    pub image: &'a ImageModel,
    /// Agent data.
    pub replay: &'a Replay,
    /// Example frames (`K · frame_len` bytes).
    pub examples: &'a [u8],
    /// The run's settings.
    pub cfg: &'a BeeConfig,
    /// Seeded randomness.
    pub rng: &'a mut StdRng,
}

impl UpdateCtx<'_> {
    /// `n` example frames drawn with replacement.
    pub fn sample_examples(&mut self, n: usize) -> Vec<u8> {
        sample_examples(self.examples, self.replay.frame_len(), n, self.rng)
    }
}

/// `n` of the `examples` frames (`fl` bytes each), drawn with replacement.
pub(super) fn sample_examples(examples: &[u8], fl: usize, n: usize, rng: &mut impl Rng) -> Vec<u8> {
    let k = examples.len() / fl;
    let mut out = Vec::with_capacity(n * fl);
    for _ in 0..n {
        let i = rng.gen_range(0..k);
        out.extend_from_slice(&examples[i * fl..(i + 1) * fl]);
    }
    out
}
