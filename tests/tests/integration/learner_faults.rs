//! One learner and three acting collectors on a real S3 bucket (SeaweedFS `weed mini`), with
//! the faults a lab meets: the learner killed mid-publish (its snapshot's files stored, its
//! manifest not), a collector killed right after a commit (before its version cut and
//! checkpoint, on a fresh machine when it comes back), and the object store itself killed
//! and restarted on the same folder while versions are being cut (every episode cuts one).
//! Like an engine with retries, the test starts again any process that exits with an error.
//! Afterwards `LATEST` names a complete snapshot, every episode is stored once and names a
//! snapshot the bucket holds, the learner finished, and `beed verify` is clean.

use e2e::{beed_with, pull_job_once, workspace_bin};
use s3test::Weed;
use schema::store::{S3Store, Store};
use schema::{SnapshotStatus, Snapshots};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const ACTORS: u64 = 3;
const PER_ACTOR: u64 = 3;
const LEARNER: &str = "job-learner";

/// The settings every process shares (the learner's must match its collectors').
const CONFIG: &str = "domain = \"drawer\"\nmethod = \"bee\"\npreset = \"tiny\"\n\
    episode_length = 8\nexamples = 4\ndataset = \"shared\"\nseed = 3\nversion_every = 1\n";

fn common(cmd: &mut Command, weed: &Weed, cache: &Path) {
    let cfg = cache.with_extension("toml");
    std::fs::write(&cfg, CONFIG).unwrap();
    cmd.args(["--data-dir", "s3://beed-test/lab"])
        .arg("--config")
        .arg(&cfg)
        .envs(weed.env())
        .env("BEED_CACHE", cache)
        .env("MUJOCO_GL", "egl")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
}

fn actor(weed: &Weed, cache: &Path, index: u64, fault: Option<(&str, &str)>) -> Child {
    let mut c = Command::new(workspace_bin("beed"));
    c.arg("collect");
    common(&mut c, weed, cache);
    c.args(["--episodes", &PER_ACTOR.to_string(), "--run-id", "job"])
        .args(["--worker", &index.to_string()])
        .args(["--learner", LEARNER, "--max-policy-lag", "1"]);
    if let Some((k, v)) = fault {
        c.env(k, v);
    }
    c.spawn().unwrap()
}

fn learner(weed: &Weed, cache: &Path, fault: Option<(&str, &str)>) -> Child {
    let mut c = Command::new(workspace_bin("beed"));
    c.arg("learn");
    common(&mut c, weed, cache);
    c.args(["--episodes", &(ACTORS * PER_ACTOR).to_string()])
        .args(["--run-id", LEARNER, "--keep-snapshots", "1"]);
    if let Some((k, v)) = fault {
        c.env(k, v);
    } else {
        c.args(["--resume", LEARNER]);
    }
    c.spawn().unwrap()
}

fn committed(store: &dyn Store) -> usize {
    store
        .list("datasets/shared/raw/")
        .map(|l| l.len())
        .unwrap_or(0)
}

/// A process of the job, and what to start in its place when it fails.
struct Proc {
    name: String,
    child: Option<Child>,
    restarts: u32,
}

#[test]
fn a_learner_and_three_collectors_survive_kill_9_and_a_store_outage() {
    let Some(mut weed) = Weed::start() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let store = Arc::new(S3Store::from_vars(s3test::BUCKET, "lab", weed.vars()).unwrap());
    let machine = |name: &str| tmp.path().join(name);
    let mut procs: Vec<Proc> = Vec::new();
    procs.push(Proc {
        name: "learner".into(),
        child: Some(learner(
            &weed,
            &machine("learner"),
            Some(("BEED_FAULT_ABORT_MID_PUBLISH", "3")),
        )),
        restarts: 0,
    });
    for i in 0..ACTORS {
        let fault = (i == 1).then_some(("BEED_FAULT_ABORT_AFTER_COMMIT", "1"));
        procs.push(Proc {
            name: format!("job-w{i}"),
            child: Some(actor(&weed, &machine(&format!("actor-{i}")), i, fault)),
            restarts: 0,
        });
    }
    let (mut bounced, mut log) = (false, Vec::new());
    let t0 = Instant::now();
    while procs.iter().any(|p| p.child.is_some()) {
        assert!(
            t0.elapsed() < Duration::from_secs(900),
            "the job did not finish: {log:#?}"
        );
        for (k, p) in procs.iter_mut().enumerate() {
            let Some(c) = p.child.as_mut() else { continue };
            let Some(status) = c.try_wait().unwrap() else {
                continue;
            };
            let out = p.child.take().unwrap().wait_with_output().unwrap();
            if status.success() {
                continue;
            }
            let err = String::from_utf8_lossy(&out.stderr);
            log.push(format!(
                "{} exited ({status}): {}",
                p.name,
                err.lines().rev().take(3).collect::<Vec<_>>().join(" | ")
            ));
            if k == 0 && p.restarts == 0 {
                use std::os::unix::process::ExitStatusExt;
                assert_eq!(
                    status.signal(),
                    Some(6),
                    "the first learner dies mid-publish"
                );
                // Killed mid-publish: LATEST still names a complete, older snapshot.
                let snaps = Snapshots::new(store.clone(), LEARNER).unwrap();
                let latest = snaps
                    .latest()
                    .unwrap()
                    .expect("the first snapshots were published");
                assert!(latest.seq < 3, "{latest}");
                snaps.fetch(&latest, &tmp.path().join("check")).unwrap();
            }
            p.restarts += 1;
            assert!(p.restarts <= 4, "{} keeps failing: {log:#?}", p.name);
            // The engine starts it again, on a fresh machine for the killed collector.
            p.child = Some(if k == 0 {
                learner(&weed, &machine("learner"), None)
            } else {
                let i = k as u64 - 1;
                actor(
                    &weed,
                    &machine(&format!("actor-{i}-{}", p.restarts)),
                    i,
                    None,
                )
            });
        }
        // The store goes down once both kills are behind, while versions are being cut.
        if !bounced
            && procs[0].restarts >= 1
            && procs[2].restarts >= 1
            && committed(store.as_ref()) >= 5
        {
            weed.stop();
            std::thread::sleep(Duration::from_secs(2));
            weed.restart();
            bounced = true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("faults and restarts: {log:#?}");
    assert!(bounced, "the store was never restarted");
    assert!(procs[0].restarts >= 1 && procs[2].restarts >= 1, "{log:#?}");

    let snaps = Snapshots::new(store.clone(), LEARNER).unwrap();
    let latest = snaps.latest().unwrap().unwrap();
    assert_eq!(
        latest.seq,
        ACTORS * PER_ACTOR,
        "the learner resumed and finished"
    );
    snaps.fetch(&latest, &tmp.path().join("latest")).unwrap();
    let (b, _) = store
        .get(&format!("runs/{LEARNER}/state.json"))
        .unwrap()
        .unwrap();
    let state: serde_json::Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(state["status"], "finished", "{state}");
    assert!(
        state["learner"]["busy_fraction"].as_f64().unwrap() > 0.0,
        "{state}"
    );

    let env = weed.env();
    let dir = tmp.path().join("pulled");
    let r = pull_job_once(
        &env,
        "s3://beed-test/lab",
        "shared",
        &dir,
        ("job", ACTORS, PER_ACTOR),
    );
    for e in r.episodes() {
        let p = e
            .meta
            .policy
            .as_ref()
            .expect("every episode names its model");
        if p.run == LEARNER {
            assert_eq!(
                snaps.status(&p.snapshot()).unwrap(),
                SnapshotStatus::Present,
                "episode {} acted with {}",
                e.episode_index,
                p.snapshot()
            );
        }
    }
    let out = beed_with(&env, &["verify", "s3://beed-test/lab", "shared"]);
    assert!(out.contains(": ok (") && !out.contains("bad file"), "{out}");
}
