//! Recovery when a writer opens a dataset: removes `.partial` files and unfinished versions,
//! verifies the newest version, repairs `CURRENT`, and finds the committed episodes that no
//! version holds yet.

use crate::error::{Error, IoContext, Result};
use crate::manifest::{Manifest, VersionId};
use crate::mcap::{self, Assigned};
use crate::writer::{CommitInfo, Published, Writer};
use crate::{fsutil, lerobot, tables};
use std::fs;
use std::path::Path;

/// The published versions in `versions/`, oldest first (folders `vNNNNNN` with a manifest).
pub(crate) fn list_versions(dir: &Path) -> Result<Vec<VersionId>> {
    let vdir = dir.join("versions");
    let mut out = Vec::new();
    for e in fs::read_dir(&vdir).at(&vdir, "listing")? {
        let e = e.at(&vdir, "listing")?;
        let name = e.file_name().to_string_lossy().to_string();
        if name.len() == 7 && name.starts_with('v') {
            if let Ok(id) = name.parse::<VersionId>() {
                if e.path().join(crate::manifest::MANIFEST).exists() {
                    out.push(id);
                }
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Loads the tables of a version (after its manifest has been checked).
pub(crate) fn load_published(vdir: &Path, manifest: Manifest) -> Result<Published> {
    let tasks = tables::read_tasks(&vdir.join("meta/tasks.parquet"))?;
    let rows = tables::read_episodes(&vdir.join(lerobot::EPISODES_PATH), &tasks)?;
    if rows.len() as u64 != manifest.total_episodes
        || rows.last().map(|r| r.to_index).unwrap_or(0) != manifest.total_frames
    {
        return Err(Error::corrupt(
            vdir.join(crate::manifest::MANIFEST),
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

pub(crate) fn recover(w: &mut Writer) -> Result<()> {
    let raw = w.dir.join("raw");
    let versions = w.dir.join("versions");
    // 1. Half-written files and versions never published.
    for e in fs::read_dir(&raw).at(&raw, "listing")? {
        let p = e.at(&raw, "listing")?.path();
        if p.extension().is_some_and(|x| x == "partial") {
            fs::remove_file(&p).at(&p, "removing partial file")?;
        }
    }
    for e in fs::read_dir(&versions).at(&versions, "listing")? {
        let p = e.at(&versions, "listing")?.path();
        if p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(".tmp-"))
        {
            fs::remove_dir_all(&p).at(&p, "removing unfinished version")?;
        }
    }
    fsutil::fsync_dir(&raw)?;
    fsutil::fsync_dir(&versions)?;
    let stale = w.dir.join("CURRENT.tmp");
    if stale.exists() {
        fs::remove_file(&stale).at(&stale, "removing")?;
    }

    // 2. The newest version, fully verified; CURRENT names it.
    if let Some(id) = list_versions(&w.dir)?.last().copied() {
        let vdir = versions.join(id.to_string());
        let m = Manifest::load(&vdir)?;
        if m.version != id {
            return Err(Error::corrupt(
                vdir.join(crate::manifest::MANIFEST),
                format!("names version {}", m.version),
            ));
        }
        m.verify_files(&vdir)?;
        let p = load_published(&vdir, m)?;
        let current = fs::read_to_string(w.dir.join("CURRENT")).unwrap_or_default();
        if current.trim() != id.to_string() {
            crate::version::write_current(&w.dir, id)?;
        }
        for r in &p.rows {
            w.committed.insert(
                r.meta.uuid,
                CommitInfo {
                    uuid: r.meta.uuid,
                    episode_index: r.episode_index,
                    from_index: r.from_index,
                    to_index: r.to_index,
                    path: mcap::raw_path(&raw, &r.meta.uuid),
                    duplicate: false,
                },
            );
        }
        w.next_episode = p.rows.len() as u64;
        w.next_index = p.rows.last().map(|r| r.to_index).unwrap_or(0);
        w.published = Some(p);
    }

    // 3. Committed episodes that no version holds, in commit order.
    let mut extra: Vec<(Assigned, uuid::Uuid, u64)> = Vec::new();
    for e in fs::read_dir(&raw).at(&raw, "listing")? {
        let p = e.at(&raw, "listing")?.path();
        if p.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        let Some(uuid) = p
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse::<uuid::Uuid>().ok())
        else {
            continue;
        };
        if w.committed.contains_key(&uuid) {
            continue;
        }
        let r = mcap::read_episode(&p)?;
        if r.episode.meta.uuid != uuid {
            return Err(Error::corrupt(
                &p,
                format!("holds episode {}", r.episode.meta.uuid),
            ));
        }
        extra.push((r.assigned, uuid, r.episode.len() as u64));
    }
    extra.sort_by_key(|(a, _, _)| a.episode_index);
    for (_, uuid, len) in extra {
        // Positions are re-assigned contiguously after the published ones (they equal the
        // recorded ones unless raw files were removed by hand).
        let a = Assigned {
            episode_index: w.next_episode,
            from_index: w.next_index,
        };
        let info = CommitInfo {
            uuid,
            episode_index: a.episode_index,
            from_index: a.from_index,
            to_index: a.from_index + len,
            path: mcap::raw_path(&raw, &uuid),
            duplicate: false,
        };
        w.next_episode += 1;
        w.next_index += len;
        w.committed.insert(uuid, info);
        w.pending.push((uuid, a, len));
    }
    Ok(())
}
