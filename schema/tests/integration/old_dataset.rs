//! A dataset written by the schema-1.1 writer (before the many-writer protocol: episode
//! indexes assigned at commit, a `LOCK` file, no commit stamps) still reads, verifies and
//! takes new episodes from this build: its unpublished episode is recovered, and the indexes
//! stay contiguous.

use crate::common::{episode, spec, writer};
use schema::{Dataset, DatasetReader, EnvSpec, Provenance, VersionSel};
use std::path::Path;

fn small_spec() -> EnvSpec {
    let mut s = spec();
    (s.image.height, s.image.width) = (16, 16);
    s
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// The fixture, copied under `root/datasets/old`, with the lock file its writer left.
fn old_dataset(root: &Path) -> std::path::PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/schema-1.1");
    let dir = Dataset::dir(root, "old");
    copy_tree(&src, &dir);
    std::fs::write(dir.join("LOCK"), "pid 4194303 (schema-tests 0.0.1)").unwrap();
    dir
}

#[test]
fn a_schema_1_1_dataset_reads_verifies_and_takes_new_episodes() {
    let root = tempfile::tempdir().unwrap();
    let s = small_spec();
    old_dataset(root.path());

    // Read as it is: both versions verify and hold the episodes their writer committed.
    for (v, n) in [(1, 3), (2, 5)] {
        let r =
            DatasetReader::open(root.path(), "old", VersionSel::Pinned(format!("v{v}"))).unwrap();
        assert_eq!(r.manifest().schema_version, "1.1.0");
        r.verify().unwrap();
        assert_eq!(r.episodes().len(), n, "v{v}");
        for k in 0..n as u64 {
            let want = episode(&s, k, 4);
            assert_eq!(r.episode_steps(k).unwrap(), want.steps, "v{v} episode {k}");
            assert_eq!(r.episodes()[k as usize].meta.uuid, want.meta.uuid);
            assert_eq!(r.final_observation(k).unwrap(), want.final_observation);
        }
    }

    // A writer of this build opens it (the old lock does not stop it), publishes the episode
    // the old writer committed but never cut, and appends after it.
    let mut w = Dataset::create_or_open(root.path(), "old", &s, writer()).unwrap();
    assert_eq!(w.current_version().unwrap().to_string(), "v000003");
    for k in 6..8 {
        w.commit_episode(&episode(&s, k, 4)).unwrap();
    }
    // A retried commit of an old writer's episode is a duplicate, not a new episode.
    assert!(w.commit_episode(&episode(&s, 2, 4)).unwrap().duplicate);
    let cut = w
        .cut_version(Provenance {
            reason: "after the upgrade".into(),
            ..Default::default()
        })
        .unwrap();
    assert_eq!(
        (cut.version.to_string().as_str(), cut.new_episodes),
        ("v000004", 2)
    );
    drop(w);

    let r = DatasetReader::open(root.path(), "old", VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.episodes().len(), 8);
    let mut next_frame = 0;
    for (k, e) in r.episodes().iter().enumerate() {
        let want = episode(&s, k as u64, 4);
        assert_eq!(e.episode_index, k as u64);
        assert_eq!(e.meta.uuid, want.meta.uuid, "episode {k} moved");
        assert_eq!((e.from_index, e.length), (next_frame, 4), "episode {k}");
        next_frame = e.to_index;
        assert_eq!(
            r.episode_steps(k as u64).unwrap(),
            want.steps,
            "episode {k}"
        );
    }
    // The old versions are untouched.
    for v in [1u64, 2] {
        let old =
            DatasetReader::open(root.path(), "old", VersionSel::Pinned(format!("v{v}"))).unwrap();
        old.verify().unwrap();
    }
}
