//! A dataset writer: commits episodes to `raw/` exactly once (put-if-absent under the
//! episode's uuid) and cuts versions through the claim protocol of [`crate::cut`]. Any number
//! of writers, in any processes and on any machines, may write one dataset at once.

use crate::episode::{validate_spec, Episode};
use crate::error::{Error, Result};
use crate::handle::DatasetFile;
pub use crate::handle::{CutInfo, Writer, WriterInfo};
use crate::manifest::{Provenance, VersionId};
use crate::mcap::{self, CommitStamp};
use crate::spec::EnvSpec;
use crate::store::{LocalStore, Store};
use crate::video::VideoCodec;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use uuid::Uuid;

/// The result of a commit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommitInfo {
    /// The episode's uuid.
    pub uuid: Uuid,
    /// Its raw MCAP file (a path, or an `s3://` name).
    pub path: PathBuf,
    /// True when this uuid had already been committed (nothing was written).
    pub duplicate: bool,
}

/// Entry point to a dataset.
pub struct Dataset;

impl Dataset {
    /// The folder of dataset `name` under a data root: `<root>/datasets/<name>`.
    pub fn dir(root: &Path, name: &str) -> PathBuf {
        root.join("datasets").join(name)
    }

    /// The key prefix of dataset `name` in a store: `datasets/<name>`.
    pub fn prefix(name: &str) -> String {
        crate::layout::dataset(name)
    }

    /// Fails unless `name` can name a dataset.
    pub fn check_name(name: &str) -> Result<()> {
        if name.is_empty()
            || name.contains(['/', '\\'])
            || name.starts_with('.')
            || name.chars().any(char::is_control)
        {
            return Err(Error::NotFound(format!(
                "{name:?} is not a valid dataset name"
            )));
        }
        Ok(())
    }

    /// Opens dataset `name` in the local data folder `root` for writing; see
    /// [`Dataset::open_in`].
    pub fn create_or_open(
        root: &Path,
        name: &str,
        spec: &EnvSpec,
        info: WriterInfo,
    ) -> Result<Writer> {
        Self::open_in(Arc::new(LocalStore::new(root)), name, spec, info)
    }

    /// Opens dataset `name` in `store` for writing, creating it if needed: checks that `spec`
    /// and the schema major version match the dataset's, removes provably abandoned
    /// leftovers, and publishes any committed but unpublished episodes as a new version.
    pub fn open_in(
        store: Arc<dyn Store>,
        name: &str,
        spec: &EnvSpec,
        info: WriterInfo,
    ) -> Result<Writer> {
        Self::check_name(name)?;
        Writer::open_prefix(
            store,
            Self::prefix(name),
            spec,
            info,
            crate::claim::DEFAULT_LEASE,
        )
    }
}

impl Dataset {
    /// Opens the existing dataset `name` in `store` for writing, with the env spec it records
    /// (e.g. to cut a version of what other writers committed).
    pub fn open_existing(store: Arc<dyn Store>, name: &str, info: WriterInfo) -> Result<Writer> {
        Self::check_name(name)?;
        let (spec, video) =
            crate::published::spec_and_video(store.as_ref(), name)?.ok_or_else(|| {
                Error::NotFound(format!("no dataset '{name}' in {}", store.describe()))
            })?;
        Self::open_in(store, name, &spec, info.with_video(video))
    }
}

impl Writer {
    /// Opens (creating if needed) the dataset in the local folder `dir`; see
    /// [`Dataset::open_in`].
    pub fn open(dir: &Path, spec: &EnvSpec, info: WriterInfo) -> Result<Self> {
        let parent = dir.parent().unwrap_or(Path::new("."));
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| Error::NotFound(format!("{}: not a dataset folder", dir.display())))?;
        Dataset::check_name(&name)?;
        Self::open_prefix(
            Arc::new(LocalStore::new(parent)),
            name,
            spec,
            info,
            crate::claim::DEFAULT_LEASE,
        )
    }

    /// Opens the dataset under key `prefix` of `store`, with claims on versions leased for
    /// `lease`.
    pub fn open_prefix(
        store: Arc<dyn Store>,
        prefix: String,
        spec: &EnvSpec,
        info: WriterInfo,
        lease: Duration,
    ) -> Result<Self> {
        validate_spec(spec)?;
        if let Some(codec) = info.video {
            crate::video::check_encoder(codec)?;
        }
        let ds_key = crate::layout::dataset_json(&prefix);
        let ds_path = store.display_path(&ds_key);
        let mine = DatasetFile {
            schema_version: crate::SCHEMA_VERSION.into(),
            created_by: info.label(),
            spec: spec.clone(),
            video: info.video,
        };
        let bytes = serde_json::to_vec_pretty(&mine).map_err(|e| Error::corrupt(&ds_path, e))?;
        // Racing creators agree through put-if-absent: the loser checks the winner's spec.
        let name = |v: Option<VideoCodec>| v.map_or("off", VideoCodec::name);
        let ds_spec = match store.put_if_absent(&ds_key, &bytes)? {
            Some(_) => mine.spec,
            None => {
                let (bytes, _) = store.get(&ds_key)?.ok_or_else(|| Error::Missing {
                    path: ds_path.clone(),
                })?;
                let ds: DatasetFile =
                    serde_json::from_slice(&bytes).map_err(|e| Error::corrupt(&ds_path, e))?;
                crate::check_schema_version(&ds_path, &ds.schema_version)?;
                let mut differences = ds.spec.differences(spec);
                if ds.video != info.video {
                    differences.push(format!(
                        "video: the dataset stores {:?}, this writer {:?} (set video = {:?}, or use another dataset)",
                        name(ds.video),
                        name(info.video),
                        name(ds.video)
                    ));
                }
                if !differences.is_empty() {
                    return Err(Error::SpecMismatch {
                        path: ds_path,
                        differences,
                    });
                }
                ds.spec
            }
        };
        let mut w = Writer {
            store,
            prefix,
            spec: ds_spec,
            info,
            id: Uuid::new_v4().simple().to_string(),
            seq: 0,
            last_ms: 0,
            lease,
            published: None,
            in_published: HashSet::new(),
        };
        crate::recover::recover(&mut w)?;
        Ok(w)
    }

    /// Sets the lease of this writer's claims (tests use short ones).
    pub fn with_lease(mut self, lease: Duration) -> Self {
        self.lease = lease;
        self
    }

    /// The dataset's location, for messages (a folder, or an `s3://` name).
    pub fn dir(&self) -> PathBuf {
        self.store.display_path(&self.prefix)
    }

    /// The store the dataset lives in.
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// The dataset's env spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The newest version this writer has seen published, if any.
    pub fn current_version(&self) -> Option<VersionId> {
        self.published.as_ref().map(|p| p.id)
    }

    /// Episodes in the newest version this writer has seen.
    pub fn published_episodes(&self) -> u64 {
        self.published
            .as_ref()
            .map_or(0, |p| p.manifest.total_episodes)
    }

    /// The uuids of every committed episode (published or not), from `raw/`.
    pub(crate) fn raw_uuids(&self) -> Result<Vec<Uuid>> {
        Ok(self
            .store
            .list(&crate::layout::raw_dir(&self.prefix))?
            .iter()
            .filter_map(|m| {
                m.key
                    .rsplit('/')
                    .next()
                    .and_then(|n| n.strip_suffix(".mcap"))
                    .and_then(|n| n.parse::<Uuid>().ok())
            })
            .collect())
    }

    /// Committed episodes (by any writer) that the newest version this writer has seen does
    /// not hold.
    pub(crate) fn pending_uuids(&self) -> Result<Vec<Uuid>> {
        Ok(self
            .raw_uuids()?
            .into_iter()
            .filter(|u| !self.in_published.contains(u))
            .collect())
    }

    /// The uuids of every committed episode (by any writer), published or not, unordered.
    pub fn committed_uuids(&self) -> Result<Vec<Uuid>> {
        self.raw_uuids()
    }

    /// Reads committed episode `uuid` back from its raw MCAP file, with its commit stamp (what
    /// a learner that follows the dataset trains on).
    pub fn read_committed(&self, uuid: &Uuid) -> Result<mcap::RawEpisode> {
        let key = crate::layout::raw(&self.prefix, &mcap::raw_name(uuid));
        let path = self.store.display_path(&key);
        let (bytes, _) = self
            .store
            .get(&key)?
            .ok_or_else(|| Error::Missing { path: path.clone() })?;
        mcap::read_episode_bytes(&path, &bytes)
    }

    /// Episodes committed (by any writer), published or not.
    pub fn episode_count(&self) -> Result<u64> {
        Ok(self.raw_uuids()?.len() as u64)
    }

    /// Whether an episode with this uuid is committed (by any writer).
    pub fn is_committed(&self, uuid: &Uuid) -> Result<bool> {
        Ok(self.in_published.contains(uuid)
            || self
                .store
                .head(&crate::layout::raw(&self.prefix, &mcap::raw_name(uuid)))?
                .is_some())
    }

    /// Committed episodes (by any writer) not yet in the newest version this writer has seen.
    pub fn pending_count(&self) -> Result<usize> {
        Ok(self.pending_uuids()?.len())
    }

    fn next_stamp(&mut self) -> CommitStamp {
        // Monotone per writer even if the clock steps back.
        self.last_ms = crate::claim::now_ms().max(self.last_ms);
        self.seq += 1;
        CommitStamp {
            unix_ms: self.last_ms,
            writer: self.id.clone(),
            seq: self.seq,
        }
    }

    /// Stores `ep` durably as `raw/<uuid>.mcap`, once: put-if-absent, so of any number of
    /// writers committing one uuid exactly one stores it. Committing a uuid that is already
    /// stored, with the same length, writes nothing and returns `duplicate: true`. Its
    /// `episode_index` and frame indexes are assigned when a version is cut.
    pub fn commit_episode(&mut self, ep: &Episode) -> Result<CommitInfo> {
        ep.validate(&self.spec)?;
        if self.info.video.is_some() {
            let stamps: Vec<f32> = ep.steps.iter().map(|s| s.timestamp).collect();
            crate::video::check_timestamps(&ep.meta.uuid, &stamps, self.spec.fps)?;
        }
        let key = crate::layout::raw(&self.prefix, &mcap::raw_name(&ep.meta.uuid));
        let path = self.store.display_path(&key);
        let stamp = self.next_stamp();
        let bytes = mcap::encode_episode(
            &path,
            ep,
            &self.spec,
            &stamp,
            self.info.images,
            &self.info.label(),
        )?;
        if self.store.put_if_absent(&key, &bytes)?.is_some() {
            return Ok(CommitInfo {
                uuid: ep.meta.uuid,
                path,
                duplicate: false,
            });
        }
        let (old, _) = self
            .store
            .get(&key)?
            .ok_or_else(|| Error::Missing { path: path.clone() })?;
        let old = mcap::read_episode_bytes(&path, &old)?;
        if old.episode.meta.uuid != ep.meta.uuid || old.episode.len() != ep.len() {
            return Err(Error::InvalidEpisode {
                uuid: ep.meta.uuid.to_string(),
                problem: format!(
                    "this uuid is already committed with {} steps; this one has {}",
                    old.episode.len(),
                    ep.len()
                ),
            });
        }
        Ok(CommitInfo {
            uuid: ep.meta.uuid,
            path,
            duplicate: true,
        })
    }

    /// Publishes every committed episode that no version holds yet (this writer's and any
    /// other's) as a new immutable version, and moves `CURRENT` to it. With nothing pending it
    /// returns the current version (`created: false`); on a dataset with no episodes at all it
    /// fails with [`Error::Empty`]. If another writer is cutting, this waits for it (at most
    /// the lease, if that writer died) and then publishes what it left.
    pub fn cut_version(&mut self, provenance: Provenance) -> Result<CutInfo> {
        crate::cut::cut(self, provenance)
    }
}
