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
        }
    }
}
