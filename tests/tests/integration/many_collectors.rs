//! Many collectors, one dataset in a real S3 bucket (SeaweedFS `weed mini`): 4 `beed collect
//! --worker` processes, each with its own working folder as if on its own machine, write one
//! dataset; one is killed with `kill -9` mid-run and started again on a fresh machine (a new
//! working folder), where it resumes from the run folder mirrored in the bucket. The final
//! version holds exactly the episodes asked for, each once. `beed pull` and `beed verify` read
//! it from the bucket, and `beed verify` names a file damaged there.

use e2e::{beed_with, pull_job_once, run_beed_with, workspace_bin};
use s3test::Weed;
use schema::store::{S3Store, Store};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const EPISODES: u64 = 3;

fn worker(weed: &Weed, cache: &Path, index: u64) -> Child {
    Command::new(workspace_bin("beed"))
        .args(["collect", "--data-dir", "s3://beed-test/lab"])
        .args([
            "--domain", "drawer", "--preset", "tiny", "--method", "random",
        ])
        .args(["--episodes", &EPISODES.to_string(), "--episode-length", "8"])
        .args(["--examples", "4", "--dataset", "shared"])
        .args([
            "--run-id",
            "job",
            "--seed",
            "3",
            "--worker",
            &index.to_string(),
        ])
        .envs(weed.env())
        .env("BEED_CACHE", cache)
        .env("MUJOCO_GL", "egl")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

fn episodes_done(store: &dyn Store, run: &str) -> u64 {
    store
        .get(&format!("runs/{run}/state.json"))
        .unwrap()
        .and_then(|(b, _)| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["episodes_done"].as_u64())
        .unwrap_or(0)
}

#[test]
fn four_collectors_write_one_bucket_dataset_and_a_killed_one_resumes_elsewhere() {
    let Some(weed) = Weed::start() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let store = S3Store::from_vars(s3test::BUCKET, "lab", weed.vars()).unwrap();
    let mut kids: Vec<Child> = (0..4)
        .map(|i| worker(&weed, &tmp.path().join(format!("machine-{i}")), i))
        .collect();
    // Kill worker 0 once its first episode is mirrored to the bucket.
    let t0 = Instant::now();
    while episodes_done(&store, "job-w0") < 1 {
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "worker 0 made no progress"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    kids[0].kill().unwrap(); // SIGKILL
    kids[0].wait().unwrap();
    // The engine reschedules it onto another machine: a fresh working folder.
    kids[0] = worker(&weed, &tmp.path().join("machine-0-again"), 0);
    for (i, k) in kids.iter_mut().enumerate() {
        assert!(k.wait().unwrap().success(), "worker {i} failed");
    }
    for i in 0..4 {
        assert_eq!(episodes_done(&store, &format!("job-w{i}")), EPISODES);
    }
    let env = weed.env();
    let dir = tmp.path().join("pulled");
    let r = pull_job_once(
        &env,
        "s3://beed-test/lab",
        "shared",
        &dir,
        ("job", 4, EPISODES),
    );
    for (k, e) in r.episodes().iter().enumerate() {
        assert_eq!(e.episode_index, k as u64);
    }
    // Every published version verifies, file by file.
    for v in schema::verify::versions(&store, "shared").unwrap() {
        let c = schema::verify::check_version(&store, "shared", v);
        assert!(c.problems.is_empty(), "{v}: {:?}", c.problems);
    }
    let out = beed(&weed, &["verify", "s3://beed-test/lab", "shared"]);
    assert!(out.contains(": ok (") && !out.contains("bad file"), "{out}");

    // `beed verify` on the bucket names a damaged file and fails.
    let current = r.version().to_string();
    let key = format!("datasets/shared/versions/{current}/meta/info.json");
    let (mut bytes, _) = store.get(&key).unwrap().unwrap();
    bytes[0] ^= 1;
    store.put(&key, &bytes).unwrap();
    let (ok, text) = run_beed(&weed, &["verify", "s3://beed-test/lab", "shared"]);
    assert!(!ok, "a damaged version passed: {text}");
    assert!(
        text.contains("meta/info.json") && text.contains(&current),
        "{text}"
    );
}

/// Runs `beed ARGS` against the bucket: whether it succeeded, and its output.
fn run_beed(weed: &Weed, args: &[&str]) -> (bool, String) {
    run_beed_with(&weed.env(), args)
}

/// Runs `beed ARGS` against the bucket; panics with its output unless it succeeds.
fn beed(weed: &Weed, args: &[&str]) -> String {
    beed_with(&weed.env(), args)
}
