//! What a published version holds, read back: `CURRENT`, a manifest, and the episodes and
//! tasks tables, from a writer's store or from a local version folder. The public functions
//! answer a server's questions about any store: which datasets, which version is current,
//! and a version's manifest.

use crate::error::{Error, Result};
use crate::handle::{Published, Writer};
use crate::lerobot;
use crate::manifest::{Manifest, VersionId, MANIFEST, MANIFEST_SHA};
use crate::store::Store;
use crate::tables;
use std::path::PathBuf;

/// The version `CURRENT` of the dataset under key `prefix` names, and its tag (`None` before
/// the first version).
pub(crate) fn current_in<S: Store + ?Sized>(
    store: &S,
    prefix: &str,
) -> Result<Option<(VersionId, String)>> {
    let key = crate::layout::current(prefix);
    let Some((bytes, tag)) = store.get(&key)? else {
        return Ok(None);
    };
    let s = String::from_utf8_lossy(&bytes);
    let id = s.trim().parse().map_err(|_| {
        Error::corrupt(
            store.display_path(&key),
            format!("{:?} is not a version name", s.trim()),
        )
    })?;
    Ok(Some((id, tag)))
}

/// The published versions of the dataset under key `prefix`, oldest first: the version folders
/// with a manifest, up to the one `CURRENT` names (one above it is a cut in progress, or an
/// unfinished one). The one rule for every store and for a local dataset folder.
pub(crate) fn versions_in<S: Store + ?Sized>(store: &S, prefix: &str) -> Result<Vec<VersionId>> {
    // An unreadable `CURRENT` publishes nothing (what `DatasetReader` and `verify` then report).
    let Ok(Some((current, _))) = current_in(store, prefix) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for d in store.list_dirs(&crate::layout::versions(prefix))? {
        if let Ok(v) = d.parse::<VersionId>() {
            if v <= current
                && store
                    .head(&crate::layout::version_file(prefix, v, MANIFEST))?
                    .is_some()
            {
                out.push(v);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The datasets in `store`: every `datasets/<name>/` holding a `dataset.json`, sorted.
pub fn datasets(store: &dyn Store) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for name in store.list_dirs(crate::layout::DATASETS)? {
        if crate::Dataset::check_name(&name).is_ok()
            && store
                .head(&crate::layout::dataset_json(&crate::Dataset::prefix(&name)))?
                .is_some()
        {
            out.push(name);
        }
    }
    Ok(out)
}

/// The env spec dataset `name` records in its `dataset.json` (`None`: no such dataset), with
/// the file's format version checked.
pub fn spec(store: &dyn Store, name: &str) -> Result<Option<crate::EnvSpec>> {
    Ok(spec_and_video(store, name)?.map(|(s, _)| s))
}

/// The env spec and the camera's video codec (`None`: PNG frames) that dataset `name`
/// records in its `dataset.json`; `None`: no such dataset.
pub fn spec_and_video(
    store: &dyn Store,
    name: &str,
) -> Result<Option<(crate::EnvSpec, Option<crate::VideoCodec>)>> {
    let key = crate::layout::dataset_json(&crate::Dataset::prefix(name));
    let path = store.display_path(&key);
    let Some((bytes, _)) = store.get(&key)? else {
        return Ok(None);
    };
    let ds: crate::handle::DatasetFile =
        serde_json::from_slice(&bytes).map_err(|e| Error::corrupt(&path, e))?;
    crate::check_schema_version(&path, &ds.schema_version)?;
    Ok(Some((ds.spec, ds.video)))
}

/// The version `CURRENT` of dataset `name` names (`None` before the first cut).
pub fn current(store: &dyn Store, name: &str) -> Result<Option<VersionId>> {
    Ok(current_in(store, &crate::Dataset::prefix(name))?.map(|(v, _)| v))
}

/// The checked manifest of version `id` of dataset `name`, with the bytes of its
/// `manifest.json`; `None` if the version has no manifest.
pub fn manifest(
    store: &dyn Store,
    name: &str,
    id: VersionId,
) -> Result<Option<(Manifest, Vec<u8>)>> {
    manifest_at(store, &crate::Dataset::prefix(name), id)
}

/// [`manifest`] of the dataset under key `prefix`.
fn manifest_at<S: Store + ?Sized>(
    store: &S,
    prefix: &str,
    id: VersionId,
) -> Result<Option<(Manifest, Vec<u8>)>> {
    let Some((bytes, sha)) = manifest_files(store, prefix, id)? else {
        return Ok(None);
    };
    let path = store.display_path(&crate::layout::version_file(prefix, id, MANIFEST));
    let m = Manifest::parse(&path, &bytes, &sha)?;
    if m.version != id {
        return Err(Error::corrupt(path, format!("names version {}", m.version)));
    }
    Ok(Some((m, bytes)))
}

/// The version `CURRENT` names, and the tag to move it with (both `None` before the first).
pub(crate) fn read_current(w: &Writer) -> Result<(Option<VersionId>, Option<String>)> {
    Ok(current_in(w.store.as_ref(), &w.prefix)?.unzip())
}

/// The bytes of `manifest.json` and `manifest.sha256` of version `id` of the dataset under
/// `prefix`, unchecked; `None` if either is missing.
pub(crate) fn manifest_files<S: Store + ?Sized>(
    store: &S,
    prefix: &str,
    id: VersionId,
) -> Result<Option<(Vec<u8>, Vec<u8>)>> {
    let get = |name: &str| store.get(&crate::layout::version_file(prefix, id, name));
    Ok(match (get(MANIFEST)?, get(MANIFEST_SHA)?) {
        (Some((m, _)), Some((sha, _))) => Some((m, sha)),
        _ => None,
    })
}

/// Loads and checks the manifest of version `id` from the writer's store.
pub(crate) fn load_manifest(w: &Writer, id: VersionId) -> Result<Manifest> {
    let path = || {
        w.store
            .display_path(&crate::layout::version_file(&w.prefix, id, MANIFEST))
    };
    manifest_at(w.store.as_ref(), &w.prefix, id)?
        .map(|(m, _)| m)
        .ok_or_else(|| Error::Missing { path: path() })
}

/// Makes `w`'s view of the newest version `cur`: loads its manifest (checked), checks every
/// file's size against a listing, and loads its tables (hashed). Nothing if already there.
pub(crate) fn refresh(w: &mut Writer, cur: Option<VersionId>) -> Result<()> {
    if w.published.as_ref().map(|p| p.id) == cur {
        return Ok(());
    }
    let Some(id) = cur else {
        w.published = None;
        w.in_published.clear();
        return Ok(());
    };
    let m = load_manifest(w, id)?;
    let vprefix = crate::layout::version(&w.prefix, id);
    let sizes: std::collections::HashMap<String, u64> = w
        .store
        .list(&format!("{vprefix}/"))?
        .into_iter()
        .map(|o| (o.key, o.size))
        .collect();
    for f in &m.files {
        let key = format!("{vprefix}/{}", f.path);
        match sizes.get(&key) {
            None => {
                return Err(Error::Missing {
                    path: w.store.display_path(&key),
                })
            }
            Some(&n) if n != f.bytes => {
                return Err(Error::ChecksumMismatch {
                    path: w.store.display_path(&key),
                    expected: format!("{} bytes", f.bytes),
                    actual: format!("{n} bytes"),
                })
            }
            Some(_) => {}
        }
    }
    let store = w.store.clone();
    let fetch = |rel: &str| -> Result<Vec<u8>> {
        let key = format!("{vprefix}/{rel}");
        store
            .get(&key)?
            .map(|(b, _)| b)
            .ok_or_else(|| Error::Missing {
                path: store.display_path(&key),
            })
    };
    let label = |rel: &str| store.display_path(&format!("{vprefix}/{rel}"));
    let p = load(&fetch, &label, m)?;
    w.in_published = p.rows.iter().map(|r| r.meta.uuid).collect();
    w.published = Some(p);
    Ok(())
}

/// Loads the tables of a version whose manifest has been checked: `fetch` gives a file's
/// bytes, `label` its name in errors. Each table is hashed against the manifest.
pub(crate) fn load(
    fetch: &dyn Fn(&str) -> Result<Vec<u8>>,
    label: &dyn Fn(&str) -> PathBuf,
    manifest: Manifest,
) -> Result<Published> {
    let table = |rel: &str| -> Result<bytes::Bytes> {
        let bytes = fetch(rel)?;
        let entry = manifest
            .file(rel)
            .ok_or_else(|| Error::corrupt(label(MANIFEST), format!("does not list {rel}")))?;
        let sha = crate::fsutil::sha256_hex(&bytes);
        if sha != entry.sha256 {
            return Err(Error::ChecksumMismatch {
                path: label(rel),
                expected: entry.sha256.clone(),
                actual: sha,
            });
        }
        Ok(bytes.into())
    };
    let tasks = tables::read_tasks(&label("meta/tasks.parquet"), table("meta/tasks.parquet")?)?;
    let rows = tables::read_episodes(
        &label(lerobot::EPISODES_PATH),
        table(lerobot::EPISODES_PATH)?,
        &tasks,
    )?;
    if rows.len() as u64 != manifest.total_episodes
        || rows.last().map(|r| r.to_index).unwrap_or(0) != manifest.total_frames
    {
        return Err(Error::corrupt(
            label(MANIFEST),
            format!(
                "says {} episodes / {} frames, the episodes table has {} / {}",
                manifest.total_episodes,
                manifest.total_frames,
                rows.len(),
                rows.last().map(|r| r.to_index).unwrap_or(0)
            ),
        ));
    }
    Ok(Published {
        id: manifest.version,
        manifest,
        rows,
        tasks,
    })
}
