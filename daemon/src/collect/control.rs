//! How a running collection is told to stop, from another thread (HTTP handler, signal).

use std::sync::atomic::{AtomicU8, Ordering};

/// How to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopMode {
    /// Finish the episode in flight, commit it, cut a version.
    Finish,
    /// Drop the episode in flight; commit what is complete, cut a version.
    Abandon,
}

/// A stop request shared between the collection thread and its controllers.
#[derive(Debug, Default)]
pub struct RunControl {
    mode: AtomicU8,
}

impl RunControl {
    /// Asks the run to stop; an abandon request is never downgraded to finish.
    pub fn request_stop(&self, mode: StopMode) {
        let v = match mode {
            StopMode::Finish => 1,
            StopMode::Abandon => 2,
        };
        self.mode.fetch_max(v, Ordering::SeqCst);
    }

    /// The stop requested so far, if any.
    pub fn mode(&self) -> Option<StopMode> {
        match self.mode.load(Ordering::SeqCst) {
            0 => None,
            1 => Some(StopMode::Finish),
            _ => Some(StopMode::Abandon),
        }
    }
}
