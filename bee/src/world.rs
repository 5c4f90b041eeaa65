//! The world model every planning method shares: the image VAE ([`ImageModel`]) and one or more
//! latent dynamics models (one for BEE and SMM, an ensemble for Disagreement), each with its own
//! Adam. The two halves are separate fields so that the dynamics half of an update can run on a
//! second thread while the VAE takes its next step (see `explore::schedule`).

use crate::augment::{random_crop_bytes, random_crop_bytes_per_batch};
use crate::config::{BeeConfig, CropOffsets, LatentInput, VaeLossKind, VaeStep};
use crate::models::dynamics::Dynamics;
use crate::models::images_to_tensor;
use crate::models::vae::{Encoder, Vae};
use crate::optim::Adam;
use crate::replay::SequenceBatch;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// Frames per chunk of a no-grad encode: every activation buffer stays well under glibc's
/// mmap threshold, so it is reused from the heap instead of faulted in afresh at each update.
const ENCODE_CHUNK: usize = 64;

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

/// Where u8 frames go to become tensors: the device and the frame size.
#[derive(Clone, Copy, Debug)]
pub struct FrameFormat {
    /// The models' device.
    pub device: Device,
    /// `(height, width)`.
    pub image: (usize, usize),
}

impl FrameFormat {
    /// Bytes per frame.
    pub fn frame_len(&self) -> usize {
        self.image.0 * self.image.1 * 3
    }

    /// `n` u8 frames as a channels_last float tensor in [0, 1] on the device.
    pub fn frames(&self, bytes: &[u8], n: usize) -> Tensor {
        images_to_tensor(bytes, n, self.image.0, self.image.1, self.device)
    }

    /// Encodes `n` u8 frames to latent means `[n, L]` (fp32) without gradients, in chunks.
    pub fn encode(&self, enc: &Encoder, bytes: &[u8], n: usize) -> Tensor {
        self.encode_as(enc, bytes, n, LatentInput::Mean)
    }

    /// Encodes `n` u8 frames to latent means or posterior samples `[n, L]` (fp32) without
    /// gradients, in chunks.
    pub fn encode_as(&self, enc: &Encoder, bytes: &[u8], n: usize, input: LatentInput) -> Tensor {
        let fl = self.frame_len();
        tch::no_grad(|| {
            let parts: Vec<Tensor> = bytes[..n * fl]
                .chunks(ENCODE_CHUNK * fl)
                .map(|c| enc.latent(&self.frames(c, c.len() / fl), input))
                .collect();
            match parts.len() {
                1 => parts.into_iter().next().expect("one part"),
                _ => Tensor::cat(&parts, 0),
            }
        })
    }
}

/// The image VAE and its optimizer.
pub struct ImageModel {
    /// The VAE.
    pub vae: Trained<Vae>,
    /// How frames become its input.
    pub format: FrameFormat,
}

impl ImageModel {
    /// `n` u8 frames as a float tensor on the model's device.
    pub fn frames(&self, bytes: &[u8], n: usize) -> Tensor {
        self.format.frames(bytes, n)
    }

    /// Encodes u8 frames to latent means without gradients.
    pub fn embed(&self, bytes: &[u8], n: usize) -> Tensor {
        self.embed_as(bytes, n, LatentInput::Mean)
    }

    /// Encodes u8 frames to latent means or posterior samples without gradients.
    pub fn embed_as(&self, bytes: &[u8], n: usize, input: LatentInput) -> Tensor {
        let enc = tch::no_grad(|| self.vae.net.encoder());
        self.format.encode_as(&enc, bytes, n, input)
    }

    /// Crops `n` u8 frames (the augmentation, pad `pad`), then encodes them without gradients.
    pub fn embed_cropped(&self, bytes: &[u8], n: usize, pad: i64, input: LatentInput) -> Tensor {
        let (h, w) = self.format.image;
        self.embed_as(&random_crop_bytes(bytes, n, h, w, pad), n, input)
    }

    /// One VAE step on a batch of agent frames, plus example frames when given (cropped).
    pub fn step(&mut self, agent: &[u8], examples: Option<&[u8]>, s: VaeStep) -> f64 {
        let fl = self.format.frame_len();
        let (h, w) = self.format.image;
        let mut bytes = agent.to_vec();
        if let Some(ex) = examples {
            bytes.extend_from_slice(ex);
        }
        let n = bytes.len() / fl;
        let cropped = match s.crop {
            CropOffsets::PerFrame => random_crop_bytes(&bytes, n, h, w, s.pad),
            CropOffsets::PerBatch => {
                let mut c = random_crop_bytes_per_batch(agent, agent.len() / fl, h, w, s.pad);
                if let Some(ex) = examples {
                    c.extend(random_crop_bytes_per_batch(ex, ex.len() / fl, h, w, s.pad));
                }
                c
            }
        };
        let x = self.frames(&cropped, n);
        let beta = s.beta;
        let loss = match s.loss {
            VaeLossKind::Paper => self.vae.net.loss(&x, beta),
            VaeLossKind::PaperPerPixel => self.vae.net.per_pixel_loss(&x, beta),
            VaeLossKind::Released => {
                let mut parts = vec![(agent.len() / fl) as i64];
                parts.extend(examples.map(|e| (e.len() / fl) as i64));
                let target = self.frames(&bytes, n);
                self.vae.net.released_loss(&x, &target, &parts, beta)
            }
        };
        self.vae.opt.backward_step(&loss.total);
        f64::try_from(&loss.total).unwrap_or(f64::NAN)
    }
}

/// One step of every dynamics model on one batch of `n` sequences of horizon `h`, its frames
/// encoded with `enc`. Returns the mean loss over the models.
pub fn fit_dynamics(
    models: &mut [Trained<Dynamics>],
    enc: &Encoder,
    format: FrameFormat,
    batch: &SequenceBatch,
    n: usize,
    h: usize,
    action_dim: usize,
) -> f64 {
    // One batch, encoded once, for every model of the ensemble (as Plan2Explore does): the
    // members differ by their initialisation; encoding 32×(H+1) frames dominates the cost.
    let z = format
        .encode(enc, &batch.frames, n * (h + 1))
        .view([n as i64, (h + 1) as i64, -1]);
    let a = Tensor::from_slice(&batch.actions)
        .view([n as i64, h as i64, action_dim as i64])
        .to_device(format.device);
    let mut total = 0.0;
    for d in models.iter_mut() {
        let loss = d.net.loss(&z, &a);
        d.opt.backward_step(&loss);
        total += f64::try_from(&loss).unwrap_or(f64::NAN);
    }
    total / models.len() as f64
}

/// VAE + dynamics ensemble.
pub struct WorldModel {
    /// The image VAE.
    pub image: ImageModel,
    /// Dynamics models (≥ 1).
    pub dynamics: Vec<Trained<Dynamics>>,
    /// Actions per step.
    pub action_dim: usize,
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
    /// Builds the VAE and `n_dynamics` dynamics models; the VAE computes in `kind`.
    pub fn new(
        cfg: &BeeConfig,
        device: Device,
        kind: Kind,
        image: (usize, usize),
        action_dim: usize,
        n_dynamics: usize,
    ) -> Self {
        let vae = Trained::new(device, cfg.vae_lr.unwrap_or(cfg.lr), |p| {
            let mut vae = Vae::build(p, cfg.latent, kind, cfg.vae_recipe(), cfg.vae_init);
            if cfg.vae_init_sigma > 0.0 {
                vae.start_sigma(cfg.vae_init_sigma);
            }
            vae
        });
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
            image: ImageModel {
                vae,
                format: FrameFormat { device, image },
            },
            dynamics,
            action_dim,
        }
    }

    /// Encodes u8 frames to latents without gradients.
    pub fn embed(&self, bytes: &[u8], n: usize) -> Tensor {
        self.image.embed(bytes, n)
    }

    /// Latent size.
    pub fn latent(&self) -> i64 {
        self.image.vae.net.latent
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `vae_lr` sets the VAE's optimizer alone; unset, every model runs at `lr`.
    #[test]
    fn vae_lr_sets_the_vae_optimizer_alone() {
        let world = |vae_lr| {
            let cfg = BeeConfig {
                vae_lr,
                ..BeeConfig::preset(crate::Preset::Tiny)
            };
            let w = WorldModel::new(&cfg, Device::Cpu, Kind::Float, (64, 64), 5, 2);
            (
                w.image.vae.opt.lr,
                w.dynamics.iter().map(|d| d.opt.lr).collect::<Vec<_>>(),
            )
        };
        assert_eq!(world(None), (1e-3, vec![1e-3, 1e-3]));
        assert_eq!(world(Some(3e-4)), (3e-4, vec![1e-3, 1e-3]));
    }
}
