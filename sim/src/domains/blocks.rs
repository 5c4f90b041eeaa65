//! `blocks`: three small coloured blocks; one or two of them are the exploration target.

use super::{add_boxes, offset, Domain, GripperAt, LooseBox, ScenePose};
use crate::config::{BlockColor, BlocksConfig};
use crate::env::TaskState;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;
use crate::scene::SceneBuilder;
use crate::world::Probe;

/// Block half size: 4.4 cm cubes, about 5 pixels wide at 64×64, small as in the paper but
/// still a clear colour patch.
pub(crate) const BLOCK_HALF: f64 = 0.022;

/// The three blocks, in [`BlockColor::ALL`] order. Blue has room 10 cm to its right and green
/// 10 cm left and 4 cm towards the camera, for the downstream goals.
pub(crate) const BLOCKS: [LooseBox; 3] = [
    LooseBox {
        name: "block_pink",
        xy: [-0.13, 0.0],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "1 0.35 0.7 1",
    },
    LooseBox {
        name: "block_green",
        xy: [0.0, 0.12],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "0.15 0.75 0.2 1",
    },
    LooseBox {
        name: "block_blue",
        xy: [0.11, 0.0],
        half: [BLOCK_HALF; 3],
        mass: 0.1,
        rgba: "0.15 0.3 1 1",
    },
];

/// The blocks domain with its target choice.
pub(crate) struct Blocks {
    cfg: BlocksConfig,
}

impl Blocks {
    /// A blocks domain exploring `cfg.targets`.
    pub(crate) fn new(cfg: BlocksConfig) -> Self {
        Self { cfg }
    }
}

impl Domain for Blocks {
    fn name(&self) -> &'static str {
        "blocks"
    }

    fn compose(&self, scene: &mut SceneBuilder) {
        add_boxes(scene, &BLOCKS);
    }

    fn probes(&self) -> Vec<Probe> {
        BLOCKS.iter().map(|b| Probe::Body(b.name)).collect()
    }

    fn loose(&self) -> Vec<&'static str> {
        BLOCKS.iter().map(|b| b.name).collect()
    }

    fn interaction(&self) -> InteractionRule {
        InteractionRule::Moved {
            objects: self.cfg.targets.iter().map(|c| c.object()).collect(),
            min_m: 0.05,
        }
    }

    /// Gripper hovering over a target block at a random height, ±2 cm in x and y around the
    /// block's initial position (with two targets, either one).
    fn example_pose(&self, start: &TaskState, rng: &mut SplitMix64) -> ScenePose {
        let pick = (rng.unit() * self.cfg.targets.len() as f64) as usize;
        let target: BlockColor = self.cfg.targets[pick.min(self.cfg.targets.len() - 1)];
        let p = start
            .object(&target.object())
            .unwrap_or([0.0, 0.0, BLOCK_HALF as f32]);
        let at = offset(
            [p[0], p[1], 0.0],
            [
                rng.range(-0.02, 0.02),
                rng.range(-0.02, 0.02),
                rng.range(0.06, 0.2),
            ],
        );
        ScenePose {
            joints: Vec::new(),
            objects: Vec::new(),
            gripper: GripperAt::World(at),
            yaw: 0.0,
            opening: 1.0,
        }
    }
}
