//! `door`: a hinged door with a handle, plus 3 or 5 loose distractor towers.

use super::articulated::Fixture;
use super::{signed_range, LooseBox};
use crate::config::ExampleStyle;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;

/// Hinge post position (x, y) on the table.
const HINGE: [f64; 2] = [-0.1, 0.1];
/// Distance from the hinge axis to the handle bar (from `assets/door.xml`: 0.17 along the
/// panel, 0.058 in front of it).
pub(crate) const HANDLE_RADIUS: f64 = 0.1796;

/// Distractor towers, outside the door's swing in either direction.
const TOWERS: [LooseBox; 5] = [
    LooseBox {
        name: "tower_0",
        xy: [0.2, 0.0],
        half: [0.02, 0.02, 0.05],
        mass: 0.2,
        rgba: "0.8 0.15 0.15 1",
    },
    LooseBox {
        name: "tower_1",
        xy: [-0.22, -0.08],
        half: [0.02, 0.02, 0.05],
        mass: 0.2,
        rgba: "0.55 0.2 0.75 1",
    },
    LooseBox {
        name: "tower_2",
        xy: [0.09, -0.13],
        half: [0.02, 0.02, 0.05],
        mass: 0.2,
        rgba: "0.1 0.7 0.75 1",
    },
    LooseBox {
        name: "tower_3",
        xy: [0.22, 0.2],
        half: [0.02, 0.02, 0.05],
        mass: 0.2,
        rgba: "0.95 0.95 0.95 1",
    },
    LooseBox {
        name: "tower_4",
        xy: [-0.24, 0.13],
        half: [0.02, 0.02, 0.05],
        mass: 0.2,
        rgba: "0.2 0.45 0.15 1",
    },
];

/// The door: a hinged panel, 3 or 5 towers (`DoorConfig::distractors`).
pub(crate) const DOOR: Fixture = Fixture {
    name: "door",
    task: "explore the door",
    asset: crate::assets::DOOR,
    anchor: HINGE,
    handle: "door_handle",
    joint: "door_hinge",
    distractors: &TOWERS,
    rule: || InteractionRule::Arc {
        joint: "door_hinge".into(),
        radius_m: HANDLE_RADIUS as f32,
        min_m: 0.05,
    },
    example_joint: door_angle,
    gripper_offset: [(-0.015, 0.015), (-0.05, -0.03), (-0.05, 0.0)],
};

/// An example's door angle: uniform in ±[5°, 45°]. The released code draws the same angles
/// (uniform in ±45°, rejecting |angle| < 5°), so both styles are this one.
fn door_angle(rng: &mut SplitMix64, _style: ExampleStyle) -> f64 {
    signed_range(rng, 5f64.to_radians(), 45f64.to_radians())
}
