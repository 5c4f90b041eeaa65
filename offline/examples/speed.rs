//! Times SV2P training iterations and planning rollouts, and reward-classifier training steps,
//! of a preset on random data, in fp32 and in bf16 in the same run:
//! `cargo run --release -p offline --example speed -- [cpu|paper] [threads] [iterations] [rollout: yes|no] [fp32|bf16|both]`.

use offline::models::reward::RewardNet;
use offline::models::sv2p::{kl_to_prior, sample, Sv2p, Sv2pConfig};
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn sv2p(cfg: &Sv2pConfig, kind: Kind, n: u32, rollout: bool, label: &str, threads: i32) {
    tch::manual_seed(0);
    let vs = VarStore::new(Device::Cpu);
    let m = Sv2p::with_kind(&vs.root(), cfg, kind);
    let mut adam = bee::optim::Adam::new(&vs, 1e-3);
    let (b, t, s) = (cfg.batch as i64, cfg.seq_len() as i64, cfg.image_size);
    let f = Tensor::rand([b, t, 3, s, s], (Kind::Float, Device::Cpu));
    let a = Tensor::rand([b, t, 5], (Kind::Float, Device::Cpu));
    let truth = Tensor::ones([b], (Kind::Bool, Device::Cpu));
    let mut step = || {
        let (mu, lv) = m.posterior(&f);
        let z = sample(&mu, &lv);
        let p = m.unroll(&f, &a, &z, &truth);
        let loss = (p - f.narrow(1, 1, t - 1)).square().mean(Kind::Float)
            + kl_to_prior(&mu, &lv).mean(Kind::Float) * 1e-3;
        adam.backward_step(&loss);
    };
    step(); // warm-up: oneDNN builds its kernels on first use
    let t0 = Instant::now();
    for _ in 0..n {
        step();
    }
    println!(
        "{} {label}: {:.3} s per SV2P training iteration (batch {b}, {t} frames, {threads} threads)",
        cfg.preset,
        t0.elapsed().as_secs_f64() / n as f64
    );
    if rollout {
        let c = cfg.context as i64;
        let ctx = Tensor::rand([200, c, 3, s, s], (Kind::Float, Device::Cpu));
        let ca = Tensor::rand([200, c - 1, 5], (Kind::Float, Device::Cpu));
        let fut = Tensor::rand([200, 10, 5], (Kind::Float, Device::Cpu));
        let z = m.prior_sample(200, Device::Cpu);
        let roll = || tch::no_grad(|| m.predict(&ctx, &ca, &fut, &z));
        let _ = roll();
        let t0 = Instant::now();
        let _ = roll();
        println!(
            "{} {label}: {:.3} s per 200 × 10-step rollout (one CEM iteration)",
            cfg.preset,
            t0.elapsed().as_secs_f64()
        );
    }
}

fn reward(kind: Kind, n: u32, label: &str) {
    tch::manual_seed(0);
    let vs = VarStore::new(Device::Cpu);
    let net = RewardNet::with_kind(&vs.root(), kind);
    let mut adam = bee::optim::Adam::new(&vs, 1e-3);
    let x = Tensor::rand([64, 3, 64, 64], (Kind::Float, Device::Cpu));
    let y = Tensor::ones([64], (Kind::Float, Device::Cpu));
    let mut step = || {
        let loss = net.forward(&x).binary_cross_entropy_with_logits::<Tensor>(
            &y,
            None,
            None,
            tch::Reduction::Mean,
        );
        adam.backward_step(&loss);
    };
    step();
    let t0 = Instant::now();
    for _ in 0..n * 4 {
        step();
    }
    println!(
        "reward {label}: {:.1} ms per classifier training step (batch 64, 64×64)",
        t0.elapsed().as_secs_f64() * 1e3 / (n * 4) as f64
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset = args.get(1).map(String::as_str).unwrap_or("cpu");
    let threads: i32 = args.get(2).and_then(|t| t.parse().ok()).unwrap_or(1);
    tch::set_num_threads(threads);
    let cfg = Sv2pConfig::preset(preset, 5).expect("preset cpu or paper");
    let n: u32 = args.get(3).and_then(|t| t.parse().ok()).unwrap_or(5);
    let rollout = args.get(4).map(String::as_str) != Some("no");
    let kinds: &[(&str, Kind)] = match args.get(5).map(String::as_str).unwrap_or("both") {
        "fp32" => &[("fp32", Kind::Float)],
        "bf16" => &[("bf16", Kind::BFloat16)],
        _ => &[("fp32", Kind::Float), ("bf16", Kind::BFloat16)],
    };
    if kinds.iter().any(|k| k.1 == Kind::BFloat16) && !bee::cpu_has_bf16() {
        eprintln!("note: this CPU has neither avx512_bf16 nor AMX; bf16 is emulated and slow here");
    }
    for &(label, kind) in kinds {
        sv2p(&cfg, kind, n, rollout, label, threads);
        reward(kind, n, label);
    }
}
