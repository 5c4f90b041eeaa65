//! Dataset store benchmark: prints the cost of committing 50-step episodes (MCAP + fsync),
//! of cutting a version of 100 episodes, and training-window read throughput (PNG decode
//! included), next to a Python reader (pyarrow + Pillow) doing the same reads on the same files.
//!
//! `cargo run --release -p schema --example dataset_bench [-- --episodes 100 --windows 2000 --horizon 10]`
//! `cargo run --release -p schema --example dataset_bench -- --store s3`: commit and cut against a local
//! S3 server (SeaweedFS `weed mini`, from `scripts/setup.sh --test`) instead of the local disk.
//! The Python peer is `bench/pyarrow_window_read.py`, run through `bench/python` (the venv of
//! `scripts/setup.sh --bench`, or `BEED_BENCH_PYTHON`).

use schema::{
    Dataset, DatasetReader, EnvSpec, Episode, EpisodeMeta, ImageSpec, Provenance, Step, VersionSel,
    WriterInfo,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

fn spec() -> EnvSpec {
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    EnvSpec {
        domain: "drawer".into(),
        image: ImageSpec {
            height: 64,
            width: 64,
            channels: 3,
        },
        state_names: names(&["x", "y", "z", "yaw", "finger"]),
        env_state_names: names(&["slide", "ox", "oy", "oz"]),
        action_names: names(&["vx", "vy", "vz", "yaw_rate", "grip"]),
        action_low: vec![-1.0; 5],
        action_high: vec![1.0; 5],
        fps: 10,
        extras: vec![],
    }
}

/// A 50-step episode whose images look like renders: flat regions, an edge, a little noise.
fn episode(s: &EnvSpec, k: u64, len: usize) -> Episode {
    let mut r = Rng(k.wrapping_mul(0x2545f4914f6cdd1d) | 1);
    let steps = (0..len)
        .map(|t| {
            let mut image = vec![0u8; s.image_len()];
            for y in 0..64usize {
                for x in 0..64usize {
                    let i = (y * 64 + x) * 3;
                    let obj = (x as i64 - 20 - t as i64 / 2).abs() < 8 && (y as i64 - 30).abs() < 6;
                    let base: [u8; 3] = if obj {
                        [200, 40, 40]
                    } else if y > 40 {
                        [120, 100, 80]
                    } else {
                        [180, 180, 190]
                    };
                    for c in 0..3 {
                        image[i + c] = base[c].saturating_add((r.next() % 3) as u8);
                    }
                }
            }
            let v = |n: usize, r: &mut Rng| (0..n).map(|_| r.f32()).collect::<Vec<f32>>();
            Step {
                image,
                state: v(5, &mut r),
                env_state: v(4, &mut r),
                action: v(5, &mut r),
                reward: r.f32(),
                timestamp: t as f32 / 10.0,
                extras: BTreeMap::new(),
            }
        })
        .collect();
    Episode {
        meta: EpisodeMeta {
            uuid: uuid::Uuid::from_u64_pair(0xbe4c, k),
            run_id: "bench".into(),
            method: "bee".into(),
            domain: s.domain.clone(),
            task: "explore the drawer".into(),
            seed: k,
            run_episode_index: k,
            interaction: Some(k.is_multiple_of(2)),
            truncation: None,
            start_unix_ns: 1_700_000_000_000_000_000,
            policy: None,
        },
        steps,
        final_observation: None,
    }
}

fn arg(name: &str, default: usize) -> usize {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn stats(mut v: Vec<f64>) -> String {
    v.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    format!(
        "mean {mean:.2} ms, median {:.2} ms, p95 {:.2} ms",
        v[v.len() / 2],
        v[v.len() * 95 / 100]
    )
}

fn main() {
    let n = arg("--episodes", 100) as u64;
    let windows = arg("--windows", 2000);
    let h = arg("--horizon", 10);
    let s = spec();
    // `--out DIR` keeps the dataset (e.g. to load it with lerobot); default: a temp dir.
    let a: Vec<String> = std::env::args().collect();
    let keep = a
        .iter()
        .position(|x| x == "--out")
        .and_then(|i| a.get(i + 1))
        .map(PathBuf::from);
    let tmp = tempfile::tempdir().expect("temp dir");
    let root_path = keep.unwrap_or_else(|| tmp.path().to_path_buf());
    let root = &root_path;
    let s3 = a.windows(2).any(|w| w[0] == "--store" && w[1] == "s3");
    let weed = s3.then(|| s3test::Weed::start().expect("weed (scripts/setup.sh --test)"));
    let store: std::sync::Arc<dyn schema::store::Store> = match &weed {
        Some(wd) => std::sync::Arc::new(
            schema::store::S3Store::from_vars(s3test::BUCKET, "bench", wd.vars()).expect("s3"),
        ),
        None => std::sync::Arc::new(schema::store::LocalStore::new(root)),
    };
    println!(
        "dataset store benchmark: {n} episodes x 50 steps, 64x64 RGB, in {}",
        store.describe()
    );
    let eps: Vec<Episode> = (0..2 * n).map(|k| episode(&s, k, 50)).collect();
    let mut w =
        Dataset::open_in(store.clone(), "bench", &s, WriterInfo::new("bench", "0")).expect("open");
    let mut commit_ms = Vec::new();
    for e in &eps[..n as usize] {
        let t = Instant::now();
        w.commit_episode(e).expect("commit");
        commit_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "commit one 50-step episode (MCAP zstd, put-if-absent: {}): {}",
        if s3 {
            "If-None-Match PUT"
        } else {
            "fsync + link + dir fsync"
        },
        stats(commit_ms)
    );
    let t = Instant::now();
    w.cut_version(Provenance::default()).expect("cut");
    let cut1 = t.elapsed().as_secs_f64() * 1e3;
    println!("cut version v1 of {n} new episodes (PNG encode, Parquet, stats, sha256, fsync): {cut1:.1} ms ({:.2} ms/episode)", cut1 / n as f64);
    for e in &eps[n as usize..] {
        w.commit_episode(e).expect("commit");
    }
    let t = Instant::now();
    w.cut_version(Provenance::default()).expect("cut");
    let cut2 = t.elapsed().as_secs_f64() * 1e3;
    println!(
        "cut version v2 of {n} new episodes on top of {n} (old data {}): {cut2:.1} ms",
        if s3 {
            "copied server-side"
        } else {
            "hard-linked"
        }
    );
    drop(w);
    if s3 {
        // Reads go through a pulled local copy; the local run measures them.
        return;
    }

    let r = DatasetReader::open(root, "bench", VersionSel::Current).expect("reader");
    let mut rng = Rng(7);
    let sel: Vec<(u64, u64)> = (0..windows)
        .map(|_| (rng.next() % (2 * n), rng.next() % (50 - h as u64 + 1)))
        .collect();
    let t = Instant::now();
    let mut checksum = 0u64;
    for &(ep, start) in &sel {
        let win = r.window(ep, start, h).expect("window");
        checksum += win.images[100] as u64;
    }
    let secs = t.elapsed().as_secs_f64();
    let rust_sps = (windows * h) as f64 / secs;
    println!("rust window read (H={h}, random, PNG decode, 1 thread): {rust_sps:.0} steps/s ({windows} windows in {secs:.2} s, check {checksum})");

    // The same windows with pyarrow + Pillow.
    let bench = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../bench");
    let py = bench.join("python");
    let sel_path = root.join("windows.json");
    let items: Vec<_> = sel
        .iter()
        .map(|&(ep, start)| {
            let e = &r.episodes()[ep as usize];
            let file = r.version_dir().join(format!(
                "data/chunk-{:03}/file-{:03}.parquet",
                e.data_chunk, e.data_file
            ));
            let first = r
                .manifest()
                .file(&format!(
                    "data/chunk-{:03}/file-{:03}.parquet",
                    e.data_chunk, e.data_file
                ))
                .and_then(|f| f.episodes)
                .map(|x| x[0])
                .unwrap_or(0);
            serde_json::json!([file, ep - first, start, h])
        })
        .collect();
    std::fs::write(&sel_path, serde_json::to_vec(&items).expect("json")).expect("write windows");
    let script = bench.join("pyarrow_window_read.py");
    match std::process::Command::new(&py)
        .arg(&script)
        .arg(&sel_path)
        .output()
    {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            print!("{text}");
            if let Some(py_sps) = text
                .split_whitespace()
                .find_map(|w| w.strip_prefix("steps_per_s="))
                .and_then(|v| v.parse::<f64>().ok())
            {
                println!(
                    "rust / python window read throughput: {:.2}x",
                    rust_sps / py_sps
                );
            }
        }
        Ok(o) => println!("python peer failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => println!(
            "python peer not run ({}: {e}): run scripts/setup.sh --bench",
            py.display()
        ),
    }
}
