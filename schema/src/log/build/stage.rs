//! Staging a version: the pending episodes read from `raw/` in commit order, the new data and
//! final observation files, the metadata tables and the manifest, all written in a private
//! folder that is removed however the build ends.

use crate::error::{Error, IoContext, Result};
use crate::lerobot::{self, EpisodeInfo, VideoSpan};
use crate::log::claim::Claim;
use crate::log::handle::{Published, Writer};
use crate::manifest::{FileEntry, Manifest, Provenance, VersionId};
use crate::mcap::{self, RawEpisode};
use crate::video::{self, VideoCodec};
use crate::{final_obs, fsutil, tables};
use arrow_array::RecordBatch;
use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

/// File name of beed's own metadata inside a version (`meta/beed.json`).
pub(crate) const BEED_META: &str = "meta/beed.json";

/// Removes the staging folder when dropped, however the build ends.
pub(super) struct Staging(pub(super) PathBuf);

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// A version built in its staging folder, not yet stored.
pub(super) struct Staged {
    pub(super) staging: Staging,
    pub(super) id: VersionId,
    /// The parent version whose files `copies` are.
    pub(super) parent: Option<VersionId>,
    /// Files the new version shares with its parent (data and final observations).
    pub(super) copies: Vec<String>,
    pub(super) manifest: Manifest,
    pub(super) rows: Vec<EpisodeInfo>,
    pub(super) tasks: Vec<String>,
}

impl Staged {
    /// What the writer knows of the version once it is published.
    pub(super) fn into_published(self) -> Published {
        Published {
            id: self.id,
            manifest: self.manifest,
            rows: self.rows,
            tasks: self.tasks,
        }
    }
}

/// Stages version `id` of `w` from its published version and the committed episodes
/// `pending` (renewing `claim` while it reads them).
pub(super) fn stage(
    w: &Writer,
    claim: &mut Claim,
    id: VersionId,
    pending: Vec<uuid::Uuid>,
    provenance: Provenance,
) -> Result<Staged> {
    let parent = w.published.as_ref();
    let staging = Staging(
        w.store
            .staging_root()
            .join(format!(".tmp-{}", uuid::Uuid::new_v4().simple())),
    );
    let mut files = Files::new(w, &staging.0, parent)?;
    for r in read_pending(w, claim, &pending)? {
        files.add(r?)?;
    }
    files.finish()?;
    let Files {
        mut entries,
        copies,
        rows,
        tasks,
        frames,
        ..
    } = files;
    let tmp = &staging.0;
    entries.extend(write_meta(w, tmp, id, &rows, &tasks, frames)?);
    let manifest = Manifest {
        version: id,
        parent: parent.map(|p| p.id),
        schema_version: crate::SCHEMA_VERSION.into(),
        writer: w.info.label(),
        created_unix_ms: crate::log::claim::now_ms(),
        total_episodes: rows.len() as u64,
        total_frames: frames,
        provenance,
        files: entries,
    };
    Ok(Staged {
        staging,
        id,
        parent: parent.map(|p| p.id),
        copies,
        manifest,
        rows,
        tasks,
    })
}

/// The pending episodes in commit order (per writer, its commit order; across writers, by
/// commit time). Ordered on their stamps first and kept compressed; the iterator decodes one
/// at a time, so a cut holds the MCAP bytes of its episodes in memory, not their frames.
fn read_pending(
    w: &Writer,
    claim: &mut Claim,
    pending: &[uuid::Uuid],
) -> Result<impl Iterator<Item = Result<RawEpisode>>> {
    let mut raws = Vec::with_capacity(pending.len());
    for uuid in pending {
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
    Ok(raws.into_iter().map(|(_, uuid, path, bytes)| {
        let r = mcap::read_episode_bytes(&path, &bytes)?;
        if r.episode.meta.uuid != uuid {
            return Err(Error::corrupt(
                &path,
                format!("holds episode {}, not {uuid}", r.episode.meta.uuid),
            ));
        }
        Ok(r)
    }))
}

/// The version's file list as it grows: the parent's shared files, then the pending
/// episodes' data (one row group each) and final observations, each kind rolled into a new
/// file at the target size.
struct Files<'a> {
    w: &'a Writer,
    tmp: &'a Path,
    schema: arrow_schema::SchemaRef,
    entries: Vec<FileEntry>,
    copies: Vec<String>,
    dirs: BTreeSet<PathBuf>,
    rows: Vec<EpisodeInfo>,
    tasks: Vec<String>,
    frames: u64,
    data_files: u64,
    batches: Vec<RecordBatch>,
    batch_bytes: usize,
    first_ep: u64,
    final_files: u64,
    finals: Vec<final_obs::Row>,
    final_bytes: usize,
    /// The camera's video file beside the open data file (video datasets only).
    encoder: Option<video::Encoder>,
}

impl<'a> Files<'a> {
    fn new(w: &'a Writer, tmp: &'a Path, parent: Option<&Published>) -> Result<Self> {
        for rel in ["meta/episodes/chunk-000", "data"] {
            let d = tmp.join(rel);
            fs::create_dir_all(&d).at(&d, "creating directory")?;
        }
        let rows: Vec<EpisodeInfo> = parent.map(|p| p.rows.clone()).unwrap_or_default();
        let mut f = Files {
            w,
            tmp,
            schema: lerobot::data_schema(&w.spec, w.info.video),
            entries: Vec::new(),
            copies: Vec::new(),
            dirs: BTreeSet::new(),
            frames: rows.last().map(|r| r.to_index).unwrap_or(0),
            first_ep: rows.len() as u64,
            rows,
            tasks: parent.map(|p| p.tasks.clone()).unwrap_or_default(),
            data_files: 0,
            batches: Vec::new(),
            batch_bytes: 0,
            final_files: 0,
            finals: Vec::new(),
            final_bytes: 0,
            encoder: None,
        };
        // Data and final observation files never change: the new version copies the
        // parent's inside the store.
        for e in parent.iter().flat_map(|p| &p.manifest.files) {
            if final_obs::is_final_file(&e.path) {
                f.final_files += 1;
            } else if e.path.starts_with("data/") {
                f.data_files += 1;
            } else if !e.path.starts_with("videos/") {
                continue;
            }
            f.copies.push(e.path.clone());
            f.entries.push(e.clone());
        }
        Ok(f)
    }

    /// Adds one episode: its row, its frames to the open data file, its final observation.
    fn add(&mut self, mut r: RawEpisode) -> Result<()> {
        let meta = &r.episode.meta;
        let task_index = match self.tasks.iter().position(|t| *t == meta.task) {
            Some(i) => i,
            None => {
                self.tasks.push(meta.task.clone());
                self.tasks.len() - 1
            }
        } as u64;
        let (chunk, file, _) = lerobot::data_file_path(self.data_files);
        let len = r.episode.len() as u64;
        let mut info = EpisodeInfo {
            episode_index: self.rows.len() as u64,
            length: len,
            from_index: self.frames,
            to_index: self.frames + len,
            task_index,
            data_chunk: chunk,
            data_file: file,
            meta: meta.clone(),
            stats: Default::default(),
            video: None,
        };
        let video = self.w.info.video;
        let (batch, png_bytes, stats) =
            lerobot::episode_batch(&self.schema, &self.w.spec, video.is_some(), &r, &info)?;
        info.stats = stats;
        if let Some(codec) = video {
            info.video = Some(self.encode(codec, &r, chunk, file)?);
        }
        if let Some(obs) = r.episode.final_observation.take() {
            self.final_bytes += obs.image.len();
            self.finals.push(final_obs::Row {
                episode_index: info.episode_index,
                length: info.length,
                obs,
            });
            // Rolled on raw pixels (PNG is smaller): a file stays under the data target.
            if self.final_bytes >= lerobot::DATA_FILE_TARGET_BYTES {
                self.flush_finals()?;
            }
        }
        self.frames = info.to_index;
        self.rows.push(info);
        self.batches.push(batch);
        // A video dataset's files roll at 1 GB of raw pixels: about 70 MB of h264 at 64×64
        // (docs/results/video/), under LeRobot's 200 MB video target.
        self.batch_bytes += if video.is_some() {
            (r.episode.len() * self.w.spec.image_len()) / 10
        } else {
            png_bytes
        };
        if self.batch_bytes >= lerobot::DATA_FILE_TARGET_BYTES {
            self.flush_data()?;
        }
        Ok(())
    }

    /// Appends an episode's frames to the open video file (starting one beside a new data
    /// file), and returns where they are in it.
    fn encode(
        &mut self,
        codec: VideoCodec,
        r: &RawEpisode,
        chunk: u64,
        file: u64,
    ) -> Result<VideoSpan> {
        if self.encoder.is_none() {
            let path = self.tmp.join(lerobot::video_file_path(self.data_files));
            self.mkdir_for(&path)?;
            self.encoder = Some(video::Encoder::start(&path, &self.w.spec, codec)?);
        }
        let enc = self.encoder.as_mut().expect("started above");
        let fps = f64::from(self.w.spec.fps);
        let from = enc.frames;
        for s in &r.episode.steps {
            enc.push(&s.image)?;
        }
        Ok(VideoSpan {
            chunk,
            file,
            from_timestamp: from as f64 / fps,
            to_timestamp: enc.frames as f64 / fps,
        })
    }

    /// Writes whatever is still open.
    fn finish(&mut self) -> Result<()> {
        if !self.batches.is_empty() {
            self.flush_data()?;
        }
        // A cut whose episodes have no final observation writes no such file, so its version
        // keeps the schema 1.0 layout.
        if !self.finals.is_empty() {
            self.flush_finals()?;
        }
        Ok(())
    }

    fn mkdir_for(&mut self, path: &Path) -> Result<()> {
        let d = path.parent().expect("data files live in a chunk directory");
        if self.dirs.insert(d.to_path_buf()) {
            fs::create_dir_all(d).at(d, "creating directory")?;
        }
        Ok(())
    }

    fn flush_data(&mut self) -> Result<()> {
        let (_, _, rel) = lerobot::data_file_path(self.data_files);
        let path = self.tmp.join(&rel);
        self.mkdir_for(&path)?;
        let n: usize = self.batches.iter().map(|b| b.num_rows()).sum();
        let batches = std::mem::take(&mut self.batches);
        lerobot::write_parquet(&path, &self.schema, &batches, self.w.info.video.is_none())?;
        let eps = [self.first_ep, self.rows.len() as u64];
        self.entries
            .push(entry(self.tmp, &rel, Some(n as u64), Some(eps))?);
        if let Some(enc) = self.encoder.take() {
            let frames = enc.frames;
            enc.finish()?;
            let vrel = lerobot::video_file_path(self.data_files);
            self.entries
                .push(entry(self.tmp, &vrel, Some(frames), Some(eps))?);
        }
        self.data_files += 1;
        self.first_ep = self.rows.len() as u64;
        self.batch_bytes = 0;
        Ok(())
    }

    fn flush_finals(&mut self) -> Result<()> {
        let rel = final_obs::file_path(self.final_files);
        let path = self.tmp.join(&rel);
        self.mkdir_for(&path)?;
        let finals = std::mem::take(&mut self.finals);
        final_obs::write_file(&path, &self.w.spec, &finals)?;
        let eps = [
            finals[0].episode_index,
            finals[finals.len() - 1].episode_index + 1,
        ];
        self.entries
            .push(entry(self.tmp, &rel, Some(finals.len() as u64), Some(eps))?);
        self.final_files += 1;
        self.final_bytes = 0;
        Ok(())
    }
}

/// Writes the metadata files (episodes and tasks tables, `info.json`, `stats.json`,
/// `meta/beed.json`) and returns their manifest entries.
fn write_meta(
    w: &Writer,
    tmp: &Path,
    id: VersionId,
    rows: &[EpisodeInfo],
    tasks: &[String],
    frames: u64,
) -> Result<Vec<FileEntry>> {
    tables::write_episodes(&tmp.join(lerobot::EPISODES_PATH), rows, tasks)?;
    tables::write_tasks(&tmp.join("meta/tasks.parquet"), tasks)?;
    let info = lerobot::info_json(
        &w.spec,
        w.info.video,
        rows.len() as u64,
        frames,
        tasks.len() as u64,
    );
    write_json(&tmp.join("meta/info.json"), &info)?;
    write_json(&tmp.join("meta/stats.json"), &lerobot::stats_json(rows))?;
    let mut beed = serde_json::json!({
        "schema_version": crate::SCHEMA_VERSION,
        "writer": w.info.label(),
        "version": id.to_string(),
        "env_spec": w.spec,
    });
    if let Some(codec) = w.info.video {
        beed["video"] = codec.describe();
    }
    write_json(&tmp.join(BEED_META), &beed)?;
    let n = rows.len() as u64;
    let mut out = vec![
        entry(tmp, lerobot::EPISODES_PATH, Some(n), Some([0, n]))?,
        entry(tmp, "meta/tasks.parquet", Some(tasks.len() as u64), None)?,
    ];
    for rel in ["meta/info.json", "meta/stats.json", BEED_META] {
        out.push(entry(tmp, rel, None, None)?);
    }
    Ok(out)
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
