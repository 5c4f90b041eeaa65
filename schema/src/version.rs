//! Cutting a version: a complete LeRobot v3.0 directory built in a temporary folder, old data
//! files hard-linked, new ones written, everything fsynced, then renamed into place and named
//! by `CURRENT`.

use crate::error::{Error, IoContext, Result};
use crate::lerobot::{self, EpisodeInfo};
use crate::manifest::{FileEntry, Manifest, Provenance, VersionId};
use crate::mcap;
use crate::writer::{Published, Writer};
use crate::{final_obs, fsutil, tables};
use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

/// File name of beed's own metadata inside a version (`meta/beed.json`).
pub(crate) const BEED_META: &str = "meta/beed.json";

/// Builds and publishes the next version of `w` from its pending episodes.
pub(crate) fn cut(w: &Writer, provenance: Provenance) -> Result<Published> {
    let versions = w.dir.join("versions");
    let parent = w.published.as_ref();
    let id = VersionId(parent.map(|p| p.id.0).unwrap_or(0) + 1);
    let tmp = versions.join(format!(".tmp-{id}"));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).at(&tmp, "removing stale temporary version")?;
    }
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
    if let Some(p) = parent {
        let pdir = versions.join(p.id.to_string());
        // Data and final observation files never change: the new version links the parent's.
        for f in p
            .manifest
            .files
            .iter()
            .filter(|f| f.path.starts_with("data/") || final_obs::is_final_file(&f.path))
        {
            let dst = tmp.join(&f.path);
            if let Some(d) = dst.parent() {
                if chunk_dirs.insert(d.to_path_buf()) {
                    fs::create_dir_all(d).at(d, "creating directory")?;
                }
            }
            let src = pdir.join(&f.path);
            fs::hard_link(&src, &dst).at(&src, "hard-linking into the new version")?;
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
    let raw = w.dir.join("raw");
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
    for (uuid, _assigned, _len) in &w.pending {
        let path = mcap::raw_path(&raw, uuid);
        let r = mcap::read_episode(&path)?;
        if r.episode.meta.uuid != *uuid {
            return Err(Error::corrupt(
                &path,
                format!("holds episode {}, not {uuid}", r.episode.meta.uuid),
            ));
        }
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
        final_files += 1;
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
        created_unix_ms: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0),
        total_episodes: rows.len() as u64,
        total_frames: frames,
        provenance,
        files,
    };
    manifest.write(&tmp)?;

    // Make every directory entry durable, then publish with one rename.
    for d in &chunk_dirs {
        fsutil::fsync_dir(d)?;
    }
    if final_files > 0 {
        fsutil::fsync_dir(&tmp.join(final_obs::DIR))?;
    }
    for rel in [
        "meta/episodes/chunk-000",
        "meta/episodes",
        "meta",
        "data",
        "",
    ] {
        fsutil::fsync_dir(&tmp.join(rel))?;
    }
    let dst = versions.join(id.to_string());
    fs::rename(&tmp, &dst).at(&dst, "publishing the version")?;
    fsutil::fsync_dir(&versions)?;
    write_current(&w.dir, id)?;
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

/// Points `CURRENT` at `id` atomically.
pub(crate) fn write_current(dir: &Path, id: VersionId) -> Result<()> {
    fsutil::replace_atomically(&dir.join("CURRENT"), format!("{id}\n").as_bytes())
}
