//! The collection loop: drive an env with an explorer, commit every episode through `schema`,
//! train between episodes, checkpoint, and resume where a run stopped.
//!
//! Per episode `i`: reseed (so a resumed run repeats what an uninterrupted one would do), collect,
//! commit (idempotent: the episode uuid is derived from run id and index), cut a version every
//! `version_every` episodes, train, checkpoint (atomic folder swap), append a metrics row, and
//! save the run state. A crash anywhere loses at most the episode in flight.

pub mod args;
pub mod backend;
pub mod charts;
pub mod cli;
pub mod control;
pub mod episode;
pub mod examples;
pub(crate) mod faults;
pub mod metrics;
pub mod policy;
mod resume;
pub(crate) mod session;
pub mod strip;

use crate::location::DataDir;
use crate::runs::config::RunConfig;
use crate::runs::{RunDir, RunState};
use anyhow::Result;
use control::RunControl;
use metrics::EpisodeRow;
use schema::Provenance;

/// What the loop reports while it runs.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum RunEvent {
    /// The run (re)started at `episode`.
    Started {
        /// First episode index this session collects.
        episode: usize,
        /// Episodes asked for.
        total: usize,
    },
    /// An episode was committed and trained on.
    Episode(Box<EpisodeRow>),
    /// A dataset version was cut.
    Version {
        /// The version id.
        version: String,
        /// Episodes it added.
        new_episodes: u64,
    },
}

/// The reason, when `e` is (caused by) a robot that needs a person.
fn needs_human(e: &anyhow::Error) -> Option<String> {
    e.chain()
        .find_map(|c| match c.downcast_ref::<sim::EnvError>() {
            Some(sim::EnvError::NeedsHuman(why)) => Some(why.clone()),
            _ => None,
        })
}

fn provenance(
    run_id: &str,
    reason: &str,
    config: serde_json::Value,
    seed: Option<u64>,
) -> Provenance {
    Provenance {
        run_id: Some(run_id.to_string()),
        config,
        seed,
        git_rev: Some(env!("BEED_GIT_REV").to_string()),
        reason: reason.to_string(),
    }
}

/// Runs (or resumes) the run in `run`, until it has every episode or is asked to stop.
/// `on_event` sees progress. Returns the final state, which is also saved in the run folder.
pub fn run(
    data: &DataDir,
    run: &RunDir,
    control: &RunControl,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunState> {
    let cfg = run.config()?;
    anyhow::ensure!(
        cfg.role == crate::runs::config::Role::Collector,
        "run {} is a {}: start it with `beed {}`",
        cfg.run_id,
        cfg.role.as_str(),
        cfg.role.command()
    );
    let mut state = run.state()?.unwrap_or_else(|| RunState::pending(&cfg));
    match run_inner(data, run, &cfg, control, on_event, &mut state) {
        Ok(()) => Ok(state),
        Err(e) => {
            run.save_failure(&mut state, &e);
            Err(e)
        }
    }
}

fn run_inner(
    data: &DataDir,
    run: &RunDir,
    cfg: &RunConfig,
    control: &RunControl,
    on_event: &mut dyn FnMut(&RunEvent),
    state: &mut RunState,
) -> Result<()> {
    let mut session = session::Session::open(data, run, cfg, state)?;
    on_event(&RunEvent::Started {
        episode: session.start,
        total: cfg.episodes,
    });
    tracing::info!(run = %cfg.run_id, start = session.start, total = cfg.episodes, "collecting");
    let (mut stop, mut paused) = (None, None);
    for i in session.start..cfg.episodes {
        match session.episode(i, control, on_event)? {
            session::Flow::Next => {}
            session::Flow::Stop(m) => {
                stop = Some(m);
                break;
            }
            session::Flow::Paused(why) => {
                paused = Some(why);
                break;
            }
        }
    }
    session.finish(paused, stop, on_event)
}

/// The legend label of a run's charts: method and domain.
pub fn chart_label(cfg: &RunConfig) -> String {
    format!("{} ({})", cfg.method.as_str(), cfg.domain)
}

/// Replaces the run's `last-episode.png` with a strip of `ep`'s frames (and mirrors it).
fn write_strip(run: &RunDir, ep: &schema::Episode, spec: &schema::EnvSpec) -> Result<()> {
    let frames: Vec<&[u8]> = ep.steps.iter().map(|s| s.image.as_slice()).collect();
    let (w, h) = (spec.image.width as usize, spec.image.height as usize);
    let png = strip::encode(&frames, w, h)?;
    crate::runs::write_atomic(&run.last_frames(), &png)?;
    run.push("last-episode.png")
}
