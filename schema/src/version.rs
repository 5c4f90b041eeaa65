//! Building a version under its claim: the pending episodes read from `raw/` and ordered by
//! commit stamp, their `episode_index` and frame `index` assigned, the new files built in a
//! private staging folder and stored, the parent's unchanged data files copied inside the
//! store (a hard link locally, a server-side copy on S3), and the manifest stored last.

use crate::claim::Claim;
use crate::error::{Error, IoContext, Result};
use crate::handle::{Published, Writer};
use crate::lerobot::{self, EpisodeInfo};
use crate::manifest::{FileEntry, Manifest, Provenance, VersionId, MANIFEST, MANIFEST_SHA};
use crate::mcap;
use crate::{final_obs, fsutil, tables};
use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

/// File name of beed's own metadata inside a version (`meta/beed.json`).
pub(crate) const BEED_META: &str = "meta/beed.json";

/// Removes the staging folder when the build ends, however it ends.
struct Staging(std::path::PathBuf);

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Builds version `id` of `w` (the claim on it held) from its published version and the
/// committed episodes `pending`, and stores it; `CURRENT` is left to the caller.
pub(crate) fn build(
    w: &Writer,
    claim: &mut Claim,
    id: VersionId,
    pending: Vec<uuid::Uuid>,
    provenance: Provenance,
) -> Result<Published> {
    let parent = w.published.as_ref();
    let staging = Staging(
        w.store
            .staging_root()
            .join(format!(".tmp-{}", uuid::Uuid::new_v4().simple())),
    );
    let tmp = staging.0.clone();
    let mkdir = |rel: &str| {
        let d = tmp.join(rel);
        fs::create_dir_all(&d).at(&d, "creating directory")
    };
    mkdir("meta/episodes/chunk-000")?;
    mkdir("data")?;

    let mut files: Vec<FileEntry> = Vec::new();
    let mut rows: Vec<EpisodeInfo> = parent.map(|p| p.rows.clone()).unwrap_or_default();
    let mut tasks: Vec<String> = parent.map(|p| p.tasks.clone()).unwrap_or_default();
    let mut data_files = 0u64;
    let mut final_files = 0u64;
    let mut chunk_dirs = BTreeSet::new();
    // Data and final observation files never change: the new version copies the parent's
    // inside the store.
    let mut copies: Vec<String> = Vec::new();
    if let Some(p) = parent {
        for f in p
            .manifest
            .files
            .iter()
            .filter(|f| f.path.starts_with("data/") || final_obs::is_final_file(&f.path))
        {
            copies.push(f.path.clone());
            files.push(f.clone());
            if final_obs::is_final_file(&f.path) {
                final_files += 1;
            } else {
                data_files += 1;
            }
        }
    }

    // New data files: the pending episodes, one row group each, rolled at the target size.
    let schema = lerobot::data_schema(&w.spec);
    let mut frames = rows.last().map(|r| r.to_index).unwrap_or(0);
    let mut batches = Vec::new();
    let mut batch_bytes = 0usize;
    let mut first_ep = rows.len() as u64;
    let flush = |batches: &mut Vec<arrow_array::RecordBatch>,
                 n: u64,
                 eps: [u64; 2],
                 files: &mut Vec<FileEntry>,
                 dirs: &mut BTreeSet<std::path::PathBuf>|
     -> Result<()> {
        let (_, _, rel) = lerobot::data_file_path(n);
        let path = tmp.join(&rel);
        let d = path.parent().expect("data files live in a chunk directory");
        if dirs.insert(d.to_path_buf()) {
            fs::create_dir_all(d).at(d, "creating directory")?;
        }
        let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
        lerobot::write_parquet(&path, &schema, batches, true)?;
        files.push(entry(&tmp, &rel, Some(rows as u64), Some(eps))?);
        batches.clear();
        Ok(())
    };
    // New final observation files: the pending episodes that have one (a cut whose episodes
    // have none writes none, so such versions keep the schema 1.0 layout).
    let mut finals: Vec<final_obs::Row> = Vec::new();
    let mut final_bytes = 0usize;
    let flush_finals = |finals: &mut Vec<final_obs::Row>,
                        n: u64,
                        files: &mut Vec<FileEntry>,
                        dirs: &mut BTreeSet<std::path::PathBuf>|
     -> Result<()> {
        let rel = final_obs::file_path(n);
        let path = tmp.join(&rel);
        let d = path
            .parent()
            .expect("final observation files live in a chunk directory");
        if dirs.insert(d.to_path_buf()) {
            fs::create_dir_all(d).at(d, "creating directory")?;
        }
        final_obs::write_file(&path, &w.spec, finals)?;
        let eps = [
            finals[0].episode_index,
            finals[finals.len() - 1].episode_index + 1,
        ];
        files.push(entry(&tmp, &rel, Some(finals.len() as u64), Some(eps))?);
        finals.clear();
        Ok(())
    };
    // The pending episodes in commit order (per writer, its commit order; across writers,
    // by commit time). Ordered on their stamps first, kept compressed, and decoded one at a
    // time: a cut holds the MCAP bytes of its episodes in memory, not their frames.
    let mut raws = Vec::with_capacity(pending.len());
    for uuid in &pending {
        claim.keep()?;
        let key = crate::layout::raw(&w.prefix, &mcap::raw_name(uuid));
        let path = w.store.display_path(&key);
        let (bytes, _) = w
            .store
            .get(&key)?
            .ok_or_else(|| Error::Missing { path: path.clone() })?;
        let stamp = mcap::read_stamp(&path, &bytes)?;
        raws.push((stamp, *uuid, path, bytes));
    }
    raws.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    let eps = raws.into_iter().map(|(_, uuid, path, bytes)| {
        let r = mcap::read_episode_bytes(&path, &bytes)?;
        if r.episode.meta.uuid != uuid {
            return Err(Error::corrupt(
                &path,
                format!("holds episode {}, not {uuid}", r.episode.meta.uuid),
            ));
        }
        Ok(r)
    });
    for r in eps {
        let r = r?;
        let task_index = match tasks.iter().position(|t| *t == r.episode.meta.task) {
            Some(i) => i,
            None => {
                tasks.push(r.episode.meta.task.clone());
                tasks.len() - 1
            }
        } as u64;
        let (chunk, file, _) = lerobot::data_file_path(data_files);
        let mut info = EpisodeInfo {
            episode_index: rows.len() as u64,
            length: r.episode.len() as u64,
            from_index: frames,
            to_index: frames + r.episode.len() as u64,
            task_index,
            data_chunk: chunk,
            data_file: file,
            meta: r.episode.meta.clone(),
            stats: Default::default(),
        };
        let (batch, png_bytes, stats) = lerobot::episode_batch(&schema, &w.spec, &r, &info)?;
        info.stats = stats;
        if let Some(obs) = r.episode.final_observation {
            final_bytes += obs.image.len();
            finals.push(final_obs::Row {
                episode_index: info.episode_index,
                length: info.length,
                obs,
            });
            // Rolled on raw pixels (PNG is smaller): a file stays under the data target.
            if final_bytes >= lerobot::DATA_FILE_TARGET_BYTES {
                flush_finals(&mut finals, final_files, &mut files, &mut chunk_dirs)?;
                final_files += 1;
                final_bytes = 0;
            }
        }
        frames = info.to_index;
        rows.push(info);
        batches.push(batch);
        batch_bytes += png_bytes;
        if batch_bytes >= lerobot::DATA_FILE_TARGET_BYTES {
            flush(
                &mut batches,
                data_files,
                [first_ep, rows.len() as u64],
                &mut files,
                &mut chunk_dirs,
            )?;
            data_files += 1;
            first_ep = rows.len() as u64;
            batch_bytes = 0;
        }
    }
    if !batches.is_empty() {
        flush(
            &mut batches,
            data_files,
            [first_ep, rows.len() as u64],
            &mut files,
            &mut chunk_dirs,
        )?;
    }
    if !finals.is_empty() {
        flush_finals(&mut finals, final_files, &mut files, &mut chunk_dirs)?;
    }

    // Metadata files.
    tables::write_episodes(&tmp.join(lerobot::EPISODES_PATH), &rows, &tasks)?;
    tables::write_tasks(&tmp.join("meta/tasks.parquet"), &tasks)?;
    let info = lerobot::info_json(&w.spec, rows.len() as u64, frames, tasks.len() as u64);
    write_json(&tmp.join("meta/info.json"), &info)?;
    write_json(&tmp.join("meta/stats.json"), &lerobot::stats_json(&rows))?;
    let beed = serde_json::json!({
        "schema_version": crate::SCHEMA_VERSION,
        "writer": w.info.label(),
        "version": id.to_string(),
        "env_spec": w.spec,
    });
    write_json(&tmp.join(BEED_META), &beed)?;
    files.push(entry(
        &tmp,
        lerobot::EPISODES_PATH,
        Some(rows.len() as u64),
        Some([0, rows.len() as u64]),
    )?);
    files.push(entry(
        &tmp,
        "meta/tasks.parquet",
        Some(tasks.len() as u64),
        None,
    )?);
    for rel in ["meta/info.json", "meta/stats.json", BEED_META] {
        files.push(entry(&tmp, rel, None, None)?);
    }
    let manifest = Manifest {
        version: id,
        parent: parent.map(|p| p.id),
        schema_version: crate::SCHEMA_VERSION.into(),
        writer: w.info.label(),
        created_unix_ms: crate::claim::now_ms(),
        total_episodes: rows.len() as u64,
        total_frames: frames,
        provenance,
        files,
    };

    // Store everything under the claim: the parent's files, the new ones, the manifest last.
    let vkey = |rel: &str| crate::layout::version_file(&w.prefix, id, rel);
    if let Some(p) = parent {
        for rel in &copies {
            claim.keep()?;
            w.store.copy(
                &crate::layout::version_file(&w.prefix, p.id, rel),
                &vkey(rel),
            )?;
        }
    }
    for f in manifest.files.iter().filter(|f| !copies.contains(&f.path)) {
        claim.keep()?;
        w.store.put_file(&vkey(&f.path), &tmp.join(&f.path))?;
    }
    let (json, sha) = manifest.encode();
    claim.keep()?;
    w.store.put(&vkey(MANIFEST), &json)?;
    w.store.put(&vkey(MANIFEST_SHA), &sha)?;
    drop(staging);
    Ok(Published {
        id,
        manifest,
        rows,
        tasks,
    })
}

fn write_json(path: &Path, v: &serde_json::Value) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(v).map_err(|e| Error::corrupt(path, e))?;
    fsutil::write_synced(path, &bytes)
}

fn entry(
    dir: &Path,
    rel: &str,
    rows: Option<u64>,
    episodes: Option<[u64; 2]>,
) -> Result<FileEntry> {
    let (sha256, bytes) = fsutil::sha256_file(&dir.join(rel))?;
    Ok(FileEntry {
        path: rel.to_string(),
        sha256,
        bytes,
        rows,
        episodes,
    })
}
