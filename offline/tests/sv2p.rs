//! SV2P on the synthetic moving-square dataset (motion = a deterministic function of the
//! action): after a short `cpu`-preset training, predictions from the context frames and the
//! actions beat repeating the last frame by a wide margin on held-out episodes; and the latent's
//! KL, sampling and phase behaviour match independent computations.

mod common;

use offline::data::{DatasetArg, Sequences};
use offline::models::sv2p::{kl_to_prior, sample, Sv2p, Sv2pConfig};
use offline::train::{load_sv2p, prediction_error, save_sv2p, train_sv2p, TrainOptions};
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn quick_cfg() -> Sv2pConfig {
    let mut c = Sv2pConfig::cpu(5);
    c.iterations = 400;
    c.phase1 = 200;
    c.phase2 = 50;
    c.anneal_end = 300;
    c.ss_k = 60.0;
    c
}

#[test]
fn sv2p_predicts_action_driven_motion_far_better_than_copying_the_last_frame() {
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
    };
    let t0 = Instant::now();
    let trained = train_sv2p(&seqs, &cfg, &opts).unwrap();
    let secs = t0.elapsed().as_secs_f64();

    let held = DatasetArg {
        name: "heldout".into(),
        version: None,
    }
    .open(dir.path())
    .unwrap();
    let hseqs = Sequences::load(&held, "heldout", cfg.seq_len()).unwrap();
    let idx: Vec<usize> = (0..hseqs.windows()).collect();
    let e = prediction_error(&trained.model, &hseqs, &idx, Device::Cpu);
    eprintln!("trained {} iterations in {secs:.1}s: held-out mse {:.5} vs copy-last {:.5} over {} windows",
        cfg.iterations, e.model, e.copy_last, e.windows);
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

    // The loss fell during training, and the checkpoint round-trips with its dataset version.
    let h = &trained.history;
    let first: f64 = h[..20].iter().map(|r| r.mse).sum::<f64>() / 20.0;
    let last: f64 = h[h.len() - 20..].iter().map(|r| r.mse).sum::<f64>() / 20.0;
    assert!(last < 0.5 * first, "training mse {first} → {last}");
    let out = dir.path().join("ckpt");
    save_sv2p(&out, &trained, offline::data::DatasetRef::of("train", &r)).unwrap();
    for f in ["model.json", "model.safetensors", "loss.csv", "loss.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let (m2, _vs, meta) = load_sv2p(&out, Device::Cpu).unwrap();
    assert_eq!(meta.dataset.as_ref().unwrap().version, "v000001");
    assert_eq!(meta.dataset.as_ref().unwrap().name, "train");
    assert_eq!(meta.config, cfg);
    tch::manual_seed(3);
    let e2 = prediction_error(&m2, &hseqs, &idx, Device::Cpu);
    tch::manual_seed(3);
    let e1 = prediction_error(&trained.model, &hseqs, &idx, Device::Cpu);
    assert!(
        (e1.model - e2.model).abs() < 1e-6,
        "reloaded model differs: {} vs {}",
        e1.model,
        e2.model
    );
}

#[test]
fn kl_matches_a_monte_carlo_estimate_and_vanishes_at_the_prior() {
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
    let mut want = img.copy() * logits.softmax(1, Kind::Float).narrow(1, 0, 1);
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
