//! TOML-configurable parameters of the simulated domains; every default is the paper's value
//! (or, where the paper has none, the value documented on the field).
//!
//! ```toml
//! [control]
//! hz = 20              # control rate = dataset fps
//! [blocks]
//! targets = ["pink"]   # or ["pink", "green"]
//! [door]
//! distractors = 5
//! ```

use crate::env::EnvError;
use serde::{Deserialize, Serialize};

/// All sim settings; a missing table or key takes its default.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Camera image size.
    pub image: ImageConfig,
    /// Control rate, action scaling and workspace.
    pub control: ControlConfig,
    /// Uniform noise (± metres) on loose objects' initial x, y, drawn from the reset seed.
    /// 0 (default) = the paper's fixed initial state.
    pub init_noise_m: f64,
    /// The `blocks` domain.
    pub blocks: BlocksConfig,
    /// The `door` domain.
    pub door: DoorConfig,
    /// The `drawer` domain.
    pub drawer: DrawerConfig,
}

impl SimConfig {
    /// Parses a TOML document; unknown keys are errors so typos do not pass silently.
    pub fn from_toml_str(text: &str) -> Result<Self, EnvError> {
        let cfg: SimConfig =
            toml::from_str(text).map_err(|e| EnvError::Config(format!("bad TOML: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks ranges and that the control period is a whole number of physics steps.
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |m: String| Err(EnvError::Config(m));
        if self.image.width == 0 || self.image.height == 0 {
            return bad("image width and height must be > 0".into());
        }
        self.control.substeps()?;
        if !(self.control.max_step_m > 0.0 && self.control.max_step_m <= 0.2) {
            return bad(format!(
                "control.max_step_m = {} must be in (0, 0.2] metres",
                self.control.max_step_m
            ));
        }
        for i in 0..3 {
            if self.control.workspace_low[i] >= self.control.workspace_high[i] {
                return bad(
                    "control.workspace_low must be below workspace_high on every axis".into(),
                );
            }
        }
        if !(0.0..=0.05).contains(&self.init_noise_m) {
            return bad(format!(
                "init_noise_m = {} must be in [0, 0.05]",
                self.init_noise_m
            ));
        }
        if self.blocks.targets.is_empty() || self.blocks.targets.len() > 2 {
            return bad("blocks.targets takes one or two of \"pink\", \"green\", \"blue\"".into());
        }
        if ![3, 5].contains(&self.door.distractors) {
            return bad(format!(
                "door.distractors = {} must be 3 or 5",
                self.door.distractors
            ));
        }
        if self.drawer.distractors > 3 {
            return bad(format!(
                "drawer.distractors = {} must be 0..=3",
                self.drawer.distractors
            ));
        }
        if !(0.0..=0.16).contains(&self.drawer.start_open_m) {
            return bad(format!(
                "drawer.start_open_m = {} must be in [0, 0.16]",
                self.drawer.start_open_m
            ));
        }
        Ok(())
    }
}

/// Camera image size in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageConfig {
    /// Columns (paper: 64).
    pub width: u32,
    /// Rows (paper: 64).
    pub height: u32,
}

impl Default for ImageConfig {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
        }
    }
}

/// How an action becomes gripper motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Control rate in Hz, which is the dataset's fps. Default 20: a 50-step episode is 2.5 s.
    pub hz: u32,
    /// Physics timestep in seconds; `1 / (hz · timestep_s)` must be a whole number of substeps.
    /// Default 0.005 (10 substeps per control step at 20 Hz).
    pub timestep_s: f64,
    /// Gripper displacement per control step at |action| = 1, metres (paper code: 1/20).
    pub max_step_m: f64,
    /// Yaw change per control step at |yaw_rate| = 1, radians. Default 0.15.
    pub max_yaw_step_rad: f64,
    /// Lower corner of the box the gripper target is clipped to (x, y, z), metres.
    pub workspace_low: [f64; 3],
    /// Upper corner of that box, metres.
    pub workspace_high: [f64; 3],
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            hz: 20,
            timestep_s: 0.005,
            max_step_m: 0.05,
            max_yaw_step_rad: 0.15,
            workspace_low: [-0.28, -0.22, 0.012],
            workspace_high: [0.28, 0.3, 0.2],
        }
    }
}

impl ControlConfig {
    /// Physics substeps per control step, or an error if the period is not a whole number.
    pub fn substeps(&self) -> Result<u32, EnvError> {
        if self.hz == 0 || !(self.timestep_s > 0.0 && self.timestep_s <= 0.01) {
            return Err(EnvError::Config(format!(
                "control.hz = {} must be > 0 and control.timestep_s = {} in (0, 0.01]",
                self.hz, self.timestep_s
            )));
        }
        let n = 1.0 / (self.hz as f64 * self.timestep_s);
        if (n - n.round()).abs() > 1e-6 || n.round() < 1.0 {
            return Err(EnvError::Config(format!(
                "a control period of 1/{} s is {n:.3} physics steps of {} s: pick hz and \
                 timestep_s so that it is a whole number (e.g. hz = 20, timestep_s = 0.005)",
                self.hz, self.timestep_s
            )));
        }
        Ok(n.round() as u32)
    }
}

/// Block colours of the `blocks` domain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BlockColor {
    /// The pink block.
    Pink,
    /// The green block.
    Green,
    /// The blue block.
    Blue,
}

impl BlockColor {
    /// All colours, in scene order.
    pub const ALL: [BlockColor; 3] = [BlockColor::Pink, BlockColor::Green, BlockColor::Blue];

    /// Lower-case colour name.
    pub fn name(self) -> &'static str {
        match self {
            BlockColor::Pink => "pink",
            BlockColor::Green => "green",
            BlockColor::Blue => "blue",
        }
    }

    /// The block's object name in [`crate::TaskState`], e.g. `"block_pink"`.
    pub fn object(self) -> String {
        format!("block_{}", self.name())
    }
}

/// The `blocks` domain: three small blocks, one or two of them the exploration target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlocksConfig {
    /// Target block(s); interaction = any target moved ≥ 5 cm. Default `["pink"]`.
    pub targets: Vec<BlockColor>,
}

impl Default for BlocksConfig {
    fn default() -> Self {
        Self {
            targets: vec![BlockColor::Pink],
        }
    }
}

/// The `door` domain: a hinged door plus distractor towers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DoorConfig {
    /// Number of distractor towers, 3 or 5. Default 3.
    pub distractors: u32,
}

impl Default for DoorConfig {
    fn default() -> Self {
        Self { distractors: 3 }
    }
}

/// The `drawer` domain: a drawer that starts slightly open, plus distractor blocks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DrawerConfig {
    /// How far the drawer is open at reset, metres (paper: 0.05).
    pub start_open_m: f64,
    /// Number of distractor blocks, 0..=3. Default 2.
    pub distractors: u32,
}

impl Default for DrawerConfig {
    fn default() -> Self {
        Self {
            start_open_m: 0.05,
            distractors: 2,
        }
    }
}

/// Which example generator: the paper's text or the authors' released code, where they differ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExampleStyle {
    /// The appendix's examples (block at its start position, drawer open 0–14 cm, …).
    #[default]
    Paper,
    /// The released code's (`envs/manip_env/utils.py`, `tabletop.py` `get_goal`): the target block
    /// moved anywhere in a ±0.2 m square with the gripper above it, the drawer open 5–14 cm. The
    /// door's generator draws the same angles as the paper's, so the door is unchanged.
    Released,
}

impl std::str::FromStr for ExampleStyle {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(Self::Paper),
            "released" => Ok(Self::Released),
            o => Err(format!(
                "unknown example style '{o}': use paper or released"
            )),
        }
    }
}
