//! `beed bench episode`: one BEE episode's compute with no environment, on random data, with the
//! paper's model sizes, H = 10 and the LSTM dynamics. Its definition is fixed, because it is
//! compared against an eager PyTorch program doing the same math (`bench/torch_episode.py`):
//! - 5 plans, each: encode 1 frame, roll out 1000×10 sequences, score by the max of 3
//!   discriminators, take one of the top 5;
//! - 20 updates, each: a VAE step on 32+32 cropped frames, a dynamics step on 32 sequences of 11
//!   frames (encoded without grad) and 10 actions;
//! - then one step of each of the 3 discriminators on its own 32+32 cropped frames (encoded
//!   without grad), with mixup.
//!
//! It prints `plan_ms`, `update_ms` and, last, `episode_compute_ms`, each the median of 5
//! episodes after 1 warm-up.

use anyhow::Result;
use bee::{BeeConfig, EpisodeData, Explorer, Replay};
use rand::{Rng, SeedableRng};
use std::time::Instant;

const FL: usize = 64 * 64 * 3;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs the benchmark with `threads` libtorch threads (0 = every core).
pub fn episode(threads: usize, episodes: usize) -> Result<()> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    tch::set_num_threads(threads as i32);
    let cfg = BeeConfig {
        warmup_episodes: 0,
        horizon_curriculum: vec![],
        final_horizon: 10,
        ..BeeConfig::default()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut noise = |n: usize| (0..n).map(|_| rng.gen::<u8>()).collect::<Vec<u8>>();
    let examples = noise(100 * FL);
    let mut replay = Replay::new(cfg.recent_episodes, FL, 5);
    for _ in 0..20 {
        let frames = noise(51 * FL);
        let actions = (0..50 * 5)
            .map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0)
            .collect();
        replay.push(EpisodeData { frames, actions });
    }
    let frame = noise(FL);
    let mut ex = Explorer::new(cfg.clone(), (64, 64), 5, examples, 0)?;
    println!(
        "beed bench episode: paper models (L={}, LSTM dynamics, {} discriminators), {} plans of {}×{}, {} updates, batch {}, torch threads {threads}",
        cfg.latent, cfg.discriminators, 50 / cfg.replan_every, cfg.planner.samples, cfg.planner.horizon, cfg.updates_per_episode, cfg.batch_size
    );
    let (mut plans, mut updates, mut totals) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..=episodes {
        ex.begin_episode(i as u64);
        let t0 = Instant::now();
        for _ in 0..50 / cfg.replan_every {
            std::hint::black_box(ex.plan(&frame, 1000));
        }
        let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        std::hint::black_box(ex.train(&replay, 1000));
        let update_ms = t1.elapsed().as_secs_f64() * 1e3;
        if i > 0 {
            plans.push(plan_ms);
            updates.push(update_ms);
            totals.push(plan_ms + update_ms);
        }
    }
    println!(
        "plan_ms {:.1}  (per plan {:.1})",
        median(plans.clone()),
        median(plans) / 5.0
    );
    println!("update_ms {:.1}", median(updates));
    println!("episode_compute_ms {:.1}", median(totals));
    Ok(())
}
