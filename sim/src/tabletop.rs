//! [`TabletopEnv`]: the MuJoCo implementation of [`Env`] for every tabletop domain.
//!
//! Control: each action moves the mocap target by at most `control.max_step_m` per axis
//! (clipped to the workspace box) and `control.max_yaw_step_rad` in yaw, interpolated over
//! `1 / (hz · timestep_s)` physics substeps; the gripper follows through a weld constraint.
//! Default 20 Hz, 10 substeps of 5 ms.

use crate::config::ExampleStyle;
use crate::config::SimConfig;
use crate::domains::{self, Domain, GripperAt, ScenePose};
use crate::env::{
    clip_action, Env, EnvError, Observation, StepResult, TaskState, ACTION_DIM, ACTION_NAMES,
    CLIPPED_ACTION_KEY, STATE_NAMES,
};
use crate::gripper::GripperControl;
use crate::metrics::{InteractionRule, InteractionTracker};
use crate::render::Renderer;
use crate::rng::SplitMix64;
use crate::scene::SceneBuilder;
use crate::world::World;
use schema::{EnvSpec, FeatureSpec, ImageSpec};
use std::marker::PhantomData;

/// The camera every scene renders from.
pub const CAMERA: &str = "front";

/// A simulated tabletop domain. Not `Send`: create and use it on one thread (it owns a GL context).
pub struct TabletopEnv {
    domain: Box<dyn Domain>,
    cfg: SimConfig,
    xml: String,
    world: World,
    renderer: Renderer,
    control: GripperControl,
    substeps: u32,
    ready: bool,
    // The GL context must stay on the thread that made it.
    _not_send: PhantomData<*const ()>,
}

/// Builds the named domain (`"blocks"`, `"door"`, `"drawer"`) with the given settings.
pub fn make_env(name: &str, cfg: &SimConfig) -> Result<TabletopEnv, EnvError> {
    TabletopEnv::new(name, cfg)
}

impl TabletopEnv {
    /// Builds the named domain; see [`make_env`].
    pub fn new(name: &str, cfg: &SimConfig) -> Result<Self, EnvError> {
        cfg.validate()?;
        let domain = domains::domain(name, cfg)?;
        let mut scene = SceneBuilder::new(domain.gripper_start());
        domain.compose(&mut scene);
        let xml = scene.build(
            name,
            cfg.control.timestep_s,
            cfg.image.width,
            cfg.image.height,
        );
        let world = World::new(name, &xml, &domain.probes(), &domain.joints())?;
        let renderer = Renderer::new(
            world.model(),
            CAMERA,
            cfg.image.width as usize,
            cfg.image.height as usize,
        )?;
        let control = GripperControl::new(cfg.control.clone(), domain.gripper_start());
        Ok(Self {
            substeps: cfg.control.substeps()?,
            domain,
            cfg: cfg.clone(),
            xml,
            world,
            renderer,
            control,
            ready: false,
            _not_send: PhantomData,
        })
    }

    /// The domain name.
    pub fn domain_name(&self) -> &'static str {
        self.domain.name()
    }

    /// The settings this env was built with.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The complete MJCF of this scene (for benchmarks and debugging in other tools).
    pub fn scene_xml(&self) -> &str {
        &self.xml
    }

    /// Physics substeps per control step.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// This domain's interaction metric.
    pub fn interaction_rule(&self) -> InteractionRule {
        self.domain.interaction()
    }

    /// A tracker for the interaction metric, starting from the current state (call after reset).
    pub fn interaction_tracker(&self) -> InteractionTracker {
        InteractionTracker::new(self.domain.interaction(), &self.task_state())
    }

    /// Applies an action to the physics without rendering; returns the clipped action.
    /// [`Env::step`] is this plus [`TabletopEnv::observe`].
    pub fn step_physics(&mut self, action: &[f32]) -> Result<[f32; ACTION_DIM], EnvError> {
        if !self.ready {
            return Err(EnvError::NeedsReset("no episode in progress"));
        }
        let a = clip_action(action)?;
        let motion = self.control.command(&a, self.world.hand_pos());
        self.world
            .set_fingers(motion.opening * crate::world::FINGER_TRAVEL);
        for k in 1..=self.substeps {
            let (p, yaw) = motion.at(k, self.substeps);
            self.world.set_mocap(p, yaw);
            self.world.step();
        }
        if !self.world.is_finite() {
            // Leave a sane state behind; the caller must start a new episode.
            self.world.reset();
            self.world.forward();
            self.ready = false;
            return Err(EnvError::Diverged);
        }
        Ok(a)
    }

    /// Renders the current state and reads the proprio and environment state.
    pub fn observe(&mut self) -> Result<Observation, EnvError> {
        let frame = self.renderer.render(self.world.data_mut())?;
        Ok(Observation {
            image: frame.rgb,
            state: self.world.proprio(),
            env_state: env_state(&self.world.task_state()),
        })
    }

    /// Puts the scene into `pose` (starting from the reset-0 initial state) and renders it.
    /// The env is then mid-episode at that state: `step` continues from there.
    pub fn pose(&mut self, pose: &ScenePose) -> Result<Observation, EnvError> {
        self.reset_state(0);
        for (j, v) in &pose.joints {
            if !self.world.set_joint(j, *v) {
                return Err(EnvError::Config(format!(
                    "the {} scene has no joint '{j}'",
                    self.domain.name()
                )));
            }
        }
        for (o, p) in &pose.objects {
            if !self.world.set_free(o, *p) {
                return Err(EnvError::Config(format!(
                    "the {} scene has no loose object '{o}'",
                    self.domain.name()
                )));
            }
        }
        self.world.forward();
        let at = match &pose.gripper {
            GripperAt::World(p) => *p,
            GripperAt::Object { name, offset } => {
                let ts = self.world.task_state();
                let p = ts.object(name).ok_or_else(|| {
                    EnvError::Config(format!(
                        "the {} scene has no object '{name}'",
                        self.domain.name()
                    ))
                })?;
                crate::domains::offset(p, *offset)
            }
        };
        let at = self.control.clip(at);
        self.world.set_gripper(at, pose.yaw, pose.opening);
        self.control.reset(at, pose.yaw);
        self.world.forward();
        self.ready = true;
        self.observe()
    }

    /// One example pose of this domain (the appendix's human example), drawn from `rng`.
    pub(crate) fn example_pose(
        &self,
        start: &TaskState,
        rng: &mut SplitMix64,
        style: ExampleStyle,
    ) -> ScenePose {
        self.domain.example_pose(start, rng, style)
    }

    /// The initial state for `seed`, without rendering.
    fn reset_state(&mut self, seed: u64) {
        self.world.reset();
        for (j, v) in self.domain.initial_joints() {
            self.world.set_joint(j, v);
        }
        if self.cfg.init_noise_m > 0.0 {
            let mut rng = SplitMix64::new(seed);
            let n = self.cfg.init_noise_m;
            for o in self.domain.loose() {
                if let Some(p) = self.world.free_pos(o) {
                    let q = [p[0] + rng.range(-n, n), p[1] + rng.range(-n, n), p[2]];
                    self.world.set_free(o, q);
                }
            }
        }
        let start = self.domain.gripper_start();
        self.world.set_gripper(start, 0.0, 1.0);
        self.control.reset(start, 0.0);
        self.world.forward();
        self.ready = true;
    }
}

impl Env for TabletopEnv {
    fn spec(&self) -> EnvSpec {
        let ts = self.world.task_state();
        EnvSpec {
            domain: self.domain.name().to_string(),
            image: ImageSpec {
                height: self.cfg.image.height,
                width: self.cfg.image.width,
                channels: 3,
            },
            state_names: STATE_NAMES.iter().map(|s| s.to_string()).collect(),
            env_state_names: env_state_names(&ts),
            action_names: ACTION_NAMES.iter().map(|s| s.to_string()).collect(),
            action_low: vec![-1.0; ACTION_DIM],
            action_high: vec![1.0; ACTION_DIM],
            fps: self.cfg.control.hz,
            extras: vec![FeatureSpec {
                key: CLIPPED_ACTION_KEY.to_string(),
                names: ACTION_NAMES.iter().map(|s| s.to_string()).collect(),
                description:
                    "the action after clipping each component to [-1, 1] (what was applied)"
                        .to_string(),
            }],
        }
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        self.reset_state(seed);
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError> {
        let clipped = self.step_physics(action)?;
        Ok(StepResult {
            obs: self.observe()?,
            extras: vec![(CLIPPED_ACTION_KEY.to_string(), clipped.to_vec())],
        })
    }

    fn task_state(&self) -> TaskState {
        self.world.task_state()
    }
}

/// Environment state vector: each object's x, y, z, then each joint value.
fn env_state(ts: &TaskState) -> Vec<f32> {
    ts.objects
        .iter()
        .flat_map(|o| o.pos)
        .chain(ts.joints.iter().map(|(_, v)| *v))
        .collect()
}

/// Names matching [`env_state`], e.g. `block_pink.x`, `door_hinge`.
fn env_state_names(ts: &TaskState) -> Vec<String> {
    ts.objects
        .iter()
        .flat_map(|o| ["x", "y", "z"].map(|a| format!("{}.{a}", o.name)))
        .chain(ts.joints.iter().map(|(n, _)| n.clone()))
        .collect()
}
