//! The world model every planning method shares: the image VAE and one or more latent dynamics
//! models (one for BEE and SMM, an ensemble for Disagreement), each with its own Adam.

use crate::augment::random_crop;
use crate::config::BeeConfig;
use crate::models::dynamics::Dynamics;
use crate::models::images_to_tensor;
use crate::models::vae::Vae;
use crate::optim::Adam;
use crate::replay::Replay;
use rand::Rng;
use tch::nn::VarStore;
use tch::{Device, Tensor};

/// A network with its variables and optimizer.
pub struct Trained<M> {
    /// Variables (saved in checkpoints).
    pub vs: VarStore,
    /// The network.
    pub net: M,
    /// Its optimizer.
    pub opt: Adam,
}

impl<M> Trained<M> {
    /// Builds a network in a fresh `VarStore` on `device`, with Adam at `lr`.
    pub fn new(device: Device, lr: f64, build: impl FnOnce(tch::nn::Path) -> M) -> Self {
        let vs = VarStore::new(device);
        let net = build(vs.root());
        let opt = Adam::new(&vs, lr);
        Self { vs, net, opt }
    }
}

/// VAE + dynamics ensemble.
pub struct WorldModel {
    /// The image VAE.
    pub vae: Trained<Vae>,
    /// Dynamics models (≥ 1).
    pub dynamics: Vec<Trained<Dynamics>>,
    device: Device,
    image: (usize, usize),
    action_dim: usize,
}

/// Losses of one world-model update.
#[derive(Clone, Copy, Debug, Default)]
pub struct WorldLosses {
    /// VAE total loss.
    pub vae: f64,
    /// Mean dynamics loss over the ensemble.
    pub dynamics: f64,
}

impl WorldModel {
    /// Builds the VAE and `n_dynamics` dynamics models.
    pub fn new(
        cfg: &BeeConfig,
        device: Device,
        image: (usize, usize),
        action_dim: usize,
        n_dynamics: usize,
    ) -> Self {
        let vae = Trained::new(device, cfg.lr, |p| Vae::new(p, cfg.latent));
        let dynamics = (0..n_dynamics)
            .map(|_| {
                Trained::new(device, cfg.lr, |p| {
                    Dynamics::new(
                        p,
                        cfg.dynamics,
                        cfg.latent,
                        action_dim as i64,
                        cfg.dynamics_hidden,
                    )
                })
            })
            .collect();
        Self {
            vae,
            dynamics,
            device,
            image,
            action_dim,
        }
    }

    /// `n` u8 frames as a float tensor on the model's device.
    pub fn frames(&self, bytes: &[u8], n: usize) -> Tensor {
        images_to_tensor(bytes, n, self.image.0, self.image.1, self.device)
    }

    /// Encodes u8 frames to latents without gradients.
    pub fn embed(&self, bytes: &[u8], n: usize) -> Tensor {
        tch::no_grad(|| self.vae.net.embed(&self.frames(bytes, n)))
    }

    /// One VAE step on a batch of agent frames, plus example frames when given (cropped).
    pub fn vae_step(&mut self, agent: &[u8], examples: Option<&[u8]>, pad: i64, beta: f64) -> f64 {
        let fl = self.image.0 * self.image.1 * 3;
        let mut x = self.frames(agent, agent.len() / fl);
        if let Some(ex) = examples {
            x = Tensor::cat(&[x, self.frames(ex, ex.len() / fl)], 0);
        }
        let loss = self.vae.net.loss(&random_crop(&x, pad), beta);
        self.vae.opt.backward_step(&loss.total);
        f64::try_from(&loss.total).unwrap_or(f64::NAN)
    }

    /// One step of every dynamics model on one batch of `n` sequences of horizon `h`.
    pub fn dynamics_step(
        &mut self,
        replay: &Replay,
        n: usize,
        h: usize,
        rng: &mut impl Rng,
    ) -> Option<f64> {
        // One batch, encoded once, for every model of the ensemble (as Plan2Explore does): the
        // members differ by their initialisation; encoding 32×(H+1) frames dominates the cost.
        let batch = replay.sample_sequences(n, h, rng)?;
        let z = self
            .embed(&batch.frames, n * (h + 1))
            .view([n as i64, (h + 1) as i64, -1]);
        let a = Tensor::from_slice(&batch.actions)
            .view([n as i64, h as i64, self.action_dim as i64])
            .to_device(self.device);
        let mut total = 0.0;
        for i in 0..self.dynamics.len() {
            let d = &mut self.dynamics[i];
            let loss = d.net.loss(&z, &a);
            d.opt.backward_step(&loss);
            total += f64::try_from(&loss).unwrap_or(f64::NAN);
        }
        Some(total / self.dynamics.len() as f64)
    }

    /// Rolls `[M, T, A]` action sequences out from `z0 [1, L]` through every dynamics model:
    /// `[K, M, T, L]` for K models.
    pub fn rollout(&self, z0: &Tensor, actions: &Tensor) -> Tensor {
        let m = actions.size()[0];
        let z = z0.expand([m, z0.size()[1]], false);
        if let [d] = self.dynamics.as_slice() {
            // A single model: no stacking copy of the whole rollout.
            return d.net.rollout(&z, actions).unsqueeze(0);
        }
        Tensor::stack(
            &self
                .dynamics
                .iter()
                .map(|d| d.net.rollout(&z, actions))
                .collect::<Vec<_>>(),
            0,
        )
    }

    /// Latent size.
    pub fn latent(&self) -> i64 {
        self.vae.net.latent
    }
}
