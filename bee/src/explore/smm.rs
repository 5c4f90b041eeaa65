//! SMM's reward: log p*(z) − log p(z), with p* a latent VAE fitted to the example latents and p
//! one fitted to the agent's latents (both ELBO estimates). The example term's weight is a
//! setting: 1 in the paper, 1000 in the released code.
//!
//! `smm_variant = "released"` runs what the authors' released code does instead: its two
//! optimizers are swapped, so neither density VAE ever changes from its random initialisation,
//! and its reward is `1000 · SE_goal − SE_density` (summed squared reconstruction errors on a
//! sampled code), the paper's formula with the sign inverted.

use super::{load_trained, save_trained, Contents, RewardModel, UpdateCtx};
use crate::config::{BeeConfig, LatentInput, SmmVariant};
use crate::models::smm::LatentVae;
use crate::world::Trained;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The two density models.
pub struct SmmReward {
    agent: Trained<LatentVae>,
    examples: Trained<LatentVae>,
    example_weight: f64,
    variant: SmmVariant,
    input: LatentInput,
}

/// SMM's state reward `[N]` of latents `[N, L]` under `variant`, with the example model `p_star`
/// (weighted `weight`) and the agent model `p`.
pub fn smm_reward(
    variant: SmmVariant,
    weight: f64,
    p_star: &LatentVae,
    p: &LatentVae,
    z: &Tensor,
) -> Tensor {
    match variant {
        SmmVariant::Paper => p_star.log_density(z) * weight - p.log_density(z),
        SmmVariant::Released => p_star.squared_error(z) * weight - p.squared_error(z),
    }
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
            example_weight: cfg.smm_weight(),
            variant: cfg.smm_variant,
            input: cfg.latent_input,
        }
    }
}

impl RewardModel for SmmReward {
    fn latent_reward(&self, z: &Tensor) -> Option<Tensor> {
        // The densities are fp32 models; planned latents may come in bf16.
        let z = z.to_kind(Kind::Float);
        Some(smm_reward(
            self.variant,
            self.example_weight,
            &self.examples.net,
            &self.agent.net,
            &z,
        ))
    }
    fn update(&mut self, ctx: &mut UpdateCtx) -> Option<f64> {
        if ctx.examples.is_empty() || ctx.replay.is_empty() {
            return None;
        }
        let n = ctx.cfg.batch_size;
        let ex = ctx.sample_examples(n);
        let ag = ctx.replay.sample_frames(n, ctx.rng);
        let z_ex = ctx.image.embed_as(&ex, n, self.input);
        let z_ag = ctx.image.embed_as(&ag, n, self.input);
        let mut total = 0.0;
        for (model, z) in [(&mut self.examples, z_ex), (&mut self.agent, z_ag)] {
            let loss = model.net.neg_elbo(&z).mean(Kind::Float);
            // The released code steps the other model's optimizer, whose gradients are zero:
            // its loss is computed and reported, and nothing changes.
            if self.variant == SmmVariant::Paper {
                model.opt.backward_step(&loss);
            }
            total += f64::try_from(&loss).unwrap_or(f64::NAN);
        }
        Some(total / 2.0)
    }
    fn save(&self, dir: &Path, what: Contents) -> Result<(), tch::TchError> {
        save_trained(&self.agent, &dir.join("smm_agent"), what)?;
        save_trained(&self.examples, &dir.join("smm_examples"), what)
    }
    fn load(&mut self, dir: &Path, what: Contents) -> Result<(), tch::TchError> {
        load_trained(&mut self.agent, &dir.join("smm_agent"), what)?;
        load_trained(&mut self.examples, &dir.join("smm_examples"), what)
    }
}
