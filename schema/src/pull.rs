//! Copying one published version into a local folder, checked file by file against its
//! manifest: what `beed pull` does, and how a reader opens a version that lives in an object
//! store.
//!
//! The folder becomes a LeRobot root that keeps its `manifest.json`. Each file is downloaded to
//! `DIR/.beed-pull/<path>.part` (resumed from its length where the source can), hashed, fsynced
//! and renamed into place; the manifest is written last, so a folder with a manifest is
//! complete. A file already in place with the right bytes is kept; one with wrong bytes is
//! fetched again. If the source's bytes do not match the manifest, the pull stops and names the
//! file. Files the manifest does not list are left alone and reported.

use crate::error::{Error, IoContext, Result};
use crate::fsutil;
use crate::manifest::{Manifest, VersionId, MANIFEST, MANIFEST_SHA};
use crate::store::{LocalStore, Store};
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// Folder inside the destination that holds partial downloads.
pub const PART_DIR: &str = ".beed-pull";

/// Where published versions can be read from.
pub trait Source {
    /// The source, for messages.
    fn describe(&self) -> String;
    /// The version `CURRENT` of dataset `name` names.
    fn current(&self, name: &str) -> Result<VersionId>;
    /// The bytes of `manifest.json` of `name`@`v`, and the content of its `manifest.sha256`.
    fn manifest(&self, name: &str, v: VersionId) -> Result<(Vec<u8>, String)>;
    /// Writes the bytes of file `rel` of `name`@`v` from `offset` on to `out`; returns the
    /// offset it actually continued from (0 when the source sends whole files only).
    fn fetch(
        &self,
        name: &str,
        v: VersionId,
        rel: &str,
        offset: u64,
        out: &mut dyn Write,
    ) -> Result<u64>;
}

/// Bytes per ranged read when a file is copied out of a store.
pub const FETCH_CHUNK: u64 = 8 << 20;

fn version_key(name: &str, v: VersionId, rel: &str) -> String {
    crate::layout::version_file(&crate::Dataset::prefix(name), v, rel)
}

impl<S: Store + ?Sized> Source for S {
    fn describe(&self) -> String {
        Store::describe(self)
    }

    fn current(&self, name: &str) -> Result<VersionId> {
        let cur = crate::published::current_in(self, &crate::Dataset::prefix(name))?;
        cur.map(|(v, _)| v).ok_or_else(|| {
            Error::NotFound(format!(
                "{}: no dataset '{name}' with a published version",
                Store::describe(self)
            ))
        })
    }

    fn manifest(&self, name: &str, v: VersionId) -> Result<(Vec<u8>, String)> {
        let (m, sha) = crate::published::manifest_files(self, &crate::Dataset::prefix(name), v)?
            .ok_or_else(|| {
                Error::NotFound(format!(
                    "{}: no version {v} of '{name}'",
                    Store::describe(self)
                ))
            })?;
        Ok((m, String::from_utf8_lossy(&sha).trim().to_string()))
    }

    fn fetch(
        &self,
        name: &str,
        v: VersionId,
        rel: &str,
        offset: u64,
        out: &mut dyn Write,
    ) -> Result<u64> {
        let key = version_key(name, v, rel);
        let path = self.display_path(&key);
        let size = self
            .head(&key)?
            .ok_or_else(|| Error::Missing { path: path.clone() })?
            .size;
        let from = if offset <= size { offset } else { 0 };
        let mut ranges = crate::store::Ranges::new(self, key, from, size, FETCH_CHUNK);
        while let Some(bytes) = ranges.next_range()? {
            out.write_all(&bytes)
                .map_err(|e| Error::io(&path, "copying", e))?;
        }
        Ok(from)
    }
}

/// Progress of a pull, in bytes (a progress bar, or nothing: `()`).
pub trait Progress {
    /// The pull of `label` will move `total` bytes.
    fn start(&mut self, _total: u64, _label: &str) {}
    /// `n` more bytes arrived (negative: a restart took them back).
    fn add(&mut self, _n: i64) {}
    /// The pull ended.
    fn finish(&mut self) {}
}

impl Progress for () {}

/// What a pull did.
#[derive(Debug)]
pub struct PullReport {
    /// The version pulled.
    pub version: VersionId,
    /// Files downloaded (or downloaded again).
    pub fetched: Vec<String>,
    /// Files already in place with the right bytes.
    pub kept: usize,
    /// Bytes downloaded.
    pub bytes: u64,
    /// Files in the folder that the manifest does not list (left alone).
    pub unlisted: Vec<String>,
}

/// Moves `from` to `to` (creating its folder) and fsyncs the folder.
fn sync_rename(from: &Path, to: &Path) -> Result<()> {
    let d = to.parent().expect("inside the destination");
    std::fs::create_dir_all(d).at(d, "creating")?;
    std::fs::rename(from, to).at(to, "moving a download into")?;
    fsutil::fsync_dir(d)
}

/// A writer that reports what passes through it.
struct Counted<'a> {
    out: &'a mut std::fs::File,
    progress: &'a mut dyn Progress,
}

impl Write for Counted<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.progress.add(n as i64);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Downloads `rel` into `part`, resuming from its length; returns the part's sha256.
fn download<S: Source + ?Sized>(
    source: &S,
    name: &str,
    v: VersionId,
    f: &crate::manifest::FileEntry,
    part: &Path,
    progress: &mut dyn Progress,
) -> Result<String> {
    let parent = part.parent().expect("a parent");
    std::fs::create_dir_all(parent).at(parent, "creating")?;
    let mut out = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(false)
        .read(true)
        .open(part)
        .at(part, "opening")?;
    let mut offset = out.metadata().at(part, "reading")?.len();
    if offset > f.bytes {
        out.set_len(0).at(part, "truncating")?;
        offset = 0;
    }
    out.seek(std::io::SeekFrom::Start(offset))
        .at(part, "seeking")?;
    progress.add(offset as i64);
    let from = source.fetch(
        name,
        v,
        &f.path,
        offset,
        &mut Counted {
            out: &mut out,
            progress,
        },
    )?;
    if from != offset {
        // The source restarted the file: keep only what it sent from `from` on.
        out.set_len(0).at(part, "truncating")?;
        out.seek(std::io::SeekFrom::Start(0)).at(part, "seeking")?;
        progress.add(-(offset as i64));
        source.fetch(
            name,
            v,
            &f.path,
            0,
            &mut Counted {
                out: &mut out,
                progress,
            },
        )?;
    }
    out.sync_all().at(part, "fsync")?;
    Ok(fsutil::sha256_file(part)?.0)
}

/// Pulls `name` at `version` (default: its `CURRENT`) from `source` into `dir`.
pub fn pull<S: Source + ?Sized>(
    source: &S,
    name: &str,
    version: Option<VersionId>,
    dir: &Path,
    progress: &mut dyn Progress,
) -> Result<PullReport> {
    let v = match version {
        Some(v) => v,
        None => source.current(name)?,
    };
    let (mbytes, msha) = source.manifest(name, v)?;
    let src_manifest = PathBuf::from(format!(
        "{}/{}",
        source.describe(),
        version_key(name, v, MANIFEST)
    ));
    let m = Manifest::parse(&src_manifest, &mbytes, msha.as_bytes())?;
    if m.version != v {
        return Err(Error::corrupt(
            src_manifest,
            format!("asked for {v}, the manifest says {}", m.version),
        ));
    }
    std::fs::create_dir_all(dir).at(dir, "creating")?;
    let parts = dir.join(PART_DIR);
    // A manifest in place means a complete pull of *that* version; another version's manifest
    // is removed first, so the folder is never a complete root of a mix.
    let have = dir.join(MANIFEST);
    if have.is_file() && fsutil::read(&have)? != mbytes {
        std::fs::remove_file(dir.join(MANIFEST_SHA)).ok();
        std::fs::remove_file(&have).at(&have, "removing")?;
    }
    let mut todo = Vec::new();
    let mut kept = 0;
    for f in &m.files {
        let good = std::fs::metadata(dir.join(&f.path)).is_ok_and(|md| md.len() == f.bytes)
            && f.verify(dir).is_ok();
        if good {
            kept += 1;
        } else {
            todo.push(f);
        }
    }
    progress.start(
        todo.iter().map(|f| f.bytes).sum(),
        &format!("pulling {name}@{v}"),
    );
    let (mut fetched, mut bytes) = (Vec::new(), 0);
    for f in todo {
        let part = parts.join(format!("{}.part", f.path));
        let mut sha = download(source, name, v, f, &part, progress)?;
        if sha != f.sha256 {
            // The resumed part may have been a stale prefix: once more from the start.
            let had = std::fs::metadata(&part).map(|m| m.len()).unwrap_or(0);
            progress.add(-(had as i64));
            std::fs::remove_file(&part).at(&part, "removing")?;
            sha = download(source, name, v, f, &part, progress)?;
        }
        if sha != f.sha256 {
            std::fs::remove_file(&part).ok();
            return Err(Error::Store(format!(
                "{}: the source's bytes of {} do not match the manifest (sha256 {sha}, manifest {}): the source is corrupt; run `beed verify` there",
                source.describe(),
                f.path,
                f.sha256
            )));
        }
        sync_rename(&part, &dir.join(&f.path))?;
        fetched.push(f.path.clone());
        bytes += f.bytes;
    }
    progress.finish();
    // The manifest last: its presence says the folder is complete.
    std::fs::create_dir_all(&parts).at(&parts, "creating")?;
    for (file, content) in [
        (MANIFEST_SHA, format!("{msha}\n").into_bytes()),
        (MANIFEST, mbytes),
    ] {
        let tmp = parts.join(file);
        fsutil::write_synced(&tmp, &content)?;
        sync_rename(&tmp, &dir.join(file))?;
    }
    std::fs::remove_dir_all(&parts).ok();
    let mut listed: std::collections::HashSet<&str> =
        m.files.iter().map(|f| f.path.as_str()).collect();
    listed.extend([MANIFEST, MANIFEST_SHA]);
    // The same walk as a local store's listing: every regular file, as a `/`-separated key.
    let unlisted: Vec<String> = LocalStore::new(dir)
        .list("")?
        .into_iter()
        .map(|o| o.key)
        .filter(|k| !listed.contains(k.as_str()))
        .collect();
    Ok(PullReport {
        version: v,
        bytes,
        fetched,
        kept,
        unlisted,
    })
}
