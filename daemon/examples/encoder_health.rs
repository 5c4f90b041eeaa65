//! Diagnostic: replay a dataset's first episodes through the image VAE's online training (20
//! steps per episode, 32 agent frames drawn from the episodes so far plus 32 examples, as a
//! run's warm-up trains it) and print the encoder's health as it goes: the fraction of positive
//! ReLU outputs in each layer, and how much the posterior mean varies over frames and examples.
//! `cargo run --release -p daemon --example encoder_health -- DATA_DIR DATASET EXAMPLES_DIR EPISODES INIT LOSS [LR] [SEED]`
//! with INIT `tch` (this crate's default initialisation) or `torch` (PyTorch's), LOSS `paper` or `released`.
use rand::{Rng, SeedableRng};
use schema::{DatasetReader, VersionSel};
use tch::{Device, Kind, Tensor};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (data, ds, exdir) = (&a[1], &a[2], &a[3]);
    let episodes: usize = a[4].parse().unwrap();
    let init = a[5].as_str();
    let loss: bee::config::VaeLossKind = match a[6].as_str() {
        "paper" => bee::config::VaeLossKind::Paper,
        _ => bee::config::VaeLossKind::Released,
    };
    let lr: f64 = a.get(7).map_or(1e-3, |s| s.parse().unwrap());
    let seed: u64 = a.get(8).map_or(0, |s| s.parse().unwrap());
    tch::set_num_threads(1);
    tch::manual_seed(seed as i64);
    let fl = 64 * 64 * 3;
    let mut names: Vec<_> = std::fs::read_dir(exdir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    let mut ex = Vec::new();
    for p in &names {
        ex.extend(
            schema::image::decode_any_png(&std::fs::read(p).unwrap())
                .unwrap()
                .0,
        );
    }
    let n_ex = ex.len() / fl;
    let r = DatasetReader::open(std::path::Path::new(data), ds, VersionSel::Current).unwrap();
    let eps: Vec<Vec<u8>> = r
        .episodes()
        .iter()
        .take(episodes)
        .map(|e| {
            r.episode_steps(e.episode_index)
                .unwrap()
                .into_iter()
                .flat_map(|s| s.image)
                .collect()
        })
        .collect();
    let cfg = bee::BeeConfig {
        lr,
        ..bee::BeeConfig::default()
    };
    let mut world = bee::world::WorldModel::new(&cfg, Device::Cpu, Kind::Float, (64, 64), 5, 1);
    if init == "torch" {
        world.image.vae.net.reset_torch_default();
    }
    // A fixed probe set: 50 examples and one frame in ten of the last episode's.
    let probe_frames: Vec<u8> = eps
        .last()
        .unwrap()
        .chunks(fl)
        .step_by(5)
        .flatten()
        .copied()
        .collect();
    let n_pf = probe_frames.len() / fl;
    let probe_ex = &ex[..50.min(n_ex) * fl];
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let std_over = |z: &Tensor| {
        f64::try_from(z.std_dim([0i64].as_slice(), false, false).mean(Kind::Float)).unwrap()
    };
    println!(
        "episode,vae_loss,{},frame_spread,example_spread,centroid_gap",
        (0..9)
            .map(|i| if i < 8 {
                format!("enc{i}")
            } else {
                "fc1".into()
            })
            .collect::<Vec<_>>()
            .join(",")
    );
    for k in 0..episodes {
        let mut losses = 0.0;
        for _ in 0..cfg.updates_per_episode {
            let mut agent = Vec::with_capacity(32 * fl);
            for _ in 0..32 {
                let e = &eps[rng.gen_range(0..=k)];
                let i = rng.gen_range(0..e.len() / fl);
                agent.extend_from_slice(&e[i * fl..(i + 1) * fl]);
            }
            let mut exb = Vec::with_capacity(32 * fl);
            for _ in 0..32 {
                let i = rng.gen_range(0..n_ex);
                exb.extend_from_slice(&ex[i * fl..(i + 1) * fl]);
            }
            losses += world
                .image
                .step(&agent, Some(&exb), cfg.crop_pad, cfg.vae_beta, loss);
        }
        if k % 5 == 4 || k < 5 {
            let enc = tch::no_grad(|| world.image.vae.net.encoder());
            let xf = world.image.frames(&probe_frames, n_pf);
            let (act, zf) = enc.relu_activity(&xf);
            let zx = world.image.embed(probe_ex, probe_ex.len() / fl);
            let gap = f64::try_from(
                (zx.mean_dim([0i64].as_slice(), false, Kind::Float)
                    - zf.mean_dim([0i64].as_slice(), false, Kind::Float))
                .norm(),
            )
            .unwrap();
            println!(
                "{k},{:.1},{},{:.4},{:.4},{:.4}",
                losses / cfg.updates_per_episode as f64,
                act.iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(","),
                std_over(&zf),
                std_over(&zx),
                gap
            );
        }
    }
}
