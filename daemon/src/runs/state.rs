//! `state.json`: where a run stands (status, progress, last error), as the collect loop and
//! `beed serve` both report it.

use super::config::RunConfig;
use super::now_unix;
use serde::{Deserialize, Serialize};

/// Where a run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Created, not started yet.
    Pending,
    /// Collecting.
    Running,
    /// Collected every episode it was asked for.
    Finished,
    /// Stopped on request; resumable.
    Stopped,
    /// Stopped by an error (see `error`); resumable once the cause is fixed.
    Failed,
    /// The process died while it was running (found at start-up); resumable.
    Interrupted,
    /// A robot needs a person (user stop, frozen camera, silent bridge, repeated reflexes);
    /// `error` says what. Resumable once that is fixed.
    Paused,
}

/// `state.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Run id.
    pub run_id: String,
    /// Status.
    pub status: RunStatus,
    /// Episodes collected and committed (the next episode index).
    pub episodes_done: usize,
    /// Episodes asked for.
    pub episodes_total: usize,
    /// Dataset it writes.
    pub dataset: String,
    /// The last error, if it failed.
    pub error: Option<String>,
    /// Interaction rate over the last 100 episodes (sim only).
    pub interaction_rate_100: Option<f64>,
    /// Newest dataset version it cut.
    pub last_version: Option<String>,
    /// Something the run works around (e.g. bf16 asked for on a CPU without it: fp32 instead).
    #[serde(default)]
    pub warning: Option<String>,
    /// Last update, seconds since the Unix epoch.
    pub updated_unix: u64,
    /// A learner's (`beed learn`) own figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<LearnerState>,
    /// A collector that acts with a learner's snapshots: which one, and how long it waited.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acting: Option<ActingState>,
}

/// What a learner reports in `state.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Episodes the dataset has committed that it has not trained on yet.
    pub backlog: u64,
    /// Fraction of wall time spent training, checkpointing and publishing since it started.
    pub busy_fraction: f64,
    /// The same over its last [`LearnerState::WINDOW`] episodes.
    pub recent_busy_fraction: f64,
    /// True when the learner holds the collectors back: busy at least 90% of the recent window
    /// with committed episodes still waiting for it. More learner compute (a GPU) or a larger
    /// `max_policy_lag` is the fix.
    pub bottleneck: bool,
    /// The newest snapshot it published.
    pub latest_snapshot: Option<schema::SnapshotId>,
    /// Snapshots it pruned since it started (`keep_snapshots`).
    pub pruned: u64,
}

impl LearnerState {
    /// Episodes over which `recent_busy_fraction` is taken.
    pub const WINDOW: usize = 20;
    /// `recent_busy_fraction` at or above which, with a backlog, the learner is the bottleneck.
    pub const BOTTLENECK_BUSY: f64 = 0.9;
}

/// What a collector of a learner reports in `state.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ActingState {
    /// The learner run whose snapshots it acts with.
    pub learner: String,
    /// The snapshot its last episode acted with.
    pub snapshot: Option<schema::SnapshotId>,
    /// Episodes committed beyond that snapshot when its last episode started.
    pub lag: Option<u64>,
    /// Seconds it has waited for a fresh enough snapshot since it started (`max_policy_lag`).
    pub waited_s: f64,
    /// `waited_s` as a fraction of its wall time since it started.
    pub wait_fraction: f64,
}

impl RunState {
    /// Adds `msg` to the warning, after any warning already there (once: a message already in
    /// it is not repeated).
    pub fn add_warning(&mut self, msg: &str) {
        self.warning = Some(match self.warning.take() {
            Some(w) if w.contains(msg) => w,
            Some(w) => format!("{w}; {msg}"),
            None => msg.to_string(),
        });
    }

    /// The state of a run that has not started yet.
    pub fn pending(cfg: &RunConfig) -> Self {
        Self {
            run_id: cfg.run_id.clone(),
            status: RunStatus::Pending,
            episodes_done: 0,
            episodes_total: cfg.episodes,
            dataset: cfg.dataset.clone(),
            error: None,
            interaction_rate_100: None,
            last_version: None,
            warning: None,
            updated_unix: now_unix(),
            learner: None,
            acting: None,
        }
    }
}
