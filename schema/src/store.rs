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

use crate::error::{Error, Result};
use crate::fsutil;
use futures_util::TryStreamExt;
use object_store::{ObjectStore, ObjectStoreExt};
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
    /// Every object under `prefix` (a key prefix ending in `/`, or empty), in key order.
    fn list(&self, prefix: &str) -> Result<Vec<ObjectMeta>>;
    /// Removes the object; absent is not an error.
    fn delete(&self, key: &str) -> Result<()>;
    /// Copies an object inside the store (server-side on S3, a hard link locally).
    fn copy(&self, from: &str, to: &str) -> Result<()>;
}

fn check_key(key: &str) -> Result<()> {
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

/// A store in a local folder (see the module doc for its guarantees).
#[derive(Debug)]
pub struct LocalStore {
    root: PathBuf,
}

/// Temporary files are named so that [`LocalStore::list`] never reports them.
const TMP_PREFIX: &str = ".tmp-";

impl LocalStore {
    /// A store rooted at `root` (created on first write).
    pub fn new(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
        }
    }

    fn path(&self, key: &str) -> Result<PathBuf> {
        check_key(key)?;
        Ok(self.root.join(key))
    }

    fn io(&self, key: &str, what: &str, e: std::io::Error) -> Error {
        Error::Store(format!("{}: {what} {key}: {e}", self.root.display()))
    }

    /// A durable temporary copy of `bytes` beside `dest`.
    fn write_tmp(&self, key: &str, dest: &Path, bytes: &[u8]) -> Result<PathBuf> {
        let dir = dest.parent().expect("keys have a parent");
        std::fs::create_dir_all(dir).map_err(|e| self.io(key, "creating the folder of", e))?;
        let tmp = dir.join(format!("{TMP_PREFIX}{}", uuid::Uuid::new_v4()));
        fsutil::write_synced(&tmp, bytes)?;
        Ok(tmp)
    }

    /// fsyncs the folder of `dest`, so that a rename or link into it survives a crash.
    fn sync_dir(&self, dest: &Path) -> Result<()> {
        fsutil::fsync_dir(dest.parent().expect("keys have a parent"))
    }

    /// The tag of the file at `p`: inode, size and modification time (a replace makes a new
    /// inode, so an overwrite always changes it).
    fn etag(md: &std::fs::Metadata) -> String {
        use std::os::unix::fs::MetadataExt;
        format!(
            "{:x}-{:x}-{:x}.{:x}",
            md.ino(),
            md.len(),
            md.mtime(),
            md.mtime_nsec()
        )
    }

    fn lock(&self) -> Result<std::fs::File> {
        std::fs::create_dir_all(&self.root).map_err(|e| self.io(".store.lock", "creating", e))?;
        let f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(self.root.join(".store.lock"))
            .map_err(|e| self.io(".store.lock", "opening", e))?;
        f.lock().map_err(|e| self.io(".store.lock", "locking", e))?;
        Ok(f)
    }
}

impl Store for LocalStore {
    fn describe(&self) -> String {
        self.root.display().to_string()
    }

    fn get(&self, key: &str) -> Result<Option<(Vec<u8>, String)>> {
        let p = self.path(key)?;
        match std::fs::File::open(&p) {
            Ok(mut f) => {
                let md = f.metadata().map_err(|e| self.io(key, "reading", e))?;
                let mut v = Vec::with_capacity(md.len() as usize);
                std::io::Read::read_to_end(&mut f, &mut v)
                    .map_err(|e| self.io(key, "reading", e))?;
                Ok(Some((v, Self::etag(&md))))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(self.io(key, "reading", e)),
        }
    }

    fn head(&self, key: &str) -> Result<Option<ObjectMeta>> {
        match std::fs::metadata(self.path(key)?) {
            Ok(md) => Ok(Some(ObjectMeta {
                key: key.to_string(),
                size: md.len(),
                etag: Self::etag(&md),
            })),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(self.io(key, "reading", e)),
        }
    }

    fn put(&self, key: &str, bytes: &[u8]) -> Result<String> {
        let dest = self.path(key)?;
        let tmp = self.write_tmp(key, &dest, bytes)?;
        std::fs::rename(&tmp, &dest).map_err(|e| self.io(key, "renaming into", e))?;
        self.sync_dir(&dest)?;
        Ok(self.head(key)?.map(|m| m.etag).unwrap_or_default())
    }

    fn put_if_absent(&self, key: &str, bytes: &[u8]) -> Result<Option<String>> {
        let dest = self.path(key)?;
        let tmp = self.write_tmp(key, &dest, bytes)?;
        // link(2) fails with EEXIST if the key exists: atomic between processes.
        let r = std::fs::hard_link(&tmp, &dest);
        let _ = std::fs::remove_file(&tmp);
        match r {
            Ok(()) => {
                self.sync_dir(&dest)?;
                Ok(self.head(key)?.map(|m| m.etag))
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(None),
            Err(e) => Err(self.io(key, "linking", e)),
        }
    }

    fn put_if_match(&self, key: &str, bytes: &[u8], etag: &str) -> Result<Option<String>> {
        let _guard = self.lock()?;
        match self.head(key)? {
            Some(m) if m.etag == etag => self.put(key, bytes).map(Some),
            _ => Ok(None),
        }
    }

    fn list(&self, prefix: &str) -> Result<Vec<ObjectMeta>> {
        let mut out = Vec::new();
        let start = self.root.join(prefix.trim_end_matches('/'));
        if !start.is_dir() {
            return Ok(out);
        }
        let mut stack = vec![start];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).map_err(|e| self.io(prefix, "listing", e))? {
                let e = e.map_err(|e| self.io(prefix, "listing", e))?;
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with(TMP_PREFIX) || name == ".store.lock" {
                    continue;
                }
                let p = e.path();
                let ft = e.file_type().map_err(|e| self.io(prefix, "listing", e))?;
                if ft.is_dir() {
                    stack.push(p);
                } else if ft.is_file() {
                    let md = e.metadata().map_err(|e| self.io(prefix, "listing", e))?;
                    let rel = p.strip_prefix(&self.root).expect("under the root");
                    let key: Vec<String> = rel
                        .components()
                        .map(|c| c.as_os_str().to_string_lossy().into_owned())
                        .collect();
                    out.push(ObjectMeta {
                        key: key.join("/"),
                        size: md.len(),
                        etag: Self::etag(&md),
                    });
                }
            }
        }
        out.sort_by(|a, b| a.key.cmp(&b.key));
        Ok(out)
    }

    fn delete(&self, key: &str) -> Result<()> {
        match std::fs::remove_file(self.path(key)?) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(self.io(key, "removing", e)),
        }
    }

    fn copy(&self, from: &str, to: &str) -> Result<()> {
        let (src, dest) = (self.path(from)?, self.path(to)?);
        if let Some(d) = dest.parent() {
            std::fs::create_dir_all(d).map_err(|e| self.io(to, "creating the folder of", e))?;
        }
        let _ = std::fs::remove_file(&dest);
        if std::fs::hard_link(&src, &dest).is_err() {
            let bytes = std::fs::read(&src).map_err(|e| self.io(from, "reading", e))?;
            self.put(to, &bytes)?;
        }
        self.sync_dir(&dest)?;
        Ok(())
    }
}

/// A store in an S3-compatible bucket (see the module doc).
pub struct S3Store {
    store: object_store::aws::AmazonS3,
    bucket: String,
    prefix: String,
    rt: tokio::runtime::Runtime,
}

impl std::fmt::Debug for S3Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "S3Store(s3://{}/{})", self.bucket, self.prefix)
    }
}

impl S3Store {
    /// The bucket with the endpoint and credentials of the standard `AWS_*` variables.
    pub fn from_env(bucket: &str, prefix: &str) -> Result<Self> {
        use object_store::aws::{AmazonS3Builder, S3ConditionalPut};
        let mut b = AmazonS3Builder::from_env()
            .with_bucket_name(bucket)
            .with_conditional_put(S3ConditionalPut::ETagMatch);
        if let Ok(url) = std::env::var("AWS_ENDPOINT_URL") {
            b = b.with_endpoint(url);
        }
        if std::env::var("AWS_REGION").is_err() && std::env::var("AWS_DEFAULT_REGION").is_err() {
            b = b.with_region("us-east-1");
        }
        let store = b.build().map_err(|e| {
            Error::Store(format!(
                "s3://{bucket}: {e} (set AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY; AWS_ALLOW_HTTP=true for http)"
            ))
        })?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| Error::Store(format!("starting the S3 client's runtime: {e}")))?;
        Ok(Self {
            store,
            bucket: bucket.to_string(),
            prefix: prefix.trim_matches('/').to_string(),
            rt,
        })
    }

    fn path(&self, key: &str) -> Result<object_store::path::Path> {
        check_key(key)?;
        let full = if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}/{key}", self.prefix)
        };
        object_store::path::Path::parse(&full)
            .map_err(|e| Error::Store(format!("'{key}' is not a valid key: {e}")))
    }

    fn err(&self, key: &str, what: &str, e: object_store::Error) -> Error {
        Error::Store(format!(
            "s3://{}/{}: {what} {key}: {e}",
            self.bucket, self.prefix
        ))
    }

    fn key_of(&self, p: &object_store::path::Path) -> String {
        let s = p.as_ref();
        match self.prefix.is_empty() {
            true => s.to_string(),
            false => s
                .strip_prefix(&format!("{}/", self.prefix))
                .unwrap_or(s)
                .to_string(),
        }
    }

    fn put_mode(
        &self,
        key: &str,
        bytes: &[u8],
        mode: object_store::PutMode,
    ) -> Result<Option<String>> {
        let p = self.path(key)?;
        let payload = object_store::PutPayload::from(bytes.to_vec());
        let opts = object_store::PutOptions {
            mode,
            ..Default::default()
        };
        match self.rt.block_on(self.store.put_opts(&p, payload, opts)) {
            Ok(r) => Ok(Some(r.e_tag.unwrap_or_default())),
            Err(object_store::Error::AlreadyExists { .. })
            | Err(object_store::Error::Precondition { .. }) => Ok(None),
            Err(e) => Err(self.err(key, "writing", e)),
        }
    }
}

impl Store for S3Store {
    fn describe(&self) -> String {
        format!("s3://{}/{}", self.bucket, self.prefix)
    }

    fn get(&self, key: &str) -> Result<Option<(Vec<u8>, String)>> {
        let p = self.path(key)?;
        let r = self.rt.block_on(async {
            match self.store.get(&p).await {
                Ok(r) => {
                    let etag = r.meta.e_tag.clone().unwrap_or_default();
                    r.bytes().await.map(|b| Some((b.to_vec(), etag)))
                }
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        });
        r.map_err(|e| self.err(key, "reading", e))
    }

    fn head(&self, key: &str) -> Result<Option<ObjectMeta>> {
        let p = self.path(key)?;
        match self.rt.block_on(self.store.head(&p)) {
            Ok(m) => Ok(Some(ObjectMeta {
                key: key.to_string(),
                size: m.size,
                etag: m.e_tag.unwrap_or_default(),
            })),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.err(key, "reading", e)),
        }
    }

    fn put(&self, key: &str, bytes: &[u8]) -> Result<String> {
        self.put_mode(key, bytes, object_store::PutMode::Overwrite)
            .map(Option::unwrap_or_default)
    }

    fn put_if_absent(&self, key: &str, bytes: &[u8]) -> Result<Option<String>> {
        self.put_mode(key, bytes, object_store::PutMode::Create)
    }

    fn put_if_match(&self, key: &str, bytes: &[u8], etag: &str) -> Result<Option<String>> {
        let v = object_store::UpdateVersion {
            e_tag: Some(etag.to_string()),
            version: None,
        };
        self.put_mode(key, bytes, object_store::PutMode::Update(v))
    }

    fn list(&self, prefix: &str) -> Result<Vec<ObjectMeta>> {
        let trimmed = prefix.trim_end_matches('/');
        let p = match (self.prefix.is_empty(), trimmed.is_empty()) {
            (true, true) => None,
            (true, false) => Some(object_store::path::Path::from(trimmed)),
            (false, true) => Some(object_store::path::Path::from(self.prefix.as_str())),
            (false, false) => Some(object_store::path::Path::from(format!(
                "{}/{trimmed}",
                self.prefix
            ))),
        };
        let metas: Vec<object_store::ObjectMeta> = self
            .rt
            .block_on(self.store.list(p.as_ref()).try_collect())
            .map_err(|e| self.err(prefix, "listing", e))?;
        let mut out: Vec<ObjectMeta> = metas
            .into_iter()
            .map(|m| ObjectMeta {
                key: self.key_of(&m.location),
                size: m.size,
                etag: m.e_tag.unwrap_or_default(),
            })
            .collect();
        out.sort_by(|a, b| a.key.cmp(&b.key));
        Ok(out)
    }

    fn delete(&self, key: &str) -> Result<()> {
        let p = self.path(key)?;
        match self.rt.block_on(self.store.delete(&p)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.err(key, "removing", e)),
        }
    }

    fn copy(&self, from: &str, to: &str) -> Result<()> {
        let (a, b) = (self.path(from)?, self.path(to)?);
        self.rt
            .block_on(self.store.copy(&a, &b))
            .map_err(|e| self.err(from, "copying", e))
    }
}
