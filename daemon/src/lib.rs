//! `beed`, the BEE collection daemon: it runs exploration *runs* on a simulator or a real Panda,
//! commits every episode crash-safely into versioned datasets, and serves them over HTTP.
//! This crate owns the collection loop, run lifecycle and persistence, the HTTP API and the
//! Panda backend; the algorithm lives in `bee`, the environments in `sim`, the files in `schema`.

pub mod api;
pub mod bench;
pub mod collect;
pub mod compare;
pub mod doctor;
pub mod example_sets;
pub mod registry;
pub mod robot;
pub mod runs;
pub mod serve_config;
pub mod server;
pub mod storage;
