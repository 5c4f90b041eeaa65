//! The released code's variants (`smm_variant`, `discriminator_loss`, `latent_input`,
//! `vae_loss`): each shows the behaviour of the authors' released code, checked against an
//! independent computation, and conflicting settings are refused.

use bee::config::{DiscriminatorLoss, LatentInput, SmmVariant, VaeLossKind};
use bee::explore::smm::smm_reward;
use bee::models::discriminator::{released_loss, Discriminator};
use bee::models::smm::LatentVae;
use bee::models::vae::Vae;
use bee::optim::Adam;
use bee::{BeeConfig, Explorer, Method, Preset, Replay};
use rand::SeedableRng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

mod common;
use common::{episode, examples, frame, FL, TORCH_RNG};

const CPU: (Kind, Device) = (Kind::Float, Device::Cpu);

fn vals(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

fn files(dir: &std::path::Path, stem: &str) -> Vec<u8> {
    std::fs::read(dir.join(format!("{stem}.safetensors"))).unwrap()
}

/// Released SMM: two rounds of training leave both density VAEs exactly as initialised (the
/// image VAE still trains); the paper's variant changes them.
#[test]
fn released_smm_density_models_never_change() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    for variant in [SmmVariant::Released, SmmVariant::Paper] {
        let cfg = BeeConfig {
            method: Method::Smm,
            smm_variant: variant,
            ..BeeConfig::preset(Preset::Tiny)
        };
        let mut ex = Explorer::new(cfg, (64, 64), 5, examples(), 3).unwrap();
        let (before, after) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        ex.save(before.path()).unwrap();
        let a = ex.train(&replay, 3);
        let b = ex.train(&replay, 4);
        ex.save(after.path()).unwrap();
        assert!(a.reward_loss.unwrap().is_finite() && b.reward_loss.unwrap().is_finite());
        assert_ne!(files(before.path(), "vae"), files(after.path(), "vae"));
        for stem in ["smm_agent", "smm_examples"] {
            let same = files(before.path(), stem) == files(after.path(), stem);
            assert_eq!(
                same,
                variant == SmmVariant::Released,
                "{variant:?}: {stem} unchanged = {same}"
            );
        }
    }
}

/// With density models trained as the paper trains them (p on agent latents, p* on example
/// latents), the paper's reward prefers an example latent and the released formula, whose sign
/// is inverted, prefers an agent latent.
#[test]
fn released_smm_formula_ranks_agent_latents_above_example_latents() {
    let _g = TORCH_RNG.lock().unwrap();
    tch::manual_seed(11);
    let (l, code) = (16, 8);
    let fit = |shift: f64| {
        let vs = VarStore::new(Device::Cpu);
        let m = LatentVae::new(vs.root(), l, code, 0.5);
        let mut opt = Adam::new(&vs, 1e-3);
        for _ in 0..400 {
            let z = Tensor::randn([64, l], CPU) * 0.3 + shift;
            opt.backward_step(&m.neg_elbo(&z).mean(Kind::Float));
        }
        (vs, m)
    };
    let (_va, agent) = fit(0.0);
    let (_ve, goal) = fit(2.0);
    let za = Tensor::randn([256, l], CPU) * 0.3;
    let ze = Tensor::randn([256, l], CPU) * 0.3 + 2.0;
    let mean = |variant, w, z: &Tensor| {
        vals(&tch::no_grad(|| smm_reward(variant, w, &goal, &agent, z)).mean(Kind::Float))[0]
    };
    let (pa, pe) = (
        mean(SmmVariant::Paper, 1.0, &za),
        mean(SmmVariant::Paper, 1.0, &ze),
    );
    assert!(pa < pe, "paper: agent {pa} should rank below example {pe}");
    let (ra, re) = (
        mean(SmmVariant::Released, 1000.0, &za),
        mean(SmmVariant::Released, 1000.0, &ze),
    );
    assert!(
        ra > re,
        "released: agent {ra} should rank above example {re}"
    );
}

fn bce(x: f64, y: f64) -> f64 {
    x.max(0.0) - x * y + (1.0 + (-x.abs()).exp()).ln()
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The released discriminator loss on a fixed batch equals the formula of `train_classifiers`
/// worked out by hand in f64: BCE over agent (0) and example (1) latents, plus 0.1 × BCE of the
/// mixed inputs' logits against the mixed outputs.
#[test]
fn released_discriminator_loss_equals_a_hand_computation() {
    let _g = TORCH_RNG.lock().unwrap();
    tch::manual_seed(2);
    let (n, l) = (4usize, 6i64);
    let vs = VarStore::new(Device::Cpu);
    let d = Discriminator::new(vs.root(), l);
    // Big inputs so that the logits are far from 0 and the two terms are both visible.
    let neg = Tensor::randn([n as i64, l], CPU) * 3.0;
    let pos = Tensor::randn([n as i64, l], CPU) * 3.0 + 1.0;
    let lam = Tensor::from_slice(&[0.1f32, 0.5, 0.7, 0.95]);
    let got = vals(&released_loss(&d, &neg, &pos, &lam, 0.1, false))[0];

    let logit = |z: &[f64]| {
        vals(&d.logits(
            &Tensor::from_slice(z).to_kind(Kind::Float).view([1, l]),
            false,
        ))[0]
    };
    let (nv, pv, lv) = (vals(&neg), vals(&pos), vals(&lam));
    let row = |v: &[f64], i: usize| v[i * l as usize..(i + 1) * l as usize].to_vec();
    let mut clean = 0.0;
    let mut mix = 0.0;
    for (i, &lam_i) in lv.iter().enumerate().take(n) {
        let (ln, lp) = (logit(&row(&nv, i)), logit(&row(&pv, i)));
        clean += bce(ln, 0.0) + bce(lp, 1.0);
        let mixed: Vec<f64> = row(&nv, i)
            .iter()
            .zip(row(&pv, i))
            .map(|(a, b)| lam_i * a + (1.0 - lam_i) * b)
            .collect();
        let target = lam_i * sigmoid(ln) + (1.0 - lam_i) * sigmoid(lp);
        mix += bce(logit(&mixed), target);
    }
    let want = clean / (2 * n) as f64 + 0.1 * mix / n as f64;
    assert!(
        (got - want).abs() < 1e-5 * want.abs().max(1.0),
        "released loss {got} vs hand {want}"
    );
    // The mixup term is not a constant: the loss changes with λ.
    let other = vals(&released_loss(
        &d,
        &neg,
        &pos,
        &Tensor::from_slice(&[0.9f32, 0.5, 0.3, 0.05]),
        0.1,
        false,
    ))[0];
    assert!(
        (other - got).abs() > 1e-6,
        "λ has no effect: {other} vs {got}"
    );
}

/// `latent_input = "sample"`: the encoder's latent is a draw from the posterior, whose mean and
/// spread over many draws are the posterior's μ and σ = exp(logvar / 2).
#[test]
fn sampled_latents_follow_the_posterior() {
    let _g = TORCH_RNG.lock().unwrap();
    tch::manual_seed(4);
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), 32);
    let x = bee::models::images_to_tensor(&frame(10, 20), 1, 64, 64, Device::Cpu);
    let enc = tch::no_grad(|| vae.snapshot());
    let post = enc.forward(&x);
    let mu = post.mean.shallow_clone();
    assert_eq!(
        vals(&enc.latent(&x, LatentInput::Mean)),
        vals(&mu),
        "mean is the posterior mean"
    );
    let draws = enc.latent(&x.repeat([1000, 1, 1, 1]), LatentInput::Sample);
    let (m, s) = (
        vals(&draws.mean_dim([0i64].as_slice(), false, Kind::Float)),
        vals(&draws.std_dim([0i64].as_slice(), true, false)),
    );
    let (mu, sd) = (vals(&mu), vals(&(&post.log_var * 0.5).exp()));
    for i in 0..32 {
        assert!(
            (m[i] - mu[i]).abs() < 0.1 * sd[i],
            "dim {i}: mean {} vs μ {}",
            m[i],
            mu[i]
        );
        assert!(
            (s[i] / sd[i] - 1.0).abs() < 0.1,
            "dim {i}: std {} vs σ {}",
            s[i],
            sd[i]
        );
    }
}

/// `vae_loss = "released"` on one batch is the paper loss's reconstruction divided by the
/// pixels per image plus β · its KL divided by L (same noise), summed over the batch's parts;
/// and it scores the decoding against the target it is given (the uncropped frame).
#[test]
fn released_vae_loss_is_per_pixel_and_per_dimension_means_summed_over_parts() {
    let _g = TORCH_RNG.lock().unwrap();
    tch::manual_seed(6);
    let l = 32;
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), l);
    let bytes: Vec<u8> = (0..4).flat_map(|i| frame(8 * i, 40 - 8 * i)).collect();
    let x = bee::models::images_to_tensor(&bytes, 4, 64, 64, Device::Cpu);
    let beta = 0.5;
    tch::manual_seed(9);
    let paper = vae.loss(&x, beta);
    tch::manual_seed(9);
    let one = vae.released_loss(&x, &x, &[4], beta);
    let pixels = (3 * 64 * 64) as f64;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-4 * b.abs().max(1e-6);
    assert!(
        close(one.recon, paper.recon / pixels),
        "{} vs {}",
        one.recon,
        paper.recon / pixels
    );
    assert!(
        close(one.kl, paper.kl / l as f64),
        "{} vs {}",
        one.kl,
        paper.kl / l as f64
    );
    let total = vals(&one.total)[0];
    assert!(close(total, one.recon + beta * one.kl));
    // Two parts of two: each part's means, summed (the agent batch and the example batch).
    tch::manual_seed(9);
    let two = vae.released_loss(&x, &x, &[2, 2], beta);
    tch::manual_seed(9);
    let (recon_x, _) = {
        let post = vae.encode(&x);
        let z = &post.mean + (&post.log_var * 0.5).exp() * post.mean.randn_like();
        (vae.decode(&z), ())
    };
    let se = (recon_x - &x).square();
    let want = vals(&se.narrow(0, 0, 2).mean(Kind::Float))[0]
        + vals(&se.narrow(0, 2, 2).mean(Kind::Float))[0];
    assert!(close(two.recon, want), "{} vs {want}", two.recon);
    // Another target gives another error.
    tch::manual_seed(9);
    let shifted = vae.released_loss(&x, &(x.flip([3])), &[4], beta);
    assert!((shifted.recon - one.recon).abs() > 1e-6);
}

/// Settings that contradict a released variant are refused with a message naming both.
#[test]
fn conflicting_released_settings_are_refused() {
    let base = BeeConfig::preset(Preset::Tiny);
    let err = BeeConfig {
        discriminator_loss: DiscriminatorLoss::Released,
        mixup_weight: Some(0.1),
        ..base.clone()
    }
    .validate()
    .unwrap_err();
    assert!(
        err.contains("mixup_weight") && err.contains("released"),
        "{err}"
    );
    let err = BeeConfig {
        smm_variant: SmmVariant::Released,
        smm_example_weight: Some(1.0),
        ..base.clone()
    }
    .validate()
    .unwrap_err();
    assert!(
        err.contains("smm_example_weight") && err.contains("1000"),
        "{err}"
    );
    let ok = BeeConfig {
        smm_variant: SmmVariant::Released,
        smm_example_weight: Some(1000.0),
        vae_loss: VaeLossKind::Released,
        latent_input: LatentInput::Sample,
        ..base.clone()
    };
    ok.validate().unwrap();
    assert_eq!(ok.smm_weight(), 1000.0);
    assert_eq!(base.smm_weight(), 1.0);
    assert_eq!(
        BeeConfig {
            smm_variant: SmmVariant::Released,
            ..base
        }
        .smm_weight(),
        1000.0
    );
}

/// Every released option together trains and plans end to end.
#[test]
fn all_released_options_train_and_plan() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    for method in [Method::Bee, Method::Smm] {
        let cfg = BeeConfig {
            method,
            warmup_episodes: 0,
            smm_variant: SmmVariant::Released,
            discriminator_loss: DiscriminatorLoss::Released,
            latent_input: LatentInput::Sample,
            vae_loss: VaeLossKind::Released,
            ..BeeConfig::preset(Preset::Tiny)
        };
        let mut ex = Explorer::new(cfg, (64, 64), 5, examples(), 3).unwrap();
        let s = ex.train(&replay, 3);
        let vae = s.vae_loss.unwrap();
        assert!(
            vae.is_finite() && vae < 10.0,
            "{method:?}: per-pixel VAE loss {vae}"
        );
        assert!(s.reward_loss.unwrap().is_finite());
        let plan = ex.plan(&frame(20, 20), 1);
        assert!(plan.iter().all(|a| (-1.0..=1.0).contains(a)));
        let ep = episode(&mut rng, 5);
        let r = ex.transition_rewards(&ep.frames, &ep.actions);
        assert!(r.len() == 5 && r.iter().all(|v| v.is_finite()));
    }
}
