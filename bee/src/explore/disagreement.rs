//! The Disagreement baseline (Plan2Explore-style): the reward is the variance of the predicted
//! latents across the world model's ensemble of dynamics models; the ensemble trains with the
//! world model, so there is nothing else to train or save here.

use super::{Contents, RewardModel};
use crate::models::dynamics::ensemble_variance;
use std::path::Path;
use tch::{Kind, Tensor};

/// Ensemble-variance reward.
pub struct DisagreementReward;

impl RewardModel for DisagreementReward {
    fn latent_reward(&self, _z: &Tensor) -> Option<Tensor> {
        None
    }
    fn trajectory_score(&self, preds: &Tensor) -> Tensor {
        ensemble_variance(preds).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }
    fn transition_rewards(&self, _next_z: &Tensor, one_step: &Tensor) -> Tensor {
        // [K, T, L] -> [K, 1, T, L] so ensemble_variance gives [1, T].
        ensemble_variance(&one_step.unsqueeze(1)).squeeze_dim(0)
    }
    fn save(&self, _dir: &Path, _what: Contents) -> Result<(), tch::TchError> {
        Ok(())
    }
    fn load(&mut self, _dir: &Path, _what: Contents) -> Result<(), tch::TchError> {
        Ok(())
    }
}
