//! How a running collection is told to stop, from another thread (HTTP handler, signal).

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::OnceLock;

/// A check the loop runs before each episode (the daemon's free-space check).
type Preflight = Box<dyn Fn() -> Result<(), String> + Send + Sync>;

/// How to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopMode {
    /// Finish the episode in flight, commit it, cut a version.
    Finish,
    /// Drop the episode in flight; commit what is complete, cut a version.
    Abandon,
}

/// A stop request shared between the collection thread and its controllers.
#[derive(Default)]
pub struct RunControl {
    mode: AtomicU8,
    preflight: OnceLock<Preflight>,
}

impl std::fmt::Debug for RunControl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunControl")
            .field("mode", &self.mode())
            .field("preflight", &self.preflight.get().is_some())
            .finish()
    }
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

    /// Installs a check run before every episode; an `Err` fails the run with that message
    /// (`beed serve` uses it to keep a free-space reserve). Only the first call has an effect.
    pub fn set_preflight(&self, f: impl Fn() -> Result<(), String> + Send + Sync + 'static) {
        let _ = self.preflight.set(Box::new(f));
    }

    /// Runs the installed check (Ok when there is none).
    pub fn preflight(&self) -> Result<(), String> {
        self.preflight.get().map_or(Ok(()), |f| f())
    }
}
