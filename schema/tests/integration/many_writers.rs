//! Many writers of one dataset, on a local folder and on a real S3 server (SeaweedFS `weed
//! mini`, see the `s3test` crate): the commit protocol's invariants.
//! - No acknowledged episode is lost or duplicated, across all writers.
//! - A reader that resolves `CURRENT` never sees a partial version.
//! - 16 racing cutters leave every published version's files matching its manifest.
//! - A writer killed at any moment (mid-upload or mid-cut) loses at most its episode in
//!   flight, and blocks the others for at most its lease; `CURRENT` stays complete.

use crate::common::{episode, spec, writer, Rng};
use s3test::Weed;
use schema::store::{LocalStore, S3Store, Store};
use schema::{Dataset, DatasetReader, Provenance, VersionId, Writer};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

const NAME: &str = "shared";

fn prov(reason: &str) -> Provenance {
    Provenance {
        reason: reason.into(),
        ..Default::default()
    }
}

fn s3(w: &Weed, prefix: &str) -> Arc<dyn Store> {
    Arc::new(S3Store::from_vars(s3test::BUCKET, prefix, w.vars()).unwrap())
}

fn open(store: &Arc<dyn Store>, lease: Duration) -> Writer {
    Writer::open_prefix(
        store.clone(),
        Dataset::prefix(NAME),
        &spec(),
        writer(),
        lease,
    )
    .unwrap()
}

/// Every published version verifies (every file hashed); returns the uuids of `CURRENT`'s
/// episodes, in `episode_index` order, checking that the indexes are contiguous.
fn published(store: &Arc<dyn Store>) -> (VersionId, Vec<uuid::Uuid>) {
    let versions = schema::verify::versions(store.as_ref(), NAME).unwrap();
    assert!(!versions.is_empty(), "no published version");
    for v in &versions {
        let c = schema::verify::check_version(store.as_ref(), NAME, *v);
        assert!(c.problems.is_empty(), "{v}: {:?}", c.problems);
    }
    let dir = tempfile::tempdir().unwrap();
    schema::pull::pull(store.as_ref(), NAME, None, dir.path(), &mut ()).unwrap();
    let r = DatasetReader::open_version_dir(dir.path()).unwrap();
    let mut from = 0;
    for (k, e) in r.episodes().iter().enumerate() {
        assert_eq!(e.episode_index, k as u64);
        assert_eq!(e.from_index, from, "frame indexes contiguous");
        from = e.to_index;
    }
    (
        r.version(),
        r.episodes().iter().map(|e| e.meta.uuid).collect(),
    )
}

/// A reader's view while writers race: `CURRENT` names a version whose manifest is in place
/// and lists only files that exist with their sizes.
fn current_is_complete(store: &dyn Store) -> bool {
    let prefix = Dataset::prefix(NAME);
    let Some((cur, _)) = store.get(&format!("{prefix}/CURRENT")).unwrap() else {
        return true;
    };
    let v = String::from_utf8_lossy(&cur).trim().to_string();
    let vp = format!("{prefix}/versions/{v}");
    let (Some((m, _)), Some((sha, _))) = (
        store.get(&format!("{vp}/manifest.json")).unwrap(),
        store.get(&format!("{vp}/manifest.sha256")).unwrap(),
    ) else {
        return false;
    };
    let m = schema::Manifest::parse(std::path::Path::new("m"), &m, &sha).unwrap();
    let sizes: std::collections::HashMap<String, u64> = store
        .list(&format!("{vp}/"))
        .unwrap()
        .into_iter()
        .map(|o| (o.key, o.size))
        .collect();
    m.files
        .iter()
        .all(|f| sizes.get(&format!("{vp}/{}", f.path)) == Some(&f.bytes))
}

/// 4 writers commit 6 episodes each and cut after every second one, while a reader checks
/// `CURRENT` over and over; a retried commit is a duplicate, not an error.
fn four_writers(store: Arc<dyn Store>) {
    let stop = Arc::new(AtomicBool::new(false));
    let reader = {
        let (store, stop) = (store.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut looks = 0;
            while !stop.load(Ordering::Relaxed) {
                assert!(
                    current_is_complete(store.as_ref()),
                    "a reader saw a partial version"
                );
                looks += 1;
            }
            looks
        })
    };
    let writers: Vec<_> = (0..4u64)
        .map(|t| {
            let store = store.clone();
            std::thread::spawn(move || {
                let mut w = open(&store, Duration::from_secs(5));
                let mut acked = Vec::new();
                for i in 0..6 {
                    let e = episode(&spec(), t * 100 + i, 8 + (i as usize));
                    assert!(!w.commit_episode(&e).unwrap().duplicate);
                    acked.push(e.meta.uuid);
                    if i % 2 == 1 {
                        w.cut_version(prov("every 2")).unwrap();
                    }
                }
                // An engine's retry of the last commit.
                let again = episode(&spec(), t * 100 + 5, 13);
                assert!(w.commit_episode(&again).unwrap().duplicate);
                acked
            })
        })
        .collect();
    let acked: Vec<uuid::Uuid> = writers
        .into_iter()
        .flat_map(|h| h.join().unwrap())
        .collect();
    stop.store(true, Ordering::Relaxed);
    assert!(reader.join().unwrap() > 0);
    // Every writer cut after its last commit, so everything is published.
    let (_, stored) = published(&store);
    assert_eq!(stored.len(), 24, "each episode once");
    let stored: BTreeSet<_> = stored.into_iter().collect();
    assert_eq!(stored, acked.into_iter().collect::<BTreeSet<_>>());
}

/// 16 threads commit an episode each, then cut at once.
fn sixteen_racing_cutters(store: Arc<dyn Store>) {
    let n = 16;
    let barrier = Arc::new(Barrier::new(n));
    let handles: Vec<_> = (0..n as u64)
        .map(|t| {
            let (store, barrier) = (store.clone(), barrier.clone());
            std::thread::spawn(move || {
                let mut w = open(&store, Duration::from_secs(5));
                // All open first: an open publishes what others committed (recovery), and
                // this test counts the cuts' own new episodes.
                barrier.wait();
                w.commit_episode(&episode(&spec(), t, 6)).unwrap();
                barrier.wait();
                w.cut_version(prov("race")).unwrap()
            })
        })
        .collect();
    let cuts: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let made: u64 = cuts.iter().map(|c| c.new_episodes).sum();
    assert_eq!(made, n as u64, "every episode in exactly one new version");
    let (v, stored) = published(&store);
    assert_eq!(stored.len(), n);
    assert_eq!(
        v,
        cuts.iter().map(|c| c.version).max().unwrap(),
        "CURRENT is the newest cut"
    );
    // No claim is left behind.
    let claims = store
        .list(&format!("{}/claims/", Dataset::prefix(NAME)))
        .unwrap();
    assert!(claims.is_empty(), "{claims:?}");
}

#[test]
fn local_folder_many_writers_and_racing_cutters() {
    let d = tempfile::tempdir().unwrap();
    four_writers(Arc::new(LocalStore::new(&d.path().join("a"))));
    sixteen_racing_cutters(Arc::new(LocalStore::new(&d.path().join("b"))));
}

#[test]
fn s3_many_writers_and_racing_cutters_on_a_real_server() {
    let Some(w) = Weed::start() else { return };
    four_writers(s3(&w, "four"));
    sixteen_racing_cutters(s3(&w, "sixteen"));
}

/// A claim left by a writer on another machine that died mid-cut, with half a version
/// uploaded: the next cut waits for the lease (no longer), removes the half version and
/// publishes everything.
fn dead_foreign_cutter(store: Arc<dyn Store>) {
    let lease = Duration::from_millis(1500);
    let mut w = open(&store, lease);
    w.commit_episode(&episode(&spec(), 0, 5)).unwrap();
    w.cut_version(prov("first")).unwrap();
    w.commit_episode(&episode(&spec(), 1, 5)).unwrap();
    let p = Dataset::prefix(NAME);
    let claim = format!(
        r#"{{"version":"v000002","holder":"elsewhere","writer":"beed","host":"another-host","pid":1,"lease_ms":{},"lease_until_unix_ms":{}}}"#,
        lease.as_millis(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_millis()
            + lease.as_millis()
    );
    store
        .put_if_absent(&format!("{p}/claims/v000002.json"), claim.as_bytes())
        .unwrap()
        .unwrap();
    store
        .put(
            &format!("{p}/versions/v000002/data/chunk-000/file-000.parquet"),
            b"half an upload",
        )
        .unwrap();
    let t0 = Instant::now();
    let cut = w.cut_version(prov("after a dead cutter")).unwrap();
    let waited = t0.elapsed();
    assert!(
        waited >= lease / 2 && waited < lease + Duration::from_secs(4),
        "waited {waited:?} for a lease of {lease:?}"
    );
    assert_eq!((cut.version, cut.new_episodes), (VersionId(2), 1));
    let (v, stored) = published(&store);
    assert_eq!((v, stored.len()), (VersionId(2), 2));
}

/// A version its writer stored completely but died before publishing is published as is.
fn complete_but_unpublished(store: Arc<dyn Store>) {
    let p = Dataset::prefix(NAME);
    {
        let mut w = open(&store, Duration::from_secs(5));
        w.commit_episode(&episode(&spec(), 0, 5)).unwrap();
        w.cut_version(prov("first")).unwrap();
    }
    // Turn v1 into "v1 complete, CURRENT not yet written": as if the cutter died between its
    // manifest and CURRENT.
    store.delete(&format!("{p}/CURRENT")).unwrap();
    let w = open(&store, Duration::from_secs(5));
    assert_eq!(w.current_version(), Some(VersionId(1)), "rolled forward");
    let (v, stored) = published(&store);
    assert_eq!((v, stored.len()), (VersionId(1), 1));
}

#[test]
fn dead_cutters_block_at_most_a_lease_local_and_s3() {
    let d = tempfile::tempdir().unwrap();
    dead_foreign_cutter(Arc::new(LocalStore::new(&d.path().join("a"))));
    complete_but_unpublished(Arc::new(LocalStore::new(&d.path().join("b"))));
    let Some(w) = Weed::start() else { return };
    dead_foreign_cutter(s3(&w, "dead"));
    complete_but_unpublished(s3(&w, "complete"));
}

const CHILD_VAR: &str = "SCHEMA_S3_CRASH_PREFIX";

/// The child: commits episodes into the bucket forever (acknowledging each on stdout) and
/// cuts every 2; the parent kills it at random moments.
#[test]
fn s3_crash_child() {
    let Ok(prefix) = std::env::var(CHILD_VAR) else {
        return;
    };
    let base: u64 = std::env::var("SCHEMA_S3_CRASH_BASE")
        .unwrap()
        .parse()
        .unwrap();
    let store: Arc<dyn Store> = Arc::new(S3Store::from_env(s3test::BUCKET, &prefix).unwrap());
    let mut w = open(&store, Duration::from_secs(2));
    println!("S3-OPENED");
    for k in base.. {
        let e = episode(&spec(), k, 6);
        w.commit_episode(&e).unwrap();
        println!("S3-COMMITTED {}", e.meta.uuid);
        if k % 2 == 1 {
            w.cut_version(prov("crash test")).unwrap();
        }
    }
}

#[test]
fn s3_writers_killed_at_random_moments_lose_nothing_acknowledged() {
    if std::env::var_os(CHILD_VAR).is_some() {
        return;
    }
    let Some(weed) = Weed::start() else { return };
    let store = s3(&weed, "crash");
    let mut rng = Rng(0x5eed_cafe);
    let mut acked = BTreeSet::new();
    let rounds = 8;
    for round in 0..rounds {
        // Two writers at once; one is killed at a random moment, the other a little later.
        let kids: Vec<_> = (0..2u64)
            .map(|j| {
                let mut c = std::process::Command::new(std::env::current_exe().unwrap());
                // The child test's name in this binary: its module path less the crate.
                let here = module_path!().split_once("::").map_or("", |(_, m)| m);
                c.args([
                    "--exact",
                    &format!("{here}::s3_crash_child"),
                    "--nocapture",
                    "--test-threads=1",
                ])
                .envs(weed.env())
                .env(CHILD_VAR, "crash")
                .env("SCHEMA_S3_CRASH_BASE", ((round * 2 + j) * 1000).to_string())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::null());
                let mut child = c.spawn().unwrap();
                let out = child.stdout.take().unwrap();
                // Lines as they come, so that the kill waits for a first commit, not a fixed
                // time that a loaded machine may not meet.
                let (tx, rx) = std::sync::mpsc::channel();
                std::thread::spawn(move || {
                    use std::io::BufRead;
                    for l in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                        let _ = tx.send(l);
                    }
                });
                (child, rx)
            })
            .collect();
        let committed = |l: &str| {
            l.strip_prefix("S3-COMMITTED ")
                .map(|u| u.parse::<uuid::Uuid>().unwrap())
        };
        // The first commit of either child starts the clock (process start-up varies with the
        // machine's load); then both die at random moments of what follows.
        let deadline = Instant::now() + Duration::from_secs(60);
        'first: loop {
            for (_, rx) in &kids {
                while let Ok(l) = rx.try_recv() {
                    if let Some(u) = committed(&l) {
                        acked.insert(u);
                        break 'first;
                    }
                }
            }
            assert!(
                Instant::now() < deadline,
                "round {round}: no child committed within 60 s"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(rng.next() % 800));
        for (mut child, rx) in kids {
            std::thread::sleep(Duration::from_millis(rng.next() % 150));
            child.kill().unwrap();
            child.wait().unwrap();
            // The reader ends at the pipe's EOF, after the child's last line.
            acked.extend(rx.iter().filter_map(|l| committed(&l)));
        }
        assert!(
            current_is_complete(store.as_ref()),
            "round {round}: CURRENT names an incomplete version"
        );
    }
    // Anyone's next open publishes what the dead writers committed, without waiting out
    // their leases (they ran here, and are gone).
    let t0 = Instant::now();
    drop(open(&store, Duration::from_secs(2)));
    assert!(t0.elapsed() < Duration::from_secs(10));
    let (_, stored) = published(&store);
    let set: BTreeSet<_> = stored.iter().copied().collect();
    assert_eq!(set.len(), stored.len(), "no episode twice");
    let lost: Vec<_> = acked.difference(&set).collect();
    assert!(lost.is_empty(), "acknowledged episodes lost: {lost:?}");
    assert!(
        stored.len() <= acked.len() + 2 * rounds as usize,
        "extras can only be episodes in flight at a kill"
    );
}
