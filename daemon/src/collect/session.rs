//! One session of a run: from opening its env, dataset and models (restored where it
//! stopped) to its last episode, one [`Session::episode`] at a time, then [`Session::finish`]
//! cuts the final version and saves the run's status.

use super::charts;
use super::control::{RunControl, StopMode};
use super::metrics::{self, EpisodeRow};
use super::{backend, chart_label, episode, examples, faults, provenance, write_strip, RunEvent};
use crate::location::DataDir;
use crate::runs::config::RunConfig;
use crate::runs::{checkpoint, now_unix, RunDir, RunState, RunStatus};
use anyhow::{anyhow, Context, Result};
use bee::{EpisodeData, Explorer, Replay};
use schema::{Writer, WriterInfo};
use std::time::Instant;

/// What the loop does after an episode.
pub(super) enum Flow {
    /// Go on with the next episode.
    Next,
    /// Stop, as the control asked.
    Stop(StopMode),
    /// Pause: the robot needs a person.
    Paused(String),
}

/// The env and the models of a run, as a collector and a learner both build them.
pub(crate) struct Models {
    /// The env (sim or robot).
    pub env: backend::Backend,
    /// Its spec.
    pub spec: schema::EnvSpec,
    /// The explorer, with the run's examples (and held-out examples).
    pub explorer: Explorer,
    /// Torch intra-op threads in use.
    pub threads: usize,
}

impl Models {
    /// Opens the env, calls `with_spec` on its spec (e.g. to open the dataset, whose spec
    /// check must come before any model error), makes (or reloads) the run's examples and
    /// builds the explorer; a precision warning goes into `state`.
    pub fn open<T>(
        run: &RunDir,
        cfg: &RunConfig,
        state: &mut RunState,
        with_spec: impl FnOnce(&schema::EnvSpec) -> Result<T>,
    ) -> Result<(Self, T)> {
        let bee_cfg = cfg.bee_config()?;
        let threads = bee::set_torch_threads(bee_cfg.torch_threads);
        let mut env = backend::Backend::open(&cfg.domain, &cfg.sim, cfg.robot.as_ref())?;
        let spec = env.env().spec();
        let t = with_spec(&spec)?;
        let (h, w) = (spec.image.height as usize, spec.image.width as usize);
        let ex = examples::for_run(
            &mut env,
            &run.examples(),
            &run.held_out_examples(),
            cfg.examples_dir.as_deref(),
            cfg.examples,
            cfg.seed,
            cfg.example_style,
        )?;
        run.push_dir("examples")?;
        let mut explorer = Explorer::new(
            bee_cfg,
            (h, w),
            spec.action_dim(),
            ex.train.frames,
            cfg.seed,
        )?;
        if let Some(held_out) = ex.held_out {
            run.push_dir("examples-held-out")?;
            explorer.set_held_out_examples(held_out.frames)?;
        }
        state.warning = explorer.precision_warning().map(str::to_string);
        if let Some(w) = &state.warning {
            tracing::warn!(run = %cfg.run_id, "{w}");
        }
        Ok((
            Self {
                env,
                spec,
                explorer,
                threads,
            },
            t,
        ))
    }
}

/// A collector that acts with a learner's snapshots (`RunConfig::learner`) instead of training.
struct Actor {
    /// The learner's snapshots.
    snaps: schema::Snapshots,
    /// `max_policy_lag`.
    max_lag: u64,
    /// The snapshot the explorer holds.
    loaded: Option<schema::SnapshotId>,
    /// Episodes committed beyond it when the current episode started.
    lag: Option<u64>,
    /// Episodes the dataset held when the current episode started.
    committed: u64,
    /// Seconds waited for a fresh enough snapshot, and since when this session counts.
    waited_s: f64,
    since: std::time::Instant,
}

/// Everything a running run holds.
pub(super) struct Session<'a> {
    run: &'a RunDir,
    cfg: &'a RunConfig,
    state: &'a mut RunState,
    env: backend::Backend,
    writer: Writer,
    explorer: Explorer,
    replay: Replay,
    rows: Vec<EpisodeRow>,
    config_json: serde_json::Value,
    /// The weights the next episode acts with (`None` for Random).
    policy: Option<schema::PolicyRef>,
    /// Set when the run acts with a learner's snapshots.
    actor: Option<Actor>,
    /// The first episode this session collects.
    pub start: usize,
}

impl<'a> Session<'a> {
    /// Opens the env, the dataset and the models, and restores the run where it stopped.
    pub fn open(
        data: &'a DataDir,
        run: &'a RunDir,
        cfg: &'a RunConfig,
        state: &'a mut RunState,
    ) -> Result<Self> {
        let (
            Models {
                env,
                spec,
                mut explorer,
                threads,
            },
            mut writer,
        ) = Models::open(run, cfg, state, |spec| {
            data.open_writer(
                &cfg.dataset,
                spec,
                WriterInfo::new("beed", env!("CARGO_PKG_VERSION"))
                    .with_video(cfg.video.codec(cfg.robot.is_some())),
            )
        })?;
        tracing::info!(
            run = %cfg.run_id,
            precision = explorer.precision().as_str(),
            threads,
            "models ready"
        );
        let (h, w) = (spec.image.height as usize, spec.image.width as usize);
        let recent = explorer.config().recent_episodes;
        let replay = Replay::new(recent, h * w * 3, spec.action_dim());
        let restored =
            super::resume::restore(data, run, cfg, &mut writer, &mut explorer, state, replay)?;
        let config_json = serde_json::to_value(cfg)?;
        let policy = if cfg.method.learns() {
            // Its episodes name its own weights (a learner's, for a collector that acts with
            // them, once it has them), which it does not keep: say so in the store, so that
            // `beed verify` tells "not kept" from "lost".
            data.snapshots(&cfg.run_id)?
                .set_run_models(&schema::snapshot::RunModels {
                    kind: "checkpoint".into(),
                    keep_snapshots: None,
                })
                .context("recording the run's model snapshots")?;
            let dir = run.policy_dir();
            let _ = std::fs::remove_dir_all(&dir);
            explorer.save_policy(&dir)?;
            Some(schema::PolicyRef {
                run: cfg.run_id.clone(),
                seq: restored.start as u64,
                sha256: super::policy::id_of(&dir)?,
            })
        } else {
            None
        };
        let actor = match &cfg.learner {
            Some(l) => Some(Actor {
                snaps: data.snapshots(l)?,
                max_lag: cfg.max_policy_lag as u64,
                loaded: None,
                lag: None,
                committed: 0,
                waited_s: 0.0,
                since: std::time::Instant::now(),
            }),
            None => None,
        };
        state.status = RunStatus::Running;
        state.episodes_done = restored.start;
        state.error = None;
        state.updated_unix = now_unix();
        run.save_state(state)?;
        Ok(Self {
            run,
            cfg,
            state,
            env,
            writer,
            explorer,
            replay: restored.replay,
            rows: restored.rows,
            config_json,
            policy,
            actor,
            start: restored.start,
        })
    }

    /// Collects, commits and trains on episode `i`, checkpoints, and writes its row.
    pub fn episode(
        &mut self,
        i: usize,
        control: &RunControl,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<Flow> {
        let (cfg, run) = (self.cfg, self.run);
        if let Some(m) = control.mode() {
            return Ok(Flow::Stop(m));
        }
        // E.g. the daemon's free-space reserve: failing here, between episodes, leaves every
        // committed episode intact (the next open of the dataset publishes any not yet cut).
        control
            .preflight()
            .map_err(|e| anyhow!("before episode {i}: {e}"))?;
        if let Some(m) = self.sync_policy(i, control)? {
            return Ok(Flow::Stop(m));
        }
        self.explorer.begin_episode(i as u64);
        let id = episode::EpisodeIdentity {
            run_id: &cfg.run_id,
            method: cfg.method.as_str(),
            task: &cfg.task,
            index: i as u64,
            plan_index: self.actor.as_ref().map_or(i, |a| a.committed as usize),
            seed: cfg.seed.wrapping_add(i as u64),
            policy: self.policy.clone(),
        };
        let c = match episode::collect(
            &mut self.env,
            &mut self.explorer,
            &id,
            cfg.episode_length,
            control,
        ) {
            Ok(Some(c)) => c,
            Ok(None) => return Ok(Flow::Stop(StopMode::Abandon)),
            Err(e) => match super::needs_human(&e) {
                Some(why) => return Ok(Flow::Paused(why)),
                None => return Err(e),
            },
        };
        let tc = Instant::now();
        self.writer
            .commit_episode(&c.episode)
            .context("committing the episode")?;
        faults::after_commit(i);
        // A picture for people: a failure to draw it never stops the run.
        if let Err(e) = write_strip(run, &c.episode, self.writer.spec()) {
            tracing::warn!(run = %cfg.run_id, error = %format!("{e:#}"), "could not write last-episode.png");
        }
        if (i + 1).is_multiple_of(cfg.version_every) {
            let cut = self.writer.cut_version(provenance(
                &cfg.run_id,
                &format!("every {} episodes", cfg.version_every),
                self.config_json.clone(),
                Some(cfg.seed),
            ))?;
            self.state.last_version = Some(cut.version.to_string());
            on_event(&RunEvent::Version {
                version: cut.version.to_string(),
                new_episodes: cut.new_episodes,
            });
        }
        let commit_s = tc.elapsed().as_secs_f64();
        let mean_reward =
            c.episode.steps.iter().map(|s| s.reward).sum::<f32>() / c.episode.len() as f32;
        if let Some(why) = c.paused {
            // Committed as truncated; the checkpoint must count it, or a resume would collect
            // index i again under the same episode uuid.
            let explorer = &self.explorer;
            checkpoint::save(run, i + 1, |d| Ok(explorer.save(d)?))?;
            self.state.episodes_done = i + 1;
            return Ok(Flow::Paused(why));
        }
        let acted = self.policy.clone();
        let (stats, train_s, checkpoint_s) = if self.actor.is_some() {
            // The learner trains; this checkpoint only counts the episode.
            let tk = Instant::now();
            checkpoint::prepare(run, i + 1, |d| Ok(std::fs::create_dir_all(d)?))?;
            (bee::TrainStats::default(), 0.0, tk.elapsed().as_secs_f64())
        } else {
            self.replay.push(EpisodeData {
                frames: c.frames,
                actions: c.actions,
            });
            let tt = Instant::now();
            let stats = self.explorer.train(&self.replay, i + 1);
            let train_s = tt.elapsed().as_secs_f64();
            let tk = Instant::now();
            let explorer = &self.explorer;
            checkpoint::prepare(run, i + 1, |d| Ok(explorer.save(d)?))?;
            if acted.is_some() {
                self.policy = Some(schema::PolicyRef {
                    run: cfg.run_id.clone(),
                    seq: (i + 1) as u64,
                    sha256: super::policy::id_of(&checkpoint::staging(run))?,
                });
            }
            (stats, train_s, tk.elapsed().as_secs_f64())
        };
        let mut row = EpisodeRow {
            interaction: c.interaction.map(u8::from),
            moved_released: c.moved_released.map(u8::from),
            progress_m: c.progress_m,
            plan_s: c.plan_s,
            step_s: c.step_s,
            train_s,
            commit_s,
            checkpoint_s,
            policy_seq: acted.as_ref().map(|p| p.seq),
            policy_sha256: acted.map(|p| p.sha256),
            policy_lag: self.actor.as_ref().and_then(|a| a.lag),
            ..EpisodeRow::trained(i, mean_reward, &stats)
        };
        self.rows.push(row.clone());
        row.interaction_rate_100 = metrics::rate_100(&self.rows);
        *self.rows.last_mut().expect("just pushed") = row.clone();
        // The row goes in before the checkpoint that counts its episode: a crash between the
        // two leaves the row ahead of the checkpoint, which the resume drops and collects
        // again; the other order could leave a checkpointed episode without its row.
        metrics::append(&run.metrics_csv(), &row)?;
        run.push("metrics.csv")?;
        faults::before_checkpoint(i);
        checkpoint::publish(run, i + 1)?;
        self.warn_once(i);
        let is_robot = cfg.robot.is_some();
        if (i + 1).is_multiple_of(10) {
            charts::write_charts(run, &chart_label(cfg), &self.rows, !is_robot)?;
        }
        self.state.episodes_done = i + 1;
        self.state.interaction_rate_100 = (!is_robot).then_some(row.interaction_rate_100);
        self.state.updated_unix = now_unix();
        run.save_state(self.state)?;
        on_event(&RunEvent::Episode(Box::new(row)));
        Ok(Flow::Next)
    }

    /// For a collector of a learner: waits until the learner's newest snapshot is at most
    /// `max_policy_lag` episodes behind what the dataset has committed, then loads it if it is
    /// new. A warm-up episode (random actions) does not wait for a first snapshot: it is scored
    /// by the run's own initial weights, and names them. Returns the stop asked for meanwhile.
    fn sync_policy(&mut self, i: usize, control: &RunControl) -> Result<Option<StopMode>> {
        let Some(actor) = &mut self.actor else {
            return Ok(None);
        };
        let mut waiting: Option<std::time::Instant> = None;
        loop {
            let committed = self.writer.episode_count()?;
            let latest = actor.snaps.latest()?;
            let fresh = match &latest {
                Some(l) => l.seq + actor.max_lag >= committed,
                // Warm-up is the dataset's first episodes, whoever collects them.
                None => self.explorer.is_warmup(committed as usize),
            };
            if fresh {
                if let Some(l) = latest.clone().filter(|l| actor.loaded.as_ref() != Some(l)) {
                    // Claimed before it is read, so the learner's pruning leaves it; refused
                    // only if it was pruned meanwhile, and then LATEST has moved on.
                    if !actor.snaps.claim(&self.cfg.run_id, &l)? {
                        continue;
                    }
                    let dir = self.run.policy_dir();
                    let _ = std::fs::remove_dir_all(&dir);
                    actor.snaps.fetch(&l, &dir)?;
                    self.explorer.load_policy(&dir).with_context(|| {
                        format!("loading snapshot {l} of learner {}", actor.snaps.run())
                    })?;
                    self.policy = Some(schema::PolicyRef {
                        run: actor.snaps.run().to_string(),
                        seq: l.seq,
                        sha256: l.sha256.clone(),
                    });
                    actor.loaded = Some(l);
                }
                actor.lag = latest.as_ref().map(|l| committed.saturating_sub(l.seq));
                actor.committed = committed;
                actor.waited_s += waiting.map_or(0.0, |t| t.elapsed().as_secs_f64());
                let wall = actor.since.elapsed().as_secs_f64();
                self.state.acting = Some(crate::runs::ActingState {
                    learner: actor.snaps.run().to_string(),
                    snapshot: actor.loaded.clone(),
                    lag: actor.lag,
                    waited_s: actor.waited_s,
                    wait_fraction: if wall > 0.0 {
                        actor.waited_s / wall
                    } else {
                        0.0
                    },
                });
                return Ok(None);
            }
            if let Some(m) = control.mode() {
                return Ok(Some(m));
            }
            if waiting.is_none() {
                tracing::info!(
                    run = %self.cfg.run_id, episode = i, committed,
                    snapshot = ?latest.map(|l| l.seq),
                    "waiting for learner {}'s snapshot", actor.snaps.run()
                );
                waiting = Some(std::time::Instant::now());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }

    /// Each health warning goes to the log once, when it first holds, and stays in state.json.
    fn warn_once(&mut self, i: usize) {
        let health = [
            (
                self.cfg.method.has_discriminators()
                    && metrics::discriminators_at_chance(&self.rows),
                metrics::DISCRIMINATORS_AT_CHANCE,
            ),
            (metrics::encoder_dead(&self.rows), metrics::ENCODER_DEAD),
        ];
        for (holds, msg) in health {
            if holds
                && !self
                    .state
                    .warning
                    .as_deref()
                    .is_some_and(|w| w.contains(msg))
            {
                tracing::warn!(run = %self.cfg.run_id, episode = i, "{msg}");
                self.state.add_warning(msg);
            }
        }
    }

    /// Cuts the final version, draws the charts and saves the run's status: paused (the robot
    /// needs a person), finished, or stopped.
    pub fn finish(
        mut self,
        paused: Option<String>,
        stop: Option<StopMode>,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<()> {
        let (cfg, run) = (self.cfg, self.run);
        let reason = match (&paused, stop) {
            (Some(_), _) => "paused: the robot needs a person",
            (None, Some(_)) => "stop",
            (None, None) => "end of run",
        };
        // A run stopped before its first episode into a new dataset has nothing to publish:
        // that is a stop, not a failure (cut_version would fail with `Empty`).
        if self.writer.episode_count()? > 0 {
            let cut = self.writer.cut_version(provenance(
                &cfg.run_id,
                reason,
                self.config_json,
                Some(cfg.seed),
            ))?;
            if cut.created {
                on_event(&RunEvent::Version {
                    version: cut.version.to_string(),
                    new_episodes: cut.new_episodes,
                });
            }
        }
        if let Some(a) = &self.actor {
            // It acts with nothing now: its lease no longer holds a snapshot back from pruning
            // (its committed episodes do, by name).
            // A lease left behind only keeps one snapshot from pruning: not worth failing a
            // run that has committed everything.
            if let Err(e) = a.snaps.release(&cfg.run_id) {
                tracing::warn!(run = %cfg.run_id, error = %e, "could not drop the snapshot lease");
            }
        }
        if self.writer.current_version().is_some() {
            self.state.last_version = self.writer.current_version().map(|v| v.to_string());
        }
        if !self.rows.is_empty() {
            charts::write_charts(run, &chart_label(cfg), &self.rows, cfg.robot.is_none())?;
        }
        if let Some(why) = paused {
            // Stop the arm before anyone walks up to it (the bridge's watchdog would too).
            let _ = self.env.stop();
            tracing::warn!(run = %cfg.run_id, reason = %why, "run paused: the robot needs a person");
            self.state.status = RunStatus::Paused;
            self.state.error = Some(format!(
                "paused: {why}. Committed episodes are safe; resume the run when it is fixed"
            ));
        } else {
            self.state.status = if self.state.episodes_done >= cfg.episodes {
                RunStatus::Finished
            } else {
                RunStatus::Stopped
            };
        }
        self.state.updated_unix = now_unix();
        run.save_state(self.state)?;
        Ok(())
    }
}
