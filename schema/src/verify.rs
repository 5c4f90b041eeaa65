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
