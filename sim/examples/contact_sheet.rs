//! Writes a PNG contact sheet of one domain, enlarged: row 1 the initial frame and frames of a
//! random episode, rows 2–3 generated example states, row 4 the domain's downstream goals.
//!
//! `cargo run --release -p sim --example contact_sheet -- --domain door --out /tmp/door.png`
//! Options: `--scale N` (default 4), `--seed S`, `--size PX` (image size, default 64),
//! `--config FILE.toml`, `--example-style paper|released`.

use sim::{DownstreamTask, Env, Frame, SimConfig, TabletopEnv};
use std::path::PathBuf;

const COLS: usize = 8;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut domain = "blocks".to_string();
    let mut out = PathBuf::from("contact_sheet.png");
    let (mut scale, mut seed, mut size) = (4usize, 0u64, 64u32);
    let mut cfg = SimConfig::default();
    let mut style = sim::examples::ExampleStyle::Paper;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--domain" => domain = val()?,
            "--out" => out = val()?.into(),
            "--scale" => scale = val()?.parse()?,
            "--seed" => seed = val()?.parse()?,
            "--size" => size = val()?.parse()?,
            "--example-style" => style = val()?.parse()?,
            "--config" => cfg = SimConfig::from_toml_str(&std::fs::read_to_string(val()?)?)?,
            _ => return Err(format!("unknown argument {a}; see the file's doc comment").into()),
        }
    }
    cfg.image.width = size;
    cfg.image.height = size;
    let mut env = TabletopEnv::new(&domain, &cfg)?;
    let s = size as usize;
    let frame = |img: Vec<u8>| Frame {
        width: s,
        height: s,
        rgb: img,
    };

    let mut tiles = vec![frame(env.reset(seed)?.image)];
    let mut rng = sim::rng::SplitMix64::new(seed);
    let mut tracker = env.interaction_tracker();
    for t in 0..49 {
        let a: Vec<f32> = (0..5).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let r = env.step(&a)?;
        tracker.observe(&env.task_state());
        if t % 7 == 6 {
            tiles.push(frame(r.obs.image));
        }
    }
    eprintln!(
        "random episode: interaction {} (best {:.3} m)",
        tracker.interacted(),
        tracker.best_m()
    );
    tiles.truncate(COLS);
    while tiles.len() < COLS {
        tiles.push(frame(vec![0; s * s * 3]));
    }
    for ex in env.example_states_in(2 * COLS, seed, style)? {
        tiles.push(ex.frame(s, s));
    }
    let mut goals = Vec::new();
    for task in DownstreamTask::all() {
        let mut tenv = task.make_env(&cfg)?;
        if task.domain == domain {
            goals.push(frame(tenv.goal(&task)?.image));
            eprintln!("goal tile {}: {}", goals.len(), task.name);
        }
    }
    goals.resize(COLS, frame(vec![0; s * s * 3]));
    tiles.extend(goals);
    let sheet = compose(&tiles, s, scale);
    sheet.save_png(&out)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// Lays tiles out `COLS` per row, each enlarged `scale`× (nearest neighbour), 2 px gaps.
fn compose(tiles: &[Frame], s: usize, scale: usize) -> Frame {
    let gap = 2;
    let cell = s * scale + gap;
    let rows = tiles.len().div_ceil(COLS);
    let (w, h) = (COLS * cell, rows * cell);
    let mut rgb = vec![255u8; w * h * 3];
    for (i, t) in tiles.iter().enumerate() {
        let (ox, oy) = ((i % COLS) * cell, (i / COLS) * cell);
        for y in 0..s * scale {
            for x in 0..s * scale {
                let src = ((y / scale) * s + x / scale) * 3;
                let dst = ((oy + y) * w + ox + x) * 3;
                rgb[dst..dst + 3].copy_from_slice(&t.rgb[src..src + 3]);
            }
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
    }
}
