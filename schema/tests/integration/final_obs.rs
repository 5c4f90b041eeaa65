//! The final observation of each episode (the `s'` of its last transition): bit-exact round
//! trips through the raw MCAP, recovery and the Parquet versions; datasets written before it
//! existed (schema 1.0) still open, verify and read, and report it missing instead of failing.

use crate::common::{episode, old_episode, spec, writer};
use schema::{
    Dataset, DatasetReader, Episode, Error, FinalObservation, McapImage, Provenance, VersionSel,
};
use sha2::Digest;
use std::os::unix::fs::MetadataExt;
use std::path::Path;

const FINAL_0: &str = "meta/final_observations/chunk-000/file-000.parquet";
const FINAL_1: &str = "meta/final_observations/chunk-000/file-001.parquet";

fn prov() -> Provenance {
    Provenance {
        reason: "test".into(),
        ..Default::default()
    }
}

/// Equal bytes, and floats equal bit for bit (so -0.0 and 0.0 differ).
fn assert_bit_exact(got: &FinalObservation, want: &FinalObservation, what: &str) {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(got.image == want.image, "{what}: image differs");
    assert_eq!(bits(&got.state), bits(&want.state), "{what}: state");
    assert_eq!(
        bits(&got.env_state),
        bits(&want.env_state),
        "{what}: env_state"
    );
    assert_eq!(
        got.timestamp.to_bits(),
        want.timestamp.to_bits(),
        "{what}: timestamp"
    );
}

fn raw_path(root: &Path, e: &Episode) -> std::path::PathBuf {
    Dataset::dir(root, "d").join(format!("raw/{}.mcap", e.meta.uuid))
}

fn final_of(e: &Episode) -> &FinalObservation {
    e.final_observation
        .as_ref()
        .expect("the test episode has a final observation")
}

#[test]
fn final_observations_round_trip_through_mcap_and_versions() {
    for images in [McapImage::Raw, McapImage::Png] {
        let root = tempfile::tempdir().unwrap();
        let s = spec();
        let mut eps: Vec<_> = (0..8).map(|k| episode(&s, k, 6 + k as usize)).collect();
        // Values that only a bit-exact store keeps.
        let last_t = eps[2].steps.last().unwrap().timestamp;
        let f = eps[2].final_observation.as_mut().unwrap();
        f.state[0] = -0.0;
        f.env_state[1] = f32::MIN_POSITIVE / 4.0; // subnormal
        f.timestamp = last_t; // equal to the last step's: allowed
        let mut w = Dataset::create_or_open(
            root.path(),
            "d",
            &s,
            schema::WriterInfo { images, ..writer() },
        )
        .unwrap();
        for e in &eps[..5] {
            w.commit_episode(e).unwrap();
        }
        w.cut_version(prov()).unwrap();
        for e in &eps[5..] {
            w.commit_episode(e).unwrap();
        }
        w.cut_version(prov()).unwrap();
        drop(w);

        let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
        r.verify().unwrap();
        assert!(r.has_final_observations());
        for (k, e) in eps.iter().enumerate() {
            let what = format!("{images:?} episode {k}");
            let raw = r.read_raw_episode(&e.meta.uuid).unwrap();
            assert_bit_exact(
                final_of(&raw.episode),
                final_of(e),
                &format!("{what} (MCAP)"),
            );
            let bytes = std::fs::read(raw_path(root.path(), e)).unwrap();
            assert!(
                has_channel(&bytes, "/final/camera") && has_channel(&bytes, "/final/observation")
            );
            let got = r.final_observation(k as u64).unwrap().expect("stored");
            assert_bit_exact(&got, final_of(e), &format!("{what} (Parquet)"));
            // The steps are untouched: no padded frame.
            assert_eq!(r.episodes()[k].length, e.len() as u64);
            assert_eq!(r.episode_steps(k as u64).unwrap(), e.steps);
        }
        // One file per cut, listed with its rows and episodes; v2 links v1's.
        let m = r.manifest();
        let f0 = m.file(FINAL_0).unwrap();
        assert_eq!((f0.rows, f0.episodes), (Some(5), Some([0, 5])));
        let f1 = m.file(FINAL_1).unwrap();
        assert_eq!((f1.rows, f1.episodes), (Some(3), Some([5, 8])));
        let r1 = DatasetReader::open(root.path(), "d", VersionSel::Pinned("v1".into())).unwrap();
        assert!(r1.manifest().file(FINAL_1).is_none());
        assert_eq!(
            std::fs::metadata(r1.version_dir().join(FINAL_0))
                .unwrap()
                .ino(),
            std::fs::metadata(r.version_dir().join(FINAL_0))
                .unwrap()
                .ino(),
            "v2 hard-links v1's final observation file"
        );
        assert!(matches!(r.final_observation(8), Err(Error::NotFound(_))));
        // LeRobot's view is unchanged: the frames are the steps only.
        let info: serde_json::Value =
            serde_json::from_slice(&std::fs::read(r.version_dir().join("meta/info.json")).unwrap())
                .unwrap();
        let frames: usize = eps.iter().map(Episode::len).sum();
        assert_eq!(info["total_frames"], frames);
    }
}

#[test]
fn recovery_publishes_the_final_observations_from_the_mcap() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let eps: Vec<_> = (0..3).map(|k| episode(&s, k, 7)).collect();
    {
        let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
        for e in &eps {
            w.commit_episode(e).unwrap();
        }
        // Dropped without a cut: as if the process died here.
    }
    let w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    assert_eq!(w.pending_count().unwrap(), 0);
    drop(w);
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.manifest().provenance.reason, "recovery");
    r.verify().unwrap();
    for (k, e) in eps.iter().enumerate() {
        let got = r.final_observation(k as u64).unwrap().unwrap();
        assert_bit_exact(&got, final_of(e), &format!("recovered episode {k}"));
    }
}

/// Rewrites a dataset written by this build into what schema 1.0 wrote: the schema version in
/// `dataset.json`, the manifests, `meta/beed.json` and the MCAP metadata (the files hold no
/// final observation already, so nothing else differs).
fn downgrade_to_schema_1_0(dir: &Path) {
    let (new, old) = (schema::SCHEMA_VERSION, "1.0.0");
    assert_eq!(new.len(), old.len(), "same length: MCAP offsets stay valid");
    let replace = |p: &Path| {
        let b = std::fs::read(p).unwrap();
        let (from, to) = (new.as_bytes(), old.as_bytes());
        // Only the version that follows a `schema_version` key: pixel bytes can spell
        // "1.3.0" by chance.
        let key = b"schema_version";
        let named = |b: &[u8], i: usize| {
            b[i.saturating_sub(key.len() + 8)..i]
                .windows(key.len())
                .any(|w| w == key)
        };
        let at: Vec<usize> = (0..b.len().saturating_sub(from.len()))
            .filter(|&i| &b[i..i + from.len()] == from && named(&b, i))
            .collect();
        assert_eq!(
            at.len(),
            1,
            "{} should name its schema version once",
            p.display()
        );
        let mut b = b;
        b[at[0]..at[0] + to.len()].copy_from_slice(to);
        std::fs::write(p, b).unwrap();
    };
    replace(&dir.join("dataset.json"));
    for e in std::fs::read_dir(dir.join("raw")).unwrap() {
        replace(&e.unwrap().path());
    }
    for v in DatasetReader::versions(dir).unwrap() {
        let vdir = dir.join("versions").join(v.to_string());
        let beed = vdir.join("meta/beed.json");
        replace(&beed);
        let mpath = vdir.join("manifest.json");
        let mut m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&mpath).unwrap()).unwrap();
        m["schema_version"] = old.into();
        let sha = hex(&std::fs::read(&beed).unwrap());
        for f in m["files"].as_array_mut().unwrap() {
            if f["path"] == "meta/beed.json" {
                f["sha256"] = sha.clone().into();
            }
        }
        let bytes = serde_json::to_vec_pretty(&m).unwrap();
        std::fs::write(&mpath, &bytes).unwrap();
        std::fs::write(vdir.join("manifest.sha256"), format!("{}\n", hex(&bytes))).unwrap();
    }
}

fn hex(b: &[u8]) -> String {
    sha2::Sha256::digest(b)
        .iter()
        .map(|x| format!("{x:02x}"))
        .collect()
}

/// Whether the MCAP file `b` has a channel on `topic` (the summary section repeats the channel
/// records uncompressed; a topic is stored as a u32 length and the bytes).
fn has_channel(b: &[u8], topic: &str) -> bool {
    let mut pat = (topic.len() as u32).to_le_bytes().to_vec();
    pat.extend_from_slice(topic.as_bytes());
    b.windows(pat.len()).any(|w| w == pat)
}

/// Every path under `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.push(p.strip_prefix(dir).unwrap().to_string_lossy().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn datasets_from_before_final_observations_still_work() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let old: Vec<_> = (0..4).map(|k| old_episode(&s, k, 9)).collect();
    let dir = Dataset::dir(root.path(), "d");
    {
        let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
        for e in &old[..3] {
            w.commit_episode(e).unwrap();
        }
        w.cut_version(prov()).unwrap();
        // One committed but never published: the next writer recovers it.
        w.commit_episode(&old[3]).unwrap();
    }
    // Exactly the layout of schema 1.0: no final observation file, channel or marker.
    let v1 = dir.join("versions/v000001");
    assert_eq!(
        tree(&v1),
        [
            "data",
            "data/chunk-000",
            "data/chunk-000/file-000.parquet",
            "manifest.json",
            "manifest.sha256",
            "meta",
            "meta/beed.json",
            "meta/episodes",
            "meta/episodes/chunk-000",
            "meta/episodes/chunk-000/file-000.parquet",
            "meta/info.json",
            "meta/stats.json",
            "meta/tasks.parquet",
        ]
    );
    let raw0 = std::fs::read(dir.join(format!("raw/{}.mcap", old[0].meta.uuid))).unwrap();
    assert!(has_channel(&raw0, "/camera"));
    assert!(!has_channel(&raw0, "/final/camera") && !has_channel(&raw0, "/final/observation"));
    downgrade_to_schema_1_0(&dir);

    // Read it as a 1.0 dataset: opens, verifies, reads, and says the final observations are
    // missing rather than failing.
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.manifest().schema_version, "1.0.0");
    r.verify().unwrap();
    assert!(!r.has_final_observations());
    for (k, e) in old[..3].iter().enumerate() {
        assert_eq!(r.episode_steps(k as u64).unwrap(), e.steps);
        assert_eq!(r.final_observation(k as u64).unwrap(), None);
        let raw = r.read_raw_episode(&e.meta.uuid).unwrap();
        assert_eq!(raw.schema_version, "1.0.0");
        assert_eq!(raw.episode, *e);
    }
    assert!(matches!(r.final_observation(3), Err(Error::NotFound(_))));

    // A writer of this build appends to it: recovery publishes the unpublished 1.0 episode
    // (still without a final observation), then new episodes bring theirs.
    let new: Vec<_> = (4..6).map(|k| episode(&s, k, 5)).collect();
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    assert_eq!(w.current_version().unwrap().to_string(), "v000002");
    let v2 = dir.join("versions/v000002");
    assert!(!v2.join("meta/final_observations").exists());
    for e in &new {
        w.commit_episode(e).unwrap();
    }
    w.cut_version(prov()).unwrap();
    drop(w);
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    assert_eq!(r.version().to_string(), "v000003");
    r.verify().unwrap();
    assert!(r.has_final_observations());
    for k in 0..4 {
        assert_eq!(r.final_observation(k).unwrap(), None, "episode {k}");
    }
    for (k, e) in new.iter().enumerate() {
        let got = r.final_observation(4 + k as u64).unwrap().unwrap();
        assert_bit_exact(&got, final_of(e), &format!("appended episode {k}"));
    }
    assert_eq!(r.manifest().file(FINAL_0).unwrap().episodes, Some([4, 6]));
    // The older versions still read as they did.
    for v in ["v1", "v2"] {
        let r = DatasetReader::open(root.path(), "d", VersionSel::Pinned(v.into())).unwrap();
        r.verify().unwrap();
        assert!(!r.has_final_observations(), "{v}");
        assert_eq!(r.final_observation(0).unwrap(), None);
    }
}

#[test]
fn invalid_final_observations_are_refused_with_the_reason() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    type Damage = fn(&mut FinalObservation);
    let cases: [(&str, Damage); 5] = [
        ("final observation: image has 12287 bytes", |o| {
            o.image.pop();
        }),
        (
            "final observation: state has 4 values, the spec declares 5",
            |o| {
                o.state.pop();
            },
        ),
        ("final observation: env_state[2] is not finite", |o| {
            o.env_state[2] = f32::INFINITY
        }),
        (
            "final observation: timestamp 0.1 is not finite or is before",
            |o| o.timestamp = 0.1,
        ),
        ("final observation: timestamp NaN", |o| {
            o.timestamp = f32::NAN
        }),
    ];
    for (want, damage) in cases {
        let mut e = episode(&s, 0, 5);
        damage(e.final_observation.as_mut().unwrap());
        let err = w.commit_episode(&e).unwrap_err();
        assert!(
            matches!(err, Error::InvalidEpisode { .. }) && err.to_string().contains(want),
            "{err}"
        );
    }
    assert_eq!(w.episode_count().unwrap(), 0, "nothing was committed");
}

#[test]
fn damaged_final_observation_files_are_detected() {
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    for k in 0..3 {
        w.commit_episode(&episode(&s, k, 4)).unwrap();
    }
    w.cut_version(prov()).unwrap();
    drop(w);
    let f = Dataset::dir(root.path(), "d")
        .join("versions/v000001")
        .join(FINAL_0);
    let mut b = std::fs::read(&f).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x5a;
    std::fs::write(&f, &b).unwrap();
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    let err = r.verify().unwrap_err();
    assert!(
        matches!(err, Error::ChecksumMismatch { .. }) && err.to_string().contains("file-000"),
        "{err}"
    );
    // Reads over the damage never panic.
    for k in 0..3 {
        let _ = r.final_observation(k);
    }
    // Truncated: refused at open (its size differs from the manifest's).
    std::fs::write(&f, &b[..b.len() - 8]).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::ChecksumMismatch { .. })
            && err.to_string().contains("final_observations"),
        "{err}"
    );
    // Removed: named as missing.
    std::fs::remove_file(&f).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(matches!(err, Error::Missing { .. }), "{err}");
}

#[test]
fn dataset_md_shows_the_transitions_example_verbatim() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let md = std::fs::read_to_string(dir.join("DATASET.md")).unwrap();
    let py = std::fs::read_to_string(dir.join("examples/transitions.py")).unwrap();
    assert!(
        md.contains(&format!("```python\n{py}```")),
        "the snippet in DATASET.md differs from examples/transitions.py: copy the file into it"
    );
}
