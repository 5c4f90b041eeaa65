//! `PandaEnv`: the `env_api::Env` contract on a real Franka Panda behind a bridge. Each step limits
//! the action (speed, rate, workspace box), sends it, waits one control period (unless the
//! bridge runs simulated time), reads the state and the newest camera frame, and records the
//! requested and the clipped action. Reflex errors are recovered automatically a bounded number
//! of times per hour; a user stop, a frozen camera, a silent bridge or too many reflexes become
//! [`EnvError::NeedsHuman`], which pauses the run.

use super::camera::{BridgeCamera, Camera, FreezeDetector, RawFrame};
use super::client::{BridgeClient, PROTOCOL_VERSION};
use super::config::{CameraSource, ResetMode, RobotConfig};
use super::limits::{Command, Limits};
use super::proto::{HealthReply, ResetRequest, RobotMode, RobotState, StateReply, StepRequest};
use env_api::{Env, EnvError, Observation, StepResult, TaskState};
use env_api::{ACTION_DIM, ACTION_NAMES, CLIPPED_ACTION_KEY, STATE_NAMES};
use schema::{EnvSpec, FeatureSpec, ImageSpec};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Key of the extra feature holding the action as the explorer asked for it.
pub const REQUESTED_ACTION_KEY: &str = "action.requested";
/// The bridge error name of a gripper that did not follow its command.
pub const GRIPPER_STALLED: &str = "gripper_stalled";

/// A Franka Panda (or anything speaking the bridge protocol) as an `Env`.
pub struct PandaEnv {
    cfg: RobotConfig,
    limits: Limits,
    client: BridgeClient,
    health: HealthReply,
    camera: Box<dyn Camera>,
    bridge_camera: Option<BridgeCamera>,
    freeze: FreezeDetector,
    seq: u64,
    prev: Command,
    /// When `prev` was applied: after the command deadline the bridge has stopped the arm.
    prev_at: Instant,
    /// When `state` was read.
    state_at: Instant,
    state: Option<RobotState>,
    recoveries: VecDeque<Instant>,
    stamps0: Option<(i64, i64)>,
}

impl PandaEnv {
    /// Connects to the bridge named in `cfg`, checks its protocol version and opens the camera.
    pub fn connect(cfg: &RobotConfig) -> Result<Self, EnvError> {
        cfg.validate()
            .map_err(|e| EnvError::Config(format!("{e:#}")))?;
        let mut client = BridgeClient::new(
            &cfg.bridge_uri(),
            Duration::from_millis(cfg.rpc_timeout_ms),
            cfg.rpc_attempts,
        )?;
        let health = client.health()?;
        if health.protocol_version != PROTOCOL_VERSION {
            return Err(EnvError::Robot(format!(
                "the bridge at {} speaks protocol version {}, this beed speaks {}: update the \
                 older of the two",
                client.uri(),
                health.protocol_version,
                PROTOCOL_VERSION
            )));
        }
        let (camera, bridge_camera): (Box<dyn Camera>, _) = match cfg.camera.source {
            CameraSource::Bridge => {
                if !health.camera {
                    return Err(EnvError::Robot(format!(
                        "robot.camera.source = \"bridge\" but the bridge at {} serves no \
                         camera: start the bridge with a camera, or set source = \"v4l\"",
                        client.uri()
                    )));
                }
                let c = BridgeCamera::default();
                (Box::new(c.clone()), Some(c))
            }
            CameraSource::V4l => (open_v4l(cfg)?, None),
        };
        tracing::info!(
            bridge = %client.uri(), robot = %health.robot_model, impl_ = %health.bridge,
            sim_time = health.sim_time, watchdog_ms = health.watchdog_ms, "connected to the robot bridge"
        );
        Ok(Self {
            limits: Limits::from_config(cfg).with_watchdog_ms(health.watchdog_ms),
            freeze: FreezeDetector::new(cfg.camera.frozen_after_steps),
            cfg: cfg.clone(),
            client,
            health,
            camera,
            bridge_camera,
            seq: 0,
            prev: Command::default(),
            prev_at: Instant::now(),
            state_at: Instant::now(),
            state: None,
            recoveries: VecDeque::new(),
            stamps0: None,
        })
    }

    /// What the bridge said about itself when we connected.
    pub fn bridge_health(&self) -> &HealthReply {
        &self.health
    }

    /// The current observation, without commanding anything (for checks such as `beed doctor`).
    pub fn look(&mut self) -> Result<Observation, EnvError> {
        let reply = self.client.get_state(self.want_image())?;
        // Not a step: the freeze detector counts steps, so how often a slow planner holds the
        // arm must not change when a frozen camera pauses the run.
        self.observe(reply, false).map(|(obs, _)| obs)
    }

    /// Whether the end effector is inside the configured workspace box.
    pub fn inside_workspace(&self) -> bool {
        let (p, _) = self.pose();
        (0..3).all(|i| p[i] >= self.cfg.workspace_low[i] && p[i] <= self.cfg.workspace_high[i])
    }

    /// Asks the bridge to stop the arm now.
    pub fn stop(&mut self) -> Result<(), EnvError> {
        self.prev = Command::default();
        self.client.stop().map(|_| ())
    }

    /// Stops the arm and returns a fresh observation: what a slow planner should plan from,
    /// instead of letting the arm coast on its last command until the watchdog stops it.
    pub fn hold(&mut self) -> Result<Observation, EnvError> {
        self.stop()?;
        self.look()
    }

    fn want_image(&self) -> bool {
        self.bridge_camera.is_some()
    }

    /// Handles a refused command or a bad mode: recover a reflex within the hourly budget,
    /// or ask for a person.
    fn handle_mode(&mut self, st: &RobotState) -> Result<(), EnvError> {
        let errors = st.errors.join(", ");
        match st.mode() {
            RobotMode::Reflex => {
                let hour = Duration::from_secs(3600);
                while self.recoveries.front().is_some_and(|t| t.elapsed() > hour) {
                    self.recoveries.pop_front();
                }
                if self.recoveries.len() >= self.cfg.max_recoveries_per_hour as usize {
                    return Err(EnvError::NeedsHuman(format!(
                        "reflex error ({errors}) after {} automatic recoveries in the last \
                         hour: check the workspace for obstacles and the arm for collisions, \
                         then resume the run",
                        self.recoveries.len()
                    )));
                }
                let r = self.client.recover()?;
                if !r.recovered {
                    return Err(EnvError::NeedsHuman(format!(
                        "the bridge could not recover from a reflex ({errors}): {}",
                        r.message
                    )));
                }
                self.recoveries.push_back(Instant::now());
                // The arm is at rest where the reflex left it: limit the next command from there.
                self.prev = Command::default();
                if let Some(st) = r.state.filter(|s| s.ee.is_some()) {
                    self.state = Some(st);
                    self.state_at = Instant::now();
                }
                tracing::warn!(%errors, used = self.recoveries.len(), "recovered from a reflex error");
                Ok(())
            }
            RobotMode::UserStopped => Err(EnvError::NeedsHuman(format!(
                "the user stop is engaged{}: release it when the workspace is safe, then \
                 resume the run",
                if errors.is_empty() {
                    String::new()
                } else {
                    format!(" ({errors})")
                }
            ))),
            RobotMode::Other => Err(EnvError::NeedsHuman(format!(
                "the robot is in a mode that refuses commands (guiding or Desk?){}: put it \
                 back in execution mode, then resume the run",
                if errors.is_empty() {
                    String::new()
                } else {
                    format!(" ({errors})")
                }
            ))),
            m => Err(EnvError::NeedsHuman(format!(
                "the bridge refused a command in mode {m:?} with errors [{errors}]: check the \
                 bridge's log and the arm, then resume the run"
            ))),
        }
    }

    /// Turns a state reply into an observation; for the observation of a step (`step`), checks
    /// for a frozen camera.
    fn observe(
        &mut self,
        reply: StateReply,
        step: bool,
    ) -> Result<(Observation, RawFrame), EnvError> {
        let st = reply
            .state
            .ok_or_else(|| EnvError::Robot("the bridge sent a reply without a state".into()))?;
        if let (Some(cam), Some(img)) = (&self.bridge_camera, reply.image) {
            cam.post(RawFrame {
                width: img.width,
                height: img.height,
                rgb: img.rgb,
                stamp_ns: img.stamp_ns,
                seq: img.frame_seq,
            })
            .map_err(|e| EnvError::Robot(e.to_string()))?;
        }
        let frame = self
            .camera
            .latest()
            .map_err(|e| EnvError::NeedsHuman(e.to_string()))?;
        let ee = st.ee.ok_or_else(|| {
            EnvError::Robot("the bridge sent a state without the end-effector pose".into())
        })?;
        let moved = self.state.as_ref().and_then(|s| s.ee).map_or(0.0, |p| {
            ((p.x - ee.x).powi(2) + (p.y - ee.y).powi(2) + (p.z - ee.z).powi(2)).sqrt()
        });
        if let Some(msg) = step.then(|| self.freeze.observe(&frame, moved)).flatten() {
            return Err(EnvError::NeedsHuman(format!(
                "{msg} ({})",
                self.camera.describe()
            )));
        }
        let (w, h) = (self.cfg.camera.width, self.cfg.camera.height);
        let obs = Observation {
            image: frame.fit(w, h),
            state: vec![
                ee.x as f32,
                ee.y as f32,
                ee.z as f32,
                ee.yaw as f32,
                st.gripper_width as f32,
            ],
            env_state: Vec::new(),
        };
        self.state = Some(st);
        self.state_at = Instant::now();
        Ok((obs, frame))
    }

    /// The pose now: the last observed one advanced by the last command for the time since
    /// (at most its window, after which the bridge stopped it). A simulated-time bridge does
    /// not move between calls.
    fn predicted_pose(&self) -> ([f64; 3], f64) {
        let (p, yaw) = self.pose();
        if self.health.sim_time {
            return (p, yaw);
        }
        let age = self
            .state_at
            .elapsed()
            .as_secs_f64()
            .min(self.limits.horizon);
        let v = self.prev.v;
        (
            std::array::from_fn(|i| p[i] + v[i] * age),
            yaw + self.prev.w_yaw * age,
        )
    }

    fn pose(&self) -> ([f64; 3], f64) {
        let ee = self.state.as_ref().and_then(|s| s.ee).unwrap_or_default();
        ([ee.x, ee.y, ee.z], ee.yaw)
    }
}

#[cfg(feature = "v4l")]
fn open_v4l(cfg: &RobotConfig) -> Result<Box<dyn Camera>, EnvError> {
    let c = &cfg.camera;
    super::v4l_camera::V4lCamera::open(&c.device, c.capture_width, c.capture_height)
        .map(|c| Box::new(c) as Box<dyn Camera>)
        .map_err(|e| EnvError::Robot(e.to_string()))
}

#[cfg(not(feature = "v4l"))]
fn open_v4l(_: &RobotConfig) -> Result<Box<dyn Camera>, EnvError> {
    Err(EnvError::Robot(
        "this beed was built without the `v4l` feature: rebuild with it, or serve the camera \
         from the bridge (camera.source = \"bridge\")"
            .into(),
    ))
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn joint_names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("{prefix}{i}")).collect()
}

impl Env for PandaEnv {
    fn spec(&self) -> EnvSpec {
        let feature = |key: &str, names: Vec<String>, description: &str| FeatureSpec {
            key: key.into(),
            names,
            description: description.into(),
        };
        EnvSpec {
            domain: "panda".into(),
            image: ImageSpec {
                height: self.cfg.camera.height,
                width: self.cfg.camera.width,
                channels: 3,
            },
            state_names: names(&STATE_NAMES),
            env_state_names: Vec::new(),
            action_names: names(&ACTION_NAMES),
            action_low: vec![-1.0; ACTION_DIM],
            action_high: vec![1.0; ACTION_DIM],
            fps: self.cfg.control_hz,
            extras: vec![
                feature(
                    REQUESTED_ACTION_KEY,
                    names(&ACTION_NAMES),
                    "the action as the explorer asked for it, before any limit",
                ),
                feature(
                    CLIPPED_ACTION_KEY,
                    names(&ACTION_NAMES),
                    "the command sent, in action units, after the speed, rate and workspace \
                     limits (velocity / max velocity; gripper ±1)",
                ),
                feature(
                    "robot.q",
                    joint_names("q", 7),
                    "joint positions after the step, rad",
                ),
                feature(
                    "robot.dq",
                    joint_names("dq", 7),
                    "joint velocities after the step, rad/s",
                ),
                feature(
                    "robot.f_ext",
                    names(&["fx", "fy", "fz", "tx", "ty", "tz"]),
                    "estimated external wrench on the end effector, base frame, N and N·m",
                ),
                feature(
                    "robot.stamps",
                    names(&["state_s", "camera_s"]),
                    "monotonic time of the state and of the camera frame that follow the step, \
                     seconds since the episode's first observation (source clocks)",
                ),
                feature(
                    "robot.events",
                    names(&["recovered", "gripper_stalled", "wall_clipped"]),
                    "1 where this step needed a reflex recovery, saw a stalled gripper, or was \
                     clipped by a workspace face",
                ),
            ],
        }
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        self.freeze.clear();
        self.prev = Command::default();
        self.stamps0 = None;
        let want_image = self.want_image();
        // A reflex or user stop refuses the reset motion: recover (within the budget) and try
        // once more, so that an episode never starts from wherever the arm stopped.
        let mut recovered = false;
        let (reply, st) = loop {
            let reply = match self.cfg.reset {
                ResetMode::JointPose => {
                    let req = ResetRequest {
                        q: self.cfg.reset_q.to_vec(),
                        randomize_rad: self.cfg.reset_randomize_rad,
                        seed,
                        want_image,
                    };
                    let timeout = Duration::from_secs_f64(self.cfg.reset_timeout_s);
                    self.client.reset(req, timeout)?
                }
                ResetMode::None => {
                    self.client.stop()?;
                    self.client.get_state(want_image)?
                }
            };
            let st = reply.state.clone().unwrap_or_default();
            let ready = matches!(st.mode(), RobotMode::Idle | RobotMode::Move);
            if ready && (reply.applied || self.cfg.reset == ResetMode::None) {
                break (reply, st);
            }
            if ready || recovered {
                return Err(EnvError::NeedsHuman(format!(
                    "the arm did not reach the reset pose (mode {:?}, errors [{}]): check the \
                     workspace and robot.reset_q, then resume the run",
                    st.mode(),
                    st.errors.join(", ")
                )));
            }
            self.handle_mode(&st)?;
            recovered = true;
        };
        self.seq = self.seq.max(st.last_seq);
        let (obs, frame) = self.observe(reply, true)?;
        let stamp = self.state.as_ref().map_or(0, |s| s.stamp_ns);
        self.stamps0 = Some((stamp, frame.stamp_ns));
        Ok(obs)
    }

    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError> {
        if action.len() != ACTION_DIM {
            return Err(EnvError::ActionDim {
                expected: ACTION_DIM,
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(EnvError::ActionNotFinite {
                index,
                name: ACTION_NAMES[index],
                value,
            });
        }
        if self.state.is_none() {
            return Err(EnvError::NeedsReset("no observation yet"));
        }
        // After a pause (a long plan) the bridge stopped the arm: rate-limit from rest, not
        // from a velocity it no longer has.
        if self.prev_at.elapsed().as_secs_f64() > self.limits.horizon {
            self.prev = Command::default();
        }
        let mut recovered = false;
        let mut resynced = false;
        let (limited, reply) = loop {
            // Limit from where the arm is now, not where it was when last observed.
            let (p, yaw) = self.predicted_pose();
            let limited = self.limits.apply(action, p, yaw, &self.prev);
            let c = limited.command;
            let req = StepRequest {
                seq: self.seq + 1,
                vx: c.v[0],
                vy: c.v[1],
                vz: c.v[2],
                w_yaw: c.w_yaw,
                gripper_closed: c.gripper_closed,
                deadline_ms: self.cfg.command_deadline_ms,
                want_image: false,
            };
            let r = self.client.step(req)?;
            let last_seq = r.state.as_ref().map_or(0, |s| s.last_seq);
            if r.applied && r.duplicate && last_seq > req.seq && !resynced {
                // Our seq is behind the bridge's (it kept a session we do not know about):
                // that "duplicate" was never ours. Catch up and send it again.
                tracing::warn!(
                    ours = req.seq,
                    bridge = last_seq,
                    "resyncing the command seq"
                );
                self.seq = last_seq;
                resynced = true;
                continue;
            }
            if r.applied {
                self.seq += 1;
                break (limited, r);
            }
            if recovered {
                return Err(EnvError::NeedsHuman(
                    "the bridge refused the command again right after a recovery".into(),
                ));
            }
            // Recovers (and zeroes `prev`: the arm is at rest), then the command is recomputed.
            self.handle_mode(&r.state.unwrap_or_default())?;
            recovered = true;
        };
        let applied_at = Instant::now();
        self.prev = limited.command;
        self.prev_at = applied_at;
        let stalled = reply
            .state
            .as_ref()
            .is_some_and(|s| s.errors.iter().any(|e| e == GRIPPER_STALLED));
        if stalled {
            tracing::warn!("the gripper did not follow its command; it is re-sent next step");
        }
        let walls = limited.walls.iter().any(|&w| w);
        if !self.health.sim_time {
            // The command acts for one full period before the next observation, even when
            // this step started late (after a reset, a hold or a slow plan).
            let next = applied_at + Duration::from_secs_f64(self.cfg.dt());
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let state_reply = self.client.get_state(self.want_image())?;
        let (obs, frame) = self.observe(state_reply, true)?;
        let st = self.state.as_ref().expect("observed");
        let (s0, c0) = self.stamps0.unwrap_or((st.stamp_ns, frame.stamp_ns));
        let pad = |v: &[f64], n: usize| -> Vec<f32> {
            (0..n)
                .map(|i| v.get(i).copied().unwrap_or(0.0) as f32)
                .collect()
        };
        let extras = vec![
            (REQUESTED_ACTION_KEY.to_string(), action.to_vec()),
            (
                CLIPPED_ACTION_KEY.to_string(),
                limited.clipped_action.to_vec(),
            ),
            ("robot.q".to_string(), pad(&st.q, 7)),
            ("robot.dq".to_string(), pad(&st.dq, 7)),
            ("robot.f_ext".to_string(), pad(&st.f_ext, 6)),
            (
                "robot.stamps".to_string(),
                vec![
                    ((st.stamp_ns - s0) as f64 / 1e9) as f32,
                    ((frame.stamp_ns - c0) as f64 / 1e9) as f32,
                ],
            ),
            (
                "robot.events".to_string(),
                vec![
                    recovered as u8 as f32,
                    stalled as u8 as f32,
                    walls as u8 as f32,
                ],
            ),
        ];
        Ok(StepResult { obs, extras })
    }

    fn task_state(&self) -> TaskState {
        let (p, _) = self.pose();
        TaskState {
            gripper: p.map(|x| x as f32),
            objects: Vec::new(),
            joints: Vec::new(),
        }
    }
}

impl Drop for PandaEnv {
    fn drop(&mut self) {
        // Best effort: the bridge's watchdog stops the arm anyway.
        let _ = self.client.stop();
    }
}
