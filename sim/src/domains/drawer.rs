//! `drawer`: a drawer in a cabinet that starts slightly open, plus loose distractor blocks.

use super::{add_boxes, Domain, GripperAt, LooseBox, ScenePose};
use crate::config::DrawerConfig;
use crate::domains::blocks::BLOCK_HALF;
use crate::env::TaskState;
use crate::examples::ExampleStyle;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;
use crate::scene::{num, SceneBuilder};
use crate::world::Probe;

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

/// The drawer domain.
pub(crate) struct Drawer {
    cfg: DrawerConfig,
}

impl Drawer {
    /// A drawer starting `cfg.start_open_m` open with `cfg.distractors` blocks.
    pub(crate) fn new(cfg: DrawerConfig) -> Self {
        Self { cfg }
    }

    fn distractors(&self) -> &'static [LooseBox] {
        &DISTRACTORS[..self.cfg.distractors as usize]
    }
}

impl Domain for Drawer {
    fn name(&self) -> &'static str {
        "drawer"
    }

    fn default_task(&self) -> String {
        "explore the drawer".into()
    }

    fn compose(&self, scene: &mut SceneBuilder) {
        scene.add(
            crate::assets::DRAWER,
            &[("X", num(CABINET[0])), ("Y", num(CABINET[1]))],
        );
        add_boxes(scene, self.distractors());
    }

    fn probes(&self) -> Vec<Probe> {
        let mut p = vec![Probe::Site("drawer_handle")];
        p.extend(self.distractors().iter().map(|t| Probe::Body(t.name)));
        p
    }

    fn joints(&self) -> Vec<&'static str> {
        vec!["drawer_slide"]
    }

    fn loose(&self) -> Vec<&'static str> {
        self.distractors().iter().map(|t| t.name).collect()
    }

    fn initial_joints(&self) -> Vec<(&'static str, f64)> {
        vec![("drawer_slide", self.cfg.start_open_m)]
    }

    fn interaction(&self) -> InteractionRule {
        InteractionRule::Opened {
            joint: "drawer_slide".into(),
            min_m: 0.03,
        }
    }

    /// Gripper near the handle, drawer open a random 0–14 cm.
    fn example_pose(
        &self,
        _start: &TaskState,
        rng: &mut SplitMix64,
        style: ExampleStyle,
    ) -> ScenePose {
        // The released code "slightly increased the goal range" to 5–14 cm (`get_goal`).
        let low = match style {
            ExampleStyle::Paper => 0.0,
            ExampleStyle::Released => 0.05,
        };
        ScenePose {
            joints: vec![("drawer_slide".into(), rng.range(low, 0.14))],
            objects: Vec::new(),
            gripper: GripperAt::Object {
                name: "drawer_handle".into(),
                offset: [
                    rng.range(-0.03, 0.03),
                    rng.range(-0.05, -0.025),
                    rng.range(-0.02, 0.04),
                ],
            },
            yaw: 0.0,
            opening: 1.0,
        }
    }
}
