//! A fake Panda bridge for CI and for trying the robot path without an arm: a tonic server that
//! speaks the real protocol, backed by the MuJoCo `drawer` scene (camera frames are its
//! renders), with fault injection (see [`Faults`]). It runs simulated time: each applied `Step`
//! advances the scene one control period, so clients need not wait in real time.
//!
//! It keeps the bridge's own rules: each `seq` is applied once, the gripper is commanded only on
//! change, reflexes refuse commands until `Recover`, a user stop refuses until a person releases
//! it, and a watchdog stops motion when commands stop coming.

pub mod faults;
mod service;
mod world;

pub use faults::Faults;

use super::proto::panda_bridge_server::PandaBridgeServer;
use super::proto::RobotMode;
use service::{watchdog, Robot, Service, Shared};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use world::World;

/// Why the fake bridge could not start or write its photos.
#[derive(Debug, thiserror::Error)]
pub enum FakeError {
    /// The MuJoCo scene behind the robot did not load.
    #[error("starting the fake robot's scene: {0}")]
    Scene(String),
    /// The simulator failed (a domain name, example states, a render).
    #[error("{0}")]
    Sim(#[from] sim::EnvError),
    /// Writing an example photo failed.
    #[error("{0}")]
    Render(#[from] sim::render::RenderError),
    /// The server or a file could not be opened.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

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

pub struct FakeBridge {
    /// The address it listens on.
    pub addr: SocketAddr,
    shared: Arc<Shared>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FakeBridge {
    /// Starts the scene and the server; returns once it accepts connections.
    pub fn spawn(cfg: FakeConfig) -> Result<Self, FakeError> {
        let world = World::start(&cfg.domain, cfg.hz, cfg.capture).map_err(FakeError::Scene)?;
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
                recent_seqs: Default::default(),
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
pub fn write_examples(
    cfg: &FakeConfig,
    k: usize,
    dir: &std::path::Path,
) -> Result<usize, FakeError> {
    let mut sc = sim::SimConfig::default();
    sc.control.hz = cfg.hz;
    (sc.image.width, sc.image.height) = cfg.capture;
    let mut env = sim::TabletopEnv::new(&cfg.domain, &sc)?;
    let states = env.example_states(k, 0)?;
    std::fs::create_dir_all(dir)?;
    for (i, s) in states.iter().enumerate() {
        let f = sim::Frame {
            width: cfg.capture.0 as usize,
            height: cfg.capture.1 as usize,
            rgb: s.obs.image.clone(),
        };
        f.save_png(&dir.join(format!("{i:03}.png")))?;
    }
    Ok(states.len())
}
