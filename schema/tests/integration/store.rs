//! Writer and reader on real files: round trip, idempotent commits, locking, spec checks,
//! recovery, and typed errors on damaged files.

use crate::common::{episode, spec, writer};
use schema::{Dataset, DatasetReader, Error, Provenance, VersionSel};
use std::os::unix::fs::MetadataExt;

/// Every file under `dir` with its size and modification time, in order.
fn tree(dir: &std::path::Path) -> Vec<(std::path::PathBuf, u64, i64, i64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                stack.push(p);
            } else {
                out.push((p, m.len(), m.mtime(), m.mtime_nsec()));
            }
        }
    }
    out.sort();
    out
}

fn prov(reason: &str) -> Provenance {
    Provenance {
        reason: reason.into(),
        run_id: Some("run-0".into()),
        seed: Some(7),
        ..Default::default()
    }
}

#[test]
fn round_trip_two_versions_bit_exact() {
    let root = tempfile::tempdir().unwrap();
    let spec = spec();
    let eps: Vec<_> = (0..12)
        .map(|k| episode(&spec, k, 20 + k as usize))
        .collect();
    let mut w = Dataset::create_or_open(root.path(), "d", &spec, writer()).unwrap();
    for e in &eps[..7] {
        let c = w.commit_episode(e).unwrap();
        assert!(!c.duplicate);
    }
    let v1 = w.cut_version(prov("test")).unwrap();
    assert_eq!(
        (v1.version.to_string().as_str(), v1.new_episodes),
        ("v000001", 7)
    );
    for e in &eps[7..] {
        w.commit_episode(e).unwrap();
    }
    // A retry of an already committed episode stores nothing new.
    let again = w.commit_episode(&eps[3]).unwrap();
    assert!(again.duplicate);
    let v2 = w.cut_version(prov("test")).unwrap();
    assert_eq!(v2.new_episodes, 5);
    // Nothing pending: no new version.
    assert!(!w.cut_version(prov("test")).unwrap().created);
    drop(w);

    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.version().to_string(), "v000002");
    r.verify().unwrap();
    assert_eq!(r.episodes().len(), 12);
    let mut from = 0;
    for (k, (info, e)) in r.episodes().iter().zip(&eps).enumerate() {
        assert_eq!(info.episode_index, k as u64);
        assert_eq!(info.from_index, from);
        assert_eq!(info.length, e.len() as u64);
        assert_eq!(info.meta, e.meta);
        from = info.to_index;
        assert_eq!(
            r.episode_steps(k as u64).unwrap(),
            e.steps,
            "episode {k} differs"
        );
        let raw = r.read_raw_episode(&e.meta.uuid).unwrap();
        assert_eq!(raw.episode, *e);
        assert!(raw.episode.final_observation.is_some());
        assert_eq!(raw.stamp.seq, k as u64 + 1, "one writer's commit counter");
        assert_eq!(r.final_observation(k as u64).unwrap(), e.final_observation);
    }
    assert!(r.has_final_observations());
    assert_eq!(r.total_frames(), from);
    let win = r.window(5, 3, 4).unwrap();
    assert_eq!(win.len, 4);
    for i in 0..4 {
        assert_eq!(win.step(i, r.spec()), eps[5].steps[3 + i]);
    }
    assert_eq!(win.done, vec![false; 4]);
    assert!(
        r.window(5, 20, 10).is_err(),
        "a window past the episode end is refused"
    );

    // The pinned older version still has 7 episodes, and its data file is shared, not copied.
    let r1 = DatasetReader::open(root.path(), "d", VersionSel::Pinned("v1".into())).unwrap();
    assert_eq!(r1.episodes().len(), 7);
    r1.verify().unwrap();
    let f = "data/chunk-000/file-000.parquet";
    let a = std::fs::metadata(r1.version_dir().join(f)).unwrap();
    let b = std::fs::metadata(r.version_dir().join(f)).unwrap();
    assert_eq!(a.ino(), b.ino(), "v2 hard-links v1's data file");
    assert!(r
        .version_dir()
        .join("data/chunk-000/file-001.parquet")
        .exists());
    let m = r.manifest();
    assert_eq!(m.parent.map(|p| p.to_string()), Some("v000001".into()));
    assert_eq!(m.file(f).unwrap().episodes, Some([0, 7]));
    assert_eq!(
        m.file("data/chunk-000/file-001.parquet").unwrap().episodes,
        Some([7, 12])
    );

    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(r.version_dir().join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["total_episodes"], 12);
    assert_eq!(info["total_frames"], from);
    assert_eq!(info["total_tasks"], 2);
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["features"]["observation.image"]["dtype"], "image");
    assert_eq!(r.tasks(), ["open the drawer", "explore the drawer ✓"]);
    assert_eq!(
        DatasetReader::versions(&Dataset::dir(root.path(), "d"))
            .unwrap()
            .len(),
        2
    );
}

#[test]
fn writers_share_a_dataset_and_specs_must_match() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let mut a = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    let mut b = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    a.commit_episode(&episode(&s, 0, 5)).unwrap();
    b.commit_episode(&episode(&s, 1, 6)).unwrap();
    // Either writer's cut publishes both writers' committed episodes.
    let cut = b.cut_version(prov("both")).unwrap();
    assert_eq!((cut.new_episodes, cut.created), (2, true));
    assert!(!a.cut_version(prov("again")).unwrap().created);
    drop((a, b));
    let mut other = s.clone();
    other.fps = 20;
    other.action_names.pop();
    other.action_low.pop();
    other.action_high.pop();
    let before = tree(root.path());
    let err = Dataset::create_or_open(root.path(), "d", &other, writer())
        .err()
        .unwrap();
    let msg = err.to_string();
    assert!(matches!(err, Error::SpecMismatch { .. }), "{msg}");
    assert!(
        msg.contains("fps 10 vs 20") && msg.contains("action space"),
        "{msg}"
    );
    // A refused writer writes nothing: not a file is added, removed or changed.
    assert_eq!(tree(root.path()), before, "a refused writer wrote");

    // A dataset of another schema major (a newer build's) refuses the writer, which writes
    // nothing either.
    let ds_json = Dataset::dir(root.path(), "d").join("dataset.json");
    let text = std::fs::read_to_string(&ds_json).unwrap();
    let major = format!("\"{}\"", schema::SCHEMA_VERSION);
    assert!(text.contains(&major), "{text}");
    std::fs::write(&ds_json, text.replace(&major, "\"9.0.0\"")).unwrap();
    let before = tree(root.path());
    let err = Dataset::create_or_open(root.path(), "d", &s, writer())
        .err()
        .unwrap();
    assert!(matches!(err, Error::UnsupportedSchema { .. }), "{err}");
    assert_eq!(tree(root.path()), before, "a refused writer wrote");
    std::fs::write(&ds_json, text).unwrap();
    // Another domain with the same spaces may append.
    let mut same = s.clone();
    same.domain = "door".into();
    Dataset::create_or_open(root.path(), "d", &same, writer()).unwrap();
}

#[test]
fn recovery_publishes_committed_episodes_and_removes_partials() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let eps: Vec<_> = (0..4).map(|k| episode(&s, k, 10)).collect();
    {
        let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
        w.commit_episode(&eps[0]).unwrap();
        w.cut_version(prov("a")).unwrap();
        w.commit_episode(&eps[1]).unwrap();
        w.commit_episode(&eps[2]).unwrap();
        // Dropped without cutting: as if the process died here.
    }
    let dir = Dataset::dir(root.path(), "d");
    // Leftovers of interrupted writes: abandoned ones (older than the stated limit) go, a
    // fresh one may belong to a live writer and stays.
    let old = std::time::SystemTime::now() - schema::ABANDONED_AFTER * 2;
    let age = |p: &std::path::Path| {
        std::fs::File::open(p).unwrap().set_modified(old).unwrap();
    };
    std::fs::write(dir.join("raw/0000-dead.mcap.partial"), b"half an episode").unwrap();
    age(&dir.join("raw/0000-dead.mcap.partial"));
    std::fs::write(dir.join("raw/.tmp-dead"), b"half a put").unwrap();
    age(&dir.join("raw/.tmp-dead"));
    std::fs::write(dir.join("raw/.tmp-live"), b"a put in progress").unwrap();
    std::fs::create_dir_all(dir.join("versions/.tmp-v000009/data")).unwrap();
    age(&dir.join("versions/.tmp-v000009"));
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    assert_eq!(w.current_version().unwrap().to_string(), "v000002");
    assert_eq!(w.pending_count().unwrap(), 0);
    assert!(!dir.join("raw/0000-dead.mcap.partial").exists());
    assert!(!dir.join("raw/.tmp-dead").exists());
    assert!(dir.join("raw/.tmp-live").exists());
    assert!(!dir.join("versions/.tmp-v000009").exists());
    assert!(w.commit_episode(&eps[2]).unwrap().duplicate);
    w.commit_episode(&eps[3]).unwrap();
    drop(w);
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.episodes().len(), 3);
    assert_eq!(r.manifest().provenance.reason, "recovery");
    // The episode committed after the recovery gets the next index at the next cut.
    let w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    assert_eq!(w.current_version().unwrap().to_string(), "v000003");
    drop(w);
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.episodes()[3].meta.uuid, eps[3].meta.uuid);
    assert_eq!(r.episodes()[3].episode_index, 3);
}

#[test]
fn invalid_episodes_are_refused_with_the_reason() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    let mut e = episode(&s, 0, 5);
    e.steps[2].image.pop();
    let msg = w.commit_episode(&e).unwrap_err().to_string();
    assert!(msg.contains("step 2: image has 12287 bytes"), "{msg}");
    let mut e = episode(&s, 0, 5);
    e.steps[1].action[4] = f32::NAN;
    let msg = w.commit_episode(&e).unwrap_err().to_string();
    assert!(msg.contains("step 1: action[4] is not finite"), "{msg}");
    let mut e = episode(&s, 0, 5);
    e.steps[0].extras.clear();
    assert!(matches!(
        w.commit_episode(&e),
        Err(Error::InvalidEpisode { .. })
    ));
    let e = schema::Episode {
        steps: vec![],
        ..episode(&s, 0, 1)
    };
    assert!(w
        .commit_episode(&e)
        .unwrap_err()
        .to_string()
        .contains("no steps"));
    assert!(matches!(w.cut_version(prov("x")), Err(Error::Empty { .. })));
    assert_eq!(w.episode_count().unwrap(), 0, "nothing was committed");
}
