//! Shared helpers of the offline tests: a synthetic "moving square" world whose motion is a
//! deterministic function of the action, written as a real dataset through `schema`'s writer.
#![allow(dead_code)]

use schema::{Dataset, EnvSpec, Episode, EpisodeMeta, ImageSpec, Provenance, Step, WriterInfo};
use std::collections::BTreeMap;
use std::path::Path;

/// Image side.
pub const S: usize = 64;
/// Side of the square, pixels.
pub const SQ: f32 = 14.0;
/// Pixels moved per step at |action| = 1.
pub const SPEED: f32 = 4.0;

/// The spec of the synthetic world: sim-like spaces (5-D action), env state = square x, y.
pub fn spec() -> EnvSpec {
    EnvSpec {
        domain: "square".into(),
        image: ImageSpec {
            height: S as u32,
            width: S as u32,
            channels: 3,
        },
        state_names: ["x", "y", "z", "yaw", "finger"].map(String::from).to_vec(),
        env_state_names: vec!["square.x".into(), "square.y".into()],
        action_names: ["vx", "vy", "vz", "yaw_rate", "gripper"]
            .map(String::from)
            .to_vec(),
        action_low: vec![-1.0; 5],
        action_high: vec![1.0; 5],
        fps: 20,
        extras: Vec::new(),
    }
}

/// A small deterministic generator (xorshift).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in [−1, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

/// The world: a red square on a grey floor with a fixed blue marker; action x, y move it by
/// `SPEED` pixels (clipped to the image), the other components do nothing.
#[derive(Clone, Debug)]
pub struct Square {
    pub x: f32,
    pub y: f32,
}

impl Square {
    pub fn step(&mut self, a: &[f32]) {
        let lim = S as f32 - SQ;
        self.x = (self.x + SPEED * a[0].clamp(-1.0, 1.0)).clamp(0.0, lim);
        self.y = (self.y + SPEED * a[1].clamp(-1.0, 1.0)).clamp(0.0, lim);
    }

    pub fn render(&self) -> Vec<u8> {
        let mut img = vec![0u8; S * S * 3];
        for r in 0..S {
            for c in 0..S {
                let p = &mut img[(r * S + c) * 3..(r * S + c) * 3 + 3];
                let (fx, fy) = (c as f32 + 0.5, r as f32 + 0.5);
                if fx >= self.x && fx < self.x + SQ && fy >= self.y && fy < self.y + SQ {
                    p.copy_from_slice(&[230, 40, 40]);
                } else if (2..6).contains(&r) && (2..6).contains(&c) {
                    p.copy_from_slice(&[40, 40, 220]);
                } else {
                    p.copy_from_slice(&[90, 90, 90]);
                }
            }
        }
        img
    }
}

/// Episode `k`: random start, `len` random actions.
pub fn episode(k: u64, len: usize, seed: u64) -> Episode {
    let mut r = Rng(0x9e3779b97f4a7c15 ^ (k + 1 + seed * 7919).wrapping_mul(0x2545f4914f6cdd1d));
    let lim = S as f32 - SQ;
    let mut w = Square {
        x: (r.f32() * 0.5 + 0.5) * lim,
        y: (r.f32() * 0.5 + 0.5) * lim,
    };
    let steps = (0..len)
        .map(|t| {
            let action: Vec<f32> = (0..5).map(|_| r.f32()).collect();
            let s = Step {
                image: w.render(),
                state: vec![0.0; 5],
                env_state: vec![w.x, w.y],
                action: action.clone(),
                reward: 0.0,
                timestamp: t as f32 / 20.0,
                extras: BTreeMap::new(),
            };
            w.step(&action);
            s
        })
        .collect();
    Episode {
        meta: EpisodeMeta {
            uuid: uuid::Uuid::from_u64_pair(seed + 1, k + 1),
            run_id: "synthetic".into(),
            method: "random".into(),
            domain: "square".into(),
            task: "move the square".into(),
            seed: k,
            run_episode_index: k,
            interaction: None,
            truncation: None,
            start_unix_ns: 0,
            policy: None,
        },
        steps,
        final_observation: None,
    }
}

/// Writes `episodes` episodes of `len` steps into dataset `name` under `root` and cuts a version.
pub fn make_dataset(root: &Path, name: &str, episodes: u64, len: usize, seed: u64) {
    let mut w = Dataset::create_or_open(root, name, &spec(), WriterInfo::new("offline-tests", "0"))
        .expect("create dataset");
    for k in 0..episodes {
        w.commit_episode(&episode(k, len, seed)).expect("commit");
    }
    w.cut_version(Provenance {
        reason: "test".into(),
        ..Default::default()
    })
    .expect("cut");
}

/// The easy foresight task of the tests: move the square 20 px right, from (10, 25) to
/// (30, 25), success within 5 px in both axes at the end of the trial.
pub struct SquareTask {
    pub w: Square,
}

/// Where the square starts and where the goal puts it.
pub const START: (f32, f32) = (10.0, 25.0);
pub const GOAL: (f32, f32) = (30.0, 25.0);

impl SquareTask {
    pub fn new() -> Self {
        SquareTask {
            w: Square {
                x: START.0,
                y: START.1,
            },
        }
    }
    pub fn goal_image() -> Vec<u8> {
        Square {
            x: GOAL.0,
            y: GOAL.1,
        }
        .render()
    }
}

impl offline::foresight::TrialEnv for SquareTask {
    fn reset(&mut self, _seed: u64) -> offline::Result<Vec<u8>> {
        self.w = Square {
            x: START.0,
            y: START.1,
        };
        Ok(self.w.render())
    }
    fn step(&mut self, action: &[f32]) -> offline::Result<Vec<u8>> {
        self.w.step(action);
        Ok(self.w.render())
    }
    fn success(&self) -> bool {
        (self.w.x - GOAL.0).abs() < 5.0 && (self.w.y - GOAL.1).abs() < 5.0
    }
    fn image_size(&self) -> usize {
        S
    }
    fn action_dim(&self) -> usize {
        5
    }
}
