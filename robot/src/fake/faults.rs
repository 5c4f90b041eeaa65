//! Faults the fake bridge can inject, each keyed to the count of applied `Step` commands
//! (1-based), so a test can say "a reflex on the 30th command".

use serde::{Deserialize, Serialize};

/// What goes wrong, and when.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Faults {
    /// Added to every reply, milliseconds.
    pub latency_ms: u64,
    /// Every n-th applied command's reply is held back for `hold_ms` (a lost reply; the
    /// command itself was applied). 0 = never.
    pub drop_every: u64,
    /// How long a dropped reply is held, milliseconds.
    pub hold_ms: u64,
    /// Commands on which a Cartesian reflex stops the arm (the command is refused).
    pub reflex_at: Vec<u64>,
    /// The command on which the user stop is engaged (refused until a person releases it).
    pub user_stop_at: Option<u64>,
    /// The command from which gripper commands stall, for `gripper_stall_steps` commands.
    pub gripper_stall_at: Option<u64>,
    /// How many gripper commands in a row stall.
    pub gripper_stall_steps: u64,
    /// The command from which the camera serves the same frame forever.
    pub freeze_camera_at: Option<u64>,
    /// The command on which the bridge dies (stops answering; as a process, it exits).
    pub exit_at: Option<u64>,
}

impl Faults {
    /// Parses `name=value` pairs: `latency_ms=30`, `drop_every=7`, `reflex_at=20,45`,
    /// `user_stop_at=150`, `gripper_stall_at=12`, `gripper_stall_steps=3`,
    /// `freeze_camera_at=40`, `exit_at=120`, `hold_ms=2000`.
    pub fn parse(specs: &[String]) -> Result<Self, String> {
        let mut f = Faults {
            hold_ms: 2000,
            gripper_stall_steps: 3,
            ..Default::default()
        };
        for s in specs {
            let (k, v) = s
                .split_once('=')
                .ok_or_else(|| format!("fault '{s}' is not name=value"))?;
            let num = |v: &str| -> Result<u64, String> {
                v.trim()
                    .parse()
                    .map_err(|_| format!("fault {k}: '{v}' is not a whole number"))
            };
            match k.trim() {
                "latency_ms" => f.latency_ms = num(v)?,
                "drop_every" => f.drop_every = num(v)?,
                "hold_ms" => f.hold_ms = num(v)?,
                "reflex_at" => {
                    f.reflex_at = v.split(',').map(num).collect::<Result<_, _>>()?;
                }
                "user_stop_at" => f.user_stop_at = Some(num(v)?),
                "gripper_stall_at" => f.gripper_stall_at = Some(num(v)?),
                "gripper_stall_steps" => f.gripper_stall_steps = num(v)?,
                "freeze_camera_at" => f.freeze_camera_at = Some(num(v)?),
                "exit_at" => f.exit_at = Some(num(v)?),
                other => {
                    return Err(format!(
                        "unknown fault '{other}': use latency_ms, drop_every, hold_ms, \
                         reflex_at, user_stop_at, gripper_stall_at, gripper_stall_steps, \
                         freeze_camera_at or exit_at"
                    ))
                }
            }
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let f = Faults::parse(&["reflex_at=3,9".into(), "latency_ms=20".into()]).unwrap();
        assert_eq!(f.reflex_at, vec![3, 9]);
        assert_eq!(f.latency_ms, 20);
        assert_eq!(f.hold_ms, 2000);
        assert!(Faults::parse(&["reflex=3".into()])
            .unwrap_err()
            .contains("unknown fault"));
        assert!(Faults::parse(&["exit_at=x".into()])
            .unwrap_err()
            .contains("whole number"));
    }
}
