//! Synthetic data shared by the explorer tests: a bright square that the actions move.
#![allow(dead_code)]

use bee::EpisodeData;
use rand::Rng;

pub const FL: usize = 64 * 64 * 3;

/// libtorch's generator is process-global: tests that compare seeded results hold this.
pub static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A frame with a bright square at (x, y): a stand-in for a moving gripper.
pub fn frame(x: usize, y: usize) -> Vec<u8> {
    let mut f = vec![20u8; FL];
    for r in y..(y + 8).min(64) {
        for c in x..(x + 8).min(64) {
            let i = (r * 64 + c) * 3;
            f[i..i + 3].copy_from_slice(&[230, 60, 160]);
        }
    }
    f
}

pub fn episode(rng: &mut impl Rng, t: usize) -> EpisodeData {
    let (mut x, mut y) = (28i32, 28i32);
    let mut frames = frame(x as usize, y as usize);
    let mut actions = Vec::new();
    for _ in 0..t {
        let a: Vec<f32> = (0..5).map(|_| rng.gen_range(-1.0..=1.0)).collect();
        x = (x + (a[0] * 3.0) as i32).clamp(0, 56);
        y = (y + (a[1] * 3.0) as i32).clamp(0, 56);
        frames.extend(frame(x as usize, y as usize));
        actions.extend(a);
    }
    EpisodeData { frames, actions }
}

pub fn examples() -> Vec<u8> {
    (0..6).flat_map(|i| frame(50 + i % 3, 4 + i / 3)).collect()
}
