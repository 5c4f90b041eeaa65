//! Reading a published version: its episodes, random-access step windows from the Parquet
//! data (one row group per episode, so a window decodes only its own rows), checksum
//! verification, the raw MCAP episodes, and each episode's final observation.

use crate::episode::{FinalObservation, Step};
use crate::error::{Error, IoContext, Result};
use crate::lerobot::{self, EpisodeInfo, IMAGE_KEY};
use crate::manifest::{Manifest, VersionId};
use crate::mcap::{self, RawEpisode};
use crate::spec::EnvSpec;
use crate::tables::Cols;
use crate::{final_obs, fsutil, recover};
use arrow_array::{
    Array, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, StructArray,
};
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder, RowSelection,
    RowSelector,
};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Which version to open.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VersionSel {
    /// The one `CURRENT` names.
    Current,
    /// A pinned version, `"v000001"` or `"v1"`.
    Pinned(String),
}

/// Consecutive steps of one episode, as flat row-major arrays (ready for tensors).
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// The episode.
    pub episode_index: u64,
    /// First frame (within the episode).
    pub start: u64,
    /// Number of steps.
    pub len: usize,
    /// `len × height × width × 3` u8.
    pub images: Vec<u8>,
    /// `len × state dims`.
    pub state: Vec<f32>,
    /// `len × env state dims` (empty when the spec has none).
    pub env_state: Vec<f32>,
    /// `len × action dims`.
    pub action: Vec<f32>,
    /// `len` exploration rewards (`next.reward`).
    pub reward: Vec<f32>,
    /// `len` flags, true on the episode's last frame (`next.done`).
    pub done: Vec<bool>,
    /// `len` timestamps (s since episode start).
    pub timestamp: Vec<f32>,
    /// `len` global frame indexes.
    pub index: Vec<u64>,
    /// Extra features, `len × dims` each.
    pub extras: BTreeMap<String, Vec<f32>>,
}

impl Window {
    /// Step `i` of the window as a [`Step`].
    pub fn step(&self, i: usize, spec: &EnvSpec) -> Step {
        let sl = |v: &[f32], d: usize| v[i * d..(i + 1) * d].to_vec();
        let il = spec.image_len();
        Step {
            image: self.images[i * il..(i + 1) * il].to_vec(),
            state: sl(&self.state, spec.state_names.len()),
            env_state: sl(&self.env_state, spec.env_state_names.len()),
            action: sl(&self.action, spec.action_dim()),
            reward: self.reward[i],
            timestamp: self.timestamp[i],
            extras: spec
                .extras
                .iter()
                .map(|f| (f.key.clone(), sl(&self.extras[&f.key], f.names.len())))
                .collect(),
        }
    }
}

/// A read-only view of one published version of a dataset.
pub struct DatasetReader {
    dir: PathBuf,
    vdir: PathBuf,
    manifest: Manifest,
    spec: EnvSpec,
    /// The camera's video codec (`None`: PNG frames in the data files).
    video: Option<crate::VideoCodec>,
    episodes: Vec<EpisodeInfo>,
    tasks: Vec<String>,
    /// Per data file: the first episode it holds, and its cached Parquet metadata.
    files: Mutex<HashMap<(u64, u64), ArrowReaderMetadata>>,
    /// Per final observation file (by manifest path): its metadata and row → episode map.
    finals: Mutex<HashMap<String, Arc<final_obs::FileIndex>>>,
}

impl DatasetReader {
    /// Opens dataset `name` under data root `root` (`<root>/datasets/<name>`).
    pub fn open(root: &Path, name: &str, sel: VersionSel) -> Result<Self> {
        Self::open_dir(&crate::Dataset::dir(root, name), sel)
    }

    /// Opens dataset `name` at a data location: a local folder is read in place; a version in
    /// an object store is first pulled (checked against its manifest, resumed if interrupted)
    /// into `<cache>/<bucket>/<prefix>/<name>/<version>`, then read from there.
    pub fn open_location(
        loc: &crate::store::Location,
        name: &str,
        sel: VersionSel,
        cache: &Path,
    ) -> Result<Self> {
        use crate::store::Location;
        match loc {
            Location::Local(root) => Self::open(root, name, sel),
            Location::S3 { bucket, prefix } => {
                crate::Dataset::check_name(name)?;
                let store = loc.open()?;
                let v = match sel {
                    VersionSel::Current => crate::pull::Source::current(store.as_ref(), name)?,
                    VersionSel::Pinned(s) => s.parse()?,
                };
                let dir = cache
                    .join(bucket)
                    .join(prefix)
                    .join(name)
                    .join(v.to_string());
                crate::pull::pull(store.as_ref(), name, Some(v), &dir, &mut ())?;
                Self::open_version_dir(&dir)
            }
        }
    }

    /// The published versions of the dataset in folder `dir`, oldest first.
    pub fn versions(dir: &Path) -> Result<Vec<VersionId>> {
        recover::list_versions(dir)
    }

    /// Opens the version `sel` of the dataset in folder `dir`. Checks the manifest's checksum
    /// and schema version, that every file exists with its size, and the metadata files' sha256.
    pub fn open_dir(dir: &Path, sel: VersionSel) -> Result<Self> {
        let id: VersionId = match sel {
            VersionSel::Current => {
                let p = dir.join("CURRENT");
                let s = std::fs::read_to_string(&p).at(&p, "reading")?;
                s.trim().parse().map_err(|_| {
                    Error::corrupt(&p, format!("{:?} is not a version name", s.trim()))
                })?
            }
            VersionSel::Pinned(s) => s.parse()?,
        };
        let vdir = dir.join("versions").join(id.to_string());
        if !vdir.is_dir() {
            return Err(Error::NotFound(format!(
                "{}: no version {id}",
                dir.display()
            )));
        }
        Self::open_at(dir, &vdir)
    }

    /// Opens a bare version folder (a LeRobot root with its `manifest.json`, such as one made
    /// by `beed pull`), with the same checks as [`Self::open_dir`].
    pub fn open_version_dir(vdir: &Path) -> Result<Self> {
        if !vdir.join(crate::manifest::MANIFEST).is_file() {
            return Err(Error::NotFound(format!(
                "{}: no manifest.json (not a dataset version folder)",
                vdir.display()
            )));
        }
        Self::open_at(vdir, vdir)
    }

    fn open_at(dir: &Path, vdir: &Path) -> Result<Self> {
        let vdir = vdir.to_path_buf();
        let manifest = Manifest::load(&vdir)?;
        manifest.check_sizes(&vdir)?;
        // The small metadata files are hashed at every open; the final observation files hold
        // an image per episode, so like the data files they are size-checked here and hashed
        // by `verify`.
        for f in manifest
            .files
            .iter()
            .filter(|f| f.path.starts_with("meta/") && !final_obs::is_final_file(&f.path))
        {
            f.verify(&vdir)?;
        }
        let beed_path = vdir.join(crate::build::BEED_META);
        let beed: serde_json::Value = serde_json::from_slice(&fsutil::read(&beed_path)?)
            .map_err(|e| Error::corrupt(&beed_path, e))?;
        let spec: EnvSpec = serde_json::from_value(beed["env_spec"].clone())
            .map_err(|e| Error::corrupt(&beed_path, e))?;
        let video = match beed.get("video") {
            None => None,
            Some(v) => Some(
                serde_json::from_value(v["codec"].clone())
                    .map_err(|e| Error::corrupt(&beed_path, format!("video.codec: {e}")))?,
            ),
        };
        let fetch = |rel: &str| fsutil::read(&vdir.join(rel));
        let label = |rel: &str| vdir.join(rel);
        let p = crate::published::load(&fetch, &label, manifest)?;
        Ok(DatasetReader {
            dir: dir.to_path_buf(),
            vdir,
            manifest: p.manifest,
            spec,
            video,
            episodes: p.rows,
            tasks: p.tasks,
            files: Mutex::new(HashMap::new()),
            finals: Mutex::new(HashMap::new()),
        })
    }

    /// The version opened.
    pub fn version(&self) -> VersionId {
        self.manifest.version
    }

    /// Its manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The version's folder (a LeRobot v3.0 root).
    pub fn version_dir(&self) -> &Path {
        &self.vdir
    }

    /// The dataset's env spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Every episode, by `episode_index`.
    pub fn episodes(&self) -> &[EpisodeInfo] {
        &self.episodes
    }

    /// Each episode's index in the run that collected it, by `episode_index` (which run
    /// episodes a version holds, e.g. after a resume).
    pub fn run_episode_indices(&self) -> Vec<u64> {
        self.episodes
            .iter()
            .map(|e| e.meta.run_episode_index)
            .collect()
    }

    /// Task texts, by `task_index`.
    pub fn tasks(&self) -> &[String] {
        &self.tasks
    }

    /// Total frames.
    pub fn total_frames(&self) -> u64 {
        self.manifest.total_frames
    }

    /// Hashes every file of the version and compares it with the manifest.
    pub fn verify(&self) -> Result<()> {
        self.manifest.verify_files(&self.vdir)
    }

    /// Reads the raw MCAP file of an episode of this dataset.
    pub fn read_raw_episode(&self, uuid: &uuid::Uuid) -> Result<RawEpisode> {
        mcap::read_episode(&mcap::raw_path(&self.dir.join("raw"), uuid))
    }

    /// All steps of an episode, from the Parquet data.
    pub fn episode_steps(&self, episode: u64) -> Result<Vec<Step>> {
        let len = self.episode(episode)?.length;
        let w = self.window(episode, 0, len as usize)?;
        Ok((0..w.len).map(|i| w.step(i, &self.spec)).collect())
    }

    /// Whether any episode of this version has a final observation (false for versions written
    /// before beed kept them, schema 1.0, and for datasets whose episodes all predate it).
    pub fn has_final_observations(&self) -> bool {
        self.manifest
            .files
            .iter()
            .any(|f| final_obs::is_final_file(&f.path))
    }

    /// The observation after the last action of `episode` (image decoded to `height × width × 3`
    /// u8, like [`DatasetReader::episode_steps`]), or `None` when the episode was stored without
    /// one (before schema 1.1). Fails with [`Error::NotFound`] for an episode the version lacks.
    pub fn final_observation(&self, episode: u64) -> Result<Option<FinalObservation>> {
        let length = self.episode(episode)?.length;
        let mut entry = None;
        for f in self
            .manifest
            .files
            .iter()
            .filter(|f| final_obs::is_final_file(&f.path))
        {
            let [first, end] = f.episodes.ok_or_else(|| {
                Error::corrupt(
                    self.vdir.join(crate::manifest::MANIFEST),
                    format!("{} has no episode range", f.path),
                )
            })?;
            if (first..end).contains(&episode) {
                entry = Some(f);
                break;
            }
        }
        let Some(f) = entry else {
            return Ok(None);
        };
        let path = self.vdir.join(&f.path);
        let index = {
            let mut cache = self.finals.lock().unwrap_or_else(|e| e.into_inner());
            match cache.get(&f.path) {
                Some(i) => i.clone(),
                None => {
                    let i = Arc::new(final_obs::load_index(&path)?);
                    cache.insert(f.path.clone(), i.clone());
                    i
                }
            }
        };
        match index.episodes.binary_search(&episode) {
            Ok(row) => final_obs::read_row(&path, &index, row, &self.spec, length).map(Some),
            Err(_) => Ok(None),
        }
    }

    fn episode(&self, episode: u64) -> Result<&EpisodeInfo> {
        self.episodes.get(episode as usize).ok_or_else(|| {
            Error::NotFound(format!(
                "{}: no episode {episode} (it has {})",
                self.vdir.display(),
                self.episodes.len()
            ))
        })
    }

    /// The camera's video codec, when the version stores it as video.
    pub fn video(&self) -> Option<crate::VideoCodec> {
        self.video
    }

    /// Frames `start..start+len` of a video episode, decoded from its video file.
    fn video_frames(&self, ep: &EpisodeInfo, start: u64, len: usize) -> Result<Vec<u8>> {
        let span = ep.video.ok_or_else(|| {
            Error::corrupt(
                self.vdir.join(lerobot::EPISODES_PATH),
                format!("episode {} has no video columns", ep.episode_index),
            )
        })?;
        let rel = lerobot::video_file_path(span.chunk * lerobot::CHUNKS_SIZE + span.file);
        if self.manifest.file(&rel).is_none() {
            return Err(Error::corrupt(
                self.vdir.join("manifest.json"),
                format!("does not list {rel}"),
            ));
        }
        let path = self.vdir.join(&rel);
        crate::video::decode(
            &path,
            &self.spec,
            span.first_frame(self.spec.fps) + start,
            len,
        )
    }

    /// Steps `start..start+len` of an episode, decoded (PNG or video included) from its row
    /// group only.
    pub fn window(&self, episode: u64, start: u64, len: usize) -> Result<Window> {
        let ep = self.episode(episode)?;
        if len == 0 || start + len as u64 > ep.length {
            return Err(Error::NotFound(format!(
                "episode {episode} has {} steps; window {start}..{} is out of range",
                ep.length,
                start + len as u64
            )));
        }
        let rel = lerobot::data_file_path(ep.data_chunk * lerobot::CHUNKS_SIZE + ep.data_file).2;
        let path = self.vdir.join(&rel);
        let entry = self.manifest.file(&rel).ok_or_else(|| {
            Error::corrupt(
                self.vdir.join("manifest.json"),
                format!("does not list {rel}"),
            )
        })?;
        let first = entry.episodes.map(|e| e[0]).unwrap_or(0);
        let pq = |e: &dyn std::fmt::Display| Error::corrupt(&path, format!("Parquet: {e}"));
        let file = std::fs::File::open(&path).at(&path, "opening")?;
        let meta = {
            let mut cache = self.files.lock().unwrap_or_else(|e| e.into_inner());
            match cache.get(&(ep.data_chunk, ep.data_file)) {
                Some(m) => m.clone(),
                None => {
                    let m = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new())
                        .map_err(|e| pq(&e))?;
                    cache.insert((ep.data_chunk, ep.data_file), m.clone());
                    m
                }
            }
        };
        let rg = (episode - first) as usize;
        let md = meta.metadata();
        if rg >= md.num_row_groups() || md.row_group(rg).num_rows() as u64 != ep.length {
            return Err(Error::corrupt(
                &path,
                format!("row group {rg} does not hold episode {episode}"),
            ));
        }
        let sel = RowSelection::from(vec![
            RowSelector::skip(start as usize),
            RowSelector::select(len),
        ]);
        let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(file, meta)
            .with_row_groups(vec![rg])
            .with_row_selection(sel)
            .with_batch_size(len)
            .build()
            .map_err(|e| pq(&e))?;
        let mut w = Window {
            episode_index: episode,
            start,
            len,
            images: Vec::with_capacity(len * self.spec.image_len()),
            state: Vec::new(),
            env_state: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            done: Vec::new(),
            timestamp: Vec::new(),
            index: Vec::new(),
            extras: BTreeMap::new(),
        };
        if self.video.is_some() {
            w.images = self.video_frames(ep, start, len)?;
        }
        for batch in reader {
            let batch = batch.map_err(|e| pq(&e))?;
            let c = Cols {
                path: &path,
                batch: &batch,
            };
            if self.video.is_none() {
                png_frames(&c, &self.spec, &path, episode, start, &mut w)?;
            }
            read_columns(&c, &self.spec, &path, &mut w)?;
        }
        let expect: Vec<u64> =
            (ep.from_index + start..ep.from_index + start + len as u64).collect();
        if w.index != expect {
            return Err(Error::corrupt(
                &path,
                format!(
                    "episode {episode}: rows hold indexes {:?}.., expected {}..",
                    w.index.first(),
                    expect[0]
                ),
            ));
        }
        Ok(w)
    }
}

/// Appends the non-image columns of one data batch to window `w`.
fn read_columns(c: &Cols, spec: &EnvSpec, path: &Path, w: &mut Window) -> Result<()> {
    let vec = |key: &str, out: &mut Vec<f32>| -> Result<()> {
        let a = c.get::<FixedSizeListArray>(key)?;
        let v = a
            .values()
            .as_any()
            .downcast_ref::<Float32Array>()
            .ok_or_else(|| Error::corrupt(path, format!("{key} is not float32")))?;
        let d = a.value_length() as usize;
        out.extend_from_slice(&v.values()[a.offset() * d..(a.offset() + a.len()) * d]);
        Ok(())
    };
    vec("observation.state", &mut w.state)?;
    vec("action", &mut w.action)?;
    if !spec.env_state_names.is_empty() {
        vec("observation.environment_state", &mut w.env_state)?;
    }
    for f in &spec.extras {
        vec(&f.key, w.extras.entry(f.key.clone()).or_default())?;
    }
    w.reward
        .extend_from_slice(c.get::<Float32Array>("next.reward")?.values());
    w.timestamp
        .extend_from_slice(c.get::<Float32Array>("timestamp")?.values());
    w.done.extend(
        c.get::<BooleanArray>("next.done")?
            .iter()
            .map(|b| b.unwrap_or(false)),
    );
    w.index.extend(
        c.get::<Int64Array>("index")?
            .values()
            .iter()
            .map(|i| *i as u64),
    );
    Ok(())
}

/// Decodes the PNG frames of one data batch into window `w`.
fn png_frames(
    c: &Cols,
    spec: &EnvSpec,
    path: &Path,
    episode: u64,
    start: u64,
    w: &mut Window,
) -> Result<()> {
    let img = c.get::<StructArray>(IMAGE_KEY)?;
    let bytes = img
        .column_by_name("bytes")
        .and_then(|a| a.as_any().downcast_ref::<BinaryArray>())
        .ok_or_else(|| Error::corrupt(path, "image column has no binary `bytes` field"))?;
    for i in 0..bytes.len() {
        let (px, iw, ih) = crate::image::decode_png(bytes.value(i)).map_err(|e| {
            Error::corrupt(
                path,
                format!(
                    "episode {episode} frame {}: {e}",
                    start as usize + w.index.len() + i
                ),
            )
        })?;
        if iw != spec.image.width || ih != spec.image.height {
            return Err(Error::corrupt(
                path,
                format!(
                    "image is {iw}x{ih}, the spec says {}x{}",
                    spec.image.width, spec.image.height
                ),
            ));
        }
        w.images.extend_from_slice(&px);
    }
    Ok(())
}
