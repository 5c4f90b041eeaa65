//! The encoder ablation's replay: a dataset's first episodes through the image VAE's online
//! training alone (U = 20 steps per episode, 32 agent frames drawn from the episodes so far plus
//! 32 examples, as a run's warm-up trains it), printing the encoder's health (`bee::probe`) on a
//! fixed probe set every few episodes as CSV.
//!
//! ```text
//! cargo run --release -p daemon --example encoder_health -- \
//!     DATA DATASET EXAMPLES_DIR EPISODES ARM [--seed S] [--lr LR] [--bf16] [--every K]
//! ```
//!
//! ARM is one of the ablation's arms (A0 … A11, see `arm`) or a TOML fragment of `[bee]`
//! settings, e.g. `'vae_posterior = "sigma"'`. The probe set is the first 50 examples and every
//! tenth frame of the first ten episodes, the same for every arm and seed.
use anyhow::{bail, Context, Result};
use bee::probe::{EncoderReport, ProbeSet};
use rand::{Rng, SeedableRng};
use schema::{DatasetReader, VersionSel};
use tch::{Device, Kind};

/// Arm A9's recipe: the paper loss per pixel, σ starting at 0.1.
const A9: &str = "vae_loss = \"paper_per_pixel\"\nvae_init_sigma = 0.1";

/// The paper's rate for the VAE, which every arm but A10 names (A10 is the default since Round 7).
const PAPER_VAE_LR: &str = "vae_lr = 1e-3";

/// The `[bee]` settings of each named arm (docs/results/encoder/README.md). Each names its loss
/// and the VAE's rate, so that an arm means the same whatever the preset's defaults are (A10,
/// the default since Round 7, is the only one at 3e-4).
fn arm(name: &str) -> String {
    let own = match name {
        "A0" => "vae_loss = \"paper\"",
        "A1" => "vae_loss = \"paper\"\nvae_posterior = \"sigma\"\nvae_init = \"torch\"",
        "A2" => "vae_loss = \"paper\"\nvae_posterior = \"sigma\"",
        "A3" => "vae_loss = \"paper\"\nvae_posterior = \"bounded_log_var\"\nvae_init = \"torch\"",
        "A4" => "vae_loss = \"released\"",
        "A5" => "vae_loss = \"paper_per_pixel\"",
        "A6" => {
            "vae_posterior = \"sigma\"\nvae_init = \"torch\"\nvae_loss = \"released\"\n\
             vae_decoder_last_relu = false\ncrop_offsets = \"per_batch\""
        }
        "A7" => "vae_loss = \"paper_per_pixel\"\nvae_posterior = \"sigma\"\nvae_init = \"torch\"",
        "A8" => "vae_loss = \"paper_per_pixel\"\nvae_decoder_last_relu = false",
        "A9" => return format!("{A9}\n{PAPER_VAE_LR}"),
        // Round 4: one change each to A9.
        "A10" => return format!("{A9}\nvae_lr = 3e-4"),
        "A11" => return format!("{A9}\n{PAPER_VAE_LR}\ncrop_offsets = \"per_batch\""),
        other => return other.into(),
    };
    // Every arm before A9 leaves σ where the initialisation puts it, whatever the default.
    format!("{own}\nvae_init_sigma = 0.0\n{PAPER_VAE_LR}")
}

fn main() -> Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() < 5 {
        bail!("usage: encoder_health DATA DATASET EXAMPLES_DIR EPISODES ARM [--seed S] [--lr LR] [--bf16] [--every K]");
    }
    let (data, ds, exdir) = (&a[0], &a[1], &a[2]);
    let episodes: usize = a[3].parse().context("EPISODES")?;
    let flag = |name: &str| a.iter().position(|x| x == name).map(|i| a[i + 1].clone());
    let seed: u64 = flag("--seed").map_or(Ok(0), |s| s.parse())?;
    let every: usize = flag("--every").map_or(Ok(5), |s| s.parse())?;
    let bf16 = a.iter().any(|x| x == "--bf16");
    let mut cfg: bee::BeeConfig =
        toml::from_str(&arm(&a[4])).with_context(|| format!("arm {:?}", a[4]))?;
    if let Some(lr) = flag("--lr") {
        cfg.vae_lr = Some(lr.parse().context("--lr")?);
    }
    tch::set_num_threads(1);
    tch::manual_seed(seed as i64);
    let fl = 64 * 64 * 3;
    let mut names: Vec<_> = std::fs::read_dir(exdir)
        .with_context(|| format!("examples folder {exdir}"))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()?;
    names.sort();
    let mut ex = Vec::new();
    for p in &names {
        let png = std::fs::read(p)?;
        ex.extend(
            schema::image::decode_any_png(&png)
                .map_err(anyhow::Error::msg)?
                .0,
        );
    }
    let n_ex = ex.len() / fl;
    let r = DatasetReader::open(std::path::Path::new(data), ds, VersionSel::Current)?;
    let eps: Vec<Vec<u8>> = r
        .episodes()
        .iter()
        .take(episodes)
        .map(|e| {
            Ok(r.episode_steps(e.episode_index)?
                .into_iter()
                .flat_map(|s| s.image)
                .collect())
        })
        .collect::<Result<_>>()?;
    if eps.len() < episodes {
        bail!("{ds} has {} episodes, {episodes} asked for", eps.len());
    }
    let kind = if bf16 { Kind::BFloat16 } else { Kind::Float };
    let mut world = bee::world::WorldModel::new(&cfg, Device::Cpu, kind, (64, 64), 5, 1);
    let warmup: Vec<u8> = eps.iter().take(10).flatten().copied().collect();
    let probe = ProbeSet::new(&ex, &warmup, fl, 50, 10, 200);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let layers = (0..9).map(|i| match i {
        8 => "fc1".to_string(),
        _ => format!("enc{i}"),
    });
    let cols: Vec<String> = layers
        .clone()
        .map(|l| format!("ch_{l}"))
        .chain(layers.map(|l| format!("el_{l}")))
        .collect();
    println!(
        "episode,vae_loss,{},mean_sigma,example_spread,frame_spread,centroid_gap,alive,alive_snr",
        cols.join(",")
    );
    let step = cfg.vae_step();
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
            losses += world.image.step(&agent, Some(&exb), step);
        }
        if k % every == every - 1 || k < 5 {
            let enc = tch::no_grad(|| world.image.vae.net.encoder());
            let rep = EncoderReport::measure(&enc, &world.image.format, &probe);
            let f = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{x:.4}"))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            println!(
                "{k},{:.4},{},{},{:.4},{:.4},{:.4},{:.4},{},{}",
                losses / cfg.updates_per_episode as f64,
                f(&rep.channel_fractions),
                f(&rep.element_fractions),
                rep.mean_sigma,
                rep.example_spread,
                rep.frame_spread,
                rep.centroid_gap,
                rep.alive_by_spread() as u8,
                rep.alive() as u8
            );
        }
    }
    Ok(())
}
