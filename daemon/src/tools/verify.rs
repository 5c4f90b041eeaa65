//! `beed verify`: checks one version of a dataset, or every version, against its manifest:
//! the manifest's own checksum and schema version, then every listed file's size and sha256.
//! It names every bad file rather than stopping at the first.

use anyhow::{Context, Result};
use schema::manifest::{Manifest, VersionId};
use std::path::Path;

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

/// Checks the version folder `vdir`.
pub fn check_version(vdir: &Path, version: VersionId) -> VersionCheck {
    let mut c = VersionCheck {
        version,
        files: 0,
        bytes: 0,
        problems: Vec::new(),
    };
    let m = match Manifest::load(vdir) {
        Ok(m) => m,
        Err(e) => {
            c.problems.push(format!("manifest: {e}"));
            return c;
        }
    };
    c.files = m.files.len();
    for f in &m.files {
        let p = vdir.join(&f.path);
        match std::fs::metadata(&p) {
            Err(_) => c.problems.push(format!("{}: missing", f.path)),
            Ok(md) if md.len() != f.bytes => c.problems.push(format!(
                "{}: {} bytes, the manifest says {}",
                f.path,
                md.len(),
                f.bytes
            )),
            Ok(_) => match f.verify(vdir) {
                Ok(()) => c.bytes += f.bytes,
                Err(e) => c.problems.push(format!("{}: {e}", f.path)),
            },
        }
    }
    c
}

/// Checks version `version` (or every published version) of dataset `name` in `data_dir`.
pub fn verify(
    data_dir: &Path,
    name: &str,
    version: Option<VersionId>,
) -> Result<Vec<VersionCheck>> {
    let dir = schema::Dataset::dir(data_dir, name);
    if !dir.is_dir() {
        anyhow::bail!("no dataset '{name}' in {}", data_dir.display());
    }
    let versions = match version {
        Some(v) => vec![v],
        None => schema::DatasetReader::versions(&dir)
            .with_context(|| format!("listing the versions of '{name}'"))?,
    };
    Ok(versions
        .into_iter()
        .map(|v| check_version(&dir.join("versions").join(v.to_string()), v))
        .collect())
}
