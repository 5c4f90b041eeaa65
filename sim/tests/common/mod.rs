//! A scripted policy for tests: drive the gripper through waypoints with proportional actions.
#![allow(dead_code)]

use sim::{Env, EnvError, TabletopEnv};

/// Action that moves the gripper towards `target` (saturating at full speed), fingers `grip`.
pub fn towards(env: &TabletopEnv, target: [f32; 3], grip: f32) -> [f32; 5] {
    let g = env.task_state().gripper;
    let step = env.config().control.max_step_m as f32;
    let a = |i: usize| ((target[i] - g[i]) / step).clamp(-1.0, 1.0);
    [a(0), a(1), a(2), 0.0, grip]
}

/// Drives through `waypoints`, `steps` control steps each, without rendering.
pub fn drive(
    env: &mut TabletopEnv,
    waypoints: &[[f32; 3]],
    grip: f32,
    steps: usize,
) -> Result<(), EnvError> {
    for &w in waypoints {
        for _ in 0..steps {
            let a = towards(env, w, grip);
            env.step_physics(&a)?;
        }
    }
    Ok(())
}

/// Number of pixels that differ between two images.
pub fn changed_pixels(a: &[u8], b: &[u8]) -> usize {
    a.chunks(3).zip(b.chunks(3)).filter(|(x, y)| x != y).count()
}

/// A fresh env of `domain` with default settings, reset to seed 0.
pub fn env(domain: &str) -> TabletopEnv {
    let mut e = sim::make_env(domain, &sim::SimConfig::default()).expect("env builds");
    e.reset(0).expect("reset");
    e
}
