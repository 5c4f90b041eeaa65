//! The jointed-fixture domains (door, drawer) as one data-driven [`Domain`]: a [`Fixture`] says
//! which MJCF fragment to place where, its handle and joint, its distractors, what counts as
//! interacting and how an example poses it; [`Articulated`] does the rest for all of them.

use super::{add_boxes, Domain, GripperAt, LooseBox, ScenePose};
use crate::config::ExampleStyle;
use crate::env::TaskState;
use crate::metrics::InteractionRule;
use crate::rng::SplitMix64;
use crate::scene::{num, SceneBuilder};
use crate::world::Probe;

/// What one jointed fixture is.
pub(crate) struct Fixture {
    /// Domain name.
    pub name: &'static str,
    /// Default task text.
    pub task: &'static str,
    /// The fixture's MJCF fragment (`crate::assets`), placed with `X` and `Y`.
    pub asset: &'static str,
    /// Where the fragment goes on the table (x, y).
    pub anchor: [f64; 2],
    /// The handle's site: the first object of the task state, and where examples put the gripper.
    pub handle: &'static str,
    /// The hinge or slide joint the task state reports.
    pub joint: &'static str,
    /// The loose distractors, of which a config takes the first `n`.
    pub distractors: &'static [LooseBox],
    /// The interaction metric.
    pub rule: fn() -> InteractionRule,
    /// An example's joint value, drawn first.
    pub example_joint: fn(&mut SplitMix64, ExampleStyle) -> f64,
    /// The example gripper's offset from the handle, each axis uniform in (lo, hi), drawn after
    /// the joint in x, y, z order.
    pub gripper_offset: [(f64, f64); 3],
}

/// A fixture with its configured distractors and starting joint value.
pub(crate) struct Articulated {
    fixture: &'static Fixture,
    distractors: usize,
    start: Option<f64>,
}

impl Articulated {
    /// `fixture` with its first `distractors` distractors, its joint at `start` after each
    /// reset (`None`: the MJCF's own value).
    pub(crate) fn new(fixture: &'static Fixture, distractors: u32, start: Option<f64>) -> Self {
        Self {
            fixture,
            distractors: distractors as usize,
            start,
        }
    }

    fn distractors(&self) -> &'static [LooseBox] {
        &self.fixture.distractors[..self.distractors]
    }
}

impl Domain for Articulated {
    fn name(&self) -> &'static str {
        self.fixture.name
    }

    fn default_task(&self) -> String {
        self.fixture.task.into()
    }

    fn compose(&self, scene: &mut SceneBuilder) {
        let [x, y] = self.fixture.anchor;
        scene.add(self.fixture.asset, &[("X", num(x)), ("Y", num(y))]);
        add_boxes(scene, self.distractors());
    }

    fn probes(&self) -> Vec<Probe> {
        let mut p = vec![Probe::Site(self.fixture.handle)];
        p.extend(self.distractors().iter().map(|t| Probe::Body(t.name)));
        p
    }

    fn joints(&self) -> Vec<&'static str> {
        vec![self.fixture.joint]
    }

    fn loose(&self) -> Vec<&'static str> {
        self.distractors().iter().map(|t| t.name).collect()
    }

    fn initial_joints(&self) -> Vec<(&'static str, f64)> {
        self.start
            .map(|v| (self.fixture.joint, v))
            .into_iter()
            .collect()
    }

    fn interaction(&self) -> InteractionRule {
        (self.fixture.rule)()
    }

    fn example_pose(
        &self,
        _start: &TaskState,
        rng: &mut SplitMix64,
        style: ExampleStyle,
    ) -> ScenePose {
        let f = self.fixture;
        let joint = (f.example_joint)(rng, style);
        let offset = f.gripper_offset.map(|(lo, hi)| rng.range(lo, hi));
        ScenePose {
            joints: vec![(f.joint.into(), joint)],
            objects: Vec::new(),
            gripper: GripperAt::Object {
                name: f.handle.into(),
                offset,
            },
            yaw: 0.0,
            opening: 1.0,
        }
    }
}
