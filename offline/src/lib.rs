//! The offline half of the framework: datasets collected by `beed` (read through `schema`'s
//! reader, pinned to a version) → SV2P video prediction and reward classifiers trained offline →
//! visual-foresight control on `sim`'s downstream tasks with `bee`'s CEM planner.

pub mod ckpt;
pub mod data;
pub mod error;
pub mod foresight;
pub mod models;
pub mod reward;
pub mod train;
pub mod trial_log;

pub use error::{OfflineError, Result};
