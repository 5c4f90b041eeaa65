//! Where datasets and runs live: a local folder or an S3-compatible bucket, behind one small
//! key–value interface with the two conditional writes a multi-writer commit needs
//! (put-if-absent and compare-and-swap on an ETag).
//!
//! - [`LocalStore`] keeps the local guarantees itself: every write goes to a temporary file,
//!   is fsynced, and is renamed (or hard-linked, for put-if-absent) into place, then the folder
//!   is fsynced. Compare-and-swap holds an advisory lock on `<root>/.store.lock`, so it is
//!   atomic between processes on one machine. (`object_store`'s `LocalFileSystem` does not fsync
//!   by default and has no `PutMode::Update`.)
//! - [`S3Store`] is `object_store`'s S3 client with conditional puts through `If-None-Match: *`
//!   and `If-Match`. Endpoint and credentials come from `AWS_ENDPOINT_URL`,
//!   `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION` and `AWS_ALLOW_HTTP`.
//!
//! Keys are `/`-separated paths relative to the location's root.

mod local;
mod s3;

pub use local::LocalStore;
pub use s3::S3Store;

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A data location as a user writes it: a folder path or `s3://bucket/prefix`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    /// A local folder.
    Local(PathBuf),
    /// A bucket and a key prefix (no leading or trailing `/`; may be empty).
    S3 {
        /// Bucket name.
        bucket: String,
        /// Key prefix.
        prefix: String,
    },
}

impl std::str::FromStr for Location {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if let Some((scheme, rest)) = s.split_once("://") {
            if !scheme.eq_ignore_ascii_case("s3") {
                return Err(Error::Store(format!(
                    "'{s}': unknown location scheme '{scheme}://': use a folder path or s3://bucket/prefix"
                )));
            }
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            if bucket.len() < 3 {
                return Err(Error::Store(format!(
                    "'{s}': a bucket name has at least 3 characters"
                )));
            }
            return Ok(Location::S3 {
                bucket: bucket.to_string(),
                prefix: prefix.trim_matches('/').to_string(),
            });
        }
        if s.is_empty() {
            return Err(Error::Store("the data location is empty".into()));
        }
        Ok(Location::Local(PathBuf::from(s)))
    }
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Local(p) => write!(f, "{}", p.display()),
            Location::S3 { bucket, prefix } if prefix.is_empty() => write!(f, "s3://{bucket}"),
            Location::S3 { bucket, prefix } => write!(f, "s3://{bucket}/{prefix}"),
        }
    }
}

impl Location {
    /// Opens the location's store.
    pub fn open(&self) -> Result<Arc<dyn Store>> {
        Ok(match self {
            Location::Local(p) => Arc::new(LocalStore::new(p)),
            Location::S3 { bucket, prefix } => Arc::new(S3Store::from_env(bucket, prefix)?),
        })
    }
}

/// beed's cache folder (working copies of run folders, pulled versions): `$BEED_CACHE`, else
/// `~/.cache/beed`.
pub fn cache_dir() -> PathBuf {
    std::env::var_os("BEED_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_else(|| ".".into()))
                .join(".cache/beed")
        })
}

/// An object's size and version tag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectMeta {
    /// Key.
    pub key: String,
    /// Size in bytes.
    pub size: u64,
    /// Version tag: changes whenever the object is replaced.
    pub etag: String,
}

/// The operations datasets and runs need.
pub trait Store: Send + Sync + std::fmt::Debug {
    /// The location, for messages.
    fn describe(&self) -> String;
    /// The object's bytes and tag, `None` if absent.
    fn get(&self, key: &str) -> Result<Option<(Vec<u8>, String)>>;
    /// The object's size and tag, `None` if absent.
    fn head(&self, key: &str) -> Result<Option<ObjectMeta>>;
    /// Writes the object durably, replacing any; readers see the old or the new bytes, never
    /// a mix. Returns the new tag.
    fn put(&self, key: &str, bytes: &[u8]) -> Result<String>;
    /// Writes the object only if no object has the key; `None` if one had.
    fn put_if_absent(&self, key: &str, bytes: &[u8]) -> Result<Option<String>>;
    /// Replaces the object only if its tag is still `etag`; `None` if it changed or vanished.
    fn put_if_match(&self, key: &str, bytes: &[u8], etag: &str) -> Result<Option<String>>;
    /// Bytes `range` of the object (a range inside it: callers take its size from
    /// [`Store::head`]); `None` if absent.
    fn get_range(&self, key: &str, range: std::ops::Range<u64>) -> Result<Option<Vec<u8>>>;
    /// Every object under `prefix` (a key prefix ending in `/`, or empty), in key order.
    fn list(&self, prefix: &str) -> Result<Vec<ObjectMeta>>;
    /// The names of the "folders" right under `prefix` (a key prefix ending in `/`, or empty):
    /// the next key component of every object below, sorted, without listing those objects.
    fn list_dirs(&self, prefix: &str) -> Result<Vec<String>>;
    /// Removes the object; absent is not an error.
    fn delete(&self, key: &str) -> Result<()>;
    /// Copies an object inside the store (server-side on S3, a hard link locally).
    fn copy(&self, from: &str, to: &str) -> Result<()>;
    /// Stores the local file at `path` (a finished, fsynced file under
    /// [`Store::staging_root`]) as `key`, replacing any; the file may be moved into place.
    fn put_file(&self, key: &str, path: &Path) -> Result<String>;
    /// A local folder to build files in before [`Store::put_file`]: inside the store's own
    /// folder when local (so that a put is a rename), the system's temporary folder otherwise.
    fn staging_root(&self) -> PathBuf;
    /// Removes temporary files under `prefix` (and in the staging folder) that interrupted
    /// writes left behind, if older than `max_age`; returns how many. Object stores have none
    /// (a put is atomic), so the default does nothing.
    fn sweep_abandoned(&self, prefix: &str, max_age: std::time::Duration) -> Result<usize> {
        let _ = (prefix, max_age);
        Ok(0)
    }
    /// The store's folder, when it is a local one.
    fn local_root(&self) -> Option<&Path>;
    /// A path-like name of `key` for messages (`/data/datasets/x/CURRENT`,
    /// `s3://bucket/prefix/datasets/x/CURRENT`).
    fn display_path(&self, key: &str) -> PathBuf {
        PathBuf::from(format!("{}/{key}", self.describe().trim_end_matches('/')))
    }
}

/// One stored object read from `at` to `end` in ranges of at most `chunk` bytes, so that a
/// large file never sits whole in memory (what `beed pull` and `beed serve` stream with).
pub struct Ranges<T> {
    store: T,
    key: String,
    at: u64,
    end: u64,
    chunk: u64,
}

impl<T> Ranges<T>
where
    T: std::ops::Deref,
    T::Target: Store,
{
    /// Bytes `from..end` of `key` in `store`, `chunk` at a time.
    pub fn new(store: T, key: String, from: u64, end: u64, chunk: u64) -> Self {
        Self {
            store,
            key,
            at: from,
            end,
            chunk: chunk.max(1),
        }
    }

    /// The next range of bytes; `None` once `end` is reached. An object that vanished, or is
    /// shorter than `end`, is an error naming it.
    pub fn next_range(&mut self) -> Result<Option<Vec<u8>>> {
        if self.at >= self.end {
            return Ok(None);
        }
        let to = self.end.min(self.at + self.chunk);
        let path = || self.store.display_path(&self.key);
        let b = self
            .store
            .get_range(&self.key, self.at..to)?
            .ok_or_else(|| Error::Missing { path: path() })?;
        if b.is_empty() {
            return Err(Error::corrupt(path(), "shorter than its listed size"));
        }
        self.at += b.len() as u64;
        Ok(Some(b))
    }
}

pub(crate) fn check_key(key: &str) -> Result<()> {
    if key.is_empty()
        || key.starts_with('/')
        || key.contains('\\')
        || key
            .split('/')
            .any(|c| c.is_empty() || c == "." || c == "..")
    {
        return Err(Error::Store(format!("'{key}' is not a valid key")));
    }
    Ok(())
}
