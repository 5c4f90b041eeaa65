//! MJCF scenes shipped with the crate (our own, under `sim/assets/`).

/// A minimal scene for installation checks: a falling box, a mocap marker and camera `top`.
pub const CHECK_SCENE: &str = include_str!("../assets/check.xml");
