//! `beed collect --worker N`: an engine's retry of a worker (same job name, same index) resumes
//! its run instead of failing, after `kill -9` or after it finished, and the dataset ends with
//! exactly the episodes asked for, each once.

use e2e::workspace_bin;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn worker(data: &Path, index: &str, episodes: &str, envs: &[(&str, &str)]) -> Command {
    let mut c = Command::new(workspace_bin("beed"));
    c.args(["collect", "--data-dir", data.to_str().unwrap()])
        .args([
            "--domain",
            "drawer",
            "--preset",
            "tiny",
            "--episodes",
            episodes,
        ])
        .args([
            "--episode-length",
            "8",
            "--examples",
            "4",
            "--dataset",
            "job-ds",
        ])
        .args(["--run-id", "job", "--seed", "10", "--worker", index])
        .env("MUJOCO_GL", "egl")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    for (k, v) in envs {
        c.env(k, v);
    }
    c
}

fn state(data: &Path, run: &str) -> serde_json::Value {
    std::fs::read(data.join("runs").join(run).join("state.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or(serde_json::Value::Null)
}

#[test]
fn a_retried_worker_resumes_its_run_and_no_episode_is_lost_or_doubled() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut child = worker(&data, "1", "4", &[]).spawn().unwrap();
    let t0 = Instant::now();
    while state(&data, "job-w1")["episodes_done"]
        .as_u64()
        .unwrap_or(0)
        < 2
    {
        assert!(t0.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    // The engine retries the same worker: it resumes, it does not refuse an existing run id.
    assert!(worker(&data, "1", "4", &[]).status().unwrap().success());
    let s = state(&data, "job-w1");
    assert_eq!(
        (s["status"].as_str(), s["episodes_done"].as_u64()),
        (Some("finished"), Some(4)),
        "{s}"
    );
    let cfg = std::fs::read_to_string(data.join("runs/job-w1/config.toml")).unwrap();
    assert!(
        cfg.contains("seed = 11"),
        "seed is the base seed plus the index: {cfg}"
    );
    // A retry after it finished is a no-op that succeeds.
    assert!(worker(&data, "1", "4", &[]).status().unwrap().success());
    let r = schema::DatasetReader::open(&data, "job-ds", schema::VersionSel::Current).unwrap();
    let idx: Vec<u64> = r.episodes().iter().map(|e| e.episode_index).collect();
    assert_eq!(
        idx,
        vec![0, 1, 2, 3],
        "exactly the episodes asked for, each once"
    );
    // `auto` takes the index from the engine's variable.
    let out = worker(&data, "auto", "1", &[("JOB_COMPLETION_INDEX", "3")])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(data.join("runs/job-w3/config.toml").is_file());
    // Without a job name, --worker is refused.
    let out = Command::new(workspace_bin("beed"))
        .args([
            "collect",
            "--data-dir",
            data.to_str().unwrap(),
            "--worker",
            "0",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--run-id"));
}
