//! Shared helpers of the schema tests: a Panda-like spec with an extra feature and
//! deterministic episodes with textured images and a final observation.
#![allow(dead_code)]

use schema::{
    EnvSpec, Episode, EpisodeMeta, FeatureSpec, FinalObservation, ImageSpec, Step, WriterInfo,
};
use std::collections::BTreeMap;

/// A 64×64 RGB spec with 5 state dims, 4 env state dims, 5-D action and one extra feature.
pub fn spec() -> EnvSpec {
    EnvSpec {
        domain: "drawer".into(),
        image: ImageSpec {
            height: 64,
            width: 64,
            channels: 3,
        },
        state_names: ["x", "y", "z", "yaw", "finger"].map(String::from).to_vec(),
        env_state_names: ["drawer_slide", "obj_x", "obj_y", "obj_z"]
            .map(String::from)
            .to_vec(),
        action_names: ["vx", "vy", "vz", "yaw_rate", "grip"]
            .map(String::from)
            .to_vec(),
        action_low: vec![-1.0; 5],
        action_high: vec![1.0; 5],
        fps: 10,
        extras: vec![FeatureSpec {
            key: "action.clipped".into(),
            names: ["vx", "vy", "vz", "yaw_rate", "grip"]
                .map(String::from)
                .to_vec(),
            description: "the action after clipping to the workspace".into(),
        }],
    }
}

/// The writer info of the tests.
pub fn writer() -> WriterInfo {
    WriterInfo::new("schema-tests", "0.0.1")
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
    pub fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

/// A noisy `t`-th image of episode `k`: a smooth gradient plus some noise, compressible like a
/// render, not trivial.
fn image(spec: &EnvSpec, k: u64, t: usize, r: &mut Rng) -> Vec<u8> {
    let mut image = vec![0u8; spec.image_len()];
    for (i, px) in image.iter_mut().enumerate() {
        *px = ((i / 3 % 64) as u64 * 3 + t as u64 * 5 + k * 11 + (r.next() % 8)) as u8;
    }
    image
}

/// Episode `k` of a run: `len` steps, with noisy images and distinct values everywhere, and
/// the observation after the last action.
pub fn episode(spec: &EnvSpec, k: u64, len: usize) -> Episode {
    let mut r = Rng(0x9e3779b97f4a7c15 ^ (k + 1).wrapping_mul(0x2545f4914f6cdd1d));
    let v = |n: usize, r: &mut Rng| (0..n).map(|_| r.f32()).collect::<Vec<f32>>();
    let steps = (0..len)
        .map(|t| {
            let image = image(spec, k, t, &mut r);
            let action = v(5, &mut r);
            let clipped = action.iter().map(|a| a.clamp(-0.5, 0.5)).collect();
            Step {
                image,
                state: v(5, &mut r),
                env_state: v(4, &mut r),
                action,
                reward: r.f32() * 3.0,
                timestamp: t as f32 / spec.fps as f32,
                extras: BTreeMap::from([("action.clipped".to_string(), clipped)]),
            }
        })
        .collect();
    let final_observation = Some(FinalObservation {
        image: image(spec, k, len, &mut r),
        state: v(spec.state_names.len(), &mut r),
        env_state: v(spec.env_state_names.len(), &mut r),
        timestamp: len as f32 / spec.fps as f32,
    });
    Episode {
        meta: EpisodeMeta {
            uuid: uuid::Uuid::from_u64_pair(0xbeed, k + 1),
            run_id: format!("run-{}", k / 10),
            method: "bee".into(),
            domain: spec.domain.clone(),
            task: if k.is_multiple_of(3) {
                "open the drawer".into()
            } else {
                "explore the drawer ✓".into()
            },
            seed: 1000 + k,
            run_episode_index: k % 10,
            interaction: match k % 3 {
                0 => Some(true),
                1 => Some(false),
                _ => None,
            },
            truncation: (k % 4 == 3).then(|| "time limit".to_string()),
            start_unix_ns: 1_700_000_000_000_000_000 + k * 1_000_000_000,
            // Every other episode names a snapshot, so both kinds round-trip.
            policy: (k % 2 == 1).then(|| schema::PolicyRef {
                run: "learner-0".into(),
                seq: k,
                sha256: format!("{k:064x}"),
            }),
        },
        steps,
        final_observation,
    }
}

/// Episode `k` as stored before beed kept final observations (schema 1.0).
pub fn old_episode(spec: &EnvSpec, k: u64, len: usize) -> Episode {
    Episode {
        final_observation: None,
        ..episode(spec, k, len)
    }
}

/// The test venv's python: `BEED_TEST_PYTHON`, else `$BEED_CACHE/venv-test` (default
/// `~/.cache/beed/venv-test`). Missing is a failure, never a skip.
pub fn test_python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("BEED_TEST_PYTHON") {
        return std::path::PathBuf::from(p);
    }
    let cache = std::env::var_os("BEED_CACHE")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(std::env::var_os("HOME").expect("HOME is set"))
                .join(".cache/beed")
        });
    let py = cache.join("venv-test/bin/python");
    assert!(
        py.exists(),
        "the Python test venv is missing ({}): run scripts/setup.sh --test (or set BEED_TEST_PYTHON)",
        py.display()
    );
    py
}
