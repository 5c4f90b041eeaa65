//! Numeric checks of the networks against independent computations.

use bee::models::discriminator::{mixup_bce, Discriminator};
use bee::models::dynamics::{Dynamics, DynamicsKind};
use bee::models::spectral::SnLinear;
use bee::models::stack::DynamicsStack;
use bee::models::vae::Vae;
use bee::optim::Adam;
use tch::nn::{self, OptimizerConfig, VarStore};
use tch::{Device, Kind, Tensor};

fn f(t: &Tensor) -> f64 {
    f64::try_from(t).unwrap()
}

#[test]
fn dynamics_gradient_matches_finite_differences() {
    tch::manual_seed(1);
    for kind in [DynamicsKind::Mlp, DynamicsKind::Lstm] {
        let mut vs = VarStore::new(Device::Cpu);
        let net = Dynamics::new(vs.root(), kind, 4, 2, 8);
        vs.double();
        let z = Tensor::randn([3, 4, 4], (Kind::Double, Device::Cpu));
        let a = Tensor::randn([3, 3, 2], (Kind::Double, Device::Cpu));
        let loss = net.loss(&z, &a);
        loss.backward();
        let vars = vs.variables();
        let (name, w) = vars
            .iter()
            .find(|(n, _)| n.as_str() == "fc0.weight")
            .unwrap();
        let g = w.grad();
        for idx in [0i64, 5, 11] {
            let flat = w.view([-1]);
            let orig = flat.double_value(&[idx]);
            let eps = 1e-6;
            let eval = |v: f64| {
                tch::no_grad(|| {
                    let _ = flat.get(idx).fill_(v);
                });
                tch::no_grad(|| f(&net.loss(&z, &a)))
            };
            let up = eval(orig + eps);
            let down = eval(orig - eps);
            eval(orig);
            let fd = (up - down) / (2.0 * eps);
            let ad = g.view([-1]).double_value(&[idx]);
            assert!(
                (fd - ad).abs() < 1e-6 * (1.0 + ad.abs()),
                "{kind:?} {name}[{idx}]: finite diff {fd} vs autograd {ad}"
            );
        }
    }
}

#[test]
fn spectral_norm_bounds_the_largest_singular_value_near_one() {
    tch::manual_seed(2);
    let vs = VarStore::new(Device::Cpu);
    let l = SnLinear::new(vs.root(), 40, 30);
    // Scale the raw weight far from norm 1: normalisation must undo it.
    tch::no_grad(|| {
        let _ = l.weight.shallow_clone().g_mul_scalar_(25.0);
    });
    let x = Tensor::randn([8, 40], (Kind::Float, Device::Cpu));
    for _ in 0..50 {
        let _ = l.forward(&x, true);
    }
    let s = l.normalized_spectral_norm();
    assert!(
        (s - 1.0).abs() < 0.05,
        "σ_max of the normalised weight is {s}"
    );
    // And the raw weight really is large, so the test is not trivial.
    let (_, raw, _) = l.weight.svd(true, false);
    assert!(raw.double_value(&[0]) > 5.0);
}

#[test]
fn our_adam_matches_libtorch_adam() {
    // Fixed values, not libtorch's generator: it is global to the test binary, and the tests
    // run side by side, so a seed here would not make the two runs draw the same numbers.
    let fixed =
        |n: usize, k: f32| -> Vec<f32> { (0..n).map(|i| ((i as f32 + 1.0) * k).sin()).collect() };
    let run = |ours: bool| {
        let vs = VarStore::new(Device::Cpu);
        let lin = nn::linear(vs.root(), 6, 1, Default::default());
        tch::no_grad(|| {
            lin.ws
                .shallow_clone()
                .copy_(&Tensor::from_slice(&fixed(6, 0.7)).view([1, 6]));
            if let Some(b) = &lin.bs {
                b.shallow_clone().copy_(&Tensor::from_slice(&[0.1f32]));
            }
        });
        let x = Tensor::from_slice(&fixed(16 * 6, 1.3)).view([16, 6]);
        let y = Tensor::from_slice(&fixed(16, 2.9)).view([16, 1]);
        let loss_fn = || x.apply(&lin).mse_loss(&y, tch::Reduction::Mean);
        if ours {
            let mut opt = Adam::new(&vs, 1e-2);
            for _ in 0..20 {
                opt.backward_step(&loss_fn());
            }
        } else {
            let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
            for _ in 0..20 {
                opt.backward_step(&loss_fn());
            }
        }
        Vec::<f32>::try_from(lin.ws.flatten(0, -1)).unwrap()
    };
    let (a, b) = (run(true), run(false));
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "ours {a:?} vs libtorch {b:?}");
    }
}

#[test]
fn adam_state_round_trips() {
    tch::manual_seed(4);
    let vs = VarStore::new(Device::Cpu);
    let lin = nn::linear(vs.root(), 3, 1, Default::default());
    let mut opt = Adam::new(&vs, 1e-2);
    let x = Tensor::randn([4, 3], (Kind::Float, Device::Cpu));
    opt.backward_step(&x.apply(&lin).sum(Kind::Float));
    let mut other = Adam::new(&vs, 1e-2);
    other.load_state(opt.state()).unwrap();
    assert_eq!(other.steps(), 1);
    // A state from another network is refused, not silently accepted.
    let vs2 = VarStore::new(Device::Cpu);
    let _l2 = nn::linear(vs2.root(), 5, 2, Default::default());
    assert!(Adam::new(&vs2, 1e-2).load_state(opt.state()).is_err());
}

/// A parameter that a step's loss did not reach has taken fewer steps (its bias correction
/// differs); a restored optimizer continues exactly as the original does.
#[test]
fn restored_adam_continues_bit_identically_after_a_step_that_skipped_a_parameter() {
    tch::manual_seed(6);
    let vs = VarStore::new(Device::Cpu);
    let a = nn::linear(vs.root() / "a", 3, 1, Default::default());
    let b = nn::linear(vs.root() / "b", 3, 1, Default::default());
    let x = Tensor::randn([4, 3], (Kind::Float, Device::Cpu));
    let both = |a: &nn::Linear, b: &nn::Linear| (x.apply(a) + x.apply(b)).square().sum(Kind::Float);
    let mut opt = Adam::new(&vs, 1e-2);
    opt.backward_step(&both(&a, &b));
    opt.backward_step(&x.apply(&a).square().sum(Kind::Float)); // b takes no step
    let mut vs2 = VarStore::new(Device::Cpu);
    let a2 = nn::linear(vs2.root() / "a", 3, 1, Default::default());
    let b2 = nn::linear(vs2.root() / "b", 3, 1, Default::default());
    vs2.copy(&vs).unwrap();
    let mut opt2 = Adam::new(&vs2, 1e-2);
    opt2.load_state(opt.state()).unwrap();
    opt.backward_step(&both(&a, &b));
    opt2.backward_step(&both(&a2, &b2));
    for (name, t) in vs.variables() {
        let t2 = &vs2.variables()[&name];
        assert!(t.equal(t2), "{name} differs after the restored step");
    }
}

#[test]
fn discriminator_learns_to_separate_example_from_agent_latents() {
    tch::manual_seed(5);
    let vs = VarStore::new(Device::Cpu);
    let d = Discriminator::new(vs.root(), 16);
    let mut opt = Adam::new(&vs, 1e-3);
    let shift = Tensor::ones([16], (Kind::Float, Device::Cpu)) * 0.8;
    let pos = Tensor::randn([64, 16], (Kind::Float, Device::Cpu)) + &shift;
    let neg = Tensor::randn([64, 16], (Kind::Float, Device::Cpu)) - &shift;
    let z = Tensor::cat(&[&pos, &neg], 0);
    let y = Tensor::cat(
        &[
            Tensor::ones([64], (Kind::Float, Device::Cpu)),
            Tensor::zeros([64], (Kind::Float, Device::Cpu)),
        ],
        0,
    );
    for _ in 0..300 {
        let lam = bee::augment::mixup_lambda(128, 1.0, Device::Cpu);
        opt.backward_step(&mixup_bce(&d, &z, &y, &lam));
    }
    // Held-out latents from the same two distributions.
    let tp = d
        .logits(
            &(Tensor::randn([200, 16], (Kind::Float, Device::Cpu)) + &shift),
            false,
        )
        .sigmoid();
    let tn = d
        .logits(
            &(Tensor::randn([200, 16], (Kind::Float, Device::Cpu)) - &shift),
            false,
        )
        .sigmoid();
    let acc = (f(&tp.gt(0.5).to_kind(Kind::Float).mean(Kind::Float))
        + f(&tn.lt(0.5).to_kind(Kind::Float).mean(Kind::Float)))
        / 2.0;
    assert!(acc > 0.9, "held-out accuracy {acc}");
}

#[test]
fn vae_has_the_papers_shapes_and_its_loss_falls() {
    tch::manual_seed(6);
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), 256);
    // Fixed frames: a bright square at different places on a dark background.
    let x = Tensor::zeros([8, 3, 64, 64], (Kind::Float, Device::Cpu)) + 0.1;
    for i in 0..8 {
        let _ = x
            .get(i)
            .narrow(1, 4 + 6 * i, 12)
            .narrow(2, 8 + 4 * i, 12)
            .fill_(0.9);
    }
    let post = vae.encode(&x);
    assert_eq!(post.mean.size(), [8, 256]);
    assert_eq!(post.std.size(), [8, 256]);
    assert_eq!(vae.decode(&post.mean).size(), [8, 3, 64, 64]);
    let mut opt = Adam::new(&vs, 1e-3);
    let first = vae.loss(&x, 1e-3).recon;
    for _ in 0..40 {
        let l = vae.loss(&x, 1e-3);
        opt.backward_step(&l.total);
    }
    let last = vae.loss(&x, 1e-3).recon;
    assert!(last < first * 0.5, "reconstruction error {first} -> {last}");
}

/// The health probe sees a live encoder as live, and a layer killed by a large negative bias
/// (what Adam does to one, slowly) as dead: nothing after it depends on the frame.
#[test]
fn relu_activity_tells_a_dead_encoder_layer_from_a_live_one() {
    tch::manual_seed(7);
    let vs = VarStore::new(Device::Cpu);
    let vae = Vae::new(vs.root(), 256);
    let x = Tensor::rand([6, 3, 64, 64], (Kind::Float, Device::Cpu));
    let (live, mean) = vae.encoder().relu_activity(&x);
    assert_eq!(mean.size(), [6, 256]);
    assert_eq!(live.len(), 9, "eight convolutions and enc_fc1");
    assert!(live.iter().all(|a| (0.05..0.95).contains(a)), "{live:?}");
    let spread = |vae: &Vae| {
        f(&vae
            .embed(&x)
            .std_dim([0i64].as_slice(), false, false)
            .mean(Kind::Float))
    };
    assert!(spread(&vae) > 0.0);
    let bias = vs.variables()["enc1.bias"].shallow_clone();
    tch::no_grad(|| {
        let _ = bias.shallow_clone().fill_(-1e3);
    });
    let (dead, _) = vae.encoder().relu_activity(&x);
    assert_eq!(dead[1], 0.0, "{dead:?}");
    // Identical inputs to every later layer: the same mean for every frame, up to kernel
    // rounding across batch rows.
    let dead_spread = spread(&vae);
    assert!(
        dead_spread < 1e-5,
        "every frame gets the same posterior mean: {dead_spread}"
    );
}

/// The plan's batched rollout (one `baddbmm` per layer over the ensemble, the LSTM cell's
/// pointwise half fused in C++) predicts what each model's own eager rollout predicts.
#[test]
fn stacked_rollout_matches_each_models_own_rollout() {
    tch::manual_seed(4);
    let vs = VarStore::new(Device::Cpu);
    let (latent, action, hidden) = (16, 3, 32);
    let models: Vec<Dynamics> = (0..3)
        .map(|i| {
            Dynamics::new(
                vs.root() / format!("m{i}"),
                DynamicsKind::Lstm,
                latent,
                action,
                hidden,
            )
        })
        .collect();
    let refs: Vec<&Dynamics> = models.iter().collect();
    // Large inputs drive the gates into saturation too (sigmoid → 0 or 1, tanh → ±1).
    let z0 = Tensor::randn([1, latent], (Kind::Float, Device::Cpu)) * 3.0;
    let actions = Tensor::randn([50, 7, action], (Kind::Float, Device::Cpu)) * 3.0;
    let want = tch::no_grad(|| {
        Tensor::stack(
            &models
                .iter()
                .map(|m| m.rollout(&z0.expand([50, latent], false), &actions))
                .collect::<Vec<_>>(),
            0,
        )
    });
    let got = DynamicsStack::new(&refs, Kind::Float).rollout(&z0, &actions);
    assert_eq!(got.size(), [3, 50, 7, latent]);
    let err = f(&(&got - &want).abs().max());
    assert!(err < 1e-4, "fp32 stacked rollout differs by {err}");
    let bf = DynamicsStack::new(&refs, Kind::BFloat16).rollout(&z0, &actions);
    assert_eq!(bf.kind(), Kind::BFloat16);
    let rel = f(&((bf.to_kind(Kind::Float) - &want).norm() / want.norm()));
    // bf16 rounds every matmul input to 8 significant bits over 7 steps of 5 layers.
    assert!(
        rel < 0.03,
        "bf16 stacked rollout differs by {rel} (relative)"
    );
}
