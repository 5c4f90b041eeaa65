//! Checking published versions against their manifests, in any store: the manifest's own
//! checksum and schema version, then every listed file's size and sha256. Every bad file is
//! named, rather than stopping at the first.

use crate::error::Result;
use crate::manifest::{Manifest, VersionId, MANIFEST};
use crate::store::Store;
use std::collections::HashMap;

/// One version's outcome.
#[derive(Debug)]
pub struct VersionCheck {
    /// The version.
    pub version: VersionId,
    /// Files checked (the manifest's list).
    pub files: usize,
    /// Bytes hashed.
    pub bytes: u64,
    /// What is wrong, one line per file (empty: the version verifies).
    pub problems: Vec<String>,
}

/// The published versions of dataset `name` in `store`, oldest first: those with a manifest,
/// up to the one `CURRENT` names (one above it is a cut in progress, or an unfinished one).
pub fn versions(store: &dyn Store, name: &str) -> Result<Vec<VersionId>> {
    crate::published::versions_in(store, &crate::Dataset::prefix(name))
}

/// Checks version `v` of dataset `name` in `store`.
pub fn check_version(store: &dyn Store, name: &str, v: VersionId) -> VersionCheck {
    let mut c = VersionCheck {
        version: v,
        files: 0,
        bytes: 0,
        problems: Vec::new(),
    };
    let prefix = crate::Dataset::prefix(name);
    let vprefix = crate::layout::version(&prefix, v);
    let m = match crate::published::manifest_files(store, &prefix, v) {
        Ok(Some((m, sha))) => Manifest::parse(
            &store.display_path(&crate::layout::version_file(&prefix, v, MANIFEST)),
            &m,
            &sha,
        ),
        Ok(None) => {
            c.problems.push("manifest: missing".into());
            return c;
        }
        Err(e) => Err(e),
    };
    let m = match m {
        Ok(m) => m,
        Err(e) => {
            c.problems.push(format!("manifest: {e}"));
            return c;
        }
    };
    c.files = m.files.len();
    let sizes: HashMap<String, u64> = match store.list(&format!("{vprefix}/")) {
        Ok(l) => l.into_iter().map(|o| (o.key, o.size)).collect(),
        Err(e) => {
            c.problems.push(format!("listing: {e}"));
            return c;
        }
    };
    for f in &m.files {
        let key = format!("{vprefix}/{}", f.path);
        match sizes.get(&key) {
            None => c.problems.push(format!("{}: missing", f.path)),
            Some(&n) if n != f.bytes => c.problems.push(format!(
                "{}: {n} bytes, the manifest says {}",
                f.path, f.bytes
            )),
            Some(_) => match store.get(&key) {
                Ok(Some((bytes, _))) => {
                    let sha = crate::fsutil::sha256_hex(&bytes);
                    if sha == f.sha256 {
                        c.bytes += f.bytes;
                    } else {
                        c.problems.push(format!(
                            "{}: checksum mismatch: manifest says {}, file has {sha}",
                            f.path, f.sha256
                        ));
                    }
                }
                Ok(None) => c.problems.push(format!("{}: missing", f.path)),
                Err(e) => c.problems.push(format!("{}: {e}", f.path)),
            },
        }
    }
    c
}

/// Every model snapshot the episodes of version `v` of dataset `name` name must be in the
/// store, or have been pruned on purpose, or belong to a run that keeps none
/// (`schema::snapshot`): one line per snapshot that is not, with the episodes that name it.
/// Call it on a version [`check_version`] passed.
pub fn check_policies(store: &dyn Store, name: &str, v: VersionId) -> Vec<String> {
    let prefix = crate::Dataset::prefix(name);
    let vprefix = crate::layout::version(&prefix, v);
    let m = match crate::published::manifest_files(store, &prefix, v).and_then(|f| {
        let (m, sha) = f.ok_or_else(|| crate::Error::Missing {
            path: store.display_path(&crate::layout::version_file(&prefix, v, MANIFEST)),
        })?;
        Manifest::parse(
            &store.display_path(&crate::layout::version_file(&prefix, v, MANIFEST)),
            &m,
            &sha,
        )
    }) {
        Ok(m) => m,
        Err(e) => return vec![format!("manifest: {e}")],
    };
    let fetch = |rel: &str| -> Result<Vec<u8>> {
        let key = format!("{vprefix}/{rel}");
        store
            .get(&key)?
            .map(|(b, _)| b)
            .ok_or_else(|| crate::Error::Missing {
                path: store.display_path(&key),
            })
    };
    let label = |rel: &str| store.display_path(&format!("{vprefix}/{rel}"));
    let rows = match crate::published::load(&fetch, &label, m) {
        Ok(p) => p.rows,
        Err(e) => return vec![format!("episodes table: {e}")],
    };
    let mut named: std::collections::BTreeMap<(String, crate::SnapshotId), Vec<u64>> =
        Default::default();
    for r in &rows {
        if let Some(p) = &r.meta.policy {
            named
                .entry((p.run.clone(), p.snapshot()))
                .or_default()
                .push(r.episode_index);
        }
    }
    let mut out = Vec::new();
    for ((run, id), episodes) in named {
        let status = crate::snapshot::status_in(store, &run, &id);
        let why = match status {
            Ok(crate::SnapshotStatus::Missing) => {
                "missing: neither kept nor pruned on purpose".to_string()
            }
            Ok(_) => continue,
            Err(e) => e.to_string(),
        };
        let first = episodes[0];
        out.push(format!(
            "model snapshot {id} of run {run} (named by {} episode(s), the first {first}): {why}",
            episodes.len()
        ));
    }
    out
}
