//! `blocks`: three small coloured blocks; one or two of them are the exploration target.

use super::{add_boxes, offset, Domain, GripperAt, LooseBox, ScenePose};
use crate::config::ExampleStyle;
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

/// The top of the gripper's workspace (`ControlConfig::workspace_high` z): released examples
/// hover between the start height and here.
const RELEASED_TOP_M: f64 = 0.2;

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

    fn default_task(&self) -> String {
        let t: Vec<&str> = self.cfg.targets.iter().map(|c| c.name()).collect();
        let plural = if t.len() > 1 { "s" } else { "" };
        format!("explore the {} block{plural}", t.join(" and "))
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

    /// Paper: the gripper hovering over a target block at a random height, ±2 cm in x and y
    /// around the block's initial position (with two targets, either one). Released (`--hard`,
    /// the released code's default): the target moved anywhere in a ±0.2 m square around the
    /// table's centre, the other blocks at their start ±2 cm, the gripper ±2 cm over the target
    /// between its start height and the top of the workspace (the released 0.2–0.3 m: from the
    /// hand's start height up). The released code drops the block from up to 0.2 m; ours is set
    /// down upright, and a draw that would overlap another block is drawn again.
    fn example_pose(
        &self,
        start: &TaskState,
        rng: &mut SplitMix64,
        style: ExampleStyle,
    ) -> ScenePose {
        let pick = (rng.unit() * self.cfg.targets.len() as f64) as usize;
        let target: BlockColor = self.cfg.targets[pick.min(self.cfg.targets.len() - 1)];
        let start_of = |name: &str| start.object(name).unwrap_or([0.0, 0.0, BLOCK_HALF as f32]);
        let p = start_of(&target.object());
        if style == ExampleStyle::Paper {
            let at = offset(
                [p[0], p[1], 0.0],
                [
                    rng.range(-0.02, 0.02),
                    rng.range(-0.02, 0.02),
                    rng.range(0.06, 0.2),
                ],
            );
            return ScenePose {
                joints: Vec::new(),
                objects: Vec::new(),
                gripper: GripperAt::World(at),
                yaw: 0.0,
                opening: 1.0,
            };
        }
        let mut objects: Vec<(String, [f64; 3])> = BLOCKS
            .iter()
            .filter(|b| b.name != target.object())
            .map(|b| {
                let q = start_of(b.name);
                let d = [rng.range(-0.02, 0.02), rng.range(-0.02, 0.02), 0.0];
                (b.name.to_string(), offset(q, d))
            })
            .collect();
        // Centres closer than a block's diagonal plus 1 cm would overlap.
        let clear = 2.0 * BLOCK_HALF * std::f64::consts::SQRT_2 + 0.01;
        let mut xy = [0.0, 0.0];
        for _ in 0..100 {
            xy = [rng.range(-0.2, 0.2), rng.range(-0.2, 0.2)];
            if objects
                .iter()
                .all(|(_, o)| (o[0] - xy[0]).hypot(o[1] - xy[1]) > clear)
            {
                break;
            }
        }
        let at = [
            xy[0] + rng.range(-0.02, 0.02),
            xy[1] + rng.range(-0.02, 0.02),
            rng.range(self.gripper_start()[2], RELEASED_TOP_M),
        ];
        objects.push((target.object(), [xy[0], xy[1], p[2] as f64]));
        ScenePose {
            joints: Vec::new(),
            objects,
            gripper: GripperAt::World(at),
            yaw: 0.0,
            opening: 1.0,
        }
    }
}
