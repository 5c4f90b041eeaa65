//! bf16 learns what fp32 learns: the same models, from the same initial weights, on the same
//! batches (every random draw is shared), trained once in each precision.

mod common;
use bee::world::{fit_dynamics, WorldModel};
use bee::{BeeConfig, Explorer, Method, Precision, Preset, Replay};
use common::{episode, examples, FL, TORCH_RNG};
use rand::SeedableRng;

fn replay() -> Replay {
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..6 {
        replay.push(episode(&mut rng, 20));
    }
    replay
}

fn cfg(precision: Precision) -> BeeConfig {
    BeeConfig {
        method: Method::Bee,
        precision,
        updates_per_episode: 10,
        batch_size: 16,
        horizon_curriculum: vec![],
        final_horizon: 4,
        ..BeeConfig::preset(Preset::Tiny)
    }
}

/// The whole training schedule: mean VAE loss of each of `rounds` rounds of 10 updates.
fn vae_curve(precision: Precision, rounds: usize) -> (Explorer, Vec<f64>) {
    let replay = replay();
    let mut ex = Explorer::new(cfg(precision), (64, 64), 5, examples(), 5).unwrap();
    let mut out = Vec::new();
    for r in 0..rounds {
        ex.begin_episode(r as u64);
        out.push(ex.train(&replay, 10).vae_loss.unwrap());
    }
    (ex, out)
}

/// The dynamics fit alone, on latents encoded in `precision` by the same (fixed) encoder:
/// the loss of each of `steps` steps.
fn dynamics_curve(precision: Precision, steps: usize) -> Vec<f64> {
    let replay = replay();
    let c = cfg(precision);
    tch::manual_seed(5);
    let mut world = WorldModel::new(&c, tch::Device::Cpu, precision.kind(), (64, 64), 5, 1);
    let enc = world.image.vae.net.snapshot();
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    (0..steps)
        .map(|_| {
            let batch = replay.sample_sequences(16, 4, &mut rng).unwrap();
            let format = world.image.format;
            fit_dynamics(&mut world.dynamics, &enc, format, &batch, 16, 4, 5)
        })
        .collect()
}

/// Mean of the last `k` values.
fn tail(v: &[f64], k: usize) -> f64 {
    v[v.len() - k..].iter().sum::<f64>() / k as f64
}

#[test]
fn bf16_and_fp32_learn_alike_on_the_same_batches() {
    let _g = TORCH_RNG.lock().unwrap();
    if !bee::cpu_has_bf16() {
        // Without avx512_bf16 or AMX the run falls back to fp32, and says so. Training it
        // would only repeat the fp32 curve, so the learning check needs a native-bf16 CPU.
        let ex = Explorer::new(cfg(Precision::Bf16), (64, 64), 5, examples(), 5).unwrap();
        assert_eq!(ex.precision(), Precision::Fp32);
        assert!(ex.precision_warning().unwrap().contains("fp32"));
        eprintln!("no native bf16 on this CPU: the bf16 learning check did not run");
        return;
    }
    let (ex, bf) = vae_curve(Precision::Bf16, 12); // 120 VAE updates
    assert_eq!(ex.precision(), Precision::Bf16);
    let (_, fp) = vae_curve(Precision::Fp32, 12);
    let (dbf, dfp) = (
        dynamics_curve(Precision::Bf16, 150),
        dynamics_curve(Precision::Fp32, 150),
    );
    for (name, bf, fp, k, tol) in [
        // bf16 rounds each product to 8 significant bits (relative error ≤ 2^-9), but sums,
        // the loss and the weights are fp32. Two fp32 runs whose batches differ end about 0.5%
        // apart on this VAE curve; 3% leaves room for that and is far below the 30% fall.
        ("VAE", &bf, &fp, 2, 0.03),
        // The dynamics targets are bf16 encodes, off by ~1% after nine layers; that is noise
        // far below the fit's own error, so the curves must stay within 5%.
        ("dynamics", &dbf, &dfp, 10, 0.05),
    ] {
        for (label, c) in [("bf16", bf), ("fp32", fp)] {
            let (first, end) = (c[0], tail(c, k));
            assert!(
                end < 0.7 * first,
                "{label} {name} loss fell from {first:.4} to {end:.4}, less than 30%"
            );
        }
        let (b, f) = (tail(bf, k), tail(fp, k));
        assert!(
            (b - f).abs() <= tol * f,
            "final {name} loss: bf16 {b:.4} vs fp32 {f:.4}, more than {}% apart",
            tol * 100.0
        );
        println!("{name}: {:.4} → bf16 {b:.4}, fp32 {f:.4}", fp[0]);
    }
}

/// The bf16 VAE's gradients point where fp32's do, layer by layer, from the same weights on the
/// same frames (a wrong bf16 kernel or cast would show as a low cosine in one layer).
#[test]
fn vae_gradients_agree_between_bf16_and_fp32() {
    use bee::models::vae::Vae;
    use tch::nn::VarStore;
    use tch::{Device, Kind};
    let _g = TORCH_RNG.lock().unwrap();
    tch::manual_seed(3);
    let vs_f = VarStore::new(Device::Cpu);
    let f = Vae::new(vs_f.root(), 256);
    let mut vs_b = VarStore::new(Device::Cpu);
    let b = Vae::with_kind(vs_b.root(), 256, Kind::BFloat16);
    vs_b.copy(&vs_f).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let ep = episode(&mut rng, 31);
    let x = bee::models::images_to_tensor(&ep.frames, 32, 64, 64, Device::Cpu);
    for (vae, _) in [(&f, "fp32"), (&b, "bf16")] {
        tch::manual_seed(9);
        vae.loss(&x, 1.0).total.backward();
    }
    let (gf, gb) = (vs_f.variables(), vs_b.variables());
    let mut names: Vec<&String> = gf.keys().collect();
    names.sort();
    for name in names {
        let (g1, g2) = (gf[name].grad(), gb[name].grad());
        let n1 = f64::try_from(g1.norm()).unwrap();
        let n2 = f64::try_from(g2.norm()).unwrap();
        let cos = f64::try_from((&g1 * &g2).sum(Kind::Float)).unwrap() / (n1 * n2).max(1e-30);
        // Measured 0.997-1.000 for every layer (the least: dec_fc0.weight, enc2.bias).
        assert!(
            cos > 0.99,
            "{name}: gradient cosine {cos:.4} (|g| fp32 {n1:.3e}, bf16 {n2:.3e})"
        );
        assert!(
            (n2 / n1 - 1.0).abs() < 0.05,
            "{name}: |g| fp32 {n1:.3e}, bf16 {n2:.3e}"
        );
    }
}
