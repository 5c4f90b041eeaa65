//! The fake bridge's gRPC service: the robot's state machine (modes, seq bookkeeping, gripper,
//! faults) over the sim [`World`], and its command watchdog.

use super::world::World;
use super::{FakeConfig, FakeStats, Faults};
use crate::proto::panda_bridge_server::PandaBridge;
use crate::proto::*;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tonic::{Request, Response, Status};

/// How many applied seqs count as "recent" for duplicate detection (retries come within a few
/// steps).
const RECENT_SEQS: usize = 64;

pub(super) struct Robot {
    pub(super) mode: RobotMode,
    pub(super) errors: Vec<String>,
    pub(super) last_seq: u64,
    /// The last applied seqs, newest last (duplicate detection).
    pub(super) recent_seqs: std::collections::VecDeque<u64>,
    pub(super) stats: FakeStats,
    pub(super) last_cmd: Instant,
    pub(super) deadline: Duration,
    pub(super) moving: bool,
    pub(super) gripper_closed: bool,
    pub(super) stall_left: u64,
    pub(super) faults: Faults,
    pub(super) frame_seq: u64,
    pub(super) frozen: Option<Image>,
    pub(super) proprio: [f64; 5],
    pub(super) dead: bool,
}

pub(super) struct Shared {
    pub(super) robot: Mutex<Robot>,
    pub(super) world: World,
    pub(super) t0: Instant,
    pub(super) cfg: FakeConfig,
    pub(super) die: Mutex<Option<tokio::sync::oneshot::Sender<()>>>,
}

impl Shared {
    fn now_ns(&self) -> i64 {
        self.t0.elapsed().as_nanos() as i64
    }

    fn state(&self, r: &Robot) -> RobotState {
        let p = r.proprio;
        RobotState {
            ee: Some(Pose {
                x: p[0],
                y: p[1],
                z: p[2],
                yaw: p[3],
            }),
            // No arm in the scene: joints are not simulated.
            q: vec![0.0; 7],
            dq: vec![0.0; 7],
            f_ext: vec![0.0; 6],
            gripper_width: p[4],
            mode: r.mode as i32,
            errors: r.errors.clone(),
            stamp_ns: self.now_ns(),
            last_seq: r.last_seq,
        }
    }

    async fn delay(&self) {
        let ms = self.robot.lock().expect("robot").faults.latency_ms;
        if ms > 0 {
            tokio::time::sleep(Duration::from_millis(ms)).await;
        }
    }

    fn check_alive(&self) -> Result<(), Status> {
        if self.robot.lock().expect("robot").dead {
            return Err(Status::unavailable(
                "the fake bridge has died (fault exit_at)",
            ));
        }
        Ok(())
    }

    /// Renders a frame (or the frozen one) and refreshes the cached state.
    async fn observe(&self, want_image: bool) -> Result<Option<Image>, Status> {
        // A frozen camera freezes the frames only: the arm's state stays live.
        let snap = self.world.observe().await.map_err(Status::internal)?;
        let mut r = self.robot.lock().expect("robot");
        r.proprio = snap.proprio;
        if let Some(f) = &r.frozen {
            return Ok(want_image.then(|| f.clone()));
        }
        if !want_image {
            return Ok(None);
        }
        r.frame_seq += 1;
        let img = Image {
            width: self.cfg.capture.0,
            height: self.cfg.capture.1,
            rgb: snap.image,
            stamp_ns: self.now_ns(),
            frame_seq: r.frame_seq,
        };
        if r.faults
            .freeze_camera_at
            .is_some_and(|k| r.stats.applied >= k)
        {
            r.frozen = Some(img.clone());
        }
        Ok(Some(img))
    }

    fn reply(&self, image: Option<Image>, applied: bool, duplicate: bool) -> StateReply {
        let r = self.robot.lock().expect("robot");
        StateReply {
            state: Some(self.state(&r)),
            image,
            applied,
            duplicate,
        }
    }
}

#[derive(Clone)]
pub(super) struct Service(pub(super) Arc<Shared>);

#[tonic::async_trait]
impl PandaBridge for Service {
    async fn health(&self, _: Request<HealthRequest>) -> Result<Response<HealthReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let r = self.0.robot.lock().expect("robot");
        Ok(Response::new(HealthReply {
            protocol_version: crate::client::PROTOCOL_VERSION,
            bridge: format!(
                "beed fake bridge {} ({} scene)",
                env!("CARGO_PKG_VERSION"),
                self.0.cfg.domain
            ),
            robot_model: "fake".into(),
            camera: true,
            watchdog_ms: self.0.cfg.watchdog_ms,
            sim_time: true,
            mode: r.mode as i32,
            watchdog_trips: r.stats.watchdog_trips,
            commands_applied: r.stats.applied,
        }))
    }

    async fn get_state(
        &self,
        req: Request<GetStateRequest>,
    ) -> Result<Response<StateReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let image = self.0.observe(req.into_inner().want_image).await?;
        Ok(Response::new(self.0.reply(image, false, false)))
    }

    async fn step(&self, req: Request<StepRequest>) -> Result<Response<StateReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let req = req.into_inner();
        let (closed, hold) = {
            let mut r = self.0.robot.lock().expect("robot");
            // As the real bridge: a recently applied seq is a retry; an older or unknown seq at
            // or below the last one is a new client session (beed restarted), applied.
            if r.recent_seqs.contains(&req.seq) {
                r.stats.duplicates += 1;
                drop(r);
                return Ok(Response::new(self.0.reply(None, true, true)));
            }
            if matches!(r.mode, RobotMode::Reflex | RobotMode::UserStopped) {
                drop(r);
                return Ok(Response::new(self.0.reply(None, false, false)));
            }
            let n = r.stats.applied + 1;
            if r.faults.exit_at == Some(n) {
                r.dead = true;
                drop(r);
                if self.0.cfg.exit_process {
                    tracing::warn!("fault exit_at={n}: the fake bridge exits");
                    std::process::exit(3);
                }
                if let Some(tx) = self.0.die.lock().expect("die").take() {
                    let _ = tx.send(());
                }
                return Err(Status::unavailable(
                    "the fake bridge has died (fault exit_at)",
                ));
            }
            if let Some(i) = r.faults.reflex_at.iter().position(|&k| k == n) {
                r.faults.reflex_at.remove(i);
                r.mode = RobotMode::Reflex;
                r.errors = vec!["cartesian_reflex".into()];
                r.moving = false;
                drop(r);
                return Ok(Response::new(self.0.reply(None, false, false)));
            }
            if r.faults.user_stop_at == Some(n) {
                r.faults.user_stop_at = None;
                r.mode = RobotMode::UserStopped;
                r.moving = false;
                drop(r);
                return Ok(Response::new(self.0.reply(None, false, false)));
            }
            if r.faults.gripper_stall_at == Some(n) {
                r.stall_left = r.faults.gripper_stall_steps;
            }
            r.errors.clear();
            if req.gripper_closed != r.gripper_closed {
                if r.stall_left > 0 {
                    r.stall_left -= 1;
                    r.errors.push(crate::env::GRIPPER_STALLED.into());
                } else {
                    r.gripper_closed = req.gripper_closed;
                    r.stats.gripper_commands += 1;
                }
            }
            r.last_seq = req.seq;
            r.recent_seqs.push_back(req.seq);
            if r.recent_seqs.len() > RECENT_SEQS {
                r.recent_seqs.pop_front();
            }
            r.stats.applied = n;
            r.last_cmd = Instant::now();
            // deadline_ms = 0 means "the watchdog's".
            let deadline = match req.deadline_ms {
                0 => self.0.cfg.watchdog_ms,
                d => d.min(self.0.cfg.watchdog_ms),
            };
            r.deadline = Duration::from_millis(deadline as u64);
            r.moving = req.vx != 0.0 || req.vy != 0.0 || req.vz != 0.0 || req.w_yaw != 0.0;
            r.mode = if r.moving {
                RobotMode::Move
            } else {
                RobotMode::Idle
            };
            let hold = r.faults.drop_every > 0 && n.is_multiple_of(r.faults.drop_every);
            (r.gripper_closed, hold.then_some(r.faults.hold_ms))
        };
        let before = self.0.reply(None, true, false);
        self.0
            .world
            .step([req.vx, req.vy, req.vz], req.w_yaw, closed)
            .await
            .map_err(Status::internal)?;
        if let Some(ms) = hold {
            tokio::time::sleep(Duration::from_millis(ms)).await;
        }
        Ok(Response::new(before))
    }

    async fn reset(&self, req: Request<ResetRequest>) -> Result<Response<StateReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let req = req.into_inner();
        {
            let r = self.0.robot.lock().expect("robot");
            if r.mode != RobotMode::Idle && r.mode != RobotMode::Move {
                drop(r);
                // Like a JointMotion: refused while the arm is in a reflex or user-stopped.
                return Ok(Response::new(self.0.reply(None, false, false)));
            }
        }
        // The joint pose has no meaning in a scene without an arm; the seed picks the state.
        let snap = self
            .0
            .world
            .reset(req.seed)
            .await
            .map_err(Status::internal)?;
        {
            let mut r = self.0.robot.lock().expect("robot");
            r.proprio = snap.proprio;
            r.moving = false;
            r.mode = RobotMode::Idle;
            r.gripper_closed = false;
            r.stats.resets += 1;
        }
        let image = self.0.observe(req.want_image).await?;
        Ok(Response::new(self.0.reply(image, true, false)))
    }

    async fn recover(&self, _: Request<RecoverRequest>) -> Result<Response<RecoverReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let mut r = self.0.robot.lock().expect("robot");
        let (recovered, message) = match r.mode {
            RobotMode::UserStopped => (
                false,
                "the user stop is engaged: a person must release it".to_string(),
            ),
            RobotMode::Reflex => {
                r.mode = RobotMode::Idle;
                r.errors.clear();
                r.stats.recoveries += 1;
                (true, String::new())
            }
            _ => (true, String::new()),
        };
        let state = Some(self.0.state(&r));
        Ok(Response::new(RecoverReply {
            state,
            recovered,
            message,
        }))
    }

    async fn stop(&self, _: Request<StopRequest>) -> Result<Response<StateReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        {
            let mut r = self.0.robot.lock().expect("robot");
            r.moving = false;
            if r.mode == RobotMode::Move {
                r.mode = RobotMode::Idle;
            }
        }
        Ok(Response::new(self.0.reply(None, true, false)))
    }
}

/// A running fake bridge (in this process).
/// Stops "motion" when commands stop arriving, as the real bridge does.
pub(super) async fn watchdog(s: Arc<Shared>) {
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    loop {
        tick.tick().await;
        let mut r = s.robot.lock().expect("robot");
        if r.moving && r.last_cmd.elapsed() > r.deadline {
            r.moving = false;
            r.mode = RobotMode::Idle;
            r.stats.watchdog_trips += 1;
            tracing::info!(
                "fake bridge watchdog: no command in {:?}, arm stopped",
                r.deadline
            );
        }
    }
}
