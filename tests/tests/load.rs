//! A bounded load test: concurrent status, health and dataset-download requests while a run
//! trains. It prints the p50/p99 latencies (a benchmark figure, not a timed assertion) and
//! checks that every request succeeded and the run kept collecting meanwhile.

use e2e::{percentile, sha256_hex, tiny_run, Daemon};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const STATUS_THREADS: usize = 4;
/// Per thread, at most: one GET /v1/runs/{id} and one GET /healthz each.
const STATUS_ROUNDS: usize = 20_000;
const DOWNLOAD_THREADS: usize = 2;
/// Per thread, at most: one data file each; every 5th round also the whole tar.
const DOWNLOAD_ROUNDS: usize = 2_000;
/// The load lasts until the run has collected this many more episodes (or a cap is hit).
const EPISODES_UNDER_LOAD: u64 = 3;
const TIME_CAP: Duration = Duration::from_secs(300);

#[test]
fn status_and_downloads_stay_fast_while_a_run_trains() {
    let tmp = tempfile::tempdir().unwrap();
    let mut d = Daemon::start(&tmp.path().join("data"), &[]);
    // BEED_LOAD_PRESET=paper measures under the paper's models (minutes; not run in CI).
    let preset = std::env::var("BEED_LOAD_PRESET").unwrap_or_else(|_| "tiny".into());
    let mut run = tiny_run("load", "load-ds", 10_000);
    run["preset"] = preset.clone().into();
    // Paper episodes take tens of seconds: allow more rounds (still bounded) to span one.
    let (episodes_under_load, scale) = if preset == "tiny" {
        (EPISODES_UNDER_LOAD, 1)
    } else {
        (1, 10)
    };
    // BEED_LOAD_TORCH_THREADS=2 measures with both cores training (serve's `torch_threads = 0`
    // leaves the HTTP runtime a core).
    if let Ok(t) = std::env::var("BEED_LOAD_TORCH_THREADS") {
        run["bee"] =
            serde_json::json!({ "torch_threads": t.parse::<u64>().expect("a thread count") });
    }
    if preset != "tiny" {
        run["version_every"] = 1.into();
        run["episode_length"] = 50.into();
        run["examples"] = 20.into();
    }
    let r = d.post_json("/v1/runs", &run);
    assert_eq!(r.status, 201, "{}", r.text());
    let before = d.wait_run("load", 900, |v| v["last_version"].is_string());
    let v = before["last_version"].as_str().unwrap().to_string();
    let manifest = d.get(&format!("/v1/datasets/load-ds/versions/{v}")).json();
    let file = manifest["files"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["path"].as_str().unwrap().starts_with("data/"))
        .max_by_key(|f| f["bytes"].as_u64())
        .unwrap()
        .clone();
    let start_ep = before["episodes_done"].as_u64().unwrap();
    let enough = AtomicBool::new(false);
    let enough = &enough;
    let t0 = Instant::now();
    let mut status_lat = Vec::new();
    let mut health_lat = Vec::new();
    let mut file_lat = Vec::new();
    let mut tar_lat = Vec::new();
    std::thread::scope(|s| {
        let mut status_handles = Vec::new();
        for _ in 0..STATUS_THREADS {
            let c = d.client(None);
            status_handles.push(s.spawn(move || {
                let (mut st, mut he) = (Vec::new(), Vec::new());
                for _ in 0..STATUS_ROUNDS * scale {
                    if t0.elapsed() > TIME_CAP || enough.load(Ordering::Relaxed) {
                        break;
                    }
                    let t = Instant::now();
                    let r = c.get("/v1/runs/load");
                    st.push(t.elapsed().as_secs_f64() * 1e3);
                    assert_eq!(r.status, 200, "{}", r.text());
                    if r.json()["episodes_done"].as_u64().unwrap() >= start_ep + episodes_under_load
                    {
                        enough.store(true, Ordering::Relaxed);
                    }
                    let t = Instant::now();
                    let r = c.get("/healthz");
                    he.push(t.elapsed().as_secs_f64() * 1e3);
                    assert_eq!(r.status, 200);
                }
                (st, he)
            }));
        }
        let mut dl_handles = Vec::new();
        for _ in 0..DOWNLOAD_THREADS {
            let c = d.client(None);
            let (v, file) = (v.clone(), file.clone());
            dl_handles.push(s.spawn(move || {
                let (mut fl, mut tl) = (Vec::new(), Vec::new());
                let path = file["path"].as_str().unwrap();
                for i in 0..DOWNLOAD_ROUNDS * scale {
                    if t0.elapsed() > TIME_CAP || enough.load(Ordering::Relaxed) {
                        break;
                    }
                    let t = Instant::now();
                    let r = c.get(&format!("/v1/datasets/load-ds/versions/{v}/files/{path}"));
                    fl.push(t.elapsed().as_secs_f64() * 1e3);
                    assert_eq!(r.status, 200);
                    assert_eq!(sha256_hex(&r.body), file["sha256"].as_str().unwrap());
                    if i % 5 == 0 {
                        let t = Instant::now();
                        let r = c.get(&format!("/v1/datasets/load-ds/versions/{v}.tar"));
                        tl.push(t.elapsed().as_secs_f64() * 1e3);
                        assert_eq!(r.status, 200);
                    }
                }
                (fl, tl)
            }));
        }
        for h in status_handles {
            let (a, b) = h.join().unwrap();
            status_lat.extend(a);
            health_lat.extend(b);
        }
        for h in dl_handles {
            let (a, b) = h.join().unwrap();
            file_lat.extend(a);
            tar_lat.extend(b);
        }
    });
    let secs = t0.elapsed().as_secs_f64();
    let after = d.get("/v1/runs/load").json();
    let trained =
        after["episodes_done"].as_u64().unwrap() - before["episodes_done"].as_u64().unwrap();
    let line = |name: &str, v: &mut Vec<f64>| {
        let n = v.len();
        format!(
            "{name}: n={n} p50={:.1} ms p99={:.1} ms max={:.1} ms",
            percentile(v, 50.0),
            percentile(v, 99.0),
            percentile(v, 100.0)
        )
    };
    println!(
        "load: {STATUS_THREADS} status threads + {DOWNLOAD_THREADS} download threads for {secs:.1} s while run `load` ({preset}, blocks, bee) collected {trained} episodes"
    );
    println!("  {}", line("GET /v1/runs/{id}", &mut status_lat));
    println!("  {}", line("GET /healthz", &mut health_lat));
    println!(
        "  {} ({} bytes)",
        line("GET .../files/{data file}", &mut file_lat),
        file["bytes"]
    );
    println!("  {}", line("GET .../{v}.tar", &mut tar_lat));
    assert!(
        trained >= episodes_under_load,
        "the run must keep collecting under load (cap hit after {secs:.0} s): {after}"
    );
    assert_eq!(d.post("/v1/runs/load/stop?mode=abandon").status, 202);
    let fin = d.wait_run("load", 600, |v| v["active"] == false);
    assert_eq!(fin["status"], "stopped", "{fin}");
    assert!(d.terminate(60));
}
