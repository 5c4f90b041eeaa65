//! SV2P on the synthetic moving-square dataset (motion = a deterministic function of the
//! action): after a short `cpu`-preset training, predictions from the context frames and the
//! actions beat repeating the last frame by a wide margin on held-out episodes; and the latent's
//! KL, sampling and phase behaviour match independent computations.

mod common;

use bee::planner::cem::{CemConfig, Pick};
use offline::data::{DatasetArg, Sequences};
use offline::foresight::{markdown, run_trial, Cost, EvalRow, ForesightConfig, Policy};
use offline::models::sv2p::{kl_to_prior, sample, Sv2p, Sv2pConfig};
use offline::train::{load_sv2p, prediction_error, save_sv2p, train_sv2p, TrainOptions};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn quick_cfg() -> Sv2pConfig {
    // The cpu preset with 2 → 5 frames, batch 4 and a 250-iteration schedule, for CI time (300
    // iterations at batch 8 took 107 s on a 2-core Zen and predicted no better: mse 0.0014).
    let mut c = Sv2pConfig::cpu(5);
    c.predict = 5;
    c.iterations = 250;
    c.phase1 = 125;
    c.phase2 = 40;
    c.anneal_end = 210;
    c.ss_k = 40.0;
    c.batch = 4;
    c
}

/// One short training shared by the tests of this file (they wait for the first to finish it):
/// the data folder (with datasets `train` and `heldout`), the checkpoint folder, the training
/// history's first and last mean mse, and the seconds it took.
struct Shared {
    dir: tempfile::TempDir,
    ckpt: std::path::PathBuf,
    mse_first_last: (f64, f64),
    seconds: f64,
}

/// Held by the tests that draw from libtorch's global generator after seeding it, so that
/// parallel tests do not interleave their draws and fixed seeds give fixed results.
static RNG: Mutex<()> = Mutex::new(());

fn shared() -> &'static Shared {
    static S: OnceLock<Shared> = OnceLock::new();
    S.get_or_init(|| {
        let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
        tch::set_num_threads(1);
        let dir = tempfile::tempdir().unwrap();
        common::make_dataset(dir.path(), "train", 24, 16, 1);
        common::make_dataset(dir.path(), "heldout", 6, 16, 2);
        let cfg = quick_cfg();
        let arg: DatasetArg = "train@v1".parse().unwrap();
        let r = arg.open(dir.path()).unwrap();
        let seqs = Sequences::load(&r, "train", cfg.seq_len()).unwrap();
        let opts = TrainOptions {
            seed: 7,
            progress: false,
            device: Device::Cpu,
            holdout_episodes: 0,
            threads: 1,
            precision: bee::Precision::Fp32,
        };
        let t0 = Instant::now();
        let trained = train_sv2p(&seqs, &cfg, &opts).unwrap();
        let seconds = t0.elapsed().as_secs_f64();
        let h = &trained.history;
        let first: f64 = h[..20].iter().map(|r| r.mse).sum::<f64>() / 20.0;
        let last: f64 = h[h.len() - 20..].iter().map(|r| r.mse).sum::<f64>() / 20.0;
        let ckpt = dir.path().join("ckpt");
        save_sv2p(
            &ckpt,
            &trained,
            vec![offline::data::DatasetRef::of("train", &r)],
        )
        .unwrap();
        Shared {
            dir,
            ckpt,
            mse_first_last: (first, last),
            seconds,
        }
    })
}

#[test]
fn sv2p_predicts_action_driven_motion_far_better_than_copying_the_last_frame() {
    let sh = shared();
    let cfg = quick_cfg();
    let (model, _vs, meta) = load_sv2p(&sh.ckpt, Device::Cpu, Kind::Float).unwrap();
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(11);
    let dir = &sh.dir;

    let held = DatasetArg {
        name: "heldout".into(),
        version: None,
        path: None,
    }
    .open(dir.path())
    .unwrap();
    let hseqs = Sequences::load(&held, "heldout", cfg.seq_len()).unwrap();
    let idx: Vec<usize> = (0..hseqs.windows()).collect();
    let e = prediction_error(&model, &hseqs, &idx, Device::Cpu);
    eprintln!(
        "trained {} iterations in {:.1}s (training mse {:.5} → {:.5}): held-out mse {:.5} vs copy-last {:.5} over {} windows",
        cfg.iterations, sh.seconds, sh.mse_first_last.0, sh.mse_first_last.1, e.model, e.copy_last, e.windows
    );
    assert!(
        e.copy_last > 1e-3,
        "the baseline must see motion ({})",
        e.copy_last
    );
    assert!(
        e.model < 0.5 * e.copy_last,
        "model {} not well below copy-last {}",
        e.model,
        e.copy_last
    );

    // The loss fell during training, and the checkpoint records its dataset version and config.
    let (first, last) = sh.mse_first_last;
    assert!(last < 0.5 * first, "training mse {first} → {last}");
    for f in [
        "model.json",
        "model.safetensors",
        "loss.csv",
        "loss.png",
        "validation.json",
    ] {
        assert!(sh.ckpt.join(f).is_file(), "{f} missing");
    }
    assert_eq!(meta.dataset.as_ref().unwrap().version, "v000001");
    assert_eq!(meta.dataset.as_ref().unwrap().name, "train");
    assert_eq!(meta.config, cfg);
    // Loading is exact: both loads predict the same frames for the same latent.
    let (m2, _vs2, _) = load_sv2p(&sh.ckpt, Device::Cpu, Kind::Float).unwrap();
    let (f, a) = hseqs.batch(&[0, 1, 2], Device::Cpu);
    let f = offline::train::to_model_frames(&f, cfg.image_size);
    let c = cfg.context as i64;
    let z = model.prior_sample(3, Device::Cpu);
    let run = |m: &Sv2p| {
        m.predict(
            &f.narrow(1, 0, c),
            &a.narrow(1, 0, c - 1),
            &a.narrow(1, c - 1, 5),
            &z,
        )
    };
    let diff = (run(&model) - run(&m2)).abs().max().double_value(&[]);
    assert!(diff < 1e-6, "reloaded model differs by {diff}");
}

#[test]
fn foresight_with_the_trained_model_solves_the_easy_task_far_more_often_than_random_actions() {
    let sh = shared();
    let (model, _vs, _) = load_sv2p(&sh.ckpt, Device::Cpu, Kind::Float).unwrap();
    let goal = offline::data::resize(
        &bee::models::images_to_tensor(&common::SquareTask::goal_image(), 1, 64, 64, Device::Cpu),
        model.cfg.image_size,
    )
    .squeeze_dim(0);
    // Smaller CEM than the paper's (60 samples, 12 elites) and 3 plans of 10 steps, for CI time.
    let cfg = ForesightConfig {
        cem: CemConfig {
            samples: 60,
            horizon: 10,
            iterations: 2,
            elites: 12,
            pick: Pick::Best,
        },
        replans: 3,
    };
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    // libtorch's thread count is an OpenMP setting of the calling thread, and the test harness
    // gives each test its own thread: pin it here too, or the result depends on which test
    // happened to train the shared model.
    tch::set_num_threads(1);
    let mut env = common::SquareTask::new();
    let planner = Policy::Foresight {
        model: &model,
        cost: Cost::Pixel(goal),
    };
    let t0 = Instant::now();
    let fs: Vec<_> = (0..8)
        .map(|i| run_trial(&mut env, &planner, &cfg, i, 100 + i as u64).unwrap())
        .collect();
    let secs = t0.elapsed().as_secs_f64();
    let rnd: Vec<_> = (0..40)
        .map(|i| run_trial(&mut env, &Policy::Random, &cfg, i, 500 + i as u64).unwrap())
        .collect();
    let a = EvalRow::new("sv2p", "train@v000001", "square", "pixel", &fs);
    let b = EvalRow::new("random", "-", "square", "-", &rnd);
    eprintln!(
        "{}foresight took {secs:.1}s",
        markdown(&[a.clone(), b.clone()])
    );
    // Measured here: 3/8 and 5/8 (before the thread count was pinned), 4/8 after, 7/8 with
    // the 250-iteration batch-4 schedule, vs 0/40. "Far more often"
    // is a separation of the 95% intervals, not a fixed rate that one trial in eight can flip;
    // an untrained model solves none and fails it.
    assert!(
        a.ci_low > b.ci_high,
        "foresight solved {}/{} (Wilson [{:.3}, {:.3}]), not separated from random actions' {}/{} ([{:.3}, {:.3}])",
        a.successes,
        a.trials,
        a.ci_low,
        a.ci_high,
        b.successes,
        b.trials,
        b.ci_low,
        b.ci_high
    );
    assert!(
        b.rate <= 0.15,
        "random actions solved {}/{}: the task is not hard enough",
        b.successes,
        b.trials
    );
}

#[test]
fn kl_matches_a_monte_carlo_estimate_and_vanishes_at_the_prior() {
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(0);
    let mean = Tensor::randn([3, 1, 4, 4], (Kind::Float, Device::Cpu)) * 0.7;
    let logvar = Tensor::randn([3, 1, 4, 4], (Kind::Float, Device::Cpu)) * 0.5;
    let kl = kl_to_prior(&mean, &logvar);
    // Independent estimate: E_q[log q(z) − log p(z)] over 40k reparameterised samples, in f64.
    let n = 40_000;
    let m = mean.to_kind(Kind::Double).unsqueeze(0);
    let lv = logvar.to_kind(Kind::Double).unsqueeze(0);
    let z = sample(
        &m.expand([n, 3, 1, 4, 4], false),
        &lv.expand([n, 3, 1, 4, 4], false),
    );
    let log_q = ((&z - &m).square() / lv.exp() + &lv) * -0.5;
    let log_p = z.square() * -0.5;
    let mc = (log_q - log_p)
        .sum_dim_intlist([2i64, 3, 4].as_slice(), false, Kind::Double)
        .mean_dim([0i64].as_slice(), false, Kind::Double);
    for b in 0..3 {
        let (a, e) = (kl.double_value(&[b]), mc.double_value(&[b]));
        assert!(
            (a - e).abs() < 0.05 * a.max(1.0),
            "sequence {b}: closed form {a} vs Monte Carlo {e}"
        );
        assert!(a > 0.0);
    }
    let zero = kl_to_prior(&mean.zeros_like(), &logvar.zeros_like());
    assert!(
        zero.abs().max().double_value(&[]) < 1e-7,
        "KL(prior ‖ prior) must be 0"
    );
}

#[test]
fn the_latent_is_time_invariant_inferred_from_the_whole_sequence_and_changes_predictions() {
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(1);
    let cfg = Sv2pConfig::cpu(5);
    let vs = VarStore::new(Device::Cpu);
    let m = Sv2p::new(&vs.root(), &cfg);
    let t = cfg.seq_len() as i64;
    let s = cfg.image_size;
    let frames = Tensor::rand([2, t, 3, s, s], (Kind::Float, Device::Cpu));
    let (mean, logvar) = m.posterior(&frames);
    assert_eq!(mean.size(), [2, cfg.latent_channels, s / 8, s / 8]);
    assert_eq!(logvar.size(), mean.size());
    // The posterior reads every frame, the last included.
    let later = frames.copy();
    let _ = later.narrow(1, t - 1, 1).fill_(0.0);
    let (mean2, _) = m.posterior(&later);
    assert!((&mean - &mean2).abs().max().double_value(&[]) > 1e-6);
    // Predictions depend on z; the same z gives the same predictions (no hidden noise).
    let ctx = frames.narrow(1, 0, cfg.context as i64);
    let ca = Tensor::rand([2, cfg.context as i64 - 1, 5], (Kind::Float, Device::Cpu));
    let fut = Tensor::rand([2, 4, 5], (Kind::Float, Device::Cpu));
    let z1 = m.prior_sample(2, Device::Cpu);
    let z2 = m.prior_sample(2, Device::Cpu) * 3.0;
    let p1 = m.predict(&ctx, &ca, &fut, &z1);
    let p1b = m.predict(&ctx, &ca, &fut, &z1);
    let p2 = m.predict(&ctx, &ca, &fut, &z2);
    assert_eq!(p1.size(), [2, 4, 3, s, s]);
    assert!((&p1 - &p1b).abs().max().double_value(&[]) < 1e-6);
    assert!((&p1 - &p2).abs().max().double_value(&[]) > 1e-5);
    // Frames stay in [0, 1]: CDNA composites convex combinations of the previous frame.
    assert!(p1.min().double_value(&[]) >= -1e-5 && p1.max().double_value(&[]) <= 1.0 + 1e-5);
    // Schedule: phases, KL annealing and scheduled sampling as configured.
    assert_eq!(
        (
            cfg.phase(0),
            cfg.phase(cfg.phase1),
            cfg.phase(cfg.phase1 + cfg.phase2)
        ),
        (1, 2, 3)
    );
    assert_eq!(cfg.beta_at(cfg.phase1 + cfg.phase2), 0.0);
    assert_eq!(cfg.beta_at(cfg.anneal_end), cfg.beta);
    assert!(cfg.ground_truth_share(0) > 0.98 && cfg.ground_truth_share(cfg.iterations) < 0.2);
}

#[test]
fn fused_cdna_equals_transform_then_composite() {
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(2);
    let vs = VarStore::new(Device::Cpu);
    let c = offline::models::cdna::Cdna::new(vs.root() / "c", 32, 10, 5);
    let feats = Tensor::randn([3, 32], (Kind::Float, Device::Cpu));
    let img = Tensor::rand([3, 3, 16, 16], (Kind::Float, Device::Cpu));
    let logits = Tensor::randn([3, 11, 16, 16], (Kind::Float, Device::Cpu));
    let k = c.kernels(&feats);
    let sums = k.sum_dim_intlist([2i64, 3].as_slice(), false, Kind::Float);
    assert!(
        (sums - 1.0).abs().max().double_value(&[]) < 1e-5,
        "kernels sum to 1"
    );
    // Independent reference: each sample's kernel m applied to each channel by a plain conv.
    let want = img.copy() * logits.softmax(1, Kind::Float).narrow(1, 0, 1);
    let mask = logits.softmax(1, Kind::Float);
    for b in 0..3 {
        for m in 0..10 {
            let w = k.get(b).get(m).view([1, 1, 5, 5]);
            let x = img.get(b).unsqueeze(1); // [3,1,H,W]: channels as a batch
            let y = x
                .conv2d(&w, None::<Tensor>, [1, 1], [2, 2], [1, 1], 1)
                .squeeze_dim(1);
            let add = y * mask.get(b).get(m + 1);
            let mut slot = want.get(b);
            let _ = slot.g_add_(&add);
        }
    }
    let split = c.composite(&img, &c.transform(&img, &k), &logits);
    let fused = c.apply(&img, &k, &logits);
    assert!((&split - &want).abs().max().double_value(&[]) < 1e-5);
    assert!((&fused - &want).abs().max().double_value(&[]) < 1e-5);
}

#[test]
fn wilson_interval_matches_published_values() {
    use offline::foresight::wilson;
    // Reference values from the Wilson formula evaluated separately in Python (z = 1.959964).
    for (k, n, lo, hi) in [
        (0, 10, 0.0, 0.27753),
        (5, 10, 0.23659, 0.76341),
        (42, 100, 0.32798, 0.51794),
    ] {
        let (a, b) = wilson(k, n);
        assert!(
            (a - lo).abs() < 2e-4 && (b - hi).abs() < 2e-4,
            "{k}/{n}: [{a}, {b}] vs [{lo}, {hi}]"
        );
    }
}

#[test]
fn the_paper_preset_builds_and_predicts_64px_frames_from_five_context_frames() {
    let _rng = RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(4);
    let cfg = Sv2pConfig::paper(5);
    assert_eq!((cfg.context, cfg.predict, cfg.image_size), (5, 15, 64));
    assert_eq!(cfg.lstm, [32, 32, 64, 64, 128, 64, 32]);
    assert_eq!((cfg.masks, cfg.cdna_kernel, cfg.lstm_kernel), (10, 5, 5));
    let vs = VarStore::new(Device::Cpu);
    let m = Sv2p::new(&vs.root(), &cfg);
    let ctx = Tensor::rand([1, 5, 3, 64, 64], (Kind::Float, Device::Cpu));
    let ca = Tensor::zeros([1, 4, 5], (Kind::Float, Device::Cpu));
    let fut = Tensor::zeros([1, 2, 5], (Kind::Float, Device::Cpu));
    let z = m.prior_sample(1, Device::Cpu);
    assert_eq!(z.size(), [1, 1, 8, 8]);
    let p = tch::no_grad(|| m.predict(&ctx, &ca, &fut, &z));
    assert_eq!(p.size(), [1, 2, 3, 64, 64]);
    let (mean, _) = m.posterior(&Tensor::rand(
        [1, 20, 3, 64, 64],
        (Kind::Float, Device::Cpu),
    ));
    assert_eq!(mean.size(), [1, 1, 8, 8]);
}
