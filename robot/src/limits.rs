//! From a 5-D action to a safe velocity command: scale by the configured limits, cap the
//! speed, rate-limit the change from the last command, and clip against the workspace box.
//!
//! The box check assumes the worst: that this is the last command the bridge gets. The bridge
//! then runs it for its whole validity window `horizon` (min(command deadline, bridge
//! watchdog), longer than a control period) and brakes at the acceleration limit. So a speed
//! `v` towards a face `d` away is allowed only if `v·horizon + v²/(2a) ≤ d`; near a face the
//! command slows down smoothly and reaches it only in the limit.
//!
//! The wall wins over the rate limit: near a face the command may brake harder than the
//! acceleration limit, never push further out. From outside the box, only motion back in is
//! allowed.

use super::config::RobotConfig;

/// One velocity command, in SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Linear velocity, m/s (base frame).
    pub v: [f64; 3],
    /// Yaw rate, rad/s.
    pub w_yaw: f64,
    /// Desired gripper state.
    pub gripper_closed: bool,
}

/// What [`Limits::apply`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limited {
    /// The command to send.
    pub command: Command,
    /// The command in action units (`v / max_linear`, `w / max_yaw`, gripper ±1): what the
    /// episode records as `action.clipped`.
    pub clipped_action: [f32; 5],
    /// Which box faces clipped the command: `[x−, x+, y−, y+, z−, z+, yaw−, yaw+]`.
    pub walls: [bool; 8],
}

/// The limits of one robot, from its config.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// Speed per axis at |action| = 1 and cap of the speed's norm, m/s.
    pub max_linear: f64,
    /// Yaw rate at |action| = 1, rad/s.
    pub max_yaw: f64,
    /// Largest change of the linear velocity per second, m/s².
    pub max_linear_accel: f64,
    /// Largest change of the yaw rate per second, rad/s².
    pub max_yaw_accel: f64,
    /// Box lower corner, metres.
    pub low: [f64; 3],
    /// Box upper corner, metres.
    pub high: [f64; 3],
    /// Yaw range, radians.
    pub yaw: [f64; 2],
    /// Control period, seconds (the rate limits are per period).
    pub dt: f64,
    /// How long one command may run if no other follows, seconds (≥ `dt`).
    pub horizon: f64,
}

impl Limits {
    /// The limits a robot config sets.
    pub fn from_config(c: &RobotConfig) -> Self {
        Self {
            max_linear: c.max_linear_m_s,
            max_yaw: c.max_yaw_rad_s,
            max_linear_accel: c.max_linear_accel_m_s2,
            max_yaw_accel: c.max_yaw_accel_rad_s2,
            low: c.workspace_low,
            high: c.workspace_high,
            yaw: c.yaw_range,
            dt: c.dt(),
            horizon: (c.command_deadline_ms as f64 / 1000.0).max(c.dt()),
        }
    }

    /// The same limits with the command window shortened to the bridge's watchdog, when that
    /// is shorter than the command deadline.
    pub fn with_watchdog_ms(mut self, watchdog_ms: u32) -> Self {
        if watchdog_ms > 0 {
            self.horizon = self.horizon.min(watchdog_ms as f64 / 1000.0).max(self.dt);
        }
        self
    }

    /// Limits `action` (finite, 5 components) at end-effector position `p` and yaw `yaw`,
    /// given the previous command `prev`.
    pub fn apply(&self, action: &[f32], p: [f64; 3], yaw: f64, prev: &Command) -> Limited {
        let a: Vec<f64> = action
            .iter()
            .map(|&x| (x as f64).clamp(-1.0, 1.0))
            .collect();
        // Scale and cap the speed's norm (per-axis scaling alone would allow √3 × the limit).
        let mut v = [
            a[0] * self.max_linear,
            a[1] * self.max_linear,
            a[2] * self.max_linear,
        ];
        let n = norm(v);
        if n > self.max_linear {
            v = v.map(|x| x * self.max_linear / n);
        }
        let mut w = a[3] * self.max_yaw;
        // Rate limit: the change from the last command, as a vector.
        let dv = [v[0] - prev.v[0], v[1] - prev.v[1], v[2] - prev.v[2]];
        let max_dv = self.max_linear_accel * self.dt;
        let ndv = norm(dv);
        if ndv > max_dv {
            v = std::array::from_fn(|i| prev.v[i] + dv[i] * max_dv / ndv);
        }
        let max_dw = self.max_yaw_accel * self.dt;
        w = prev.w_yaw + (w - prev.w_yaw).clamp(-max_dw, max_dw);
        // Workspace: the command's worst-case travel must end inside the box.
        let mut walls = [false; 8];
        for i in 0..3 {
            let (vi, hit_low, hit_high) = clip_axis(
                v[i],
                p[i],
                (self.low[i], self.high[i]),
                self.horizon,
                self.max_linear_accel,
            );
            v[i] = vi;
            walls[2 * i] = hit_low;
            walls[2 * i + 1] = hit_high;
        }
        let (wc, lo, hi) = clip_axis(
            w,
            yaw,
            (self.yaw[0], self.yaw[1]),
            self.horizon,
            self.max_yaw_accel,
        );
        w = wc;
        walls[6] = lo;
        walls[7] = hi;
        let gripper_closed = a[4] > 0.0;
        let clipped_action = [
            (v[0] / self.max_linear) as f32,
            (v[1] / self.max_linear) as f32,
            (v[2] / self.max_linear) as f32,
            (w / self.max_yaw) as f32,
            if gripper_closed { 1.0 } else { -1.0 },
        ];
        Limited {
            command: Command {
                v,
                w_yaw: w,
                gripper_closed,
            },
            clipped_action,
            walls,
        }
    }
}

/// Clips one axis so that the worst-case travel `v·h + v²/(2a)` stays in `[low, high]`; from
/// outside, allows only motion back towards the box. Returns the velocity and whether the low /
/// high face clipped it.
fn clip_axis(v: f64, p: f64, (low, high): (f64, f64), h: f64, a: f64) -> (f64, bool, bool) {
    let v_max = max_speed_within(high - p, h, a);
    let v_min = -max_speed_within(p - low, h, a);
    if v > v_max {
        (v_max, false, true)
    } else if v < v_min {
        (v_min, true, false)
    } else {
        (v, false, false)
    }
}

/// The largest speed whose travel `v·h + v²/(2a)` fits in distance `d` (0 when `d ≤ 0`).
fn max_speed_within(d: f64, h: f64, a: f64) -> f64 {
    if d > 0.0 {
        a * ((h * h + 2.0 * d / a).sqrt() - h)
    } else {
        0.0
    }
}

/// Worst-case travel of speed `v` (signed) for window `h` and braking `a`.
#[cfg(test)]
fn travel(v: f64, h: f64, a: f64) -> f64 {
    v * h + v * v.abs() / (2.0 * a)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // indexing three axes in parallel arrays reads best
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limits() -> Limits {
        Limits::from_config(&RobotConfig::default())
    }

    fn centre(l: &Limits) -> [f64; 3] {
        std::array::from_fn(|i| (l.low[i] + l.high[i]) / 2.0)
    }

    #[test]
    fn the_speed_cap_near_a_face_is_the_largest_whose_travel_fits() {
        let (h, a) = (0.2, 1.0);
        for d in [0.0005, 0.004, 0.03, 0.2] {
            let v = max_speed_within(d, h, a);
            assert!((travel(v, h, a) - d).abs() < 1e-12, "d {d}: v {v}");
            assert!(travel(v * 1.01, h, a) > d);
        }
        assert_eq!(max_speed_within(-0.01, h, a), 0.0);
        // The window follows the bridge's watchdog when that is shorter, never below a period.
        let l = limits();
        assert!((l.horizon - 0.2).abs() < 1e-12);
        assert!((l.clone().with_watchdog_ms(150).horizon - 0.15).abs() < 1e-12);
        assert!((l.clone().with_watchdog_ms(20).horizon - l.dt).abs() < 1e-12);
    }

    /// A full-speed push at each of the six faces, from just inside it, is slowed so that its
    /// worst-case travel ends at the face; from outside, only motion back in is allowed.
    #[test]
    fn a_push_out_of_each_face_is_clipped_at_that_face() {
        let l = limits();
        for axis in 0..3 {
            for (side, sign) in [(0usize, -1.0f32), (1, 1.0)] {
                let mut p = centre(&l);
                let face = if side == 0 { l.low[axis] } else { l.high[axis] };
                p[axis] = face - sign as f64 * 0.004; // 4 mm inside
                let mut a = [0.0f32; 5];
                a[axis] = sign;
                // Already moving outwards at full speed, so the rate limit does not mask it.
                let mut prev = Command::default();
                prev.v[axis] = sign as f64 * l.max_linear;
                let r = l.apply(&a, p, 0.0, &prev);
                let v = r.command.v[axis];
                let end = p[axis] + travel(v, l.horizon, l.max_linear_accel);
                assert!(r.walls[2 * axis + side], "axis {axis} side {side}: {r:?}");
                assert!(
                    (end - face).abs() < 1e-9,
                    "axis {axis} side {side}: ends at {end}"
                );
                assert!(v * sign as f64 > 0.0, "still approaching the face");
                assert!((r.clipped_action[axis] as f64 - v / l.max_linear).abs() < 1e-6);
                assert_eq!(r.walls.iter().filter(|&&w| w).count(), 1);
                // From outside, the same push is zeroed, but a push back in is allowed.
                p[axis] = face + sign as f64 * 0.01;
                let r = l.apply(&a, p, 0.0, &prev);
                assert_eq!(r.command.v[axis], 0.0);
                let back: Vec<f32> = a.iter().map(|x| -x).collect();
                let r = l.apply(&back, p, 0.0, &Command::default());
                assert!(r.command.v[axis] * (sign as f64) < 0.0);
            }
        }
        // Yaw: the same at the top of the yaw range.
        let prev = Command {
            w_yaw: l.max_yaw,
            ..Default::default()
        };
        let yaw = l.yaw[1] - 0.01;
        let r = l.apply(&[0.0, 0.0, 0.0, 1.0, 0.0], centre(&l), yaw, &prev);
        assert!(r.walls[7]);
        let end = yaw + travel(r.command.w_yaw, l.horizon, l.max_yaw_accel);
        assert!((end - l.yaw[1]).abs() < 1e-9);
    }

    #[test]
    fn inside_the_box_a_steady_command_passes_unchanged() {
        let l = limits();
        let prev = Command {
            v: [0.05, -0.05, 0.0],
            w_yaw: 0.25,
            gripper_closed: false,
        };
        let a = [
            (0.05 / l.max_linear) as f32,
            (-0.05 / l.max_linear) as f32,
            0.0,
            0.5,
            0.7,
        ];
        let r = l.apply(&a, centre(&l), 0.0, &prev);
        for i in 0..3 {
            assert!((r.command.v[i] - prev.v[i]).abs() < 1e-6);
        }
        assert!((r.command.w_yaw - 0.25).abs() < 1e-9);
        assert!(r.command.gripper_closed);
        assert_eq!(r.walls, [false; 8]);
    }

    fn action() -> impl Strategy<Value = [f32; 5]> {
        prop::array::uniform5(-3.0f32..3.0)
    }

    proptest! {
        /// Speed caps, rate limits and the box (with the worst-case travel of a last command)
        /// hold for any action from any state inside.
        #[test]
        fn limits_hold_for_any_action(
            a in action(),
            f in prop::array::uniform3(0.0f64..1.0),
            fy in 0.0f64..1.0,
            pv in prop::array::uniform3(-1.0f64..1.0),
            pw in -1.0f64..1.0,
        ) {
            let l = limits();
            let p: [f64; 3] = std::array::from_fn(|i| l.low[i] + f[i] * (l.high[i] - l.low[i]));
            let yaw = l.yaw[0] + fy * (l.yaw[1] - l.yaw[0]);
            // Any previous command that itself respected the speed caps.
            let prev = Command { v: pv.map(|x| x * l.max_linear / 3f64.sqrt()),
                w_yaw: pw * l.max_yaw, gripper_closed: false };
            let r = l.apply(&a, p, yaw, &prev);
            let c = r.command;
            prop_assert!(norm(c.v) <= l.max_linear + 1e-9);
            prop_assert!(c.w_yaw.abs() <= l.max_yaw + 1e-9);
            for i in 0..3 {
                let end = p[i] + travel(c.v[i], l.horizon, l.max_linear_accel);
                prop_assert!(end >= l.low[i] - 1e-9 && end <= l.high[i] + 1e-9);
            }
            let end = yaw + travel(c.w_yaw, l.horizon, l.max_yaw_accel);
            prop_assert!(end >= l.yaw[0] - 1e-9 && end <= l.yaw[1] + 1e-9);
            let dv = norm([c.v[0] - prev.v[0], c.v[1] - prev.v[1], c.v[2] - prev.v[2]]);
            if !r.walls[..6].iter().any(|&w| w) {
                prop_assert!(dv <= l.max_linear_accel * l.dt + 1e-9);
            }
            if !r.walls[6] && !r.walls[7] {
                prop_assert!((c.w_yaw - prev.w_yaw).abs() <= l.max_yaw_accel * l.dt + 1e-9);
            }
            prop_assert_eq!(c.gripper_closed, a[4] > 0.0);
            for (i, x) in r.clipped_action.iter().enumerate() {
                prop_assert!(x.abs() <= 1.0 + 1e-6, "component {} = {}", i, x);
            }
        }

        /// Integrating any action sequence from inside never leaves the box, whether each
        /// command lasts one period or (the last one) its whole window.
        #[test]
        fn any_action_sequence_stays_in_the_box(seq in prop::collection::vec(action(), 1..60)) {
            let l = limits();
            let mut p = centre(&l);
            let mut yaw = 0.0;
            let mut prev = Command::default();
            for a in &seq {
                let r = l.apply(a, p, yaw, &prev);
                for i in 0..3 {
                    let last = p[i] + travel(r.command.v[i], l.horizon, l.max_linear_accel);
                    prop_assert!(last >= l.low[i] - 1e-9 && last <= l.high[i] + 1e-9);
                    p[i] += r.command.v[i] * l.dt;
                    prop_assert!(p[i] >= l.low[i] - 1e-9 && p[i] <= l.high[i] + 1e-9);
                }
                yaw += r.command.w_yaw * l.dt;
                prop_assert!(yaw >= l.yaw[0] - 1e-9 && yaw <= l.yaw[1] + 1e-9);
                prev = r.command;
            }
        }
    }
}
