//! `kill -9` of the daemon in the middle of a run: the restarted daemon lists the run as
//! interrupted, every published version verifies, and the resumed run finishes with every
//! episode exactly once.

use e2e::{tiny_run, Daemon};
use schema::{DatasetReader, VersionSel};

#[test]
fn kill_9_mid_run_then_restart_resume_and_finish() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let total = 7u64;
    let mut d = Daemon::start(&data, &[]);
    let r = d.post_json("/v1/runs", &tiny_run("crash", "crash-ds", total as usize));
    assert_eq!(r.status, 201, "{}", r.text());
    let before = d.wait_run("crash", 180, |v| v["episodes_done"].as_u64() >= Some(3));
    d.kill9();
    drop(d);

    // The state on disk still says running: nobody could save anything else.
    let raw: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("runs/crash/state.json")).unwrap())
            .unwrap();
    assert_eq!(raw["status"], "running");

    let d = Daemon::start(&data, &[]);
    let st = d.get("/v1/runs/crash").json();
    assert_eq!(st["status"], "interrupted", "{st}");
    assert_eq!(st["active"], false);
    let done = st["episodes_done"].as_u64().unwrap();
    assert!(
        done >= before["episodes_done"].as_u64().unwrap() && done < total,
        "{st}"
    );
    assert_eq!(d.get("/v1/runs").json()["runs"][0]["status"], "interrupted");

    // Every published version verifies.
    let dir = schema::Dataset::dir(&data, "crash-ds");
    let versions = DatasetReader::versions(&dir).unwrap();
    assert!(!versions.is_empty());
    for v in &versions {
        let r = DatasetReader::open(&data, "crash-ds", VersionSel::Pinned(v.to_string())).unwrap();
        r.verify().unwrap_or_else(|e| panic!("{v}: {e}"));
    }

    let r = d.post("/v1/runs/crash/resume");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["active"], true);
    let fin = d.wait_run("crash", 300, |v| {
        v["status"] != "running" && v["active"] == false
    });
    assert_eq!(fin["status"], "finished", "{fin}");
    assert_eq!(fin["episodes_done"].as_u64(), Some(total));

    // Exactly one copy of each of the run's episodes, all verified.
    let r = DatasetReader::open(&data, "crash-ds", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let mut idx = r.run_episode_indices();
    idx.sort();
    assert_eq!(idx, (0..total).collect::<Vec<_>>());
    // A finished run is not resumable.
    let again = d.post("/v1/runs/crash/resume");
    assert_eq!(again.status, 409, "{}", again.text());
}
