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
//! It prints `plan_ms`, `update_ms`, how long the pipeline's two threads overlapped, and, last,
//! `episode_compute_ms`, each the median of 5 episodes after 1 warm-up. With `--compare` it also
//! runs the twin twice (fp32, and bf16 autocast with channels_last and fused Adam) at the same
//! thread count, and prints the ratios.

use anyhow::{bail, Context, Result};
use bee::{BeeConfig, EpisodeData, Explorer, Method, Precision, Replay};
use rand::{Rng, SeedableRng};
use std::time::Instant;

const FL: usize = 64 * 64 * 3;

/// What to measure.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeBench {
    /// libtorch threads (0 = every core).
    pub threads: usize,
    /// Timed episodes after one warm-up.
    pub episodes: usize,
    /// Compute precision.
    pub precision: Precision,
    /// Exploration method.
    pub method: Method,
    /// The two-thread pipeline (with 2+ threads).
    pub pipeline: bool,
    /// Also run the PyTorch twin.
    pub compare: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs the benchmark.
pub fn episode(b: EpisodeBench) -> Result<()> {
    if !b.method.learns() {
        bail!("random trains nothing and plans nothing: bench bee, disagreement or smm");
    }
    if b.compare && b.method != Method::Bee {
        bail!("--compare runs the PyTorch twin of BEE only: drop --method or --compare");
    }
    let threads = if b.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        b.threads
    };
    tch::set_num_threads(threads as i32);
    let cfg = BeeConfig {
        method: b.method,
        precision: b.precision,
        pipeline: b.pipeline,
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
    if let Some(w) = ex.precision_warning() {
        eprintln!("warning: {w}");
    }
    let models = b.method.reward_models(&cfg);
    println!("{}", bee::cpu_description());
    println!(
        "beed bench episode: {} with paper models (L={}, LSTM dynamics, {models}), {} plans of {}×{}, {} updates, batch {}, torch threads {threads}, precision {}",
        b.method.as_str(), cfg.latent, 50 / cfg.replan_every, cfg.planner.samples, cfg.planner.horizon,
        cfg.updates_per_episode, cfg.batch_size, ex.precision().as_str()
    );
    let (mut plans, mut updates, mut totals, mut overlaps) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..=b.episodes {
        ex.begin_episode(i as u64);
        let t0 = Instant::now();
        for _ in 0..50 / cfg.replan_every {
            std::hint::black_box(ex.plan(&frame, 1000));
        }
        let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let stats = std::hint::black_box(ex.train(&replay, 1000));
        let update_ms = t1.elapsed().as_secs_f64() * 1e3;
        if i > 0 {
            plans.push(plan_ms);
            updates.push(update_ms);
            totals.push(plan_ms + update_ms);
            overlaps.push(stats.pipeline_overlap_s.unwrap_or(0.0) * 1e3);
        }
    }
    let plan = median(plans);
    println!("plan_ms {plan:.1}  (per plan {:.1})", plan / 5.0);
    println!("update_ms {:.1}", median(updates));
    println!(
        "pipeline_overlap_ms {:.1}  (the dynamics thread's work hidden behind the VAE's; 0 = sequential)",
        median(overlaps)
    );
    let ours = median(totals);
    if b.compare {
        let fp32 = twin(threads, b.episodes, false)?;
        let bf16 = twin(threads, b.episodes, true)?;
        println!(
            "PyTorch twin: fp32 {fp32:.1} ms, bf16 autocast {bf16:.1} ms; beed ({}) is {:.2}x the fp32 twin and {:.2}x the bf16 twin",
            ex.precision().as_str(),
            fp32 / ours,
            bf16 / ours
        );
    }
    println!("episode_compute_ms {ours:.1}");
    Ok(())
}

/// Runs `bench/torch_episode.py` through `bench/python` and returns its `episode_compute_ms`.
fn twin(threads: usize, episodes: usize, bf16: bool) -> Result<f64> {
    let bench = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench");
    let mut cmd = std::process::Command::new(bench.join("python"));
    cmd.arg("-W")
        .arg("ignore")
        .arg(bench.join("torch_episode.py"))
        .args(["--threads", &threads.to_string()])
        .args(["--episodes", &episodes.to_string()]);
    if bf16 {
        cmd.arg("--bf16");
    }
    let out = cmd
        .output()
        .with_context(|| format!("running {}", bench.join("python").display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!(
            "the PyTorch twin failed ({}): {}{}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim(),
            if out.status.code() == Some(3) {
                ""
            } else {
                "; see bench/README.md"
            }
        );
    }
    for line in text.lines() {
        println!("  twin{}: {line}", if bf16 { " bf16" } else { " fp32" });
    }
    text.lines()
        .find_map(|l| l.strip_prefix("episode_compute_ms "))
        .and_then(|v| v.trim().parse().ok())
        .context("the PyTorch twin printed no episode_compute_ms line")
}
