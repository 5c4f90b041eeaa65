//! Crash safety: a child process (this test binary, re-executed) writes episodes and cuts
//! versions while the parent SIGKILLs it at random moments, many times over. Afterwards every
//! published version verifies, no acknowledged episode is lost, and a reopen recovers cleanly.

mod common;

use common::{episode, spec, writer, Rng};
use schema::{Dataset, DatasetReader, Provenance, VersionSel};
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DIR_VAR: &str = "SCHEMA_CRASH_CHILD_DIR";
const KILLS: usize = 25;

/// The child: when started by the parent, commits episodes forever, acknowledging each on
/// stdout after `commit_episode` returns, and cuts a version every 3 episodes.
#[test]
fn crash_child() {
    let Some(root) = std::env::var_os(DIR_VAR) else {
        return;
    };
    let s = spec();
    let mut w = Dataset::create_or_open(root.as_ref(), "d", &s, writer()).unwrap();
    let mut out = std::io::stdout().lock();
    let mut k = w.episode_count().unwrap();
    writeln!(out, "CRASH-OPENED {k}").unwrap();
    loop {
        let c = w.commit_episode(&episode(&s, k, 10)).unwrap();
        writeln!(out, "CRASH-COMMITTED {}", c.uuid).unwrap();
        out.flush().unwrap();
        k += 1;
        if k.is_multiple_of(3) {
            let v = w
                .cut_version(Provenance {
                    reason: "crash test".into(),
                    ..Default::default()
                })
                .unwrap();
            writeln!(out, "CRASH-CUT {}", v.version).unwrap();
            out.flush().unwrap();
        }
    }
}

#[test]
fn sigkill_at_random_moments_loses_nothing_acknowledged() {
    if std::env::var_os(DIR_VAR).is_some() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        | 1;
    eprintln!("crash test seed {seed}");
    let mut rng = Rng(seed);
    let mut acked: BTreeSet<String> = BTreeSet::new();
    let mut cuts = 0;
    let mut checked = BTreeSet::new();
    let t0 = Instant::now();
    for round in 0..KILLS {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "crash_child", "--nocapture", "--test-threads=1"])
            .env(DIR_VAR, root.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let reader = std::thread::spawn(move || {
            BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
                .collect::<Vec<_>>()
        });
        // Kill somewhere between opening and a dozen commits in.
        std::thread::sleep(Duration::from_millis(20 + rng.next() % 280));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let lines = reader.join().unwrap();
        for l in &lines {
            if let Some(u) = l.strip_prefix("CRASH-COMMITTED ") {
                acked.insert(u.to_string());
            }
            cuts += l.starts_with("CRASH-CUT ") as usize;
        }
        // Every version published so far verifies (each is checked once: they are immutable,
        // and the final check below re-verifies the newest).
        let dir = Dataset::dir(root.path(), "d");
        if dir.join("versions").exists() {
            for v in DatasetReader::versions(&dir).unwrap() {
                if !checked.insert(v) {
                    continue;
                }
                let r = DatasetReader::open_dir(&dir, VersionSel::Pinned(v.to_string()))
                    .unwrap_or_else(|e| panic!("round {round}: version {v}: {e}"));
                r.verify()
                    .unwrap_or_else(|e| panic!("round {round}: version {v}: {e}"));
            }
        }
    }
    eprintln!(
        "{KILLS} kills, {} acknowledged episodes, {cuts} cuts, {:?}",
        acked.len(),
        t0.elapsed()
    );
    assert!(
        acked.len() >= KILLS,
        "the child should commit episodes between kills"
    );
    assert!(cuts > 0, "the child should cut versions between kills");

    // Reopen: recovery publishes everything committed.
    let s = spec();
    let w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    assert_eq!(w.pending_count().unwrap(), 0);
    let n = w.episode_count().unwrap();
    drop(w);
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let stored: BTreeSet<String> = r
        .episodes()
        .iter()
        .map(|e| e.meta.uuid.to_string())
        .collect();
    assert_eq!(stored.len() as u64, n, "no duplicates");
    let lost: Vec<_> = acked.difference(&stored).collect();
    assert!(lost.is_empty(), "acknowledged episodes lost: {lost:?}");
    // Unacknowledged extras can only be the one in flight at each kill.
    assert!(
        stored.len() <= acked.len() + KILLS,
        "{} stored, {} acknowledged",
        stored.len(),
        acked.len()
    );
    // Episodes are the ones written, in order (the child writes episode k as the k-th).
    for (k, info) in r.episodes().iter().enumerate() {
        let e = episode(&s, k as u64, 10);
        assert_eq!(info.meta.uuid, e.meta.uuid, "episode {k} out of order");
    }
    for k in [0, n / 2, n - 1] {
        assert_eq!(r.episode_steps(k).unwrap(), episode(&s, k, 10).steps);
    }
    // No leftovers but the temporary files of puts killed midway (at most one per kill; they
    // are removed once older than `ABANDONED_AFTER`, since a live writer may own a fresh one).
    let raw = std::fs::read_dir(Dataset::dir(root.path(), "d").join("raw")).unwrap();
    let other: Vec<String> = raw
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| !n.ends_with(".mcap"))
        .collect();
    assert!(
        other.len() <= KILLS && other.iter().all(|n| n.starts_with(".tmp-")),
        "{other:?}"
    );
}
