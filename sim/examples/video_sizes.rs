//! What the camera costs in a version with and without video, at the sim's 64×64 and at a
//! camera's 640×480: the same random drawer episodes (rendered by MuJoCo at each size) written
//! to one dataset per `video` setting, then bytes per episode (data files + videos), the worst
//! and mean PSNR of beed's reader against the recorded frames, and the cut's wall time.
//!
//! `cargo run --release -p sim --example video_sizes -- --out docs/results/video/beed-writer.csv`
//! Options: `--episodes N` (default 3), `--length T` (default 20), `--domain D` (drawer).

use schema::{
    Dataset, DatasetReader, Episode, EpisodeMeta, Provenance, Step, VersionSel, VideoCodec,
    WriterInfo,
};
use sim::{Env, SimConfig, TabletopEnv};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `episodes` random episodes of `length` steps rendered at `w × h`.
fn episodes(
    domain: &str,
    w: u32,
    h: u32,
    n: usize,
    length: usize,
) -> Result<(schema::EnvSpec, Vec<Episode>), Box<dyn std::error::Error>> {
    let mut cfg = SimConfig::default();
    cfg.image.width = w;
    cfg.image.height = h;
    let mut env = TabletopEnv::new(domain, &cfg)?;
    let spec = env.spec();
    let mut rng = sim::rng::SplitMix64::new(7);
    let mut out = Vec::new();
    for k in 0..n {
        let mut obs = env.reset(k as u64)?;
        let mut steps = Vec::new();
        for t in 0..length {
            let action: Vec<f32> = (0..5).map(|_| rng.range(-1.0, 1.0) as f32).collect();
            let r = env.step(&action)?;
            steps.push(Step {
                image: std::mem::take(&mut obs.image),
                state: std::mem::take(&mut obs.state),
                env_state: std::mem::take(&mut obs.env_state),
                action,
                reward: 0.0,
                timestamp: t as f32 / spec.fps as f32,
                extras: r.extras.into_iter().collect(),
            });
            obs = r.obs;
        }
        out.push(Episode {
            meta: EpisodeMeta {
                uuid: uuid::Uuid::from_u64_pair(0x5e5, (w as u64) << 32 | k as u64),
                run_id: "video-sizes".into(),
                method: "random".into(),
                domain: domain.into(),
                task: format!("explore the {domain}"),
                seed: k as u64,
                run_episode_index: k as u64,
                interaction: None,
                truncation: None,
                start_unix_ns: 0,
                policy: None,
            },
            steps,
            final_observation: None,
        });
    }
    Ok((spec, out))
}

fn bytes_under(dir: &Path, sub: &str) -> u64 {
    fn walk(p: &Path) -> u64 {
        std::fs::read_dir(p).map_or(0, |it| {
            it.flatten()
                .map(|e| {
                    let m = e.metadata().unwrap();
                    if m.is_dir() {
                        walk(&e.path())
                    } else {
                        m.len()
                    }
                })
                .sum()
        })
    }
    walk(&dir.join(sub))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut out, mut n, mut length, mut domain) =
        (None::<PathBuf>, 3usize, 20usize, "drawer".to_string());
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--out" => out = Some(val()?.into()),
            "--episodes" => n = val()?.parse()?,
            "--length" => length = val()?.parse()?,
            "--domain" => domain = val()?,
            _ => return Err(format!("unknown argument {a}; see the file's doc comment").into()),
        }
    }
    let mut rows = vec!["width,height,video,episodes,frames_per_episode,data_bytes_per_episode,video_bytes_per_episode,total_bytes_per_episode,psnr_min_db,psnr_mean_db,cut_s".to_string()];
    for (w, h) in [(64u32, 64u32), (640, 480)] {
        let (spec, eps) = episodes(&domain, w, h, n, length)?;
        for video in [None, Some(VideoCodec::H264), Some(VideoCodec::Av1)] {
            let root = tempfile::tempdir()?;
            let info = WriterInfo::new("video_sizes", env!("CARGO_PKG_VERSION")).with_video(video);
            let mut wr = Dataset::create_or_open(root.path(), "d", &spec, info)?;
            for e in &eps {
                wr.commit_episode(e)?;
            }
            let t0 = Instant::now();
            wr.cut_version(Provenance::default())?;
            let cut_s = t0.elapsed().as_secs_f64();
            let r = DatasetReader::open(root.path(), "d", VersionSel::Current)?;
            let (mut worst, mut sum, mut count) = (f64::INFINITY, 0.0, 0);
            let il = spec.image_len();
            for (i, e) in eps.iter().enumerate() {
                let win = r.window(i as u64, 0, e.len())?;
                for (t, s) in e.steps.iter().enumerate() {
                    let p = schema::image::psnr_db(&win.images[t * il..(t + 1) * il], &s.image);
                    worst = worst.min(p);
                    sum += p;
                    count += 1;
                }
            }
            let vdir = r.version_dir();
            let per = |b: u64| b / n as u64;
            let (data, vids) = (
                per(bytes_under(vdir, "data")),
                per(bytes_under(vdir, "videos")),
            );
            let name = video.map_or("off", VideoCodec::name);
            let fmt_db = |x: f64| {
                if x.is_finite() {
                    format!("{x:.1}")
                } else {
                    "inf".into()
                }
            };
            let row = format!(
                "{w},{h},{name},{n},{length},{data},{vids},{},{},{},{cut_s:.2}",
                data + vids,
                fmt_db(worst),
                fmt_db(sum / count as f64)
            );
            eprintln!("{row}");
            rows.push(row);
        }
    }
    let text = rows.join("\n") + "\n";
    match out {
        Some(p) => std::fs::File::create(&p)?.write_all(text.as_bytes())?,
        None => print!("{text}"),
    }
    Ok(())
}
