//! Disk-side services of `beed serve`: free space, download holds on versions, and retention
//! over `schema::retention` that never touches `CURRENT` or a version being read.

use schema::store::Store;
use schema::VersionId;
use std::collections::HashMap;
use std::path::Path;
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
pub type PruneError = schema::Error;

/// Removes published version `v` of dataset `name` unless it is being downloaded (then
/// `false`). The caller makes sure it is not `CURRENT`.
pub fn remove_published(
    store: &dyn Store,
    name: &str,
    v: VersionId,
    downloads: &Downloads,
) -> Result<bool, PruneError> {
    if !unpublish_unless_held(store, name, v, downloads)? {
        return Ok(false);
    }
    schema::retention::remove_version(store, name, v)?;
    Ok(true)
}

/// Unpublishes `v` unless it is held. The hold check and the unpublishing happen under the
/// downloads lock, so a download that starts now either sees the whole version or gets a
/// clean 404.
fn unpublish_unless_held(
    store: &dyn Store,
    name: &str,
    v: VersionId,
    downloads: &Downloads,
) -> Result<bool, PruneError> {
    let held = downloads.held.lock().expect("downloads lock");
    if held.contains_key(&(name.to_string(), v)) {
        return Ok(false);
    }
    schema::retention::unpublish(store, name, v)?;
    Ok(true)
}

/// Whether any version of dataset `name` is being downloaded.
pub fn downloading(downloads: &Downloads, name: &str) -> bool {
    let held = downloads.held.lock().expect("downloads lock");
    held.keys().any(|(n, _)| n == name)
}

/// Removes dataset `name` from `store` ([`schema::retention::remove_dataset`]).
pub fn remove_dataset(store: &dyn Store, name: &str) -> Result<(), PruneError> {
    schema::retention::remove_dataset(store, name)
}

/// Retention: all but the newest `keep` published versions of dataset `name` go (0 keeps
/// all), never `CURRENT`, a held version, or one above `CURRENT`
/// ([`schema::retention::prune`]). Returns the versions removed.
pub fn prune(
    store: &dyn Store,
    name: &str,
    keep: usize,
    downloads: &Downloads,
) -> Result<Vec<VersionId>, PruneError> {
    let removed = schema::retention::prune(store, name, keep, |v| {
        unpublish_unless_held(store, name, v, downloads)
    })?;
    if !removed.is_empty() {
        tracing::info!(dataset = name, ?removed, "retention pruned versions");
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    use schema::store::LocalStore;

    /// A store holding dataset `ds` with the given versions (each a data file and a manifest,
    /// unchecked: retention only looks for its presence).
    fn fake_dataset(versions: &[u64], current: u64) -> (tempfile::TempDir, LocalStore) {
        let t = tempfile::tempdir().unwrap();
        let s = LocalStore::new(t.path());
        for v in versions {
            let d = format!("datasets/ds/versions/{}", VersionId(*v));
            s.put(&format!("{d}/data/chunk-000/file-000.parquet"), b"x")
                .unwrap();
            s.put(&format!("{d}/manifest.sha256"), b"0").unwrap();
            s.put(&format!("{d}/manifest.json"), b"{}").unwrap();
        }
        s.put(
            "datasets/ds/CURRENT",
            VersionId(current).to_string().as_bytes(),
        )
        .unwrap();
        (t, s)
    }

    fn listed(s: &LocalStore) -> Vec<VersionId> {
        schema::verify::versions(s, "ds").unwrap()
    }

    #[test]
    fn prune_keeps_the_newest_current_and_held_versions() {
        // CURRENT names v5; v6 is a cut in progress (another writer's): never touched.
        let (t, s) = fake_dataset(&[1, 2, 3, 4, 5, 6], 5);
        let downloads = Arc::new(Downloads::default());
        let held = downloads.hold("ds", VersionId(1));
        let removed = prune(&s, "ds", 2, &downloads).unwrap();
        assert_eq!(removed, vec![VersionId(2), VersionId(3)]);
        assert_eq!(listed(&s), [1, 4, 5].map(VersionId).to_vec());
        let vroot = t.path().join("datasets/ds/versions");
        assert!(vroot.join("v000006/manifest.json").exists());
        assert!(
            !vroot.join("v000002").exists(),
            "a pruned version's folder stays"
        );
        // Once the download ends, the held version goes too.
        drop(held);
        assert_eq!(downloads.in_flight(), 0);
        assert_eq!(prune(&s, "ds", 2, &downloads).unwrap(), vec![VersionId(1)]);
        // keep = 0 keeps everything.
        assert!(prune(&s, "ds", 0, &downloads).unwrap().is_empty());
        assert_eq!(listed(&s), [4, 5].map(VersionId).to_vec());
    }

    #[test]
    fn an_interrupted_prune_is_finished_and_never_looks_published() {
        let (t, s) = fake_dataset(&[1, 2, 3], 3);
        let vroot = t.path().join("datasets/ds/versions");
        // A crash after v1's manifest went: its data is left, and it is no longer listed.
        s.delete("datasets/ds/versions/v000001/manifest.sha256")
            .unwrap();
        s.delete("datasets/ds/versions/v000001/manifest.json")
            .unwrap();
        assert_eq!(listed(&s), [2, 3].map(VersionId).to_vec());
        // An older build's renamed-away leftover.
        std::fs::create_dir_all(vroot.join(".pruning-v000009/data")).unwrap();
        let downloads = Arc::new(Downloads::default());
        assert_eq!(prune(&s, "ds", 5, &downloads).unwrap(), vec![]);
        let mut names: Vec<String> = std::fs::read_dir(&vroot)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["v000002", "v000003"]);
    }

    #[test]
    fn the_reserve_check_names_the_setting() {
        let t = tempfile::tempdir().unwrap();
        assert!(check_reserve(t.path(), 0).is_ok());
        let e = check_reserve(t.path(), u64::MAX).unwrap_err();
        assert!(e.contains("free_space_reserve_mib"), "{e}");
    }
}
