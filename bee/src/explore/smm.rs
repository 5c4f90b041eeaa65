//! SMM's reward: log p*(z) − log p(z), with p* a latent VAE fitted to the example latents and p
//! one fitted to the agent's latents (both ELBO estimates). The example term's weight is a
//! setting: 1 in the paper, 1000 in the released code.

use super::{load_trained, save_trained, RewardModel, UpdateCtx};
use crate::config::BeeConfig;
use crate::models::smm::LatentVae;
use crate::world::Trained;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The two density models.
pub struct SmmReward {
    agent: Trained<LatentVae>,
    examples: Trained<LatentVae>,
    example_weight: f64,
}

impl SmmReward {
    /// Builds both latent VAEs.
    pub fn new(cfg: &BeeConfig, device: Device) -> Self {
        let mk = || {
            Trained::new(device, cfg.lr, |p| {
                LatentVae::new(p, cfg.latent, cfg.smm_code, cfg.smm_beta)
            })
        };
        Self {
            agent: mk(),
            examples: mk(),
            example_weight: cfg.smm_example_weight,
        }
    }
}

impl RewardModel for SmmReward {
    fn latent_reward(&self, z: &Tensor) -> Option<Tensor> {
        // The densities are fp32 models; planned latents may come in bf16.
        let z = z.to_kind(Kind::Float);
        Some(
            self.examples.net.log_density(&z) * self.example_weight
                - self.agent.net.log_density(&z),
        )
    }
    fn update(&mut self, ctx: &mut UpdateCtx) -> Option<f64> {
        if ctx.examples.is_empty() || ctx.replay.is_empty() {
            return None;
        }
        let n = ctx.cfg.batch_size;
        let ex = ctx.sample_examples(n);
        let ag = ctx.replay.sample_frames(n, ctx.rng);
        let z_ex = ctx.image.embed(&ex, n);
        let z_ag = ctx.image.embed(&ag, n);
        let mut total = 0.0;
        for (model, z) in [(&mut self.examples, z_ex), (&mut self.agent, z_ag)] {
            let loss = model.net.neg_elbo(&z).mean(Kind::Float);
            model.opt.backward_step(&loss);
            total += f64::try_from(&loss).unwrap_or(f64::NAN);
        }
        Some(total / 2.0)
    }
    fn save(&self, dir: &Path) -> Result<(), tch::TchError> {
        save_trained(&self.agent, &dir.join("smm_agent"))?;
        save_trained(&self.examples, &dir.join("smm_examples"))
    }
    fn load(&mut self, dir: &Path) -> Result<(), tch::TchError> {
        load_trained(&mut self.agent, &dir.join("smm_agent"))?;
        load_trained(&mut self.examples, &dir.join("smm_examples"))
    }
}
