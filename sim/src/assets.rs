//! MJCF scenes and fragments shipped with the crate (our own, under `sim/assets/`).

/// A minimal scene for installation checks: a falling box, a mocap marker and camera `top`.
pub const CHECK_SCENE: &str = include_str!("../assets/check.xml");
/// The shared tabletop template (table, lights, camera `front`, section slots).
pub const TABLETOP: &str = include_str!("../assets/tabletop.xml");
/// The two-finger mocap gripper fragment.
pub const GRIPPER: &str = include_str!("../assets/gripper.xml");
/// A loose box fragment (blocks, distractor towers).
pub const FREE_BOX: &str = include_str!("../assets/free_box.xml");
/// The hinged door fragment.
pub const DOOR: &str = include_str!("../assets/door.xml");
/// The drawer-in-cabinet fragment.
pub const DRAWER: &str = include_str!("../assets/drawer.xml");
