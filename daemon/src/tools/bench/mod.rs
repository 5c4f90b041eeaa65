//! `beed bench …`: benchmarks that print their figures (never run in CI).

mod bridge;
mod episode;

pub use bridge::bridge;
pub use episode::{episode, EpisodeBench};
