//! The simulated domains and the factory that builds one from a name and a [`SimConfig`].
//! A domain only describes its objects (MJCF fragments, what to report, how to pose it);
//! [`crate::TabletopEnv`] does the physics, control and rendering for all of them.

mod articulated;
mod blocks;
mod door;
mod drawer;

use crate::config::ExampleStyle;
use crate::config::SimConfig;
use crate::env::{EnvError, TaskState};
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;
use crate::scene::SceneBuilder;
use crate::world::Probe;

use articulated::Articulated;
pub(crate) use blocks::Blocks;

/// Builds a domain's description from the sim config.
type BuildDomain = fn(&SimConfig) -> Box<dyn Domain>;

/// Every domain, by name, with the function that builds its description. A new domain is its
/// own file plus one line here; every list of domains (the command line's checks, the HTTP API's,
/// the dashboard's and `openapi.json`'s, tested against [`DOMAINS`]) follows from it.
const REGISTRY: [(&str, BuildDomain); 3] = [
    ("blocks", |c| Box::new(Blocks::new(c.blocks.clone()))),
    ("door", |c| {
        Box::new(Articulated::new(&door::DOOR, c.door.distractors, None))
    }),
    ("drawer", |c| {
        let start = Some(c.drawer.start_open_m);
        Box::new(Articulated::new(
            &drawer::DRAWER,
            c.drawer.distractors,
            start,
        ))
    }),
];

/// Names of the domains [`crate::make_env`] knows, in the registry's order.
pub const DOMAINS: [&str; REGISTRY.len()] = {
    let mut out = [""; REGISTRY.len()];
    let mut i = 0;
    while i < REGISTRY.len() {
        out[i] = REGISTRY[i].0;
        i += 1;
    }
    out
};

/// `Ok` when `name` is a domain, else the error that lists the known ones.
pub fn check_domain(name: &str) -> Result<(), EnvError> {
    if DOMAINS.contains(&name) {
        Ok(())
    } else {
        Err(EnvError::UnknownDomain {
            name: name.to_string(),
            known: DOMAINS.join(", "),
        })
    }
}

/// The task text a run of domain `name` records when its config gives none, e.g.
/// "explore the pink block".
pub fn default_task(name: &str, cfg: &SimConfig) -> Result<String, EnvError> {
    Ok(domain(name, cfg)?.default_task())
}

/// Where to put the gripper when posing a scene.
#[derive(Clone, Debug, PartialEq)]
pub enum GripperAt {
    /// At a world position (metres).
    World([f64; 3]),
    /// At an offset from an object of the task state, after joints and objects are set
    /// (e.g. next to a door handle whose position depends on the door angle).
    Object {
        /// Object name in [`TaskState`].
        name: String,
        /// Offset in metres, world frame.
        offset: [f64; 3],
    },
}

/// A configuration to put a scene into directly (example states, downstream goals).
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePose {
    /// Hinge/slide values by joint name.
    pub joints: Vec<(String, f64)>,
    /// Loose objects to move, by name, to a centre position (upright, at rest).
    pub objects: Vec<(String, [f64; 3])>,
    /// Gripper position.
    pub gripper: GripperAt,
    /// Gripper yaw, radians.
    pub yaw: f64,
    /// Finger opening in [0, 1], 1 = open.
    pub opening: f64,
}

/// What the env needs to know about one domain.
pub(crate) trait Domain {
    /// Domain name, as in [`DOMAINS`].
    fn name(&self) -> &'static str;
    /// The task text of a run that names none (the dataset's `task`).
    fn default_task(&self) -> String;
    /// Where the gripper starts each episode.
    fn gripper_start(&self) -> [f64; 3] {
        [0.0, -0.1, 0.1]
    }
    /// Adds the domain's objects to the scene.
    fn compose(&self, scene: &mut SceneBuilder);
    /// Objects the task state reports, in env-state order.
    fn probes(&self) -> Vec<Probe>;
    /// Hinge/slide joints the task state reports.
    fn joints(&self) -> Vec<&'static str> {
        Vec::new()
    }
    /// Free bodies that reset noise may move (their free joints share the body name).
    fn loose(&self) -> Vec<&'static str>;
    /// Joint values at reset.
    fn initial_joints(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// The interaction metric.
    fn interaction(&self) -> InteractionRule;
    /// One example state (the appendix's "human" example, or the released code's), from the
    /// episode's initial state.
    fn example_pose(
        &self,
        start: &TaskState,
        rng: &mut SplitMix64,
        style: ExampleStyle,
    ) -> ScenePose;
}

/// Builds the domain description for `name`.
pub(crate) fn domain(name: &str, cfg: &SimConfig) -> Result<Box<dyn Domain>, EnvError> {
    check_domain(name)?;
    let (_, build) = REGISTRY.iter().find(|(n, _)| *n == name).expect("checked");
    Ok(build(cfg))
}

/// Adds loose boxes (blocks, towers) to a scene: `(name, x, y, half sizes, rgba)`.
pub(crate) fn add_boxes(scene: &mut SceneBuilder, boxes: &[LooseBox]) {
    use crate::scene::num;
    for b in boxes {
        scene.add(
            crate::assets::FREE_BOX,
            &[
                ("NAME", b.name.to_string()),
                ("X", num(b.xy[0])),
                ("Y", num(b.xy[1])),
                ("HX", num(b.half[0])),
                ("HY", num(b.half[1])),
                ("HZ", num(b.half[2])),
                ("MASS", num(b.mass)),
                ("RGBA", b.rgba.to_string()),
            ],
        );
    }
}

/// A loose box on the table.
pub(crate) struct LooseBox {
    /// Body, joint and geom name.
    pub name: &'static str,
    /// Initial centre x, y (metres); it rests on the table.
    pub xy: [f64; 2],
    /// Half sizes (metres).
    pub half: [f64; 3],
    /// Mass (kg).
    pub mass: f64,
    /// MJCF colour.
    pub rgba: &'static str,
}

/// Random sign times a uniform magnitude in [lo, hi].
pub(crate) fn signed_range(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    let m = rng.range(lo, hi);
    if rng.coin() {
        m
    } else {
        -m
    }
}

/// `p + [dx, dy, dz]` for f32 task-state positions.
pub(crate) fn offset(p: [f32; 3], d: [f64; 3]) -> [f64; 3] {
    [p[0] as f64 + d[0], p[1] as f64 + d[1], p[2] as f64 + d[2]]
}
