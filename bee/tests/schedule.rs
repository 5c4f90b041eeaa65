//! The two-thread training schedule gives exactly the sequential result: with one intra-op
//! thread per side, every weight, optimizer moment and loss is bit-identical to the sequential
//! schedule run with one intra-op thread. (Its own test binary: the thread count is global.)

mod common;
use bee::{BeeConfig, Explorer, Method, Precision, Preset, Replay, TrainStats};
use common::{episode, examples, frame, FL};
use rand::SeedableRng;

/// Losses of each round, the plan made afterwards, and `(name, bytes)` of each checkpoint file.
type Outcome = (Vec<TrainStats>, Vec<f32>, Vec<(String, Vec<u8>)>);

/// Trains one tiny explorer for two rounds with `threads` intra-op threads; returns the
/// losses, a plan made afterwards, and every checkpoint file's bytes. Two rounds carry the
/// optimizers' state and a grown replay across a round boundary, which is what a third would
/// add again; two rounds, not three, for CI time.
fn run(method: Method, precision: Precision, threads: i32) -> Outcome {
    tch::set_num_threads(threads);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    let cfg = BeeConfig {
        method,
        precision,
        updates_per_episode: 3,
        discriminator_schedule: bee::config::DiscriminatorSchedule::EveryUpdate,
        ..BeeConfig::preset(Preset::Tiny)
    };
    let mut ex = Explorer::new(cfg, (64, 64), 5, examples(), 3).unwrap();
    let mut stats = Vec::new();
    for e in 0..2 {
        ex.begin_episode(e);
        if e > 0 {
            replay.push(episode(&mut rng, 12));
        }
        stats.push(ex.train(&replay, 3 + e as usize));
    }
    ex.begin_episode(9);
    let plan = ex.plan(&frame(28, 28), 5);
    let dir = tempfile::tempdir().unwrap();
    ex.save(dir.path()).unwrap();
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    (stats, plan, files)
}

#[test]
fn the_pipeline_is_bit_identical_to_the_sequential_schedule() {
    // bf16 only where it is native: elsewhere it falls back to fp32 and would repeat that case.
    let mut cases = vec![
        (Method::Bee, Precision::Fp32),
        (Method::Disagreement, Precision::Fp32),
        (Method::Smm, Precision::Fp32),
    ];
    if bee::cpu_has_bf16() {
        cases.push((Method::Bee, Precision::Bf16));
    }
    for (method, precision) in cases {
        let (s1, p1, f1) = run(method, precision, 1);
        let (s2, p2, f2) = run(method, precision, 2);
        assert!(s1.iter().all(|s| s.pipeline_overlap_s.is_none()));
        assert!(
            s2.iter().all(|s| s.pipeline_overlap_s.is_some()),
            "{method:?}: two threads must run the pipeline"
        );
        for (a, b) in s1.iter().zip(&s2) {
            assert_eq!(a.vae_loss, b.vae_loss, "{method:?} VAE loss");
            assert_eq!(a.dynamics_loss, b.dynamics_loss, "{method:?} dynamics loss");
            assert_eq!(a.reward_loss, b.reward_loss, "{method:?} reward loss");
        }
        assert_eq!(p1, p2, "{method:?}: the next plan");
        assert!(f1.len() >= 4, "{method:?}: checkpoint files {f1:?}");
        assert_eq!(
            f1.iter().map(|f| &f.0).collect::<Vec<_>>(),
            f2.iter().map(|f| &f.0).collect::<Vec<_>>()
        );
        for (a, b) in f1.iter().zip(&f2) {
            assert!(a.1 == b.1, "{method:?}: {} differs", a.0);
        }
    }
}
