//! The Random baseline: uniform random actions, no reward (the explorer never plans for it).

use super::{Contents, RewardModel};
use std::path::Path;
use tch::Tensor;

/// No reward model.
pub struct RandomReward;

impl RewardModel for RandomReward {
    fn latent_reward(&self, z: &Tensor) -> Option<Tensor> {
        Some(z.zeros_like().select(1, 0))
    }
    fn save(&self, _dir: &Path, _what: Contents) -> Result<(), tch::TchError> {
        Ok(())
    }
    fn load(&mut self, _dir: &Path, _what: Contents) -> Result<(), tch::TchError> {
        Ok(())
    }
}
