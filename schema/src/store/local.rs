//! The local-folder store.

use super::{check_key, ObjectMeta, Store};
use crate::error::{Error, Result};
use crate::fsutil;
use std::path::{Path, PathBuf};

/// A store in a local folder (see the module doc for its guarantees).
#[derive(Debug)]
pub struct LocalStore {
    root: PathBuf,
}

/// Temporary files are named so that [`LocalStore::list`] never reports them.
const TMP_PREFIX: &str = ".tmp-";
/// The folder of cuts being built (never listed).
pub(crate) const STAGING: &str = ".staging";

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

    /// Creates the folder `dir` (inside the root) and any missing parents, durably: each
    /// folder created is made durable by an fsync of its parent.
    fn ensure_dir(&self, key: &str, dir: &Path) -> Result<()> {
        if dir.is_dir() {
            return Ok(());
        }
        let mut missing = Vec::new();
        let mut d = dir;
        while !d.is_dir() {
            missing.push(d.to_path_buf());
            match d.parent() {
                Some(p) => d = p,
                None => break,
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| self.io(key, "creating the folder of", e))?;
        for m in missing.iter().rev() {
            if let Some(p) = m.parent() {
                fsutil::fsync_dir(p)?;
            }
        }
        Ok(())
    }

    /// Removes temporary files (of interrupted puts, and of older beed builds: `*.partial`,
    /// `*.tmp`, `.tmp-*` folders) under `prefix` older than `max_age`.
    fn sweep_tmp(&self, prefix: &str, max_age: std::time::Duration) -> Result<usize> {
        let start = self.root.join(prefix.trim_end_matches('/'));
        let mut removed = 0;
        let mut stack = vec![start];
        while let Some(d) = stack.pop() {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let Ok(md) = e.metadata() else { continue };
                let old = md
                    .modified()
                    .ok()
                    .and_then(|m| m.elapsed().ok())
                    .is_some_and(|a| a > max_age);
                let temporary = name.starts_with(TMP_PREFIX)
                    || name.ends_with(".partial")
                    || name.ends_with(".tmp");
                if temporary && old {
                    let p = e.path();
                    let r = match md.is_dir() {
                        true => std::fs::remove_dir_all(&p),
                        false => std::fs::remove_file(&p),
                    };
                    r.map_err(|e| self.io(prefix, "removing an abandoned temporary file in", e))?;
                    removed += 1;
                } else if md.is_dir() {
                    stack.push(e.path());
                }
            }
        }
        Ok(removed)
    }

    /// A durable temporary copy of `bytes` beside `dest`.
    fn write_tmp(&self, key: &str, dest: &Path, bytes: &[u8]) -> Result<PathBuf> {
        let dir = dest.parent().expect("keys have a parent");
        self.ensure_dir(key, dir)?;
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

    fn get_range(&self, key: &str, range: std::ops::Range<u64>) -> Result<Option<Vec<u8>>> {
        use std::io::{Read, Seek};
        let mut f = match std::fs::File::open(self.path(key)?) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(self.io(key, "reading", e)),
        };
        let mut v = Vec::with_capacity(range.end.saturating_sub(range.start) as usize);
        f.seek(std::io::SeekFrom::Start(range.start))
            .and_then(|_| {
                f.take(range.end.saturating_sub(range.start))
                    .read_to_end(&mut v)
            })
            .map_err(|e| self.io(key, "reading", e))?;
        Ok(Some(v))
    }

    fn list_dirs(&self, prefix: &str) -> Result<Vec<String>> {
        let dir = self.root.join(prefix.trim_end_matches('/'));
        let rd = match std::fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(self.io(prefix, "listing", e)),
        };
        let mut out = Vec::new();
        for e in rd {
            let e = e.map_err(|e| self.io(prefix, "listing", e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
            if is_dir && !name.starts_with(TMP_PREFIX) && name != STAGING {
                out.push(name);
            }
        }
        out.sort();
        Ok(out)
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
                if name.starts_with(TMP_PREFIX) || name == ".store.lock" || name == STAGING {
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
        self.ensure_dir(to, dest.parent().expect("keys have a parent"))?;
        let _ = std::fs::remove_file(&dest);
        if std::fs::hard_link(&src, &dest).is_err() {
            let bytes = std::fs::read(&src).map_err(|e| self.io(from, "reading", e))?;
            self.put(to, &bytes)?;
        }
        self.sync_dir(&dest)?;
        Ok(())
    }

    fn put_file(&self, key: &str, path: &Path) -> Result<String> {
        let dest = self.path(key)?;
        self.ensure_dir(key, dest.parent().expect("keys have a parent"))?;
        if std::fs::rename(path, &dest).is_err() {
            // Another filesystem: copy the bytes through a durable temporary file.
            let bytes =
                std::fs::read(path).map_err(|e| self.io(key, "reading the source of", e))?;
            return self.put(key, &bytes);
        }
        self.sync_dir(&dest)?;
        Ok(self.head(key)?.map(|m| m.etag).unwrap_or_default())
    }

    fn staging_root(&self) -> PathBuf {
        self.root.join(STAGING)
    }

    fn local_root(&self) -> Option<&Path> {
        Some(&self.root)
    }

    fn sweep_abandoned(&self, prefix: &str, max_age: std::time::Duration) -> Result<usize> {
        Ok(self.sweep_tmp(prefix, max_age)? + self.sweep_tmp(STAGING, max_age)?)
    }

    fn display_path(&self, key: &str) -> PathBuf {
        self.root.join(key)
    }
}
