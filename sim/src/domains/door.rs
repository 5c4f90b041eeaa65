//! `door`: a hinged door with a handle, plus 3 or 5 loose distractor towers.

use super::{add_boxes, signed_range, Domain, GripperAt, LooseBox, ScenePose};
use crate::config::DoorConfig;
use crate::env::TaskState;
use crate::examples::ExampleStyle;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;
use crate::scene::{num, SceneBuilder};
use crate::world::Probe;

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

/// The door domain.
pub(crate) struct Door {
    cfg: DoorConfig,
}

impl Door {
    /// A door with `cfg.distractors` towers.
    pub(crate) fn new(cfg: DoorConfig) -> Self {
        Self { cfg }
    }

    fn towers(&self) -> &'static [LooseBox] {
        &TOWERS[..self.cfg.distractors as usize]
    }
}

impl Domain for Door {
    fn name(&self) -> &'static str {
        "door"
    }

    fn default_task(&self) -> String {
        "explore the door".into()
    }

    fn compose(&self, scene: &mut SceneBuilder) {
        scene.add(
            crate::assets::DOOR,
            &[("X", num(HINGE[0])), ("Y", num(HINGE[1]))],
        );
        add_boxes(scene, self.towers());
    }

    fn probes(&self) -> Vec<Probe> {
        let mut p = vec![Probe::Site("door_handle")];
        p.extend(self.towers().iter().map(|t| Probe::Body(t.name)));
        p
    }

    fn joints(&self) -> Vec<&'static str> {
        vec!["door_hinge"]
    }

    fn loose(&self) -> Vec<&'static str> {
        self.towers().iter().map(|t| t.name).collect()
    }

    fn interaction(&self) -> InteractionRule {
        InteractionRule::Arc {
            joint: "door_hinge".into(),
            radius_m: HANDLE_RADIUS as f32,
            min_m: 0.05,
        }
    }

    /// Gripper next to the handle, door at a random angle in ±[5°, 45°]. The released code draws
    /// the same angles (uniform in ±45°, rejecting |angle| < 5°), so both styles are this one.
    fn example_pose(
        &self,
        _start: &TaskState,
        rng: &mut SplitMix64,
        _style: ExampleStyle,
    ) -> ScenePose {
        let angle = signed_range(rng, 5f64.to_radians(), 45f64.to_radians());
        ScenePose {
            joints: vec![("door_hinge".into(), angle)],
            objects: Vec::new(),
            gripper: GripperAt::Object {
                name: "door_handle".into(),
                offset: [
                    rng.range(-0.015, 0.015),
                    rng.range(-0.05, -0.03),
                    rng.range(-0.05, 0.0),
                ],
            },
            yaw: 0.0,
            opening: 1.0,
        }
    }
}
