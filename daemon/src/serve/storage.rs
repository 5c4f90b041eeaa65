//! Disk-side services of `beed serve`: free space, download holds on versions, and retention
//! (pruning old dataset versions without ever touching `CURRENT` or a version being read).

use schema::{DatasetReader, VersionId};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Bytes available to unprivileged writers on the filesystem holding `path`.
pub fn free_bytes(path: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a valid NUL-terminated path and `st` a properly sized out-parameter.
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    if rc != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok((st.f_bavail as u64).saturating_mul(st.f_frsize as u64))
}

/// The free-space check a run does before each episode: an error message when fewer than
/// `reserve` bytes are free under `dir`.
pub fn check_reserve(dir: &Path, reserve: u64) -> Result<(), String> {
    let free =
        free_bytes(dir).map_err(|e| format!("cannot read free space of {}: {e}", dir.display()))?;
    if free < reserve {
        return Err(format!(
            "only {} MiB free on {}, below the reserve of {} MiB (free_space_reserve_mib in daemon.toml): free some space, then resume the run",
            free >> 20,
            dir.display(),
            reserve >> 20
        ));
    }
    Ok(())
}

/// Versions being downloaded, counted per (dataset, version); retention skips them.
#[derive(Debug, Default)]
pub struct Downloads {
    held: Mutex<HashMap<(String, VersionId), usize>>,
}

/// Holds a version against pruning until dropped.
#[derive(Debug)]
pub struct DownloadGuard {
    downloads: Arc<Downloads>,
    key: (String, VersionId),
}

impl Downloads {
    /// Marks `version` of `dataset` as being read until the guard is dropped.
    pub fn hold(self: &Arc<Self>, dataset: &str, version: VersionId) -> DownloadGuard {
        let key = (dataset.to_string(), version);
        *self
            .held
            .lock()
            .expect("downloads lock")
            .entry(key.clone())
            .or_default() += 1;
        DownloadGuard {
            downloads: self.clone(),
            key,
        }
    }

    /// Downloads in flight.
    pub fn in_flight(&self) -> usize {
        self.held.lock().expect("downloads lock").values().sum()
    }
}

impl Drop for DownloadGuard {
    fn drop(&mut self) {
        let mut m = self.downloads.held.lock().expect("downloads lock");
        if let Some(n) = m.get_mut(&self.key) {
            *n -= 1;
            if *n == 0 {
                m.remove(&self.key);
            }
        }
    }
}

/// A retention failure.
#[derive(Debug, thiserror::Error)]
pub enum PruneError {
    /// The dataset's versions could not be listed.
    #[error(transparent)]
    Schema(#[from] schema::Error),
    /// A version could not be moved or removed.
    #[error("pruning {path}: {source}")]
    Io {
        /// The version folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// The version `CURRENT` names, if readable.
pub fn current_version(dataset_dir: &Path) -> Option<VersionId> {
    std::fs::read_to_string(dataset_dir.join("CURRENT"))
        .ok()?
        .trim()
        .parse()
        .ok()
}

/// Removes all but the newest `keep` published versions of the dataset in `dir` (0 keeps all),
/// never `CURRENT`, a held version, or one above `CURRENT` (a cut in progress). A version is first renamed out of the version namespace
/// (`versions/.pruning-vN`), so a crash mid-removal never leaves a half version that looks
/// published. Returns the versions removed.
pub fn prune(
    dir: &Path,
    name: &str,
    keep: usize,
    downloads: &Downloads,
) -> Result<Vec<VersionId>, PruneError> {
    let vroot = dir.join("versions");
    // Leftovers of an interrupted prune.
    if let Ok(rd) = std::fs::read_dir(&vroot) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(".pruning-") {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    if keep == 0 {
        return Ok(Vec::new());
    }
    let versions = DatasetReader::versions(dir)?;
    let current = current_version(dir);
    let mut removed = Vec::new();
    let old = versions.len().saturating_sub(keep);
    for v in &versions[..old] {
        // The hold check and the rename happen under the downloads lock, so a download that
        // starts now either sees the version or gets a clean 404.
        let held = downloads.held.lock().expect("downloads lock");
        if Some(*v) == current || held.contains_key(&(name.to_string(), *v)) {
            continue;
        }
        let from = vroot.join(v.to_string());
        let to = vroot.join(format!(".pruning-{v}"));
        std::fs::rename(&from, &to).map_err(|source| PruneError::Io {
            path: from.clone(),
            source,
        })?;
        drop(held);
        std::fs::remove_dir_all(&to).map_err(|source| PruneError::Io { path: to, source })?;
        removed.push(*v);
    }
    if !removed.is_empty() {
        tracing::info!(dataset = name, ?removed, "retention pruned versions");
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_dataset(versions: &[u64], current: u64) -> tempfile::TempDir {
        let t = tempfile::tempdir().unwrap();
        for v in versions {
            let d = t.path().join("versions").join(VersionId(*v).to_string());
            std::fs::create_dir_all(d.join("data")).unwrap();
            std::fs::write(d.join("manifest.json"), b"{}").unwrap();
        }
        std::fs::write(t.path().join("CURRENT"), VersionId(current).to_string()).unwrap();
        t
    }

    #[test]
    fn prune_keeps_the_newest_current_and_held_versions() {
        // CURRENT names v5; v6 is a cut in progress (another writer's): never touched.
        let t = fake_dataset(&[1, 2, 3, 4, 5, 6], 5);
        let downloads = Arc::new(Downloads::default());
        let held = downloads.hold("ds", VersionId(1));
        let removed = prune(t.path(), "ds", 2, &downloads).unwrap();
        assert_eq!(removed, vec![VersionId(2), VersionId(3)]);
        assert_eq!(
            DatasetReader::versions(t.path()).unwrap(),
            [1, 4, 5].map(VersionId).to_vec()
        );
        assert!(t.path().join("versions/v000006/manifest.json").exists());
        // Once the download ends, the held version goes too.
        drop(held);
        assert_eq!(downloads.in_flight(), 0);
        assert_eq!(
            prune(t.path(), "ds", 2, &downloads).unwrap(),
            vec![VersionId(1)]
        );
        // keep = 0 keeps everything; no `.pruning-*` leftovers remain.
        assert!(prune(t.path(), "ds", 0, &downloads).unwrap().is_empty());
        let names: Vec<String> = std::fs::read_dir(t.path().join("versions"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    #[test]
    fn the_reserve_check_names_the_setting() {
        let t = tempfile::tempdir().unwrap();
        assert!(check_reserve(t.path(), 0).is_ok());
        let e = check_reserve(t.path(), u64::MAX).unwrap_err();
        assert!(e.contains("free_space_reserve_mib"), "{e}");
    }
}
