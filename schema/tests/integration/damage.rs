//! Damaged files: each gives a typed error that names the file, and nothing panics.

use crate::common::{episode, spec, writer};
use schema::{Dataset, DatasetReader, Error, Provenance, VersionSel};
use std::path::{Path, PathBuf};

fn dataset(root: &Path, n: u64) -> (PathBuf, Vec<schema::Episode>) {
    let s = spec();
    let eps: Vec<_> = (0..n).map(|k| episode(&s, k, 12)).collect();
    let mut w = Dataset::create_or_open(root, "d", &s, writer()).unwrap();
    for e in &eps {
        w.commit_episode(e).unwrap();
    }
    w.cut_version(Provenance::default()).unwrap();
    (Dataset::dir(root, "d"), eps)
}

fn names(err: &Error, file: &str) -> bool {
    err.to_string().contains(file)
}

#[test]
fn truncated_mcap_is_reported_by_reader_and_recovery() {
    let root = tempfile::tempdir().unwrap();
    let (dir, eps) = dataset(root.path(), 2);
    let raw = dir.join(format!("raw/{}.mcap", eps[1].meta.uuid));
    let bytes = std::fs::read(&raw).unwrap();
    for cut in [bytes.len() - 1, bytes.len() / 2, 10, 0] {
        std::fs::write(&raw, &bytes[..cut]).unwrap();
        let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
        let err = r.read_raw_episode(&eps[1].meta.uuid).unwrap_err();
        assert!(matches!(err, Error::Corrupt { .. }), "cut at {cut}: {err}");
        assert!(names(&err, &format!("{}.mcap", eps[1].meta.uuid)), "{err}");
    }
    // A truncated raw file that no version holds stops the writer from publishing it.
    std::fs::write(&raw, &bytes).unwrap();
    let s = spec();
    let e = episode(&s, 9, 5);
    {
        let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
        w.commit_episode(&e).unwrap();
    }
    let raw9 = dir.join(format!("raw/{}.mcap", e.meta.uuid));
    let b9 = std::fs::read(&raw9).unwrap();
    std::fs::write(&raw9, &b9[..b9.len() - 30]).unwrap();
    let err = Dataset::create_or_open(root.path(), "d", &s, writer())
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::Corrupt { .. }) && names(&err, &format!("{}.mcap", e.meta.uuid)),
        "{err}"
    );
}

#[test]
fn flipped_bytes_in_parquet_fail_verification_and_recovery() {
    let root = tempfile::tempdir().unwrap();
    let (dir, _) = dataset(root.path(), 3);
    let f = dir.join("versions/v000001/data/chunk-000/file-000.parquet");
    let mut b = std::fs::read(&f).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x5a;
    b[mid + 1] ^= 0xff;
    std::fs::write(&f, &b).unwrap();
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    let err = r.verify().unwrap_err();
    assert!(
        matches!(err, Error::ChecksumMismatch { .. }) && names(&err, "file-000.parquet"),
        "{err}"
    );
    // Window reads over the damage never panic (they may fail or, for float bytes, differ).
    for ep in 0..3 {
        let _ = r.window(ep, 0, 12);
    }
    let err = Dataset::create_or_open(root.path(), "d", &spec(), writer())
        .err()
        .unwrap();
    assert!(matches!(err, Error::ChecksumMismatch { .. }), "{err}");
    // Truncated file: refused at open (size differs from the manifest), naming the file.
    std::fs::write(&f, &b[..b.len() - 8]).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::ChecksumMismatch { .. }) && names(&err, "file-000.parquet"),
        "{err}"
    );
    // A reader opened before the damage fails on the window read, naming the file.
    drop(r);
    std::fs::write(&f, &b).unwrap();
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    std::fs::write(&f, &b[..b.len() - 8]).unwrap();
    let err = r.window(0, 0, 1).unwrap_err();
    assert!(names(&err, "file-000.parquet"), "{err}");
}

#[test]
fn edited_manifest_and_unknown_schema_major_are_refused() {
    let root = tempfile::tempdir().unwrap();
    let (dir, _) = dataset(root.path(), 1);
    let m = dir.join("versions/v000001/manifest.json");
    let orig = std::fs::read_to_string(&m).unwrap();
    std::fs::write(
        &m,
        orig.replace("\"total_frames\": 12", "\"total_frames\": 13"),
    )
    .unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::ChecksumMismatch { .. }) && names(&err, "manifest.json"),
        "{err}"
    );

    // A consistent manifest (checksum updated) from a future major version.
    let current = format!("\"schema_version\": \"{}\"", schema::SCHEMA_VERSION);
    assert!(orig.contains(&current), "{orig}");
    let future = orig.replace(&current, "\"schema_version\": \"2.0.0\"");
    std::fs::write(&m, &future).unwrap();
    let sha = {
        use sha2::Digest;
        let d = sha2::Sha256::digest(future.as_bytes());
        d.iter().map(|b| format!("{b:02x}")).collect::<String>()
    };
    std::fs::write(dir.join("versions/v000001/manifest.sha256"), sha).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::UnsupportedSchema { supported: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("2.0.0"), "{err}");
}

#[test]
fn missing_files_and_versions_are_named() {
    let root = tempfile::tempdir().unwrap();
    let (dir, _) = dataset(root.path(), 1);
    let err = DatasetReader::open(root.path(), "d", VersionSel::Pinned("v7".into()))
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::NotFound(_)) && err.to_string().contains("v000007"),
        "{err}"
    );
    let err = DatasetReader::open(root.path(), "d", VersionSel::Pinned("seven".into()))
        .err()
        .unwrap();
    assert!(matches!(err, Error::NotFound(_)), "{err}");
    std::fs::remove_file(dir.join("versions/v000001/meta/tasks.parquet")).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::Missing { .. }) && names(&err, "tasks.parquet"),
        "{err}"
    );
    std::fs::remove_file(dir.join("CURRENT")).unwrap();
    let err = DatasetReader::open(root.path(), "d", VersionSel::Current)
        .err()
        .unwrap();
    assert!(
        matches!(err, Error::Missing { .. }) && names(&err, "CURRENT"),
        "{err}"
    );
}

#[test]
fn non_utf8_task_text_in_mcap_is_a_clear_error() {
    let root = tempfile::tempdir().unwrap();
    let (dir, eps) = dataset(root.path(), 1);
    let raw = dir.join(format!("raw/{}.mcap", eps[0].meta.uuid));
    let mut b = std::fs::read(&raw).unwrap();
    let task = b"open the drawer";
    let at = b
        .windows(task.len())
        .position(|w| w == task)
        .expect("task text is stored uncompressed in the metadata record");
    b[at] = 0xff;
    b[at + 1] = 0xfe;
    std::fs::write(&raw, &b).unwrap();
    let r = DatasetReader::open(root.path(), "d", VersionSel::Current).unwrap();
    let err = r.read_raw_episode(&eps[0].meta.uuid).unwrap_err();
    assert!(
        matches!(err, Error::Corrupt { .. }) && names(&err, ".mcap"),
        "{err}"
    );
}
