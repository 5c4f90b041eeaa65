//! The spaces of an environment, as a dataset records them: image size, state and action layout,
//! control rate, and any extra per-step features. `sim` envs and the Panda backend describe
//! themselves with an [`EnvSpec`]; a dataset refuses appends whose spec differs.

use serde::{Deserialize, Serialize};

/// Size of the camera image of every step (`height × width × channels`, u8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageSpec {
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Channels (3 = RGB).
    pub channels: u32,
}

/// An extra per-step f32 vector feature an env declares (e.g. the Panda's clipped action).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureSpec {
    /// Column name in the dataset, e.g. `"action.clipped"`.
    pub key: String,
    /// One name per dimension.
    pub names: Vec<String>,
    /// What the feature means, with units (goes into the README-level docs and info.json).
    pub description: String,
}

/// Everything a dataset must know about the env that produced it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Domain or robot name, e.g. `"blocks"`, `"door"`, `"drawer"`, `"panda"`.
    pub domain: String,
    /// Camera image size.
    pub image: ImageSpec,
    /// Names of the proprio state dimensions (gripper x, y, z, yaw, finger width).
    pub state_names: Vec<String>,
    /// Names of the environment state dimensions (object poses, joints; empty on a real robot).
    pub env_state_names: Vec<String>,
    /// Names of the action dimensions (5: vx, vy, vz, yaw rate, gripper).
    pub action_names: Vec<String>,
    /// Lower bound of each action dimension.
    pub action_low: Vec<f32>,
    /// Upper bound of each action dimension.
    pub action_high: Vec<f32>,
    /// Control rate in Hz: the dataset's fps.
    pub fps: u32,
    /// Extra per-step features.
    pub extras: Vec<FeatureSpec>,
}

impl EnvSpec {
    /// Number of action dimensions.
    pub fn action_dim(&self) -> usize {
        self.action_names.len()
    }

    /// Bytes in one image.
    pub fn image_len(&self) -> usize {
        (self.image.height * self.image.width * self.image.channels) as usize
    }

    /// Human-readable differences between two specs; empty when a dataset may take both.
    /// The domain name may differ (one dataset can mix tasks of the same spaces).
    pub fn differences(&self, other: &EnvSpec) -> Vec<String> {
        let mut d = Vec::new();
        if self.image != other.image {
            d.push(format!("image {:?} vs {:?}", self.image, other.image));
        }
        if self.fps != other.fps {
            d.push(format!("fps {} vs {}", self.fps, other.fps));
        }
        if self.state_names != other.state_names {
            d.push(format!(
                "state names {:?} vs {:?}",
                self.state_names, other.state_names
            ));
        }
        if self.env_state_names != other.env_state_names {
            d.push(format!(
                "environment state names {:?} vs {:?}",
                self.env_state_names, other.env_state_names
            ));
        }
        if self.action_names != other.action_names
            || self.action_low != other.action_low
            || self.action_high != other.action_high
        {
            d.push(format!(
                "action space {:?} [{:?}, {:?}] vs {:?} [{:?}, {:?}]",
                self.action_names,
                self.action_low,
                self.action_high,
                other.action_names,
                other.action_low,
                other.action_high
            ));
        }
        let keys = |s: &EnvSpec| {
            s.extras
                .iter()
                .map(|f| (f.key.clone(), f.names.clone()))
                .collect::<Vec<_>>()
        };
        if keys(self) != keys(other) {
            d.push(format!(
                "extra features {:?} vs {:?}",
                keys(self),
                keys(other)
            ));
        }
        d
    }
}
