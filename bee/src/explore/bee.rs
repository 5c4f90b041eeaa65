//! BEE's reward: relevance discriminators on the latent, trained to tell example states (1)
//! from the agent's states (0); the reward is their aggregate (max by default) probability.

use super::{load_trained, save_trained, Contents, RewardModel, UpdateCtx};
use crate::augment::mixup_lambda;
use crate::config::{BeeConfig, DiscriminatorLoss, RELEASED_MIXUP_WEIGHT};
use crate::models::discriminator::{bce, mixup_bce, released_loss, Discriminator, EnsembleReward};
use crate::models::stack::DiscriminatorStack;
use crate::world::Trained;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The discriminator ensemble, one optimizer per member.
pub struct BeeReward {
    members: Vec<Trained<Discriminator>>,
    mode: EnsembleReward,
    /// The members frozen for planning (dropped whenever they train or load).
    stack: Option<DiscriminatorStack>,
}

impl BeeReward {
    /// Builds `cfg.discriminators` members, each with its own random initialisation.
    pub fn new(cfg: &BeeConfig, device: Device) -> Self {
        let members = (0..cfg.discriminators)
            .map(|_| Trained::new(device, cfg.lr, |p| Discriminator::new(p, cfg.latent)))
            .collect();
        Self {
            members,
            mode: cfg.ensemble_reward,
            stack: None,
        }
    }

    /// One step of every member, each on its own balanced batch of cropped frames; returns the
    /// mean loss over the members. The released code sums the members' losses under one
    /// optimizer for the ensemble: the same update as one Adam per member, since Adam's state
    /// is per parameter and the members share none.
    fn step(&mut self, ctx: &mut UpdateCtx) -> Option<f64> {
        if ctx.examples.is_empty() || ctx.replay.is_empty() {
            return None;
        }
        self.stack = None;
        let n = ctx.cfg.batch_size;
        let cfg = ctx.cfg;
        let mut total = 0.0;
        for m in &mut self.members {
            let pos = ctx.sample_examples(n);
            let neg = ctx.replay.sample_frames(n, ctx.rng);
            let z = ctx.image.embed_cropped(
                &[pos, neg].concat(),
                2 * n,
                cfg.crop_pad,
                cfg.latent_input,
            );
            let dev = z.device();
            let loss = match cfg.discriminator_loss {
                DiscriminatorLoss::Paper => {
                    let y = Tensor::cat(
                        &[
                            Tensor::ones([n as i64], (Kind::Float, dev)),
                            Tensor::zeros([n as i64], (Kind::Float, dev)),
                        ],
                        0,
                    );
                    let lam = mixup_lambda(2 * n as i64, cfg.mixup_alpha, dev);
                    let mixed = mixup_bce(&m.net, &z, &y, &lam);
                    match cfg.mixup_weight {
                        None => mixed,
                        Some(w) => bce(&m.net, &z, &y) + mixed * w,
                    }
                }
                DiscriminatorLoss::Released => {
                    let lam = mixup_lambda(n as i64, cfg.mixup_alpha, dev);
                    let (ex, ag) = (z.narrow(0, 0, n as i64), z.narrow(0, n as i64, n as i64));
                    released_loss(&m.net, &ag, &ex, &lam, RELEASED_MIXUP_WEIGHT, true)
                }
            };
            m.opt.backward_step(&loss);
            total += f64::try_from(&loss).unwrap_or(f64::NAN);
        }
        Some(total / self.members.len() as f64)
    }

    /// Reward aggregated over the members (also used by tests): through the frozen batched
    /// copy when planning has prepared one, else member by member in fp32.
    pub fn reward(&self, z: &Tensor) -> Tensor {
        let p = match &self.stack {
            Some(s) => s.probs(z),
            None => Tensor::stack(
                &self
                    .members
                    .iter()
                    .map(|m| m.net.logits(z, false).sigmoid())
                    .collect::<Vec<_>>(),
                0,
            ),
        };
        self.mode.aggregate(&p)
    }
}

impl RewardModel for BeeReward {
    fn latent_reward(&self, z: &Tensor) -> Option<Tensor> {
        Some(self.reward(z))
    }
    fn prepare_plan(&mut self, kind: Kind) {
        if self.stack.is_none() {
            let members: Vec<&Discriminator> = self.members.iter().map(|m| &m.net).collect();
            self.stack = Some(DiscriminatorStack::new(&members, kind));
        }
    }
    fn update(&mut self, ctx: &mut UpdateCtx) -> Option<f64> {
        self.step(ctx)
    }
    fn update_per_episode(&mut self, ctx: &mut UpdateCtx) -> Option<f64> {
        self.step(ctx)
    }
    fn save(&self, dir: &Path, what: Contents) -> Result<(), tch::TchError> {
        for (i, m) in self.members.iter().enumerate() {
            save_trained(m, &dir.join(format!("discriminator{i}")), what)?;
        }
        Ok(())
    }
    fn load(&mut self, dir: &Path, what: Contents) -> Result<(), tch::TchError> {
        self.stack = None;
        for (i, m) in self.members.iter_mut().enumerate() {
            load_trained(m, &dir.join(format!("discriminator{i}")), what)?;
        }
        Ok(())
    }
}
