//! A fake Panda bridge for CI and for trying the robot path without an arm: a tonic server that
//! speaks the real protocol, backed by the MuJoCo `drawer` scene (camera frames are its
//! renders), with fault injection (see [`Faults`]). It runs simulated time: each applied `Step`
//! advances the scene one control period, so clients need not wait in real time.
//!
//! It keeps the bridge's own rules: each `seq` is applied once, the gripper is commanded only on
//! change, reflexes refuse commands until `Recover`, a user stop refuses until a person releases
//! it, and a watchdog stops motion when commands stop coming.

pub mod faults;
mod world;

pub use faults::Faults;
pub use world::BASE_OFFSET;

use super::proto::panda_bridge_server::{PandaBridge, PandaBridgeServer};
use super::proto::*;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tonic::{Request, Response, Status};
use world::World;

/// How to run the fake.
#[derive(Clone, Debug)]
pub struct FakeConfig {
    /// Address to listen on (port 0 picks a free one).
    pub listen: SocketAddr,
    /// Sim domain behind the robot.
    pub domain: String,
    /// Control rate (must match the client's `control_hz`).
    pub hz: u32,
    /// Camera capture size (width, height); the client centre-crops and resizes.
    pub capture: (u32, u32),
    /// Command watchdog, milliseconds.
    pub watchdog_ms: u32,
    /// Injected faults.
    pub faults: Faults,
    /// Exit the process when `faults.exit_at` fires (the CLI); in-process, just go silent.
    pub exit_process: bool,
}

impl Default for FakeConfig {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:0".parse().expect("address"),
            domain: "drawer".into(),
            hz: 10,
            capture: (96, 72),
            watchdog_ms: 200,
            faults: Faults::parse(&[]).expect("no faults"),
            exit_process: false,
        }
    }
}

/// Counters a test can read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FakeStats {
    /// Step commands applied (each seq once).
    pub applied: u64,
    /// Duplicate Steps answered without applying.
    pub duplicates: u64,
    /// Watchdog stops.
    pub watchdog_trips: u64,
    /// Successful recoveries.
    pub recoveries: u64,
    /// Gripper commands sent to the (fake) gripper, i.e. open/close changes.
    pub gripper_commands: u64,
    /// Resets.
    pub resets: u64,
}

struct Robot {
    mode: RobotMode,
    errors: Vec<String>,
    last_seq: u64,
    stats: FakeStats,
    last_cmd: Instant,
    deadline: Duration,
    moving: bool,
    gripper_closed: bool,
    stall_left: u64,
    faults: Faults,
    frame_seq: u64,
    frozen: Option<Image>,
    proprio: [f64; 5],
    dead: bool,
}

struct Shared {
    robot: Mutex<Robot>,
    world: World,
    t0: Instant,
    cfg: FakeConfig,
    die: Mutex<Option<tokio::sync::oneshot::Sender<()>>>,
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
        let frozen = self.robot.lock().expect("robot").frozen.clone();
        if let Some(f) = frozen {
            return Ok(want_image.then_some(f));
        }
        let snap = self.world.observe().await.map_err(Status::internal)?;
        let mut r = self.robot.lock().expect("robot");
        r.proprio = snap.proprio;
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
struct Service(Arc<Shared>);

#[tonic::async_trait]
impl PandaBridge for Service {
    async fn health(&self, _: Request<HealthRequest>) -> Result<Response<HealthReply>, Status> {
        self.0.check_alive()?;
        self.0.delay().await;
        let r = self.0.robot.lock().expect("robot");
        Ok(Response::new(HealthReply {
            protocol_version: super::client::PROTOCOL_VERSION,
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
            if matches!(r.mode, RobotMode::Reflex | RobotMode::UserStopped) {
                drop(r);
                return Ok(Response::new(self.0.reply(None, false, false)));
            }
            if req.seq <= r.last_seq {
                r.stats.duplicates += 1;
                drop(r);
                return Ok(Response::new(self.0.reply(None, true, true)));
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
                    r.errors.push(super::env::GRIPPER_STALLED.into());
                } else {
                    r.gripper_closed = req.gripper_closed;
                    r.stats.gripper_commands += 1;
                }
            }
            r.last_seq = req.seq;
            r.stats.applied = n;
            r.last_cmd = Instant::now();
            r.deadline = Duration::from_millis(req.deadline_ms.min(self.0.cfg.watchdog_ms) as u64);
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
pub struct FakeBridge {
    /// The address it listens on.
    pub addr: SocketAddr,
    shared: Arc<Shared>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FakeBridge {
    /// Starts the scene and the server; returns once it accepts connections.
    pub fn spawn(cfg: FakeConfig) -> anyhow::Result<Self> {
        let world = World::start(&cfg.domain, cfg.hz, cfg.capture)
            .map_err(|e| anyhow::anyhow!("starting the fake robot's scene: {e}"))?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let listener = rt.block_on(tokio::net::TcpListener::bind(cfg.listen))?;
        let addr = listener.local_addr()?;
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let (die_tx, die_rx) = tokio::sync::oneshot::channel::<()>();
        let shared = Arc::new(Shared {
            robot: Mutex::new(Robot {
                mode: RobotMode::Idle,
                errors: Vec::new(),
                last_seq: 0,
                stats: FakeStats::default(),
                last_cmd: Instant::now(),
                deadline: Duration::from_millis(cfg.watchdog_ms as u64),
                moving: false,
                gripper_closed: false,
                stall_left: 0,
                faults: cfg.faults.clone(),
                frame_seq: 0,
                frozen: None,
                proprio: [0.0; 5],
                dead: false,
            }),
            world,
            t0: Instant::now(),
            cfg,
            die: Mutex::new(Some(die_tx)),
        });
        let svc = Service(shared.clone());
        let wd = shared.clone();
        let thread = std::thread::Builder::new()
            .name("fake-bridge".into())
            .spawn(move || {
                rt.block_on(async move {
                    tokio::spawn(watchdog(wd));
                    let incoming = tonic::transport::server::TcpIncoming::from(listener)
                        .with_nodelay(Some(true));
                    let shutdown = async move {
                        tokio::select! {
                            _ = stop_rx => {}
                            _ = die_rx => {}
                        }
                    };
                    if let Err(e) = tonic::transport::Server::builder()
                        .add_service(PandaBridgeServer::new(svc))
                        .serve_with_incoming_shutdown(incoming, shutdown)
                        .await
                    {
                        tracing::error!("fake bridge server: {e}");
                    }
                });
                // Dropping the runtime here cancels handlers still sleeping (held replies).
            })?;
        Ok(Self {
            addr,
            shared,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// Replaces the injected faults (counts keep running).
    pub fn set_faults(&self, f: Faults) {
        self.shared.robot.lock().expect("robot").faults = f;
    }

    /// What a person does at the arm: releases the user stop.
    pub fn release_user_stop(&self) {
        let mut r = self.shared.robot.lock().expect("robot");
        if r.mode == RobotMode::UserStopped {
            r.mode = RobotMode::Idle;
            r.errors.clear();
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> FakeStats {
        self.shared.robot.lock().expect("robot").stats
    }

    /// Blocks until the server ends (only a fault or [`FakeBridge::shutdown`] ends it).
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// Stops the server.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FakeBridge {
    fn drop(&mut self) {
        self.stop_now();
    }
}

/// Writes `k` example photos of the fake's scene (its example states, rendered at the
/// camera's capture size, as a person would photograph them) as `NNN.png` into `dir`.
pub fn write_examples(cfg: &FakeConfig, k: usize, dir: &std::path::Path) -> anyhow::Result<usize> {
    let mut sc = sim::SimConfig::default();
    sc.control.hz = cfg.hz;
    (sc.image.width, sc.image.height) = cfg.capture;
    let mut env = sim::TabletopEnv::new(&cfg.domain, &sc).map_err(|e| anyhow::anyhow!("{e}"))?;
    let states = env
        .example_states(k, 0)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    std::fs::create_dir_all(dir)?;
    for (i, s) in states.iter().enumerate() {
        let f = sim::Frame {
            width: cfg.capture.0 as usize,
            height: cfg.capture.1 as usize,
            rgb: s.obs.image.clone(),
        };
        f.save_png(&dir.join(format!("{i:03}.png")))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(states.len())
}

/// Stops "motion" when commands stop arriving, as the real bridge does.
async fn watchdog(s: Arc<Shared>) {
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
