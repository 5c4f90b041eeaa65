//! One episode of collection: reset, plan every `replan_every` steps, step the env, track the
//! interaction metric, and assemble the `schema::Episode` plus the frames the replay buffer needs.
//! When a robot needs a person mid-episode, the steps so far become a truncated episode.

use crate::collect::backend::Backend;
use crate::collect::control::{RunControl, StopMode};
use anyhow::Result;
use bee::Explorer;
use schema::{Episode, EpisodeMeta, FinalObservation, Step};
use sim::EnvError;
use std::collections::BTreeMap;
use std::time::Instant;

/// What one episode produced.
pub struct Collected {
    /// The episode to commit.
    pub episode: Episode,
    /// `T + 1` frames (every observation, including the last) for the replay buffer.
    pub frames: Vec<u8>,
    /// `T` actions, row-major.
    pub actions: Vec<f32>,
    /// Whether the target was interacted with (`None` on a robot: nothing measures it).
    pub interaction: Option<bool>,
    /// Whether the target moved by the released `count.py`'s rule (`None` on a robot).
    pub moved_released: Option<bool>,
    /// Why the robot needs a person, when the episode was cut short for that (the run pauses).
    pub paused: Option<String>,
    /// Largest progress towards the interaction threshold, metres.
    pub progress_m: f32,
    /// Seconds spent planning.
    pub plan_s: f64,
    /// Seconds spent stepping and rendering.
    pub step_s: f64,
}

/// Who collects: the identity written into each episode.
pub struct EpisodeIdentity<'a> {
    /// Run id.
    pub run_id: &'a str,
    /// Method name.
    pub method: &'a str,
    /// Task text.
    pub task: &'a str,
    /// Index of the episode in the run.
    pub index: u64,
    /// The index the explorer's schedule sees (warm-up is its first `warmup_episodes`): the
    /// run's own, or for a collector of a learner the episodes the dataset held when this one
    /// started, so that a job's warm-up is the dataset's first episodes, as in one process.
    pub plan_index: usize,
    /// Env reset seed.
    pub seed: u64,
    /// The model snapshot that acts (`None` for Random).
    pub policy: Option<schema::PolicyRef>,
}

/// The uuid of episode `index` of run `run_id`: derived, so a re-committed episode is stored
/// once.
pub fn episode_uuid(run_id: &str, index: u64) -> uuid::Uuid {
    uuid::Uuid::new_v5(
        &uuid::Uuid::NAMESPACE_OID,
        format!("beed/{run_id}/{index}").as_bytes(),
    )
}

/// Runs one episode of `length` steps; `None` when an abandon was requested mid-episode, or
/// when the robot needed a person before a single step was taken (the error says so).
pub fn collect(
    backend: &mut Backend,
    explorer: &mut Explorer,
    id: &EpisodeIdentity,
    length: usize,
    control: &RunControl,
) -> Result<Option<Collected>> {
    let spec = backend.env().spec();
    let fps = spec.fps as f32;
    let replan = explorer.config().replan_every;
    let a_dim = spec.action_dim();
    let start_unix_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let t0 = Instant::now();
    let mut obs = backend
        .env()
        .reset(id.seed)
        .map_err(|e| anyhow::Error::new(e).context("env reset"))?;
    let mut tracker = backend.tracker();
    let mut paused = None;
    let mut step_s = t0.elapsed().as_secs_f64();
    let mut plan_s = 0.0;
    let mut frames = Vec::with_capacity((length + 1) * obs.image.len());
    let mut actions = Vec::with_capacity(length * a_dim);
    let mut steps = Vec::with_capacity(length);
    let mut plan: Vec<f32> = Vec::new();
    let mut last_plan_s = 0.0f64;
    for t in 0..length {
        if control.mode() == Some(StopMode::Abandon) {
            return Ok(None);
        }
        if t % replan == 0 {
            // A robot keeps moving while we think; stop it first when planning is slower than
            // a control period, and plan from where it actually stopped.
            if t > 0 && last_plan_s > 1.0 / fps as f64 {
                match backend.hold() {
                    Ok(Some(o)) => obs = o,
                    Ok(None) => {}
                    Err(EnvError::NeedsHuman(why)) => {
                        paused = Some(why);
                        break;
                    }
                    Err(e) => {
                        return Err(anyhow::Error::new(e).context(format!("holding at step {t}")))
                    }
                }
            }
            let tp = Instant::now();
            plan = explorer.plan(&obs.image, id.plan_index);
            last_plan_s = tp.elapsed().as_secs_f64();
            plan_s += last_plan_s;
        }
        let k = t % replan;
        let action = plan[k * a_dim..(k + 1) * a_dim].to_vec();
        let ts = Instant::now();
        let res = match backend.env().step(&action) {
            Ok(r) => r,
            // Keep what was collected: it is committed as a truncated episode.
            Err(EnvError::NeedsHuman(why)) if t > 0 => {
                tracing::warn!(step = t, reason = %why, "the robot needs a person; truncating the episode");
                paused = Some(why);
                break;
            }
            Err(e) => return Err(anyhow::Error::new(e).context(format!("env step {t}"))),
        };
        if let Some(tr) = tracker.as_mut() {
            tr.observe(&backend.env().task_state());
        }
        step_s += ts.elapsed().as_secs_f64();
        frames.extend_from_slice(&obs.image);
        actions.extend_from_slice(&action);
        let extras: BTreeMap<String, Vec<f32>> = res.extras.into_iter().collect();
        steps.push(Step {
            image: std::mem::take(&mut obs.image),
            state: std::mem::take(&mut obs.state),
            env_state: std::mem::take(&mut obs.env_state),
            action,
            reward: 0.0,
            timestamp: t as f32 / fps,
            extras,
        });
        obs = res.obs;
    }
    frames.extend_from_slice(&obs.image);
    // The outcome of the last action: kept, so every transition has its s'.
    let final_observation = FinalObservation {
        image: obs.image,
        state: obs.state,
        env_state: obs.env_state,
        timestamp: steps.len() as f32 / fps,
    };
    if paused.is_none() {
        if let Err(e) = backend.stop() {
            // The bridge's watchdog stops the arm anyway; the next reset reports a lasting fault.
            tracing::warn!(error = %e, "stopping the robot at the end of the episode");
        }
    }
    let tp = Instant::now();
    for (s, r) in steps
        .iter_mut()
        .zip(explorer.transition_rewards(&frames, &actions))
    {
        s.reward = r;
    }
    plan_s += tp.elapsed().as_secs_f64();
    let meta = EpisodeMeta {
        uuid: episode_uuid(id.run_id, id.index),
        run_id: id.run_id.to_string(),
        method: id.method.to_string(),
        domain: spec.domain.clone(),
        task: id.task.to_string(),
        seed: id.seed,
        run_episode_index: id.index,
        interaction: tracker.as_ref().map(|t| t.interacted()),
        truncation: paused
            .as_ref()
            .map(|why| format!("paused after {} of {length} steps: {why}", steps.len())),
        start_unix_ns,
        policy: id.policy.clone(),
    };
    Ok(Some(Collected {
        episode: Episode {
            meta,
            steps,
            // Test-only: write the episode as a build from before final observations did.
            final_observation: std::env::var_os("BEED_TEST_OMIT_FINAL_OBSERVATIONS")
                .is_none()
                .then_some(final_observation),
        },
        frames,
        actions,
        interaction: tracker.as_ref().map(|t| t.interacted()),
        moved_released: tracker.as_ref().map(|t| t.moved_released()),
        paused,
        progress_m: tracker.as_ref().map_or(0.0, |t| t.best_m()),
        plan_s,
        step_s,
    }))
}
