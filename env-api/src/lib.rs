//! The `Env` contract shared by the MuJoCo domains (`sim`) and the real Panda backend (`robot`).
//! Nothing here needs MuJoCo, so a machine that drives only a Panda never links the simulator:
//! a backend only has to produce images, proprio state and task state.
//!
//! # Action
//! 5-D `f32` in [−1, 1]: gripper velocity x, y, z, yaw rate, gripper open/close. Each component
//! is **clipped** to [−1, 1] (the clipped action is returned in the step extras as
//! `action.clipped`); a NaN or infinite component is an error ([`EnvError::ActionNotFinite`]) and
//! the env is left unchanged. The gripper component is read by sign: `> 0` closes, `≤ 0` opens.
//!
//! # Threads
//! Simulated envs own an OpenGL context, which belongs to the thread that made it: create an env
//! on the worker thread that steps it and keep it there (envs are deliberately not `Send`).

use schema::EnvSpec;

/// Number of action dimensions.
pub const ACTION_DIM: usize = 5;
/// Names of the action dimensions, in order.
pub const ACTION_NAMES: [&str; ACTION_DIM] = ["vx", "vy", "vz", "yaw_rate", "gripper"];
/// Names of the proprio state dimensions, in order (metres, radians, metres).
pub const STATE_NAMES: [&str; 5] = [
    "gripper.x",
    "gripper.y",
    "gripper.z",
    "gripper.yaw",
    "gripper.width",
];
/// Key of the per-step extra feature holding the action after clipping.
pub const CLIPPED_ACTION_KEY: &str = "action.clipped";

/// What the env shows after a reset or a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// `height × width × 3` RGB bytes, row 0 = top of the image.
    pub image: Vec<u8>,
    /// Proprio state, laid out as [`STATE_NAMES`].
    pub state: Vec<f32>,
    /// Environment state (object positions, joint values) as named by the spec's
    /// `env_state_names`; empty on a real robot. Never given to explorers.
    pub env_state: Vec<f32>,
}

/// The result of one control step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// The observation after the step.
    pub obs: Observation,
    /// Extra per-step features declared in the spec's `extras`, as `(key, values)`.
    pub extras: Vec<(String, Vec<f32>)>,
}

/// A named object position in the world frame (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectPos {
    /// Object name, e.g. `"block_pink"`, `"door_handle"`.
    pub name: String,
    /// World position x, y, z in metres.
    pub pos: [f32; 3],
}

/// Ground truth for metrics and tests only (explorers never see it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskState {
    /// Gripper position (between the fingertips), metres.
    pub gripper: [f32; 3],
    /// Object positions (block centres, handle points), metres.
    pub objects: Vec<ObjectPos>,
    /// Joint values by name: door angle (rad), drawer slide (m, 0 = closed).
    pub joints: Vec<(String, f32)>,
}

impl TaskState {
    /// Position of the named object, if present.
    pub fn object(&self, name: &str) -> Option<[f32; 3]> {
        self.objects.iter().find(|o| o.name == name).map(|o| o.pos)
    }

    /// Value of the named joint, if present.
    pub fn joint(&self, name: &str) -> Option<f32> {
        self.joints.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

/// Anything an env can fail at; every message says what to do.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The action has the wrong length.
    #[error(
        "action has {got} components, the env takes {expected} (vx, vy, vz, yaw_rate, gripper)"
    )]
    ActionDim {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An action component is NaN or infinite.
    #[error(
        "action component {index} ({name}) is {value}: actions must be finite; the step was \
         not applied (out-of-range finite values are clipped to [-1, 1])"
    )]
    ActionNotFinite {
        /// Component index.
        index: usize,
        /// Component name.
        name: &'static str,
        /// The offending value.
        value: f32,
    },
    /// `step` was called before the first `reset`, or after a failure that needs one.
    #[error("the env needs reset(seed) before step: {0}")]
    NeedsReset(&'static str),
    /// No domain has that name.
    #[error("unknown domain '{name}': use one of {known}")]
    UnknownDomain {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A configuration value is invalid.
    #[error("invalid sim config: {0}")]
    Config(String),
    /// The scene MJCF did not compile (a bug in the shipped assets or a bad parameter).
    #[error("MuJoCo could not compile the {domain} scene: {message}")]
    Model {
        /// Domain name.
        domain: String,
        /// MuJoCo's message.
        message: String,
    },
    /// The simulation state became non-finite; the env was reset and needs `reset(seed)`.
    #[error("physics diverged (non-finite state) during a step; call reset(seed) to continue")]
    Diverged,
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A real robot (or its bridge) cannot go on without a person: a user stop, a frozen
    /// camera, a bridge that stopped answering, too many reflex errors. Collection pauses.
    #[error("the robot needs a person: {0}")]
    NeedsHuman(String),
    /// A real robot backend failed to start or broke its protocol.
    #[error("robot backend: {0}")]
    Robot(String),
}

/// A robot or simulated scene that explorers drive, one episode at a time.
pub trait Env {
    /// The spaces this env produces (image size, state and action layout, fps, extras).
    fn spec(&self) -> EnvSpec;
    /// Starts an episode; the same seed gives the same initial state.
    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError>;
    /// Applies one action for one control period (see the module doc for clipping rules).
    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError>;
    /// Ground truth for metrics (object positions, door angle, drawer slide).
    fn task_state(&self) -> TaskState;
}

/// Checks an action and clips it to [−1, 1]: wrong length or non-finite values are errors.
pub fn clip_action(action: &[f32]) -> Result<[f32; ACTION_DIM], EnvError> {
    if action.len() != ACTION_DIM {
        return Err(EnvError::ActionDim {
            expected: ACTION_DIM,
            got: action.len(),
        });
    }
    let mut out = [0.0; ACTION_DIM];
    for (i, (&a, o)) in action.iter().zip(out.iter_mut()).enumerate() {
        if !a.is_finite() {
            return Err(EnvError::ActionNotFinite {
                index: i,
                name: ACTION_NAMES[i],
                value: a,
            });
        }
        *o = a.clamp(-1.0, 1.0);
    }
    Ok(out)
}

/// Rendering failed; the message says what to install or change.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No EGL/OpenGL context could be made: the usual cause is a missing Mesa install.
    #[error(
        "could not create a headless OpenGL (EGL) context: {0}. Install Mesa's EGL driver \
         (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or run scripts/setup.sh; \
         no X server is needed"
    )]
    NoContext(String),
    /// The model has no camera of that name.
    #[error("the model has no camera named '{0}'")]
    NoCamera(String),
    /// The model's offscreen buffer is smaller than the requested image.
    #[error(
        "the model's offscreen buffer is smaller than {width}×{height}: set \
         <visual><global offwidth=\"{width}\" offheight=\"{height}\"/></visual> in its MJCF"
    )]
    BufferTooSmall { width: usize, height: usize },
    /// Any other renderer failure.
    #[error("rendering failed: {0}")]
    Other(String),
    /// Writing the PNG failed.
    #[error("could not write {path}: {source}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
}
