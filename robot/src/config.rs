//! The `[robot]` section of a run config (or a `panda.toml` given to `beed collect --robot`):
//! where the bridge is, the velocity and workspace limits, resets and the camera. Defaults
//! follow the paper's real-robot setup (64×64 images, 100-step episodes, no reset between
//! episodes is one option) and a conservative Panda tabletop workspace.

use serde::{Deserialize, Serialize};

/// Why a robot config was refused; each message names the key and the allowed range.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The text is not TOML.
    #[error("the robot config is not TOML: {0}")]
    NotToml(toml::de::Error),
    /// A key is unknown or has the wrong type.
    #[error("invalid robot config: {0}")]
    Invalid(toml::de::Error),
    /// A value is out of range.
    #[error("{0}")]
    Range(String),
}

/// A result with a [`ConfigError`].
pub type Result<T> = std::result::Result<T, ConfigError>;

/// Returns early with a [`ConfigError::Range`] built from a format string.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err(ConfigError::Range(format!($($arg)*)))
    };
}

/// Largest dataset image side a robot run may ask for (as for simulated runs over the API).
pub const MAX_IMAGE_SIDE: u32 = 512;

/// The Franka Panda's usual "ready" joint pose, radians.
pub const PANDA_READY_Q: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// How each episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetMode {
    /// Move to `reset_q` (plus `reset_randomize_rad` noise) and open the gripper.
    JointPose,
    /// Start where the last episode ended (the paper's drawer setting: nothing is reset).
    None,
}

/// Where camera frames come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSource {
    /// Frames served by the bridge in its replies (the fake, or a bridge that owns the camera).
    Bridge,
    /// A V4L2 device on this machine (`device`).
    V4l,
}

/// Camera settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Frame source.
    pub source: CameraSource,
    /// V4L2 device path.
    pub device: String,
    /// Capture size asked of a V4L2 device (the driver may pick the nearest).
    pub capture_width: u32,
    /// Capture height asked of a V4L2 device.
    pub capture_height: u32,
    /// Dataset image width after centre-crop and resize (paper: 64).
    pub width: u32,
    /// Dataset image height (paper: 64).
    pub height: u32,
    /// Steps without a fresh frame (timestamp not advancing, or identical pixels while the arm
    /// moved) before the camera counts as frozen and the run pauses.
    pub frozen_after_steps: u32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            source: CameraSource::Bridge,
            device: "/dev/video0".into(),
            capture_width: 640,
            capture_height: 480,
            width: 64,
            height: 64,
            frozen_after_steps: 10,
        }
    }
}

/// Everything the Panda backend needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Bridge address, `host:port` or `http://host:port`.
    pub bridge: String,
    /// Control rate in Hz: the dataset's fps (the robot PC runs the 1 kHz loop).
    pub control_hz: u32,
    /// Speed at |action| = 1 on one axis, m/s; the speed's norm is also capped at this value.
    pub max_linear_m_s: f64,
    /// Yaw rate at |action| = 1, rad/s.
    pub max_yaw_rad_s: f64,
    /// Largest change of the linear velocity command per second, m/s² (rate limit); also the
    /// braking the workspace check assumes, so keep it at or below what the bridge's motion
    /// ramps achieve (franky at dynamics factor 0.1: 1.3 m/s²).
    pub max_linear_accel_m_s2: f64,
    /// Largest change of the yaw rate command per second, rad/s².
    pub max_yaw_accel_rad_s2: f64,
    /// Lower corner of the box the end effector must stay in (base frame x, y, z), metres.
    pub workspace_low: [f64; 3],
    /// Upper corner of that box, metres.
    pub workspace_high: [f64; 3],
    /// Allowed yaw range relative to the home orientation, radians.
    pub yaw_range: [f64; 2],
    /// Per-episode reset.
    pub reset: ResetMode,
    /// Joint pose for `reset = "joint_pose"`, radians.
    pub reset_q: [f64; 7],
    /// Uniform noise (± radians) on each reset joint, drawn from the episode seed.
    pub reset_randomize_rad: f64,
    /// Time allowed for one bridge call (not `Reset`), milliseconds.
    pub rpc_timeout_ms: u64,
    /// Time allowed for `Reset` (a joint motion), seconds; longer than the bridge's own reset
    /// timeout (60 s), so the bridge reports a slow reset before the client gives up on it.
    pub reset_timeout_s: f64,
    /// Tries per bridge call before the bridge counts as gone and the run pauses.
    pub rpc_attempts: u32,
    /// How long a command stays valid on the bridge, milliseconds (its watchdog may be shorter).
    pub command_deadline_ms: u32,
    /// Automatic reflex recoveries allowed per hour; one more pauses the run for a person.
    pub max_recoveries_per_hour: u32,
    /// Camera settings.
    pub camera: CameraConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            bridge: "127.0.0.1:50051".into(),
            control_hz: 10,
            max_linear_m_s: 0.15,
            max_yaw_rad_s: 0.5,
            max_linear_accel_m_s2: 1.0,
            max_yaw_accel_rad_s2: 5.0,
            // Holds the Panda's ready pose (end effector at about x 0.31, z 0.49).
            workspace_low: [0.28, -0.25, 0.03],
            workspace_high: [0.70, 0.25, 0.50],
            yaw_range: [-1.5, 1.5],
            reset: ResetMode::JointPose,
            reset_q: PANDA_READY_Q,
            reset_randomize_rad: 0.0,
            rpc_timeout_ms: 150,
            reset_timeout_s: 75.0,
            rpc_attempts: 4,
            command_deadline_ms: 200,
            max_recoveries_per_hour: 3,
            camera: CameraConfig::default(),
        }
    }
}

impl RobotConfig {
    /// Parses a robot TOML file: either a bare table of these keys or one with a `[robot]`
    /// section (so a `panda.toml` and a run config can share a file).
    pub fn from_toml(text: &str) -> Result<Self> {
        let table: toml::Table = toml::from_str(text).map_err(ConfigError::NotToml)?;
        let cfg: RobotConfig = match table.get("robot") {
            Some(v) => v.clone().try_into(),
            None => toml::Value::Table(table).try_into(),
        }
        .map_err(ConfigError::Invalid)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The bridge address as a URI tonic accepts.
    pub fn bridge_uri(&self) -> String {
        if self.bridge.contains("://") {
            self.bridge.clone()
        } else {
            format!("http://{}", self.bridge)
        }
    }

    /// Seconds per control step.
    pub fn dt(&self) -> f64 {
        1.0 / self.control_hz as f64
    }

    /// Checks ranges; each message names the key.
    pub fn validate(&self) -> Result<()> {
        if self.bridge.is_empty() {
            bail!("robot.bridge is empty: give the bridge's host:port");
        }
        if !(1..=100).contains(&self.control_hz) {
            bail!("robot.control_hz = {} must be in 1..=100", self.control_hz);
        }
        let pos = |name: &str, v: f64, max: f64| -> Result<()> {
            if !(v > 0.0 && v <= max) {
                bail!("robot.{name} = {v} must be in (0, {max}]");
            }
            Ok(())
        };
        // Hard ceilings well inside the Panda's own limits (1.7 m/s, 2.5 rad/s): this is a
        // data-collection tool, not a speed test.
        pos("max_linear_m_s", self.max_linear_m_s, 0.5)?;
        pos("max_yaw_rad_s", self.max_yaw_rad_s, 1.5)?;
        pos("max_linear_accel_m_s2", self.max_linear_accel_m_s2, 10.0)?;
        pos("max_yaw_accel_rad_s2", self.max_yaw_accel_rad_s2, 30.0)?;
        for i in 0..3 {
            if !below(self.workspace_low[i], self.workspace_high[i]) {
                bail!("robot.workspace_low must be below workspace_high on every axis");
            }
        }
        if !below(self.yaw_range[0], self.yaw_range[1]) {
            bail!("robot.yaw_range must be [low, high] with low < high");
        }
        if !below(-std::f64::consts::PI, self.yaw_range[0] + 1e-12)
            || !below(self.yaw_range[1], std::f64::consts::PI + 1e-12)
        {
            bail!("robot.yaw_range must lie within [-pi, pi] (yaw wraps around beyond)");
        }
        if !(self.reset_timeout_s > 0.0 && self.reset_timeout_s <= 600.0) {
            bail!(
                "robot.reset_timeout_s = {} must be in (0, 600]",
                self.reset_timeout_s
            );
        }
        if !(0.0..=0.5).contains(&self.reset_randomize_rad) {
            bail!("robot.reset_randomize_rad must be in [0, 0.5]");
        }
        if self.rpc_timeout_ms == 0 || self.rpc_attempts == 0 {
            bail!("robot.rpc_timeout_ms and robot.rpc_attempts must be > 0");
        }
        if self.command_deadline_ms == 0 || self.command_deadline_ms > 1000 {
            bail!("robot.command_deadline_ms must be in 1..=1000");
        }
        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.frozen_after_steps == 0 {
            bail!("robot.camera width, height and frozen_after_steps must be > 0");
        }
        // The models see these frames: the paper's 64×64, and nothing near a webcam's size.
        if c.width > MAX_IMAGE_SIDE || c.height > MAX_IMAGE_SIDE {
            bail!("robot.camera width and height must be at most {MAX_IMAGE_SIDE}");
        }
        Ok(())
    }
}

/// `a < b`, false for NaN.
fn below(a: f64, b: f64) -> bool {
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Less)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `robot/panda.toml` documents the defaults: it must parse to exactly them.
    #[test]
    fn the_shipped_panda_toml_is_the_defaults() {
        let text = include_str!("../panda.toml");
        assert_eq!(
            RobotConfig::from_toml(text).unwrap(),
            RobotConfig::default()
        );
    }

    #[test]
    fn parses_a_robot_section_or_a_bare_table_and_rejects_typos() {
        let a = RobotConfig::from_toml("[robot]\nbridge = \"10.0.0.2:50051\"\n").unwrap();
        let b = RobotConfig::from_toml("bridge = \"10.0.0.2:50051\"\n").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.bridge_uri(), "http://10.0.0.2:50051");
        assert_eq!(a.reset, ResetMode::JointPose);
        let e = RobotConfig::from_toml("max_linear = 0.1\n").unwrap_err();
        assert!(format!("{e:#}").contains("max_linear"), "{e:#}");
        let e = RobotConfig::from_toml("max_linear_m_s = 2.0\n").unwrap_err();
        assert!(format!("{e:#}").contains("max_linear_m_s = 2"), "{e:#}");
        let none =
            RobotConfig::from_toml("reset = \"none\"\n[camera]\nsource = \"v4l\"\n").unwrap();
        assert_eq!(none.reset, ResetMode::None);
        assert_eq!(none.camera.source, CameraSource::V4l);
    }
}
