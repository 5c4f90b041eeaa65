//! The real-robot backend: a Franka Panda reached over the bridge protocol
//! (`daemon/proto/panda.proto`), the [`PandaEnv`] that implements `sim::Env` on it (limits,
//! recovery, camera), and a MuJoCo-backed [`fake`] bridge that speaks the same protocol for CI.

pub mod camera;
pub mod client;
pub mod config;
pub mod env;
pub mod fake;
pub mod limits;
#[cfg(feature = "v4l")]
pub mod v4l_camera;

/// Code generated from `daemon/proto/panda.proto`.
#[allow(missing_docs, clippy::all)]
pub mod proto {
    tonic::include_proto!("beed.panda.v1");
}

pub use config::RobotConfig;
pub use env::PandaEnv;
