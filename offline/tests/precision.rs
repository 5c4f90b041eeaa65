//! bf16 learns what fp32 learns offline: SV2P and the reward classifier, from the same initial
//! weights on the same batches (same seed, so every random draw is shared), trained once in
//! each precision; and a checkpoint trained in bf16 holds fp32 weights.

mod common;

use bee::Precision;
use offline::data::{DatasetArg, Sequences};
use offline::models::reward::RewardNet;
use offline::models::sv2p::{Sv2p, Sv2pConfig};
use offline::train::{train_sv2p, TrainOptions};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn cfg() -> Sv2pConfig {
    // The cpu preset, 2 → 5 frames, phase 1 only (deterministic) for 120 iterations.
    let mut c = Sv2pConfig::cpu(5);
    c.predict = 5;
    c.iterations = 120;
    c.phase1 = 120;
    c.phase2 = 0;
    c.anneal_end = 120;
    c.ss_k = 40.0;
    c
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn sv2p_learns_alike_in_bf16_and_fp32_and_keeps_fp32_weights() {
    if !bee::cpu_has_bf16() {
        eprintln!("skipped: this CPU has neither avx512_bf16 nor AMX, so bf16 runs as fp32");
        return;
    }
    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    common::make_dataset(dir.path(), "train", 16, 12, 1);
    let c = cfg();
    let r = "train@v1"
        .parse::<DatasetArg>()
        .unwrap()
        .open(dir.path())
        .unwrap();
    let seqs = Sequences::load(&r, "train", c.seq_len()).unwrap();
    let run = |precision| {
        let opts = TrainOptions {
            seed: 3,
            progress: false,
            device: Device::Cpu,
            holdout_episodes: 0,
            threads: 1,
            precision,
        };
        train_sv2p(&seqs, &c, &opts).unwrap()
    };
    let (bf, fp) = (run(Precision::Bf16), run(Precision::Fp32));
    assert_eq!(bf.info.precision, "bf16");
    assert_eq!(fp.info.precision, "fp32");
    for (_, t) in bf.vs.variables() {
        assert_eq!(t.kind(), Kind::Float, "master weights stay fp32");
    }
    let curve = |t: &offline::train::Trained| t.history.iter().map(|h| h.mse).collect::<Vec<_>>();
    let (cb, cf) = (curve(&bf), curve(&fp));
    for (label, v) in [("bf16", &cb), ("fp32", &cf)] {
        let (first, last) = (mean(&v[..10]), mean(&v[v.len() - 20..]));
        assert!(
            last < 0.7 * first,
            "{label} SV2P mse fell from {first:.5} to {last:.5}, less than 30%"
        );
    }
    // bf16 rounds each conv input and weight to 8 significant bits; the gates, norms, CDNA
    // compositing and loss are fp32. Measured here: bf16 ends 1.3% from fp32, while two fp32
    // runs from different seeds end 25% apart (0.00096 vs 0.00077). 15% catches a precision
    // bug (a loss stuck or blown up) and stays clear of that drift.
    let (b, f) = (mean(&cb[cb.len() - 20..]), mean(&cf[cf.len() - 20..]));
    assert!(
        (b - f).abs() <= 0.15 * f,
        "final SV2P mse: bf16 {b:.5} vs fp32 {f:.5}, more than 15% apart"
    );
    println!("SV2P mse {:.5} → bf16 {b:.5}, fp32 {f:.5}", cf[0]);
}

#[test]
fn bf16_forward_and_gradients_match_fp32_closely() {
    if !bee::cpu_has_bf16() {
        eprintln!("skipped: this CPU has neither avx512_bf16 nor AMX");
        return;
    }
    // The same weights (one var store loaded into another) in each precision.
    tch::manual_seed(1);
    let vs_f = VarStore::new(Device::Cpu);
    let cfg = Sv2pConfig::cpu(5);
    let f = Sv2p::new(&vs_f.root(), &cfg);
    let rf = RewardNet::new(&(vs_f.root() / "reward"));
    let mut vs_b = VarStore::new(Device::Cpu);
    let b = Sv2p::with_kind(&vs_b.root(), &cfg, Kind::BFloat16);
    let rb = RewardNet::with_kind(&(vs_b.root() / "reward"), Kind::BFloat16);
    vs_b.copy(&vs_f).unwrap();
    let x = Tensor::rand([4, 3, 32, 32], (Kind::Float, Device::Cpu));
    let x64 = Tensor::rand([4, 3, 64, 64], (Kind::Float, Device::Cpu));
    let rel = |a: &Tensor, b: &Tensor| {
        f64::try_from((a - b).norm()).unwrap() / f64::try_from(b.norm()).unwrap()
    };
    let (yf, yb) = (f.forward(&x), b.forward(&x));
    assert_eq!(yb.kind(), Kind::Float, "outputs come back as fp32");
    assert!(
        rel(&yb, &yf) < 0.02,
        "SV2P step differs by {:.4}",
        rel(&yb, &yf)
    );
    let (lf, lb) = (rf.forward(&x64), rb.forward(&x64));
    assert!(
        rel(&lb, &lf) < 0.05,
        "reward logits differ by {:.4}",
        rel(&lb, &lf)
    );
    // Gradients reach the fp32 master weights and point the same way.
    let loss = |y: Tensor, l: Tensor| y.square().mean(Kind::Float) + l.square().mean(Kind::Float);
    loss(yf, lf).backward();
    loss(yb, lb).backward();
    let (gf, gb) = (vs_f.variables(), vs_b.variables());
    let mut cosines = Vec::new();
    for (name, wf) in &gf {
        let g1 = wf.grad();
        let g2 = gb[name].grad();
        if !g1.defined() {
            // The inference network takes no part in a step from z = 0.
            assert!(!g2.defined(), "{name}: a gradient in bf16 only");
            continue;
        }
        assert_eq!(g2.kind(), Kind::Float, "{name}: gradient is fp32");
        let n1 = f64::try_from(g1.norm()).unwrap();
        if n1 < 1e-6 {
            continue;
        }
        let cos = f64::try_from((&g1 * &g2).sum(Kind::Float)).unwrap()
            / (n1 * f64::try_from(g2.norm()).unwrap());
        // The first layers' gradients come back through 14 bf16 convolutions, each rounding
        // its inputs to 8 significant bits: their cosines measure 0.95-0.97 here, the later
        // layers' above 0.99. A wrong cast or a lost gradient path gives ~0.
        assert!(cos > 0.9, "{name}: gradient cosine {cos:.4}");
        cosines.push(cos);
    }
    assert!(
        cosines.len() > 20,
        "only {} gradients compared",
        cosines.len()
    );
    cosines.sort_by(f64::total_cmp);
    let median = cosines[cosines.len() / 2];
    assert!(median > 0.98, "median gradient cosine {median:.4}");
}
