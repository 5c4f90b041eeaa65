//! The training after an episode: U updates of the VAE and the dynamics (and of the reward model
//! when it trains every update), then the per-episode reward-model update.
//!
//! With two or more intra-op threads the updates run as a two-stage pipeline: while the main
//! thread takes VAE step k+1, a second thread runs the dynamics half of update k (the no-grad
//! encode of 32 × (H+1) frames with the encoder as it was after VAE step k, and the dynamics
//! fit). Each side gets half the threads. Every random draw happens on the main thread in the
//! sequential order, and the dynamics models are touched by one thread only, so with one
//! intra-op thread per side the result is bit-identical to the sequential schedule run with one
//! intra-op thread.

use super::{sample_examples, RewardModel, TrainStats, UpdateCtx};
use crate::config::{BeeConfig, DiscriminatorSchedule};
use crate::models::vae::{Encoder, Vae};
use crate::replay::{Replay, SequenceBatch};
use crate::world::{fit_dynamics, ImageModel, WorldModel};
use rand::rngs::StdRng;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Everything one round of training touches, borrowed apart so the halves can run in parallel.
pub(super) struct Round<'a> {
    pub cfg: &'a BeeConfig,
    pub world: &'a mut WorldModel,
    pub reward: &'a mut dyn RewardModel,
    pub examples: &'a [u8],
    pub rng: &'a mut StdRng,
    pub frame_len: usize,
}

/// The dynamics half of one update.
struct Job {
    enc: Encoder,
    batch: SequenceBatch,
}

impl Round<'_> {
    /// Runs the round; `pipeline` asks for the two-thread schedule (used when at least two
    /// intra-op threads are set).
    pub fn run(self, replay: &Replay, horizon: usize, pipeline: bool) -> TrainStats {
        let mut stats = TrainStats {
            horizon,
            ..Default::default()
        };
        if !self.cfg.method.learns() || replay.is_empty() {
            return stats;
        }
        let threads = tch::get_num_threads().max(1) as usize;
        let (cfg, rng, examples, frame_len) = (self.cfg, self.rng, self.examples, self.frame_len);
        let reward = self.reward;
        let WorldModel {
            image,
            dynamics,
            action_dim,
        } = self.world;
        let action_dim = *action_dim;
        let bs = cfg.batch_size;
        let format = image.format;
        let every = cfg.method.reward_trains_every_update()
            || cfg.discriminator_schedule == DiscriminatorSchedule::EveryUpdate;
        let mut main = Main {
            cfg,
            image,
            reward,
            replay,
            examples,
            rng,
            frame_len,
            horizon,
            every,
            vae: Vec::new(),
            rew: Vec::new(),
        };
        let dyn_losses = if pipeline && threads >= 2 {
            let (ours, theirs) = (threads - threads / 2, threads / 2);
            tch::set_num_threads(ours as i32);
            let t0 = Instant::now();
            let (losses, busy) = std::thread::scope(|s| {
                let (tx, rx) = mpsc::sync_channel::<Job>(1);
                let side = s.spawn(move || {
                    tch::set_num_threads(theirs as i32);
                    let mut out = (Vec::new(), Duration::ZERO);
                    for job in rx {
                        let t = Instant::now();
                        let (enc, batch) = (&job.enc, &job.batch);
                        out.0.push(fit_dynamics(
                            dynamics, enc, format, batch, bs, horizon, action_dim,
                        ));
                        out.1 += t.elapsed();
                    }
                    out
                });
                // The side needs its own copy: VAE step k+1 changes the weights in place.
                main.updates(|vae, batch| {
                    let enc = vae.snapshot();
                    tx.send(Job { enc, batch })
                        .expect("the dynamics thread ended early")
                });
                drop(tx);
                // The per-episode reward update overlaps the last dynamics job.
                main.per_episode();
                side.join().expect("the dynamics thread panicked")
            });
            tch::set_num_threads(threads as i32);
            // The side's busy time that fell inside the main thread's wall time.
            let wall = t0.elapsed();
            stats.pipeline_overlap_s = Some(busy.min(wall).as_secs_f64());
            losses
        } else {
            let mut losses = Vec::new();
            main.updates(|vae, batch| {
                let enc = tch::no_grad(|| vae.encoder());
                losses.push(fit_dynamics(
                    dynamics, &enc, format, &batch, bs, horizon, action_dim,
                ))
            });
            main.per_episode();
            losses
        };
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        stats.vae_loss = mean(&main.vae);
        stats.dynamics_loss = mean(&dyn_losses);
        stats.reward_loss = mean(&main.rew);
        stats
    }
}

/// What a reward-model update sees, borrowed field by field from a [`Main`] (so that the
/// reward model itself can be borrowed mutably beside it).
macro_rules! ctx {
    ($m:expr) => {
        UpdateCtx {
            image: &*$m.image,
            replay: $m.replay,
            examples: $m.examples,
            cfg: $m.cfg,
            rng: &mut *$m.rng,
        }
    };
}

/// The main thread's side: the VAE, the reward model and every random draw.
struct Main<'a> {
    cfg: &'a BeeConfig,
    image: &'a mut ImageModel,
    reward: &'a mut dyn RewardModel,
    replay: &'a Replay,
    examples: &'a [u8],
    rng: &'a mut StdRng,
    frame_len: usize,
    horizon: usize,
    every: bool,
    vae: Vec<f64>,
    rew: Vec<f64>,
}

impl Main<'_> {
    /// The U updates; each update's dynamics half (its sequence batch, with the VAE as it is
    /// after that update's step) goes to `dynamics`, in order.
    fn updates(&mut self, mut dynamics: impl FnMut(&Vae, SequenceBatch)) {
        let (cfg, bs) = (self.cfg, self.cfg.batch_size);
        for _ in 0..cfg.updates_per_episode {
            let agent = self.replay.sample_frames(bs, self.rng);
            let ex = (cfg.vae_examples && !self.examples.is_empty())
                .then(|| sample_examples(self.examples, self.frame_len, bs, self.rng));
            self.vae
                .push(self.image.step(&agent, ex.as_deref(), cfg.vae_step()));
            if let Some(batch) = self.replay.sample_sequences(bs, self.horizon, self.rng) {
                dynamics(&self.image.vae.net, batch);
            }
            if self.every {
                let l = self.reward.update(&mut ctx!(self));
                self.rew.extend(l);
            }
        }
    }

    /// The end-of-episode reward-model update.
    fn per_episode(&mut self) {
        if self.cfg.discriminator_schedule == DiscriminatorSchedule::PerEpisode {
            let l = self.reward.update_per_episode(&mut ctx!(self));
            self.rew.extend(l);
        }
    }
}
