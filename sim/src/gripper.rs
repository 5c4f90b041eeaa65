//! Turns a 5-D action into gripper motion: a bounded mocap displacement per control step,
//! clipped to the workspace box, spread evenly over the physics substeps.

use crate::config::ControlConfig;
use crate::env::ACTION_DIM;

/// Yaw is kept in [−π/2, π/2]: the two-finger gripper is symmetric under a half turn, so a wider
/// range would only add poses that look the same.
const YAW_LIMIT: f64 = std::f64::consts::FRAC_PI_2;
/// The mocap target never leads the hand by more than this (metres). Without the cap, holding
/// an action against the table or a door winds the target up and the weld then yanks the hand.
const MAX_LEAD_M: f64 = 0.04;

/// The commanded gripper pose, carried across steps.
#[derive(Clone, Debug)]
pub(crate) struct GripperControl {
    cfg: ControlConfig,
    target: [f64; 3],
    yaw: f64,
}

/// One control step's motion: interpolate from `from` to `to` over the substeps.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Motion {
    /// Mocap position at the start of the step.
    pub from: [f64; 3],
    /// Mocap position at the end of the step.
    pub to: [f64; 3],
    /// Yaw at the start of the step.
    pub yaw_from: f64,
    /// Yaw at the end of the step.
    pub yaw_to: f64,
    /// Finger opening in [0, 1] (1 = open).
    pub opening: f64,
}

impl GripperControl {
    /// A controller for this configuration, with its target at `pos`.
    pub(crate) fn new(cfg: ControlConfig, pos: [f64; 3]) -> Self {
        Self {
            cfg,
            target: pos,
            yaw: 0.0,
        }
    }

    /// Clips a position to the workspace box.
    pub(crate) fn clip(&self, p: [f64; 3]) -> [f64; 3] {
        let (lo, hi) = (self.cfg.workspace_low, self.cfg.workspace_high);
        [0, 1, 2].map(|i| p[i].clamp(lo[i], hi[i]))
    }

    /// Restarts from a known pose (reset, or a posed example state).
    pub(crate) fn reset(&mut self, pos: [f64; 3], yaw: f64) {
        self.target = self.clip(pos);
        self.yaw = yaw.clamp(-YAW_LIMIT, YAW_LIMIT);
    }

    /// The motion for an already clipped action, given where the hand actually is.
    pub(crate) fn command(&mut self, a: &[f32; ACTION_DIM], hand: [f64; 3]) -> Motion {
        let from = self.target;
        let step = self.cfg.max_step_m;
        let mut to = [0, 1, 2].map(|i| from[i] + a[i] as f64 * step);
        for i in 0..3 {
            to[i] = to[i].clamp(hand[i] - MAX_LEAD_M - step, hand[i] + MAX_LEAD_M + step);
        }
        to = self.clip(to);
        let yaw_from = self.yaw;
        let yaw_to =
            (yaw_from + a[3] as f64 * self.cfg.max_yaw_step_rad).clamp(-YAW_LIMIT, YAW_LIMIT);
        self.target = to;
        self.yaw = yaw_to;
        Motion {
            from,
            to,
            yaw_from,
            yaw_to,
            opening: if a[4] > 0.0 { 0.0 } else { 1.0 },
        }
    }
}

impl Motion {
    /// Mocap pose after `k` of `n` substeps (linear interpolation, so contacts see a steady
    /// velocity instead of one jump per control step).
    pub(crate) fn at(&self, k: u32, n: u32) -> ([f64; 3], f64) {
        let t = k as f64 / n as f64;
        let p = [0, 1, 2].map(|i| self.from[i] + (self.to[i] - self.from[i]) * t);
        (p, self.yaw_from + (self.yaw_to - self.yaw_from) * t)
    }
}
