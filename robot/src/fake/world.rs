//! The fake robot's world: the MuJoCo `drawer` scene on its own thread (a GL context belongs to
//! the thread that made it), driven by velocity commands converted to the sim's actions.

use sim::{Env, SimConfig, TabletopEnv};
use std::sync::mpsc;
use tokio::sync::oneshot;

/// Where the fake's robot base sits in sim coordinates: base = sim + this offset, so the
/// table's centre is 0.5 m in front of the "robot", as on a real desk.
pub const BASE_OFFSET: [f64; 3] = [0.5, 0.0, 0.0];

/// What the world reports.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// Gripper x, y, z (robot base frame), yaw, finger width.
    pub proprio: [f64; 5],
    /// Rendered frame, RGB8, `capture` size.
    pub image: Vec<u8>,
}

enum Job {
    Reset(u64, oneshot::Sender<Result<Snapshot, String>>),
    Step([f32; 5], oneshot::Sender<Result<(), String>>),
    Observe(oneshot::Sender<Result<Snapshot, String>>),
}

/// A handle on the sim thread.
#[derive(Clone)]
pub struct World {
    tx: mpsc::Sender<Job>,
    /// Sim control period, s.
    pub dt: f64,
    /// Gripper displacement at |action| = 1, m per step.
    pub max_step_m: f64,
    /// Yaw change at |action| = 1, rad per step.
    pub max_yaw_step_rad: f64,
}

impl World {
    /// Starts the `domain` scene at `hz` with `capture` (width, height) renders.
    pub fn start(domain: &str, hz: u32, capture: (u32, u32)) -> Result<Self, String> {
        let mut cfg = SimConfig::default();
        cfg.control.hz = hz;
        cfg.image.width = capture.0;
        cfg.image.height = capture.1;
        cfg.validate().map_err(|e| e.to_string())?;
        let (tx, rx) = mpsc::channel::<Job>();
        let (ready_tx, ready_rx) = mpsc::channel();
        let domain = domain.to_string();
        let c = cfg.clone();
        std::thread::Builder::new()
            .name("fake-robot-sim".into())
            .spawn(move || {
                let mut env = match TabletopEnv::new(&domain, &c) {
                    Ok(e) => {
                        let _ = ready_tx.send(Ok(()));
                        e
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                let _ = env.reset(0);
                for job in rx {
                    match job {
                        Job::Reset(seed, r) => {
                            let _ = r.send(
                                env.reset(seed)
                                    .map(|o| snapshot(&o))
                                    .map_err(|e| e.to_string()),
                            );
                        }
                        Job::Step(a, r) => {
                            let _ =
                                r.send(env.step_physics(&a).map(|_| ()).map_err(|e| e.to_string()));
                        }
                        Job::Observe(r) => {
                            let _ = r.send(
                                env.observe()
                                    .map(|o| snapshot(&o))
                                    .map_err(|e| e.to_string()),
                            );
                        }
                    }
                }
            })
            .map_err(|e| format!("spawning the sim thread: {e}"))?;
        ready_rx
            .recv()
            .map_err(|_| "the sim thread died".to_string())??;
        Ok(Self {
            tx,
            dt: 1.0 / hz as f64,
            max_step_m: cfg.control.max_step_m,
            max_yaw_step_rad: cfg.control.max_yaw_step_rad,
        })
    }

    async fn ask<T>(&self, job: impl FnOnce(oneshot::Sender<T>) -> Job) -> Result<T, String> {
        let (tx, rx) = oneshot::channel();
        self.tx
            .send(job(tx))
            .map_err(|_| "the sim thread is gone".to_string())?;
        rx.await.map_err(|_| "the sim thread is gone".to_string())
    }

    /// Resets the scene with `seed`.
    pub async fn reset(&self, seed: u64) -> Result<Snapshot, String> {
        self.ask(|r| Job::Reset(seed, r)).await?
    }

    /// Applies a velocity command for one control period.
    pub async fn step(&self, v: [f64; 3], w_yaw: f64, closed: bool) -> Result<(), String> {
        let s = self.dt / self.max_step_m;
        let a = [
            (v[0] * s) as f32,
            (v[1] * s) as f32,
            (v[2] * s) as f32,
            (w_yaw * self.dt / self.max_yaw_step_rad) as f32,
            if closed { 1.0 } else { -1.0 },
        ];
        self.ask(|r| Job::Step(a, r)).await?
    }

    /// Renders and reads the state.
    pub async fn observe(&self) -> Result<Snapshot, String> {
        self.ask(Job::Observe).await?
    }
}

fn snapshot(o: &sim::Observation) -> Snapshot {
    let s = &o.state;
    Snapshot {
        proprio: [
            s[0] as f64 + BASE_OFFSET[0],
            s[1] as f64 + BASE_OFFSET[1],
            s[2] as f64 + BASE_OFFSET[2],
            s[3] as f64,
            s[4] as f64,
        ],
        image: o.image.clone(),
    }
}
