//! `beed`, the BEE collection daemon: it runs exploration *runs* on a simulator or a real Panda,
//! commits every episode crash-safely into versioned datasets, and serves them over HTTP.
//! This crate owns the collection loop ([`collect`]), the on-disk run folders ([`runs`]), the
//! HTTP service ([`serve`]) and the command-line tools ([`tools`]). The algorithm lives in `bee`,
//! the environments in `sim`, the Panda backend in `robot`, the files in `schema`.

pub mod cli;
pub mod collect;
pub mod learn;
pub mod location;
pub mod runs;
pub mod serve;
pub mod tools;
