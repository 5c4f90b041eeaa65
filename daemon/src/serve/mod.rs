//! `beed serve`, the HTTP service: the server and its `daemon.toml`, the API handlers, the run
//! manager that owns the collecting threads, stored example sets, and the disk-side services
//! (free space, download holds, retention).

pub mod api;
pub mod config;
pub mod example_sets;
pub mod manager;
pub mod server;
pub mod storage;
