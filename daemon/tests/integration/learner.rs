//! A learner and one collector with `max_policy_lag = 0` are `beed collect` split in two: the
//! same seed gives the same dataset (every stored value, and the model each episode names) and
//! the same losses, bit for bit. The real `beed learn` and `beed collect --learner` binaries,
//! `tiny` preset, real MuJoCo and libtorch, the snapshots in a local folder.

use schema::{DatasetReader, VersionSel};
use std::path::Path;
use std::process::{Command, Stdio};

const EPISODES: usize = 5;

fn config(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("run.toml");
    let text = format!(
        "domain = \"drawer\"\nmethod = \"bee\"\npreset = \"tiny\"\nepisodes = {EPISODES}\n\
         episode_length = 12\nseed = 5\nexamples = 6\nversion_every = 2\ndataset = \"d\"\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn beed(cmd: &str, data: &Path, cfg: &Path, args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_beed"))
        .arg(cmd)
        .arg("--data-dir")
        .arg(data)
        .arg("--config")
        .arg(cfg)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: std::process::Child, what: &str) {
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `metrics.csv` of run `id` as rows of the named columns.
fn columns(data: &Path, id: &str, cols: &[&str]) -> Vec<Vec<String>> {
    let mut rd = csv::Reader::from_path(data.join("runs").join(id).join("metrics.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let idx: Vec<usize> = cols
        .iter()
        .map(|c| h.iter().position(|x| x == *c).unwrap())
        .collect();
    rd.records()
        .map(|r| {
            let r = r.unwrap();
            idx.iter().map(|&i| r[i].to_string()).collect()
        })
        .collect()
}

/// Every stored value of every episode, and the (seq, id) of the model it names.
fn dataset(data: &Path) -> Vec<String> {
    let r = DatasetReader::open(data, "d", VersionSel::Current).unwrap();
    r.verify().unwrap();
    r.episodes()
        .iter()
        .map(|e| {
            let steps = r.episode_steps(e.episode_index).unwrap();
            let last = r.final_observation(e.episode_index).unwrap().unwrap();
            let p = e
                .meta
                .policy
                .as_ref()
                .expect("a bee episode names its model");
            format!(
                "{} {} {:?} {:?} {:?}",
                e.meta.run_episode_index,
                p.seq,
                p.sha256,
                steps
                    .iter()
                    .map(|s| (
                        &s.action,
                        &s.state,
                        &s.env_state,
                        s.reward.to_bits(),
                        &s.image
                    ))
                    .collect::<Vec<_>>(),
                (&last.state, &last.image),
            )
        })
        .collect()
}

/// Episodes the learner run `l` in `data` has trained on.
fn trained(data: &Path) -> usize {
    std::fs::read_to_string(data.join("runs/l/state.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["episodes_done"].as_u64())
        .unwrap_or(0) as usize
}

#[test]
fn one_learner_and_one_collector_at_lag_0_are_beed_collect_split_in_two() {
    split_in_two(false);
}

/// The same, with the learner killed with `kill -9` after its second episode and resumed: the
/// collector waits for it, and the result is still `beed collect`'s, bit for bit.
#[test]
fn a_learner_killed_with_sigkill_resumes_and_changes_nothing() {
    split_in_two(true);
}

fn split_in_two(kill_learner: bool) {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path());
    let (one, split) = (tmp.path().join("one"), tmp.path().join("split"));
    finish(
        beed("collect", &one, &cfg, &["--run-id", "c"]),
        "beed collect",
    );
    // The collector may start first: it waits for the learner's snapshots.
    let actor = beed(
        "collect",
        &split,
        &cfg,
        &["--run-id", "c", "--learner", "l"],
    );
    let mut learner = beed("learn", &split, &cfg, &["--run-id", "l"]);
    if kill_learner {
        let t0 = std::time::Instant::now();
        while trained(&split) < 2 {
            assert!(
                learner.try_wait().unwrap().is_none(),
                "the learner ended early"
            );
            assert!(t0.elapsed().as_secs() < 300, "the learner made no progress");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        learner.kill().unwrap(); // SIGKILL
        learner.wait().unwrap();
        assert!(
            trained(&split) < EPISODES,
            "killed too late to test anything"
        );
        learner = Command::new(env!("CARGO_BIN_EXE_beed"))
            .args(["learn", "--resume", "l", "--data-dir"])
            .arg(&split)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
    }
    finish(actor, "beed collect --learner");
    finish(learner, "beed learn");

    let (want, got) = (dataset(&one), dataset(&split));
    assert_eq!(want.len(), EPISODES);
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert!(
            w == g,
            "episode {i} differs:\n want {w:.300}\n  got {g:.300}"
        );
    }
    assert_eq!(want.len(), got.len());
    let losses = [
        "episode",
        "mean_reward",
        "vae_loss",
        "dynamics_loss",
        "reward_loss",
        "horizon",
        "ch_enc1",
        "ch_fc1",
        "example_spread",
        "encoder_alive",
        "relevance_auc",
    ];
    assert_eq!(
        columns(&one, "c", &losses),
        columns(&split, "l", &losses),
        "the learner's losses are the single run's"
    );
    let acting = [
        "episode",
        "interaction",
        "progress_m",
        "mean_reward",
        "policy_seq",
        "policy_sha256",
    ];
    assert_eq!(columns(&one, "c", &acting), columns(&split, "c", &acting));
    // Every snapshot an episode names is in the store, complete.
    let store = std::sync::Arc::new(schema::store::LocalStore::new(&split));
    let snaps = schema::Snapshots::new(store.clone(), "l").unwrap();
    assert_eq!(snaps.latest().unwrap().unwrap().seq, EPISODES as u64);
    let v = schema::published::current(store.as_ref(), "d")
        .unwrap()
        .unwrap();
    assert!(schema::verify::check_policies(store.as_ref(), "d", v).is_empty());
    let r = DatasetReader::open(&split, "d", VersionSel::Current).unwrap();
    for e in r.episodes() {
        let p = e.meta.policy.as_ref().unwrap();
        // The warm-up episode needs no snapshot: it may name the collector's own initial
        // weights (the same weights, so the same id) if the learner had published none yet.
        if e.meta.run_episode_index == 0 && p.run == "c" {
            continue;
        }
        assert_eq!(p.run, "l");
        assert_eq!(
            snaps.status(&p.snapshot()).unwrap(),
            schema::SnapshotStatus::Present
        );
    }
}

/// Two collectors and a learner with `max_policy_lag = 1`: no episode starts with a snapshot
/// more than one committed episode behind (`policy_lag` in each collector's `metrics.csv`),
/// which the dataset's own order bounds too; every episode is stored once and names a
/// snapshot the store holds, though the learner prunes down to `keep_snapshots = 1`.
#[test]
fn no_collector_acts_with_a_snapshot_older_than_max_policy_lag() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path());
    let data = tmp.path().join("data");
    let per_worker = 3;
    let workers: Vec<_> = (0..2)
        .map(|w| {
            beed(
                "collect",
                &data,
                &cfg,
                &[
                    "--run-id",
                    "c",
                    "--worker",
                    &w.to_string(),
                    "--episodes",
                    &per_worker.to_string(),
                    "--learner",
                    "l",
                    "--max-policy-lag",
                    "1",
                ],
            )
        })
        .collect();
    let learner = beed(
        "learn",
        &data,
        &cfg,
        &["--run-id", "l", "--episodes", "6", "--keep-snapshots", "1"],
    );
    for (w, c) in workers.into_iter().enumerate() {
        finish(c, &format!("collector {w}"));
    }
    finish(learner, "beed learn");
    let mut lags = Vec::new();
    for w in ["c-w0", "c-w1"] {
        for row in columns(&data, w, &["policy_lag", "policy_seq"]) {
            if let Ok(lag) = row[0].parse::<u64>() {
                assert!(
                    lag <= 1,
                    "{w}: an episode started {lag} episodes behind: {row:?}"
                );
                lags.push(lag);
            }
        }
    }
    assert!(
        lags.len() >= 4,
        "most episodes act with a learner's snapshot: {lags:?}"
    );
    let r = DatasetReader::open(&data, "d", VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(
        r.episodes().len(),
        2 * per_worker,
        "every episode stored once"
    );
    let uuids: std::collections::HashSet<_> = r.episodes().iter().map(|e| e.meta.uuid).collect();
    assert_eq!(uuids.len(), 2 * per_worker);
    let store = schema::store::LocalStore::new(&data);
    let snaps = schema::Snapshots::new(
        std::sync::Arc::new(schema::store::LocalStore::new(&data)),
        "l",
    )
    .unwrap();
    let mut named = std::collections::HashSet::new();
    for e in r.episodes() {
        let p = e
            .meta
            .policy
            .as_ref()
            .expect("every episode names its model");
        if p.run == "l" {
            assert_eq!(
                snaps.status(&p.snapshot()).unwrap(),
                schema::SnapshotStatus::Present,
                "a snapshot an episode names was pruned"
            );
            named.insert(p.snapshot());
            // Committed in this order, so at most `episode_index` episodes were committed when
            // it started; the other collector may have committed one meanwhile.
            assert!(
                e.episode_index <= p.seq + 1 + 1,
                "episode {} acted with snapshot {}",
                e.episode_index,
                p.seq
            );
        }
    }
    assert!(
        snaps.leases().unwrap().is_empty(),
        "finished collectors release their leases"
    );
    // With no collector left, a prune keeps exactly LATEST and the named.
    let ids: std::collections::HashSet<String> = named.iter().map(|i| i.sha256.clone()).collect();
    snaps.prune(1, || Ok(ids)).unwrap();
    let latest = snaps.latest().unwrap().unwrap();
    for id in snaps.list().unwrap() {
        assert!(id == latest || named.contains(&id), "{id} was kept");
    }
    let v = schema::published::current(&store, "d").unwrap().unwrap();
    assert!(schema::verify::check_policies(&store, "d", v).is_empty());
}
