//! Where one episode's learning time goes, part by part, at the paper's sizes (a development
//! aid next to `beed bench episode`): `cargo run --release -p bee --example profile -- [bf16|fp32] [threads]`.

use bee::world::{fit_dynamics, WorldModel};
use bee::{BeeConfig, EpisodeData, Explorer, Precision, Replay};
use rand::{Rng, SeedableRng};
use std::time::Instant;

const FL: usize = 64 * 64 * 3;

fn time(label: &str, reps: usize, mut f: impl FnMut()) {
    f();
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    let ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
    println!("{label:<44} {ms:8.2} ms  (x20 = {:7.1} ms)", ms * 20.0);
}

fn main() {
    let mut args = std::env::args().skip(1);
    let precision: Precision = args.next().unwrap_or("bf16".into()).parse().unwrap();
    let threads: i32 = args.next().map_or(1, |t| t.parse().unwrap());
    tch::set_num_threads(threads);
    let cfg = BeeConfig {
        precision,
        warmup_episodes: 0,
        horizon_curriculum: vec![],
        ..BeeConfig::default()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut noise = |n: usize| (0..n).map(|_| rng.gen::<u8>()).collect::<Vec<u8>>();
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..20 {
        let frames = noise(51 * FL);
        replay.push(EpisodeData {
            frames,
            actions: vec![0.3; 250],
        });
    }
    let agent = noise(32 * FL);
    let ex = noise(32 * FL);
    let examples = noise(100 * FL);
    println!("{} at {threads} thread(s)", precision.as_str());
    let mut world = WorldModel::new(&cfg, tch::Device::Cpu, precision.kind(), (64, 64), 5, 1);
    let both = [agent.clone(), ex.clone()].concat();
    time("crop bytes, 64 frames", 10, || {
        let _ = bee::augment::random_crop_bytes(&both, 64, 64, 64, 4);
    });
    let x = world.image.frames(&both, 64);
    time("frames -> tensor, 64", 10, || {
        let _ = world.image.frames(&both, 64);
    });
    time("VAE loss forward only", 10, || {
        let _ = world.image.vae.net.loss(&x, 1e-3);
    });
    time("VAE encoder forward only (grad on)", 10, || {
        let _ = world.image.vae.net.encode(&x);
    });
    time("VAE decode forward only (grad on)", 10, || {
        let z = tch::Tensor::randn([64, 256], (tch::Kind::Float, tch::Device::Cpu));
        let _ = world.image.vae.net.decode(&z);
    });
    time("VAE loss fwd + backward (no step)", 10, || {
        let l = world.image.vae.net.loss(&x, 1e-3);
        let vars: Vec<tch::Tensor> = world.image.vae.vs.trainable_variables();
        let _ = tch::Tensor::run_backward(&[&l.total], &vars, false, false);
    });
    time("VAE step, 32 + 32 frames", 10, || {
        world
            .image
            .step(&agent, Some(&ex), bee::BeeConfig::default().vae_step());
    });
    let seq = noise(352 * FL);
    let enc = world.image.vae.net.snapshot();
    time("no-grad encode, 352 frames", 10, || {
        let _ = world.image.format.encode(&enc, &seq, 352);
    });
    time("encoder snapshot", 10, || {
        let _ = world.image.vae.net.snapshot();
    });
    let mut r = rand::rngs::StdRng::seed_from_u64(1);
    let batch = replay.sample_sequences(32, 10, &mut r).unwrap();
    time("dynamics fit incl. encode, 32 x 11", 10, || {
        let format = world.image.format;
        fit_dynamics(&mut world.dynamics, &enc, format, &batch, 32, 10, 5);
    });
    let mut explorer = Explorer::new(cfg.clone(), (64, 64), 5, examples, 0).unwrap();
    explorer.train(&replay, 1000);
    let frame = noise(FL);
    time("one plan (1000 x 10, 3 discriminators)", 10, || {
        let _ = explorer.plan(&frame, 1000);
    });
    let models: Vec<&bee::models::dynamics::Dynamics> =
        world.dynamics.iter().map(|d| &d.net).collect();
    let stack = bee::models::stack::DynamicsStack::new(&models, precision.kind());
    let z0 = tch::Tensor::randn([1, 256], (tch::Kind::Float, tch::Device::Cpu));
    let seqs = tch::Tensor::rand([1000, 10, 5], (tch::Kind::Float, tch::Device::Cpu));
    time("  rollout 1000 x 10 (stacked)", 10, || {
        let _ = stack.rollout(&z0, &seqs);
    });
    let preds = stack.rollout(&z0, &seqs).view([10000, 256]);
    let d = bee::models::discriminator::Discriminator::new(
        tch::nn::VarStore::new(tch::Device::Cpu).root(),
        256,
    );
    let dstack = bee::models::stack::DiscriminatorStack::new(&[&d, &d, &d], precision.kind());
    time("  3 discriminators on 10000 latents", 10, || {
        let _ = dstack.probs(&preds);
    });
    time("  embed one frame", 10, || {
        let _ = world.image.embed(&frame, 1);
    });
    time("whole train()", 2, || {
        explorer.train(&replay, 1000);
    });
}
