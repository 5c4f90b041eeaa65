//! `sim` owns the simulated world: the [`Env`] contract shared with the Panda backend, the MuJoCo
//! tabletop domains built from our own MJCF under `sim/assets/`, headless 64×64 rendering,
//! interaction metrics, example-state generators and downstream task definitions.
//! It knows nothing about datasets, models or HTTP.
//!
//! Envs own a GL context: create each on the worker thread that steps it and keep it there.

pub mod assets;
pub mod check;
pub mod config;
pub mod domains;
pub mod downstream;
pub mod env;
pub mod examples;
mod gripper;
pub mod metrics;
pub mod render;
pub mod rng;
mod scene;
mod tabletop;
mod world;

pub use config::{
    BlockColor, BlocksConfig, ControlConfig, DoorConfig, DrawerConfig, ImageConfig, SimConfig,
};
pub use domains::{check_domain, default_task, GripperAt, ScenePose, DOMAINS};
pub use downstream::{DownstreamTask, Success};
pub use env::{Env, EnvError, ObjectPos, Observation, StepResult, TaskState};
pub use examples::ExampleState;
pub use metrics::{InteractionRule, InteractionTracker, RELEASED_THRESHOLD};
pub use render::{Frame, RenderError, Renderer};
pub use tabletop::{make_env, TabletopEnv, CAMERA};

/// The MuJoCo library version this build is linked against (e.g. `"3.17.0"`).
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}
