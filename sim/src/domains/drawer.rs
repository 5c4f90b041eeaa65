//! `drawer`: a drawer in a cabinet that starts slightly open, plus loose distractor blocks.

use super::articulated::Fixture;
use super::LooseBox;
use crate::config::ExampleStyle;
use crate::domains::blocks::BLOCK_HALF;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;

/// Cabinet centre (x, y); it opens towards the camera.
const CABINET: [f64; 2] = [0.0, 0.17];

/// Distractor blocks, in front of and beside the drawer's travel.
const DISTRACTORS: [LooseBox; 3] = [
    LooseBox {
        name: "distractor_0",
        xy: [-0.19, -0.06],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "0.85 0.15 0.15 1",
    },
    LooseBox {
        name: "distractor_1",
        xy: [0.19, -0.04],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "0.1 0.7 0.75 1",
    },
    LooseBox {
        name: "distractor_2",
        xy: [0.1, -0.16],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "0.55 0.2 0.75 1",
    },
];

/// The drawer: a cabinet drawer starting `DrawerConfig::start_open_m` open, 0–3 blocks.
pub(crate) const DRAWER: Fixture = Fixture {
    name: "drawer",
    task: "explore the drawer",
    asset: crate::assets::DRAWER,
    anchor: CABINET,
    handle: "drawer_handle",
    joint: "drawer_slide",
    distractors: &DISTRACTORS,
    rule: || InteractionRule::Opened {
        joint: "drawer_slide".into(),
        min_m: 0.03,
    },
    example_joint: drawer_opening,
    gripper_offset: [(-0.03, 0.03), (-0.05, -0.025), (-0.02, 0.04)],
};

/// An example's opening: 0–14 cm; the released code "slightly increased the goal range" to
/// 5–14 cm (`get_goal`).
fn drawer_opening(rng: &mut SplitMix64, style: ExampleStyle) -> f64 {
    let low = match style {
        ExampleStyle::Paper => 0.0,
        ExampleStyle::Released => 0.05,
    };
    rng.range(low, 0.14)
}
