//! Collection throughput into one dataset with 1, 2 and 4 concurrent collectors (`beed collect
//! --worker`, sim, `random` method, `tiny` preset), on a local folder and on a local S3 server
//! (SeaweedFS `weed mini`). Prints episodes per second for each.
//!
//! `cargo build --release --workspace --bins && cargo run --release -p e2e --example collectors_bench [-- --episodes 6]`

use e2e::workspace_bin;
use std::process::Command;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let episodes: u64 = a
        .iter()
        .position(|x| x == "--episodes")
        .and_then(|i| a.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    let weed = s3test::Weed::start().expect("weed (scripts/setup.sh --test)");
    let tmp = tempfile::tempdir().unwrap();
    println!(
        "collectors into one dataset: drawer, random method, tiny preset, 50-step episodes, {episodes} per collector, {} cores",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    for backend in ["local", "s3"] {
        for n in [1u64, 2, 4] {
            let data = match backend {
                "local" => tmp.path().join(format!("local-{n}")).display().to_string(),
                _ => format!("s3://{}/bench-{n}", s3test::BUCKET),
            };
            let t = Instant::now();
            let kids: Vec<_> = (0..n)
                .map(|i| {
                    Command::new(workspace_bin("beed"))
                        .args(["collect", "--data-dir", &data, "--domain", "drawer"])
                        .args(["--preset", "tiny", "--method", "random", "--examples", "4"])
                        .args(["--episodes", &episodes.to_string(), "--dataset", "shared"])
                        .args(["--run-id", "bench", "--worker", &i.to_string()])
                        .env(
                            "BEED_CACHE",
                            tmp.path().join(format!("cache-{backend}-{n}-{i}")),
                        )
                        .env("MUJOCO_GL", "egl")
                        .envs(weed.env())
                        .stdout(std::process::Stdio::null())
                        .stderr(std::process::Stdio::null())
                        .spawn()
                        .unwrap()
                })
                .collect();
            for mut k in kids {
                assert!(k.wait().unwrap().success(), "a collector failed");
            }
            let secs = t.elapsed().as_secs_f64();
            println!(
                "{backend:>5}, {n} collector(s): {} episodes in {secs:.1} s = {:.2} episodes/s",
                n * episodes,
                (n * episodes) as f64 / secs
            );
        }
    }
}
