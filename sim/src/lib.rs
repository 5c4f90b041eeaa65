//! `sim` owns the simulated world: the `Env` contract shared with the Panda backend, the MuJoCo
//! tabletop domains built from our own MJCF under `sim/assets/`, headless 64×64 rendering,
//! interaction metrics, example-state generators and downstream task definitions.
//! It knows nothing about datasets, models or HTTP.

pub mod assets;
pub mod check;
pub mod render;

pub use render::{Frame, RenderError, Renderer};

/// The MuJoCo library version this build is linked against (e.g. `"3.17.0"`).
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}
