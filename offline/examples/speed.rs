//! Times SV2P training iterations and planning rollouts of a preset on random data:
//! `cargo run --release -p offline --example speed -- [cpu|paper] [threads] [iterations] [rollout: yes|no]`.

use offline::models::sv2p::{kl_to_prior, sample, Sv2p, Sv2pConfig};
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset = args.get(1).map(String::as_str).unwrap_or("cpu");
    let threads: i32 = args.get(2).and_then(|t| t.parse().ok()).unwrap_or(1);
    tch::set_num_threads(threads);
    let cfg = Sv2pConfig::preset(preset, 5).expect("preset cpu or paper");
    let vs = VarStore::new(Device::Cpu);
    let m = Sv2p::new(&vs.root(), &cfg);
    let mut adam = bee::optim::Adam::new(&vs, 1e-3);
    let (b, t, s) = (cfg.batch as i64, cfg.seq_len() as i64, cfg.image_size);
    let f = Tensor::rand([b, t, 3, s, s], (Kind::Float, Device::Cpu));
    let a = Tensor::rand([b, t, 5], (Kind::Float, Device::Cpu));
    let truth = Tensor::ones([b], (Kind::Bool, Device::Cpu));
    let n: u32 = args.get(3).and_then(|t| t.parse().ok()).unwrap_or(5);
    let t0 = Instant::now();
    for _ in 0..n {
        let (mu, lv) = m.posterior(&f);
        let z = sample(&mu, &lv);
        let p = m.unroll(&f, &a, &z, &truth);
        let loss = (p - f.narrow(1, 1, t - 1)).square().mean(Kind::Float)
            + kl_to_prior(&mu, &lv).mean(Kind::Float) * 1e-3;
        adam.backward_step(&loss);
    }
    println!(
        "{preset}: {:.3} s per training iteration (batch {b}, {t} frames, {threads} threads)",
        t0.elapsed().as_secs_f64() / n as f64
    );
    if args.get(4).map(String::as_str) == Some("no") {
        return;
    }
    let c = cfg.context as i64;
    let ctx = Tensor::rand([200, c, 3, s, s], (Kind::Float, Device::Cpu));
    let ca = Tensor::rand([200, c - 1, 5], (Kind::Float, Device::Cpu));
    let fut = Tensor::rand([200, 10, 5], (Kind::Float, Device::Cpu));
    let t0 = Instant::now();
    tch::no_grad(|| {
        let z = m.prior_sample(200, Device::Cpu);
        let _ = m.predict(&ctx, &ca, &fut, &z);
    });
    println!(
        "{preset}: {:.3} s per 200 × 10-step rollout (one CEM iteration)",
        t0.elapsed().as_secs_f64()
    );
}
