//! Removing versions and datasets from a store without ever showing a half version: a version
//! is unpublished first (its manifest checksum, then its manifest), so readers stop listing it
//! before any of its data goes; a crash in between leaves a folder below `CURRENT` without a
//! manifest, which the next [`prune`] removes. Works the same on a local folder and a bucket.
//! `CURRENT`, and any version above it (a cut in progress, maybe another writer's), are never
//! touched by [`prune`].

use crate::error::{Error, Result};
use crate::layout;
use crate::manifest::{VersionId, MANIFEST, MANIFEST_SHA};
use crate::store::Store;

/// Unpublishes version `v` of dataset `name`: from now on it is not listed nor read.
pub fn unpublish(store: &dyn Store, name: &str, v: VersionId) -> Result<()> {
    let prefix = crate::Dataset::prefix(name);
    store.delete(&layout::version_file(&prefix, v, MANIFEST_SHA))?;
    store.delete(&layout::version_file(&prefix, v, MANIFEST))?;
    Ok(())
}

/// Removes every object of version `v` of dataset `name`, then (locally) its folder. Call
/// [`unpublish`] first for a published version.
pub fn remove_version(store: &dyn Store, name: &str, v: VersionId) -> Result<()> {
    remove_prefix(store, &layout::version(&crate::Dataset::prefix(name), v))
}

/// Removes dataset `name`: `dataset.json` first (from then on it is not listed nor opened),
/// `CURRENT`, then every other object, then (locally) its folder.
pub fn remove_dataset(store: &dyn Store, name: &str) -> Result<()> {
    let prefix = crate::Dataset::prefix(name);
    store.delete(&layout::dataset_json(&prefix))?;
    store.delete(&layout::current(&prefix))?;
    remove_prefix(store, &prefix)
}

/// Removes every object under key prefix `prefix`, then (locally) its folder.
fn remove_prefix(store: &dyn Store, prefix: &str) -> Result<()> {
    for o in store.list(&format!("{prefix}/"))? {
        store.delete(&o.key)?;
    }
    if let Some(root) = store.local_root() {
        let dir = root.join(prefix);
        match std::fs::remove_dir_all(&dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Error::io(dir, "removing", e))
            }
            _ => {}
        }
    }
    Ok(())
}

/// Removes all but the newest `keep` published versions of dataset `name` (0 keeps all),
/// never `CURRENT` nor a version above it. Each old version goes through `unpublish_unless`,
/// which either unpublishes it ([`unpublish`], under whatever lock keeps readers out) and
/// returns `true`, or returns `false` to keep it (e.g. it is being downloaded); then its data
/// is removed. First it clears what an interrupted prune left. Returns the versions removed.
pub fn prune(
    store: &dyn Store,
    name: &str,
    keep: usize,
    mut unpublish_unless: impl FnMut(VersionId) -> Result<bool>,
) -> Result<Vec<VersionId>> {
    let prefix = crate::Dataset::prefix(name);
    if let Some(root) = store.local_root() {
        // Leftovers of an interrupted prune of older builds (which renamed versions away).
        if let Ok(rd) = std::fs::read_dir(root.join(layout::versions(&prefix))) {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(".pruning-") {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
    }
    if keep == 0 {
        return Ok(Vec::new());
    }
    let Some(current) = crate::published::current(store, name)? else {
        return Ok(Vec::new());
    };
    let versions = crate::verify::versions(store, name)?;
    // Leftovers of an interrupted prune: below CURRENT, no manifest.
    for d in store.list_dirs(&layout::versions(&prefix))? {
        if let Ok(v) = d.parse::<VersionId>() {
            if v < current && !versions.contains(&v) {
                remove_version(store, name, v)?;
            }
        }
    }
    let mut removed = Vec::new();
    let old = versions.len().saturating_sub(keep);
    for v in &versions[..old] {
        if *v != current && unpublish_unless(*v)? {
            remove_version(store, name, *v)?;
            removed.push(*v);
        }
    }
    Ok(removed)
}
