//! `robot` owns the real-robot backend: a Franka Panda reached over the bridge protocol
//! (`robot/proto/panda.proto`), the [`PandaEnv`] that implements `env_api::Env` on it (limits,
//! recovery, camera), its `[robot]` config, and a MuJoCo-backed [`fake`] bridge that speaks the
//! same protocol for CI. It knows nothing of models, datasets or HTTP; the Python bridge that
//! runs on the robot PC lives in `robot/bridge/`.

pub mod camera;
pub mod client;
pub mod config;
pub mod env;
#[cfg(feature = "fake")]
pub mod fake;
pub mod limits;
#[cfg(feature = "v4l")]
pub mod v4l_camera;

/// Code generated from `robot/proto/panda.proto`.
#[allow(missing_docs, clippy::all)]
pub mod proto {
    tonic::include_proto!("beed.panda.v1");
}

pub use config::{ConfigError, RobotConfig};
pub use env::PandaEnv;
