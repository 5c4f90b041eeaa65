//! The `Env` contract, re-exported from `env-api` (which needs no simulator) so that
//! `sim::Env` and `sim::env::*` keep naming it.

pub use env_api::*;
