//! Explorers: the policy that picks actions during collection, and the training it does between
//! episodes. BEE and its baselines share the world model and the CEM planner and differ only in
//! the reward they plan for ([`RewardModel`]).

pub mod bee;
pub mod disagreement;
mod health;
mod persist;
pub mod random;
mod reward;
mod schedule;
pub mod smm;

pub use health::{EncoderHealth, ProbeHealth, TrainStats};
use persist::PROBE_FILE;
pub use persist::{is_policy_file, load_trained, save_trained, Contents};
use reward::sample_examples;
pub use reward::{RewardModel, UpdateCtx};

use crate::config::{BeeConfig, LatentInput, Method};
use crate::device::{cpu_has_bf16, resolve_precision, select_device, DeviceError, Precision};
use crate::models::dynamics::Dynamics;
use crate::models::stack::DynamicsStack;
use crate::models::vae::Encoder;
use crate::planner::cem;
use crate::probe::{roc_auc, EncoderReport, ProbeSet};
use crate::replay::Replay;
use crate::world::WorldModel;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// Probe examples: the first this many of the run's examples.
const PROBE_EXAMPLES: usize = 50;
/// Probe frames: every `PROBE_STRIDE`-th frame of each of the first `PROBE_EPISODES` episodes.
const PROBE_EPISODES: usize = 10;
const PROBE_STRIDE: usize = 10;

/// Errors of building or restoring an explorer.
#[derive(Debug, thiserror::Error)]
pub enum ExplorerError {
    /// The device is not usable.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The settings cannot work.
    #[error("invalid settings: {0}")]
    Config(String),
    /// No example frames although the method needs them.
    #[error("method '{0}' needs example images, and none were given")]
    NoExamples(&'static str),
    /// A checkpoint could not be written or read.
    #[error("checkpoint {path}: {source}")]
    Checkpoint {
        /// The file or folder.
        path: String,
        /// What libtorch said.
        #[source]
        source: tch::TchError,
    },
}

/// An explorer: world model + reward model + planner + training schedule.
pub struct Explorer {
    cfg: BeeConfig,
    /// The encoder and dynamics frozen for planning, made at the first plan after a round of
    /// training (the weights do not change within an episode).
    plan_models: Option<(Encoder, DynamicsStack)>,
    precision_warning: Option<String>,
    device: Device,
    action_dim: usize,
    frame_len: usize,
    world: WorldModel,
    reward: Box<dyn RewardModel>,
    examples: Vec<u8>,
    /// The fixed probe set of the encoder's health: examples, then warm-up frames (added as the
    /// first episodes are trained on, then fixed; saved with the checkpoint).
    probe: ProbeSet,
    /// Examples no model trains on, kept to measure the state reward's ranking
    /// ([`TrainStats::relevance_auc`]).
    held_out: Vec<u8>,
    rng: StdRng,
    seed: u64,
}

impl Explorer {
    /// Builds an explorer for `image = (h, w)` RGB frames and `action_dim` actions in [−1, 1].
    pub fn new(
        cfg: BeeConfig,
        image: (usize, usize),
        action_dim: usize,
        examples: Vec<u8>,
        seed: u64,
    ) -> Result<Self, ExplorerError> {
        cfg.validate().map_err(ExplorerError::Config)?;
        if image != (64, 64) {
            return Err(ExplorerError::Config(format!(
                "the paper's VAE is built for 64×64 frames, got {}×{}: set the env's image size to 64",
                image.0, image.1
            )));
        }
        let frame_len = image.0 * image.1 * 3;
        if !examples.len().is_multiple_of(frame_len) {
            return Err(ExplorerError::Config(
                "example bytes are not a whole number of frames".into(),
            ));
        }
        if examples.is_empty() && cfg.method.needs_examples() {
            return Err(ExplorerError::NoExamples(cfg.method.as_str()));
        }
        let device = select_device(cfg.device)?;
        let resolved = resolve_precision(cfg.precision, cfg.device, cpu_has_bf16());
        let mut cfg = cfg;
        cfg.precision = resolved.precision;
        tch::manual_seed(seed as i64);
        let n_dyn = cfg.method.dynamics_models(&cfg);
        let world = WorldModel::new(&cfg, device, cfg.precision.kind(), image, action_dim, n_dyn);
        let reward: Box<dyn RewardModel> = match cfg.method {
            Method::Bee => Box::new(bee::BeeReward::new(&cfg, device)),
            Method::Disagreement => Box::new(disagreement::DisagreementReward),
            Method::Smm => Box::new(smm::SmmReward::new(&cfg, device)),
            Method::Random => Box::new(random::RandomReward),
        };
        let probe = ProbeSet::new(&examples, &[], frame_len, PROBE_EXAMPLES, 1, 0);
        Ok(Self {
            probe,
            cfg,
            plan_models: None,
            precision_warning: resolved.warning,
            device,
            action_dim,
            frame_len,
            world,
            reward,
            examples,
            held_out: Vec::new(),
            rng: StdRng::seed_from_u64(seed),
            seed,
        })
    }

    /// Sets the held-out examples (whole frames, never trained on) that
    /// [`TrainStats::relevance_auc`] is measured on.
    pub fn set_held_out_examples(&mut self, frames: Vec<u8>) -> Result<(), ExplorerError> {
        if !frames.len().is_multiple_of(self.frame_len) {
            return Err(ExplorerError::Config(
                "held-out example bytes are not a whole number of frames".into(),
            ));
        }
        self.held_out = frames;
        Ok(())
    }

    /// The ROC AUC of the state reward on the held-out examples against the probe's frames:
    /// whether what the planner climbs still ranks unseen target states above the agent's.
    fn relevance_auc(&self) -> Option<f64> {
        let fl = self.frame_len;
        let (n_pos, n_neg) = (self.held_out.len() / fl, self.probe.n_frames);
        if n_pos == 0 || n_neg == 0 {
            return None;
        }
        let frames = &self.probe.bytes[self.probe.n_examples * fl..];
        let score = |bytes: &[u8], n: usize| -> Option<Vec<f64>> {
            let r = tch::no_grad(|| self.reward.latent_reward(&self.world.embed(bytes, n)))?;
            Vec::<f64>::try_from(r.to_kind(Kind::Double).to_device(Device::Cpu)).ok()
        };
        roc_auc(&score(&self.held_out, n_pos)?, &score(frames, n_neg)?)
    }

    /// Reseeds every random source of planning for episode `index`, so a resumed run repeats
    /// exactly what an uninterrupted one would have done. Training reseeds on its own (see
    /// [`Self::train`]), so what planning drew never shifts what training draws.
    pub fn begin_episode(&mut self, index: u64) {
        self.reseed(index, 0);
    }

    /// Seeds libtorch's generator and ours from (run seed, episode index, stream).
    fn reseed(&mut self, index: u64, stream: u64) {
        let s = self
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(index.wrapping_mul(0xD1B5_4A32_D192_ED03))
            .wrapping_add(stream.wrapping_mul(0x94D0_49BB_1331_11EB));
        tch::manual_seed((s >> 1) as i64);
        self.rng = StdRng::seed_from_u64(s);
    }

    /// Whether episode `index` (0-based) is a warm-up episode of uniform random actions.
    pub fn is_warmup(&self, index: usize) -> bool {
        !self.cfg.method.learns() || index < self.cfg.warmup_episodes
    }

    /// Plans the next `planner.horizon` actions (row-major `[T, A]`) from the current frame, with
    /// each action replaced by a uniformly random one with probability `random_action_prob`.
    /// Returns uniform random actions during warm-up and for the Random method.
    pub fn plan(&mut self, frame: &[u8], episode_index: usize) -> Vec<f32> {
        let (t, a) = (self.cfg.planner.horizon, self.action_dim);
        if self.is_warmup(episode_index) {
            return (0..t * a)
                .map(|_| self.rng.gen_range(-1.0f32..=1.0))
                .collect();
        }
        let kind = self.cfg.precision.kind();
        if self.plan_models.is_none() {
            let models: Vec<&Dynamics> = self.world.dynamics.iter().map(|d| &d.net).collect();
            let encoder = self.world.image.vae.net.snapshot();
            self.plan_models = Some((encoder, DynamicsStack::new(&models, kind)));
            self.reward.prepare_plan(kind);
        }
        let (encoder, dynamics) = self.plan_models.as_ref().expect("just made");
        let z0 = self.world.image.format.encode(encoder, frame, 1);
        let reward = &self.reward;
        let plan = cem::plan(&self.cfg.planner, a, -1.0, 1.0, self.device, |seqs| {
            reward.trajectory_score(&dynamics.rollout(&z0, seqs))
        });
        let mut actions: Vec<f32> =
            Vec::<f32>::try_from(plan.actions.flatten(0, -1)).expect("f32 plan");
        for step in actions.chunks_mut(a) {
            if self.rng.gen::<f64>() < self.cfg.random_action_prob {
                for v in step.iter_mut() {
                    *v = self.rng.gen_range(-1.0f32..=1.0);
                }
            }
        }
        actions
    }

    /// The exploration reward of each executed transition of an episode: `frames` holds T + 1
    /// frames, `actions` T actions. Zeros for the Random method.
    pub fn transition_rewards(&self, frames: &[u8], actions: &[f32]) -> Vec<f32> {
        let t = actions.len() / self.action_dim;
        if !self.cfg.method.learns() || t == 0 {
            return vec![0.0; t];
        }
        tch::no_grad(|| {
            let z = self.world.embed(frames, t + 1);
            let a = Tensor::from_slice(actions)
                .view([t as i64, self.action_dim as i64])
                .to_device(self.device);
            let z_prev = z.narrow(0, 0, t as i64);
            let one_step = Tensor::stack(
                &self
                    .world
                    .dynamics
                    .iter()
                    .map(|d| d.net.step(&z_prev, &a, &d.net.initial_state(t as i64)).0)
                    .collect::<Vec<_>>(),
                0,
            );
            // The reward models score what they are trained on: posterior samples, if so set.
            let next_z = match self.cfg.latent_input {
                LatentInput::Sample if self.cfg.method.reward_reads_latent_input() => {
                    let fl = self.frame_len;
                    self.world
                        .image
                        .embed_as(&frames[fl..(t + 1) * fl], t, LatentInput::Sample)
                }
                _ => z.narrow(0, 1, t as i64),
            };
            let r = self.reward.transition_rewards(&next_z, &one_step);
            Vec::<f32>::try_from(r.to_kind(Kind::Float).to_device(Device::Cpu))
                .expect("f32 rewards")
        })
    }

    /// The training after an episode: U updates of VAE and dynamics (and the reward model when it
    /// trains every update), then the per-episode reward-model update. `episodes` is the number of
    /// episodes collected so far (it sets the dynamics horizon). Random trains nothing. With two
    /// or more intra-op threads the updates run as a two-thread pipeline (`schedule`).
    ///
    /// Every random draw of training comes from streams seeded by (run seed, `episodes`) here,
    /// so the round is a function of the models, their optimizer state and the replay buffer:
    /// a resumed run can redo the training of an episode committed just before a crash exactly.
    pub fn train(&mut self, replay: &Replay, episodes: usize) -> TrainStats {
        self.reseed(episodes as u64, 1);
        let h = self.cfg.horizon_at(episodes);
        self.plan_models = None;
        let mut stats = schedule::Round {
            cfg: &self.cfg,
            world: &mut self.world,
            reward: self.reward.as_mut(),
            examples: &self.examples,
            rng: &mut self.rng,
            frame_len: self.frame_len,
        }
        .run(replay, h, self.cfg.pipeline);
        if self.cfg.method.learns() {
            if let Some(last) = replay.last() {
                stats.encoder = Some(self.encoder_health(&last.frames));
                if replay.total_pushed() <= PROBE_EPISODES {
                    self.grow_probe(&last.frames);
                }
            }
            stats.probe = (self.probe.n_examples + self.probe.n_frames >= 2).then(|| {
                let enc = tch::no_grad(|| self.world.image.vae.net.encoder());
                ProbeHealth::from(&EncoderReport::measure(
                    &enc,
                    &self.world.image.format,
                    &self.probe,
                ))
            });
            stats.relevance_auc = self.relevance_auc();
        }
        stats
    }

    /// Adds every `PROBE_STRIDE`-th frame of one of the first episodes to the probe set.
    fn grow_probe(&mut self, frames: &[u8]) {
        let more = ProbeSet::new(&[], frames, self.frame_len, 0, PROBE_STRIDE, usize::MAX);
        self.probe.bytes.extend_from_slice(&more.bytes);
        self.probe.n_frames += more.n_frames;
    }

    /// The run's probe set (examples, then warm-up frames).
    pub fn probe(&self) -> &ProbeSet {
        &self.probe
    }

    /// The encoder's [`EncoderHealth`] on u8 `frames` (at least two). Draws nothing random.
    pub fn encoder_health(&self, frames: &[u8]) -> EncoderHealth {
        let image = &self.world.image;
        let n = frames.len() / self.frame_len;
        // One pass gives both: the layers' activity and the posterior means.
        let (active, z) = tch::no_grad(|| {
            image
                .vae
                .net
                .encoder()
                .relu_activity(&image.frames(frames, n))
        });
        let spread = z.std_dim([0i64].as_slice(), false, false).mean(Kind::Float);
        EncoderHealth {
            min_relu_active: active.into_iter().fold(f64::INFINITY, f64::min),
            latent_spread: f64::try_from(spread).unwrap_or(f64::NAN),
        }
    }

    /// Writes every model's variables and optimizer state, and the probe set, into `dir`
    /// (created if needed): a checkpoint.
    pub fn save(&self, dir: &Path) -> Result<(), ExplorerError> {
        self.save_contents(dir, Contents::Checkpoint)
    }

    /// Writes the variables alone into `dir` (created if needed): the policy a model snapshot
    /// holds, exactly the [`is_policy_file`] files of a checkpoint.
    pub fn save_policy(&self, dir: &Path) -> Result<(), ExplorerError> {
        self.save_contents(dir, Contents::Policy)
    }

    fn save_contents(&self, dir: &Path, what: Contents) -> Result<(), ExplorerError> {
        let ck = |path: &Path, source| ExplorerError::Checkpoint {
            path: path.display().to_string(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| ck(dir, tch::TchError::Io(e)))?;
        save_trained(&self.world.image.vae, &dir.join("vae"), what).map_err(|e| ck(dir, e))?;
        for (i, d) in self.world.dynamics.iter().enumerate() {
            save_trained(d, &dir.join(format!("dynamics{i}")), what).map_err(|e| ck(dir, e))?;
        }
        if what == Contents::Checkpoint {
            let counts = [self.probe.n_examples as i64, self.probe.n_frames as i64];
            let probe = [
                ("bytes".to_string(), Tensor::from_slice(&self.probe.bytes)),
                ("counts".to_string(), Tensor::from_slice(&counts)),
            ];
            Tensor::write_safetensors(&probe, dir.join(PROBE_FILE)).map_err(|e| ck(dir, e))?;
        }
        self.reward.save(dir, what).map_err(|e| ck(dir, e))
    }

    /// Restores a checkpoint written by [`Explorer::save`] with the same settings.
    pub fn load(&mut self, dir: &Path) -> Result<(), ExplorerError> {
        self.load_contents(dir, Contents::Checkpoint)
    }

    /// Loads the variables of a policy ([`Explorer::save_policy`], or a checkpoint) written
    /// with the same settings, for acting: the optimizer state and the probe set stay as they
    /// are, so an explorer that trains should load a checkpoint instead.
    pub fn load_policy(&mut self, dir: &Path) -> Result<(), ExplorerError> {
        self.load_contents(dir, Contents::Policy)
    }

    fn load_contents(&mut self, dir: &Path, what: Contents) -> Result<(), ExplorerError> {
        let ck = |source| ExplorerError::Checkpoint {
            path: dir.display().to_string(),
            source,
        };
        self.plan_models = None;
        load_trained(&mut self.world.image.vae, &dir.join("vae"), what).map_err(ck)?;
        for (i, d) in self.world.dynamics.iter_mut().enumerate() {
            load_trained(d, &dir.join(format!("dynamics{i}")), what).map_err(ck)?;
        }
        // Checkpoints of older builds have no probe set: the examples alone stay the probe.
        let probe = dir.join(PROBE_FILE);
        if what == Contents::Checkpoint && probe.exists() {
            let t: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&probe)
                .map_err(ck)?
                .into_iter()
                .collect();
            let get = |k: &str| {
                t.get(k).ok_or_else(|| {
                    ck(tch::TchError::FileFormat(format!(
                        "{}: no '{k}'",
                        probe.display()
                    )))
                })
            };
            let counts = Vec::<i64>::try_from(get("counts")?).map_err(ck)?;
            self.probe = ProbeSet {
                bytes: Vec::<u8>::try_from(get("bytes")?).map_err(ck)?,
                n_examples: counts[0] as usize,
                n_frames: counts[1] as usize,
            };
        }
        self.reward.load(dir, what).map_err(ck)
    }

    /// The settings, with `precision` resolved to what runs here.
    pub fn config(&self) -> &BeeConfig {
        &self.cfg
    }

    /// The precision the networks compute in (`Bf16` or `Fp32`).
    pub fn precision(&self) -> Precision {
        self.cfg.precision
    }

    /// Why the precision asked for is not the one used, if it is not.
    pub fn precision_warning(&self) -> Option<&str> {
        self.precision_warning.as_deref()
    }

    /// The world model (for diagnostics and tests).
    pub fn world(&self) -> &WorldModel {
        &self.world
    }
}
