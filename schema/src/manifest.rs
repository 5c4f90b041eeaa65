//! `versions/vNNNNNN/manifest.json`: every file of a version with its sha256, size, rows and
//! episode range, plus lineage and provenance. A sidecar `manifest.sha256` holds the sha256 of
//! the manifest itself, so an edited manifest is detected too.

use crate::error::{Error, Result};
use crate::fsutil;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Name of a version: `v` and six digits (`v000001`); `v1` and `1` parse too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct VersionId(pub u64);

impl fmt::Display for VersionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "v{:06}", self.0)
    }
}

impl std::str::FromStr for VersionId {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let digits = s.strip_prefix('v').unwrap_or(s);
        match digits.parse::<u64>() {
            Ok(n) if n > 0 && !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) => {
                Ok(VersionId(n))
            }
            _ => Err(Error::NotFound(format!(
                "{s:?} is not a version name (expected v000001, or v1)"
            ))),
        }
    }
}

impl Serialize for VersionId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for VersionId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Where a version's new episodes came from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The run that collected them, if one did.
    pub run_id: Option<String>,
    /// The run's configuration, as given.
    pub config: serde_json::Value,
    /// The run's seed.
    pub seed: Option<u64>,
    /// The git revision of the program that collected them.
    pub git_rev: Option<String>,
    /// Why the version was cut (e.g. `"every 100 episodes"`, `"stop"`, `"request"`, `"recovery"`).
    pub reason: String,
}

/// One file of a version.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// Path relative to the version directory, `/`-separated.
    pub path: String,
    /// Lower-case hex sha256 of the content.
    pub sha256: String,
    /// Size in bytes.
    pub bytes: u64,
    /// Rows, for Parquet files.
    pub rows: Option<u64>,
    /// Episode range `[first, last + 1)`, for data files.
    pub episodes: Option<[u64; 2]>,
}

impl FileEntry {
    /// Hashes the file under the version folder `dir` and compares it with the recorded sha256.
    pub fn verify(&self, dir: &Path) -> Result<()> {
        let p = dir.join(&self.path);
        let (sha, _) = fsutil::sha256_file(&p)?;
        if sha != self.sha256 {
            return Err(Error::ChecksumMismatch {
                path: p,
                expected: self.sha256.clone(),
                actual: sha,
            });
        }
        Ok(())
    }
}

/// The manifest of one version.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// This version.
    pub version: VersionId,
    /// The version it extends, if any.
    pub parent: Option<VersionId>,
    /// Schema version (semver) of the files.
    pub schema_version: String,
    /// The writing program and its version.
    pub writer: String,
    /// When it was cut, milliseconds since the Unix epoch.
    pub created_unix_ms: u64,
    /// Episodes in the version.
    pub total_episodes: u64,
    /// Frames in the version.
    pub total_frames: u64,
    /// Where the new episodes came from.
    pub provenance: Provenance,
    /// Every file of the version except the manifest and its checksum.
    pub files: Vec<FileEntry>,
}

/// File name of the manifest in a version directory.
pub const MANIFEST: &str = "manifest.json";
/// File name of the manifest's checksum.
pub const MANIFEST_SHA: &str = "manifest.sha256";

impl Manifest {
    /// The bytes of `manifest.json` and of `manifest.sha256`.
    pub(crate) fn encode(&self) -> (Vec<u8>, Vec<u8>) {
        let bytes = serde_json::to_vec_pretty(self).expect("a manifest serializes");
        let sha = format!("{}\n", fsutil::sha256_hex(&bytes)).into_bytes();
        (bytes, sha)
    }

    /// Loads and checks the manifest of the version in `dir`: its checksum, its format and its
    /// schema major version. Does not hash the files (see [`Manifest::verify_files`]).
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let bytes = fsutil::read(&path)?;
        let sha = fsutil::read(&dir.join(MANIFEST_SHA))?;
        Self::parse(&path, &bytes, &sha)
    }

    /// Checks and parses a manifest from the bytes of `manifest.json` (named `path` in
    /// errors) and of `manifest.sha256`.
    pub fn parse(path: &Path, bytes: &[u8], sha: &[u8]) -> Result<Self> {
        let path = path.to_path_buf();
        let expected = String::from_utf8_lossy(sha).trim().to_string();
        let actual = fsutil::sha256_hex(bytes);
        if expected != actual {
            return Err(Error::ChecksumMismatch {
                path,
                expected,
                actual,
            });
        }
        let m: Manifest = serde_json::from_slice(bytes).map_err(|e| Error::corrupt(&path, e))?;
        crate::check_schema_version(&path, &m.schema_version)?;
        Ok(m)
    }

    /// Checks that every listed file exists with the recorded size (cheap; no hashing).
    pub fn check_sizes(&self, dir: &Path) -> Result<()> {
        for f in &self.files {
            let p = dir.join(&f.path);
            let len = std::fs::metadata(&p)
                .map_err(|_| Error::Missing { path: p.clone() })?
                .len();
            if len != f.bytes {
                return Err(Error::ChecksumMismatch {
                    path: p,
                    expected: format!("{} bytes", f.bytes),
                    actual: format!("{len} bytes"),
                });
            }
        }
        Ok(())
    }

    /// Hashes every listed file and compares it with the manifest.
    pub fn verify_files(&self, dir: &Path) -> Result<()> {
        self.check_sizes(dir)?;
        for f in &self.files {
            f.verify(dir)?;
        }
        Ok(())
    }

    /// The entry of the file at `rel`, if listed.
    pub fn file(&self, rel: &str) -> Option<&FileEntry> {
        self.files.iter().find(|f| f.path == rel)
    }
}
