//! Model snapshots in the store: the weights a collector acts with, published by the run that
//! trains them, content-addressed and immutable, with a `LATEST` pointer that moves only
//! forward. The same protocol as a dataset's versions (`log`), for a second kind of object:
//!
//! ```text
//! models/<run>/RUN.json                 what the run keeps (its kind and keep_snapshots)
//! models/<run>/<seq>-<id16>/<file>      a snapshot's files (seq: episodes trained on)
//! models/<run>/<seq>-<id16>/manifest.json   written last: every file's size and sha256
//! models/<run>/LATEST                   the newest published snapshot, moved by compare-and-swap
//! models/<run>/pruned/<seq>-<id16>.json     the manifest of a snapshot removed on purpose
//! models/<run>/acting/<collector>.json  the snapshot a collector acts with (its lease)
//! ```
//!
//! # Invariants
//! 1. **Content-addressed.** A snapshot's id is the sha256 of its `sha256sum`-style listing
//!    (`<sha256>  <file>\n` per file, sorted by name), so the same weights have the same id
//!    wherever and however they were written, and `sha256sum -c` checks a fetched copy.
//! 2. **The manifest is written last**, after every file; a folder without one is a publish
//!    that has not finished (or died) and no reader uses it.
//! 3. **`LATEST` moves only forward, and only to a complete snapshot**: a compare-and-swap on
//!    its tag to a higher `seq`, create-if-absent for the first.
//! 4. **A reader never sees a partial snapshot**: [`Snapshots::fetch`] checks every file
//!    against the manifest and the manifest against the id.
//! 5. **Pruning says so.** [`Snapshots::prune`] never removes `LATEST`, the newest
//!    `keep_snapshots`, a snapshot a committed episode names, or one a collector has claimed
//!    ([`Snapshots::claim`]; the protocol is in [`prune`]); it writes the tombstone under
//!    `pruned/` before it deletes the manifest, then the files, so that [`Snapshots::status`]
//!    tells a snapshot removed on purpose from one that was lost.

use crate::error::{Error, Result};
use crate::fsutil::sha256_hex;
use crate::store::Store;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

pub mod prune;
pub use prune::Lease;

/// Where every run's snapshots live in a store.
pub const MODELS: &str = "models/";
/// A snapshot's manifest file name.
pub const SNAPSHOT_MANIFEST: &str = "manifest.json";
/// How many hex digits of the id a snapshot's folder name carries.
const ID_IN_NAME: usize = 16;

/// One published snapshot: how many episodes its models were trained on, and its content id.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SnapshotId {
    /// Episodes the models had been trained on (the checkpoint's `episodes_done`).
    pub seq: u64,
    /// sha256 of the snapshot's `sha256sum` listing (invariant 1), 64 hex digits.
    pub sha256: String,
}

impl SnapshotId {
    /// The folder name: `<seq, 8 digits>-<first 16 hex digits of the id>`.
    pub fn name(&self) -> String {
        format!("{:08}-{}", self.seq, &self.sha256[..ID_IN_NAME])
    }

    /// The `seq` and id prefix of a folder name, `None` if it is not one.
    fn parse_name(name: &str) -> Option<(u64, &str)> {
        let (seq, id) = name.split_once('-')?;
        (seq.len() == 8 && id.len() == ID_IN_NAME && id.bytes().all(|b| b.is_ascii_hexdigit()))
            .then_some(())?;
        Some((seq.parse().ok()?, id))
    }
}

impl std::fmt::Display for SnapshotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

/// One file of a snapshot.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SnapshotFile {
    /// File name (no folders).
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
    /// sha256, hex.
    pub sha256: String,
}

/// `manifest.json` of a snapshot (and, with `pruned`, its tombstone).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnapshotManifest {
    /// The run that published it.
    pub run: String,
    /// Its id.
    pub id: SnapshotId,
    /// Its files, sorted by name.
    pub files: Vec<SnapshotFile>,
    /// When it was published, seconds since the Unix epoch.
    pub created_unix: u64,
    /// On a tombstone: when and why it was removed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pruned: Option<Pruned>,
}

/// Why a snapshot was removed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pruned {
    /// When, seconds since the Unix epoch.
    pub at_unix: u64,
    /// Why, in words (e.g. "keep_snapshots = 3").
    pub reason: String,
}

/// What a run records about its snapshots in `RUN.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunModels {
    /// `learner`: it publishes snapshots here for collectors; `checkpoint`: a single-process
    /// run, whose episodes name its own checkpoint, which it replaces after every episode
    /// (so no snapshot of it is kept here, on purpose).
    pub kind: String,
    /// How many of the newest snapshots pruning keeps (besides those episodes name); `None`:
    /// every one is kept.
    pub keep_snapshots: Option<usize>,
}

/// Where a named snapshot stands.
#[derive(Clone, Debug, PartialEq)]
pub enum SnapshotStatus {
    /// Published and complete (its manifest is there).
    Present,
    /// Removed on purpose: the tombstone's reason.
    Pruned(String),
    /// The run keeps no snapshots (a single-process run's checkpoints): named, never stored.
    NotKept,
    /// Neither there nor removed on purpose: lost.
    Missing,
}

/// The id of a snapshot made of `files` (name, sha256 hex): invariant 1.
pub fn policy_id<'a>(files: impl IntoIterator<Item = (&'a str, &'a str)>) -> String {
    let mut lines: Vec<(&str, &str)> = files.into_iter().collect();
    lines.sort();
    let listing: String = lines
        .iter()
        .map(|(name, sha)| format!("{sha}  {name}\n"))
        .collect();
    sha256_hex(listing.as_bytes())
}

/// The key of `rest` under run `run`'s snapshots.
fn key(run: &str, rest: &str) -> String {
    format!("{MODELS}{run}/{rest}")
}

/// [`Snapshots::run_models`] on a borrowed store.
fn run_models_in(store: &dyn Store, run: &str) -> Result<Option<RunModels>> {
    let k = key(run, "RUN.json");
    match store.get(&k)? {
        None => Ok(None),
        Some((b, _)) => serde_json::from_slice(&b)
            .map(Some)
            .map_err(|e| Error::corrupt(store.display_path(&k), e)),
    }
}

/// [`Snapshots::status`] on a borrowed store (what `verify` holds).
pub fn status_in(store: &dyn Store, run: &str, id: &SnapshotId) -> Result<SnapshotStatus> {
    if store
        .head(&key(run, &format!("{}/{SNAPSHOT_MANIFEST}", id.name())))?
        .is_some()
    {
        return Ok(SnapshotStatus::Present);
    }
    let tomb = key(run, &format!("pruned/{}.json", id.name()));
    if let Some((b, _)) = store.get(&tomb)? {
        let m: SnapshotManifest =
            serde_json::from_slice(&b).map_err(|e| Error::corrupt(store.display_path(&tomb), e))?;
        if m.id == *id {
            return Ok(SnapshotStatus::Pruned(
                m.pruned.map(|p| p.reason).unwrap_or_default(),
            ));
        }
    }
    if run_models_in(store, run)?.is_some_and(|r| r.kind == "checkpoint") {
        return Ok(SnapshotStatus::NotKept);
    }
    Ok(SnapshotStatus::Missing)
}

/// The regular files of `dir` whose names `keep` accepts, sorted by name, each with its size
/// and sha256, and their bytes; an error if there are none.
fn read_files(
    dir: &Path,
    keep: impl Fn(&str) -> bool,
) -> Result<(Vec<SnapshotFile>, Vec<Vec<u8>>)> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing", e))? {
        let e = e.map_err(|e| Error::io(dir, "listing", e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type()
            .map_err(|x| Error::io(e.path(), "stat", x))?
            .is_file()
            && keep(&name)
        {
            names.push(name);
        }
    }
    names.sort();
    if names.is_empty() {
        return Err(Error::NotFound(format!(
            "{}: no files to publish as a snapshot",
            dir.display()
        )));
    }
    let (mut files, mut contents) = (Vec::new(), Vec::new());
    for name in names {
        let path = dir.join(&name);
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, "reading", e))?;
        files.push(SnapshotFile {
            name,
            bytes: bytes.len() as u64,
            sha256: sha256_hex(&bytes),
        });
        contents.push(bytes);
    }
    Ok((files, contents))
}

/// The id ([`policy_id`]) that the files of `dir` whose names `keep` accepts would have as a
/// published snapshot: what a run names for weights it does not publish (its checkpoint).
pub fn dir_id(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<String> {
    let (files, _) = read_files(dir, keep)?;
    Ok(policy_id(
        files.iter().map(|f| (f.name.as_str(), f.sha256.as_str())),
    ))
}

fn now_unix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// The snapshots of one run in a store.
#[derive(Clone, Debug)]
pub struct Snapshots {
    store: Arc<dyn Store>,
    run: String,
}

impl Snapshots {
    /// The snapshots of run `run` in `store` (nothing is read or written yet).
    pub fn new(store: Arc<dyn Store>, run: &str) -> Result<Self> {
        if run.is_empty()
            || run.contains(['/', '\\'])
            || run.starts_with('.')
            || run.chars().any(char::is_control)
        {
            return Err(Error::NotFound(format!("{run:?} is not a valid run id")));
        }
        Ok(Self {
            store,
            run: run.to_string(),
        })
    }

    /// The run whose snapshots these are.
    pub fn run(&self) -> &str {
        &self.run
    }

    fn key(&self, rest: &str) -> String {
        key(&self.run, rest)
    }

    fn path(&self, rest: &str) -> std::path::PathBuf {
        self.store.display_path(&self.key(rest))
    }

    /// Records what the run keeps (`RUN.json`), replacing any earlier record.
    pub fn set_run_models(&self, m: &RunModels) -> Result<()> {
        let bytes = serde_json::to_vec_pretty(m).expect("serialisable");
        self.store.put(&self.key("RUN.json"), &bytes)?;
        Ok(())
    }

    /// What the run recorded in `RUN.json` (`None`: nothing yet).
    pub fn run_models(&self) -> Result<Option<RunModels>> {
        run_models_in(self.store.as_ref(), &self.run)
    }

    /// Publishes the regular files of `dir` as the snapshot trained on `seq` episodes: every
    /// file (put-if-absent: a retried publish finds its own), then the manifest, then `LATEST`
    /// if `seq` is newer than what it names. Returns the id and whether `LATEST` moved.
    pub fn publish(&self, seq: u64, dir: &Path) -> Result<(SnapshotId, bool)> {
        self.publish_with(seq, dir, || {})
    }

    /// [`Snapshots::publish`], calling `before_manifest` once every file is stored (where a
    /// fault test kills the publisher).
    pub fn publish_with(
        &self,
        seq: u64,
        dir: &Path,
        before_manifest: impl FnOnce(),
    ) -> Result<(SnapshotId, bool)> {
        let (files, contents) = read_files(dir, |_| true)?;
        let id = SnapshotId {
            seq,
            sha256: policy_id(files.iter().map(|f| (f.name.as_str(), f.sha256.as_str()))),
        };
        let folder = id.name();
        for (f, bytes) in files.iter().zip(&contents) {
            let key = self.key(&format!("{folder}/{}", f.name));
            if self.store.put_if_absent(&key, bytes)?.is_none() {
                // A retry (or a twin learner) stored it already: same id, so same bytes,
                // unless the store lost or damaged it.
                let have = self.store.head(&key)?.map(|o| o.size);
                if have != Some(f.bytes) {
                    return Err(Error::ChecksumMismatch {
                        path: self.store.display_path(&key),
                        expected: format!("{} bytes", f.bytes),
                        actual: format!("{have:?} bytes"),
                    });
                }
            }
        }
        before_manifest();
        let manifest = SnapshotManifest {
            run: self.run.clone(),
            id: id.clone(),
            files,
            created_unix: now_unix(),
            pruned: None,
        };
        let mkey = self.key(&format!("{folder}/{SNAPSHOT_MANIFEST}"));
        let bytes = serde_json::to_vec_pretty(&manifest).expect("serialisable");
        // An existing manifest is this snapshot's own (same id): leave it as it was.
        self.store.put_if_absent(&mkey, &bytes)?;
        let moved = self.advance(&id)?;
        Ok((id, moved))
    }

    /// Moves `LATEST` to `id` if it names an older snapshot (or none); false if it already
    /// names `id` or a newer one. Retries when another publisher moved it meanwhile.
    fn advance(&self, id: &SnapshotId) -> Result<bool> {
        let key = self.key("LATEST");
        let body = serde_json::to_vec(id).expect("serialisable");
        loop {
            match self.store.get(&key)? {
                None => {
                    if self.store.put_if_absent(&key, &body)?.is_some() {
                        return Ok(true);
                    }
                }
                Some((b, tag)) => {
                    let cur: SnapshotId = serde_json::from_slice(&b)
                        .map_err(|e| Error::corrupt(self.path("LATEST"), e))?;
                    if cur.seq >= id.seq {
                        return Ok(false);
                    }
                    if self.store.put_if_match(&key, &body, &tag)?.is_some() {
                        return Ok(true);
                    }
                }
            }
        }
    }

    /// The snapshot `LATEST` names (`None` before the first publish).
    pub fn latest(&self) -> Result<Option<SnapshotId>> {
        match self.store.get(&self.key("LATEST"))? {
            None => Ok(None),
            Some((b, _)) => serde_json::from_slice(&b)
                .map(Some)
                .map_err(|e| Error::corrupt(self.path("LATEST"), e)),
        }
    }

    /// The checked manifest of snapshot `id`; `None` if it has none (unfinished or pruned).
    pub fn manifest(&self, id: &SnapshotId) -> Result<Option<SnapshotManifest>> {
        let rel = format!("{}/{SNAPSHOT_MANIFEST}", id.name());
        let Some((b, _)) = self.store.get(&self.key(&rel))? else {
            return Ok(None);
        };
        let m: SnapshotManifest =
            serde_json::from_slice(&b).map_err(|e| Error::corrupt(self.path(&rel), e))?;
        let listed = policy_id(m.files.iter().map(|f| (f.name.as_str(), f.sha256.as_str())));
        if m.id != *id || listed != id.sha256 {
            return Err(Error::corrupt(
                self.path(&rel),
                format!(
                    "lists the files of snapshot {listed:.16} (seq {}), not {id}",
                    m.id.seq
                ),
            ));
        }
        Ok(Some(m))
    }

    /// Downloads snapshot `id` into the folder `into` (created; files replaced), every file
    /// checked against the manifest. An unfinished or pruned snapshot is an error that says so.
    pub fn fetch(&self, id: &SnapshotId, into: &Path) -> Result<SnapshotManifest> {
        let Some(m) = self.manifest(id)? else {
            let why = match self.status(id)? {
                SnapshotStatus::Pruned(r) => format!("it was pruned ({r})"),
                _ => "it has no manifest (never finished, or lost)".to_string(),
            };
            return Err(Error::NotFound(format!(
                "snapshot {id} of run {}: {why}",
                self.run
            )));
        };
        std::fs::create_dir_all(into).map_err(|e| Error::io(into, "creating", e))?;
        for f in &m.files {
            let key = self.key(&format!("{}/{}", id.name(), f.name));
            let (bytes, _) = self.store.get(&key)?.ok_or_else(|| Error::Missing {
                path: self.store.display_path(&key),
            })?;
            let sha = sha256_hex(&bytes);
            if sha != f.sha256 {
                return Err(Error::ChecksumMismatch {
                    path: self.store.display_path(&key),
                    expected: f.sha256.clone(),
                    actual: sha,
                });
            }
            crate::fsutil::write_synced(&into.join(&f.name), &bytes)?;
        }
        Ok(m)
    }

    /// Every complete snapshot (with a manifest), oldest first.
    pub fn list(&self) -> Result<Vec<SnapshotId>> {
        let mut out = Vec::new();
        for (name, _) in self.folders()? {
            let rel = format!("{name}/{SNAPSHOT_MANIFEST}");
            if let Some((b, _)) = self.store.get(&self.key(&rel))? {
                let m: SnapshotManifest =
                    serde_json::from_slice(&b).map_err(|e| Error::corrupt(self.path(&rel), e))?;
                out.push(m.id);
            }
        }
        out.sort();
        Ok(out)
    }

    /// The snapshot folders (complete or not) with their `seq`.
    fn folders(&self) -> Result<Vec<(String, u64)>> {
        Ok(self
            .store
            .list_dirs(&self.key(""))?
            .into_iter()
            .filter_map(|d| SnapshotId::parse_name(&d).map(|(s, _)| (d.clone(), s)))
            .collect())
    }

    /// Where snapshot `id` stands: present, pruned on purpose, not kept by design, or lost.
    pub fn status(&self, id: &SnapshotId) -> Result<SnapshotStatus> {
        status_in(self.store.as_ref(), &self.run, id)
    }
}
