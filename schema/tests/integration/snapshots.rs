//! Model snapshots (`schema::snapshot`) on a local folder and on a real S3 server (SeaweedFS):
//! the id is the sha256 of a `sha256sum` listing, `LATEST` only moves forward and only to a
//! complete snapshot even with racing publishers and a reader fetching all the while, an
//! unfinished publish is invisible, damage is named, and pruning keeps what it must and leaves
//! a tombstone.

use crate::common::{episode, spec, writer};
use s3test::Weed;
use schema::snapshot::{policy_id, RunModels};
use schema::store::{LocalStore, S3Store, Store};
use schema::{Dataset, Error, PolicyRef, Provenance, SnapshotId, SnapshotStatus, Snapshots};
use sha2::{Digest, Sha256};
use std::collections::HashSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A folder of "model files" whose bytes depend on `k`.
fn model_dir(root: &Path, k: u64) -> std::path::PathBuf {
    let d = root.join(format!("m{k}"));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("vae.safetensors"), vec![k as u8; 5000 + k as usize]).unwrap();
    std::fs::write(d.join("dynamics0.safetensors"), format!("dyn {k}")).unwrap();
    d
}

fn hex(b: &[u8]) -> String {
    format!("{:x}", Sha256::digest(b))
}

fn local(dir: &Path) -> Arc<dyn Store> {
    Arc::new(LocalStore::new(dir))
}

#[test]
fn the_id_is_the_sha256_of_a_sha256sum_listing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = model_dir(tmp.path(), 3);
    let snaps = Snapshots::new(local(&tmp.path().join("store")), "learner").unwrap();
    let (id, moved) = snaps.publish(3, &d).unwrap();
    assert!(moved);
    // Independently: what `sha256sum dynamics0.safetensors vae.safetensors | sha256sum` gives.
    let listing = format!(
        "{}  dynamics0.safetensors\n{}  vae.safetensors\n",
        hex(b"dyn 3"),
        hex(&vec![3u8; 5003])
    );
    assert_eq!(id.sha256, hex(listing.as_bytes()));
    assert_eq!(
        id.sha256,
        policy_id([
            ("vae.safetensors", hex(&vec![3u8; 5003]).as_str()),
            ("dynamics0.safetensors", hex(b"dyn 3").as_str())
        ])
    );
    assert_eq!(id.name(), format!("00000003-{}", &id.sha256[..16]));
    // The fetched copy is byte for byte what was published.
    let out = tmp.path().join("fetched");
    let m = snaps.fetch(&id, &out).unwrap();
    assert_eq!(m.files.len(), 2);
    for f in ["vae.safetensors", "dynamics0.safetensors"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(d.join(f)).unwrap()
        );
    }
    // Publishing the same weights again is the same snapshot, not a second one.
    let (again, moved) = snaps.publish(3, &d).unwrap();
    assert_eq!((again, moved), (id.clone(), false));
    assert_eq!(snaps.list().unwrap(), vec![id]);
}

#[test]
fn latest_only_moves_forward() {
    let tmp = tempfile::tempdir().unwrap();
    let snaps = Snapshots::new(local(&tmp.path().join("store")), "learner").unwrap();
    assert_eq!(snaps.latest().unwrap(), None);
    let (five, _) = snaps.publish(5, &model_dir(tmp.path(), 5)).unwrap();
    let (two, moved) = snaps.publish(2, &model_dir(tmp.path(), 2)).unwrap();
    assert!(!moved, "an older snapshot must not move LATEST back");
    assert_eq!(snaps.latest().unwrap(), Some(five.clone()));
    // The older one is still complete and fetchable: a lagging collector may act with it.
    snaps.fetch(&two, &tmp.path().join("two")).unwrap();
    assert_eq!(snaps.list().unwrap(), vec![two, five]);
}

/// Six publishers race over seqs 1..=48 while a reader keeps fetching what `LATEST` names:
/// every fetch is complete and checked, `LATEST` never goes back, and it ends on 48.
fn racing_publishers_and_a_reader(store: Arc<dyn Store>, scratch: &Path) {
    let snaps = Snapshots::new(store, "race").unwrap();
    let dirs: Vec<_> = (1..=48).map(|k| model_dir(scratch, k)).collect();
    let done = Arc::new(AtomicBool::new(false));
    let reader = {
        let (snaps, done) = (snaps.clone(), done.clone());
        let out = scratch.join("reader");
        std::thread::spawn(move || {
            let (mut last, mut fetched) = (0, 0);
            while !done.load(Ordering::SeqCst) {
                if let Some(id) = snaps.latest().unwrap() {
                    assert!(id.seq >= last, "LATEST went back from {last} to {}", id.seq);
                    last = id.seq;
                    let m = snaps
                        .fetch(&id, &out)
                        .expect("LATEST names a complete snapshot");
                    assert_eq!(m.id, id);
                    let vae = std::fs::read(out.join("vae.safetensors")).unwrap();
                    assert_eq!(vae, vec![id.seq as u8; 5000 + id.seq as usize]);
                    fetched += 1;
                }
            }
            fetched
        })
    };
    std::thread::scope(|s| {
        for lane in 0..6 {
            let (snaps, dirs) = (&snaps, &dirs);
            s.spawn(move || {
                for (k, d) in dirs.iter().enumerate().skip(lane).step_by(6) {
                    snaps.publish(k as u64 + 1, d).unwrap();
                }
            });
        }
    });
    done.store(true, Ordering::SeqCst);
    let fetched = reader.join().unwrap();
    assert!(fetched > 0, "the reader never saw a snapshot");
    assert_eq!(snaps.latest().unwrap().unwrap().seq, 48);
    assert_eq!(snaps.list().unwrap().len(), 48);
}

#[test]
fn racing_publishers_on_a_local_folder() {
    let tmp = tempfile::tempdir().unwrap();
    racing_publishers_and_a_reader(local(&tmp.path().join("store")), tmp.path());
}

#[test]
fn racing_publishers_on_s3() {
    let Some(w) = Weed::start() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let s3 = S3Store::from_vars(s3test::BUCKET, "snaps", w.vars()).unwrap();
    racing_publishers_and_a_reader(Arc::new(s3), tmp.path());
}

#[test]
fn an_unfinished_publish_is_invisible_and_damage_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let store = local(&tmp.path().join("store"));
    let snaps = Snapshots::new(store.clone(), "learner").unwrap();
    let (one, _) = snaps.publish(1, &model_dir(tmp.path(), 1)).unwrap();
    // A publisher that died after its files, before its manifest.
    let dead = SnapshotId {
        seq: 2,
        sha256: "ab".repeat(32),
    };
    store
        .put(
            &format!("models/learner/{}/vae.safetensors", dead.name()),
            b"half",
        )
        .unwrap();
    assert_eq!(snaps.latest().unwrap(), Some(one.clone()));
    assert_eq!(snaps.list().unwrap(), vec![one.clone()]);
    let err = snaps.fetch(&dead, &tmp.path().join("x")).unwrap_err();
    assert!(
        err.to_string().contains("no manifest"),
        "an unfinished snapshot must say so: {err}"
    );
    assert_eq!(snaps.status(&dead).unwrap(), SnapshotStatus::Missing);
    // A damaged file is named, with both hashes.
    let key = format!("models/learner/{}/dynamics0.safetensors", one.name());
    store.put(&key, b"dyn X").unwrap();
    match snaps.fetch(&one, &tmp.path().join("y")).unwrap_err() {
        Error::ChecksumMismatch { path, .. } => {
            assert!(path.ends_with(format!("{}/dynamics0.safetensors", one.name())))
        }
        e => panic!("expected a checksum mismatch, got {e}"),
    }
    // A manifest that lists other files than its id says is corrupt, not silently used.
    let (three, _) = snaps.publish(3, &model_dir(tmp.path(), 3)).unwrap();
    let mkey = format!("models/learner/{}/manifest.json", three.name());
    let text = String::from_utf8(store.get(&mkey).unwrap().unwrap().0).unwrap();
    let vae3 = hex(&vec![3u8; 5003]);
    store
        .put(&mkey, text.replace(&vae3, &hex(b"other")).as_bytes())
        .unwrap();
    assert!(matches!(
        snaps.fetch(&three, &tmp.path().join("z")),
        Err(Error::Corrupt { .. })
    ));
}

#[test]
fn pruning_keeps_latest_the_newest_and_the_named_and_leaves_tombstones() {
    let tmp = tempfile::tempdir().unwrap();
    let store = local(&tmp.path().join("store"));
    let snaps = Snapshots::new(store.clone(), "learner").unwrap();
    let ids: Vec<SnapshotId> = (1..=8)
        .map(|k| snaps.publish(k, &model_dir(tmp.path(), k)).unwrap().0)
        .collect();
    // An unfinished folder below LATEST: pruning clears it too.
    let dead = format!("models/learner/00000004-{}/vae.safetensors", "cd".repeat(8));
    store.put(&dead, b"half").unwrap();
    let named: HashSet<String> = [ids[1].sha256.clone()].into();
    let pruned = snaps.prune(3, || Ok(named.clone())).unwrap();
    let want: Vec<SnapshotId> = [0, 2, 3, 4].iter().map(|&i| ids[i].clone()).collect();
    assert_eq!(pruned, want);
    let left: Vec<u64> = snaps.list().unwrap().iter().map(|i| i.seq).collect();
    assert_eq!(left, vec![2, 6, 7, 8]);
    assert_eq!(store.get(&dead).unwrap(), None);
    for id in &want {
        match snaps.status(id).unwrap() {
            SnapshotStatus::Pruned(why) => assert!(why.contains("keep_snapshots = 3"), "{why}"),
            s => panic!("{id}: {s:?}"),
        }
        assert!(store
            .list(&format!("models/learner/{}/", id.name()))
            .unwrap()
            .is_empty());
        let err = snaps.fetch(id, &tmp.path().join("p")).unwrap_err();
        assert!(err.to_string().contains("pruned"), "{err}");
    }
    assert_eq!(snaps.status(&ids[1]).unwrap(), SnapshotStatus::Present);
    // keep = 0 still never removes LATEST.
    snaps.prune(0, || Ok(HashSet::new())).unwrap();
    assert_eq!(snaps.list().unwrap(), vec![ids[7].clone()]);
    assert_eq!(snaps.latest().unwrap(), Some(ids[7].clone()));
}

/// A collector's claim keeps its snapshot, including one made while the pruner is between
/// its two reads of the leases; a claim on a pruned snapshot is refused, so the collector
/// never acts with weights that are gone.
#[test]
fn a_snapshot_a_collector_claims_is_not_pruned_and_a_pruned_one_cannot_be_claimed() {
    let tmp = tempfile::tempdir().unwrap();
    let snaps = Snapshots::new(local(&tmp.path().join("store")), "learner").unwrap();
    let ids: Vec<SnapshotId> = (1..=5)
        .map(|k| snaps.publish(k, &model_dir(tmp.path(), k)).unwrap().0)
        .collect();
    assert!(snaps.claim("c-w0", &ids[0]).unwrap());
    // c-w1 claims snapshot 2 after the pruner read the leases the first time.
    let late = snaps.clone();
    let id2 = ids[1].clone();
    let pruned = snaps
        .prune(1, move || {
            assert!(late.claim("c-w1", &id2).unwrap());
            Ok(HashSet::new())
        })
        .unwrap();
    let seqs: Vec<u64> = pruned.iter().map(|i| i.seq).collect();
    assert_eq!(seqs, vec![3, 4], "claimed 1 and 2 stay, 5 is LATEST");
    assert_eq!(snaps.status(&ids[1]).unwrap(), SnapshotStatus::Present);
    assert!(
        snaps.fetch(&ids[1], &tmp.path().join("f")).is_ok(),
        "a tombstone taken back leaves the snapshot whole"
    );
    assert!(!snaps.claim("c-w2", &ids[2]).unwrap(), "3 was pruned");
    let leases = snaps.leases().unwrap();
    assert_eq!(leases.len(), 3);
    // When c-w0 moves on and c-w1 ends, their old snapshots go at the next prune.
    assert!(snaps.claim("c-w0", &ids[4]).unwrap());
    snaps.release("c-w1").unwrap();
    snaps.release("c-w2").unwrap();
    let pruned = snaps.prune(1, || Ok(HashSet::new())).unwrap();
    let seqs: Vec<u64> = pruned.iter().map(|i| i.seq).collect();
    assert_eq!(seqs, vec![1, 2]);
    assert_eq!(snaps.list().unwrap(), vec![ids[4].clone()]);
}

#[test]
fn a_single_process_run_names_snapshots_it_does_not_keep() {
    let tmp = tempfile::tempdir().unwrap();
    let snaps = Snapshots::new(local(tmp.path()), "solo").unwrap();
    let id = SnapshotId {
        seq: 4,
        sha256: "ef".repeat(32),
    };
    assert_eq!(snaps.status(&id).unwrap(), SnapshotStatus::Missing);
    snaps
        .set_run_models(&RunModels {
            kind: "checkpoint".into(),
            keep_snapshots: None,
        })
        .unwrap();
    assert_eq!(snaps.status(&id).unwrap(), SnapshotStatus::NotKept);
    assert!(Snapshots::new(local(tmp.path()), "../up").is_err());
}

#[test]
fn verify_names_each_snapshot_that_episodes_name_and_the_store_lost() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    let store = local(&root);
    let learner = Snapshots::new(store.clone(), "learner").unwrap();
    let kept = learner.publish(1, &model_dir(tmp.path(), 1)).unwrap().0;
    let gone = learner.publish(2, &model_dir(tmp.path(), 2)).unwrap().0;
    learner.publish(3, &model_dir(tmp.path(), 3)).unwrap();
    learner
        .prune(1, || Ok([kept.sha256.clone()].into()))
        .unwrap();
    Snapshots::new(store.clone(), "solo")
        .unwrap()
        .set_run_models(&RunModels {
            kind: "checkpoint".into(),
            keep_snapshots: None,
        })
        .unwrap();
    let lost = SnapshotId {
        seq: 9,
        sha256: "12".repeat(32),
    };
    let names = [
        ("learner", &kept),
        ("learner", &gone),
        ("solo", &lost),
        ("learner", &lost),
        ("learner", &lost),
    ];
    let s = spec();
    let mut w = Dataset::create_or_open(&root, "d", &s, writer()).unwrap();
    for (k, (run, id)) in names.iter().enumerate() {
        let mut e = episode(&s, k as u64, 5);
        e.meta.policy = Some(PolicyRef {
            run: run.to_string(),
            seq: id.seq,
            sha256: id.sha256.clone(),
        });
        w.commit_episode(&e).unwrap();
    }
    let v = w.cut_version(Provenance::default()).unwrap().version;
    assert!(schema::verify::check_version(store.as_ref(), "d", v)
        .problems
        .is_empty());
    let problems = schema::verify::check_policies(store.as_ref(), "d", v);
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].contains(&format!("{lost} of run learner"))
            && problems[0].contains("2 episode(s)")
            && problems[0].contains("missing"),
        "{}",
        problems[0]
    );
}
