//! The dataset writer: owns a dataset through its lock, commits episodes to `raw/`, cuts
//! versions.

use crate::episode::{validate_spec, Episode};
use crate::error::{Error, IoContext, Result};
use crate::lock::DatasetLock;
use crate::manifest::{Manifest, Provenance, VersionId};
use crate::mcap::{self, Assigned, McapImage};
use crate::spec::EnvSpec;
use crate::{fsutil, lerobot::EpisodeInfo};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use uuid::Uuid;

/// Who writes a dataset, and how.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WriterInfo {
    /// Program name, e.g. `"beed"`.
    pub name: String,
    /// Program version, e.g. `"0.1.0"`.
    pub version: String,
    /// How raw MCAP files store images.
    pub images: McapImage,
}

impl WriterInfo {
    /// A writer called `name` at `version`, storing raw rgb8 images.
    pub fn new(name: impl Into<String>, version: impl Into<String>) -> Self {
        WriterInfo {
            name: name.into(),
            version: version.into(),
            images: McapImage::Raw,
        }
    }

    /// `"name version"`.
    pub fn label(&self) -> String {
        format!("{} {}", self.name, self.version)
    }
}

/// `dataset.json`: what every episode of the dataset shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct DatasetFile {
    pub schema_version: String,
    pub created_by: String,
    pub spec: EnvSpec,
}

/// The result of a commit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommitInfo {
    /// The episode's uuid.
    pub uuid: Uuid,
    /// Its `episode_index` in the dataset.
    pub episode_index: u64,
    /// Global index of its first frame.
    pub from_index: u64,
    /// Global index one past its last frame.
    pub to_index: u64,
    /// Its raw MCAP file.
    pub path: PathBuf,
    /// True when this uuid had already been committed (nothing was written).
    pub duplicate: bool,
}

/// The result of cutting a version.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CutInfo {
    /// The newest version after the cut.
    pub version: VersionId,
    /// Episodes added by this cut (0: nothing was pending, no version was made).
    pub new_episodes: u64,
    /// Whether a new version was created.
    pub created: bool,
}

/// The newest published version, as the writer knows it.
#[derive(Clone, Debug)]
pub(crate) struct Published {
    pub id: VersionId,
    pub manifest: Manifest,
    pub rows: Vec<EpisodeInfo>,
    pub tasks: Vec<String>,
}

/// Entry point to a dataset on disk.
pub struct Dataset;

impl Dataset {
    /// The folder of dataset `name` under a data root: `<root>/datasets/<name>`.
    pub fn dir(root: &Path, name: &str) -> PathBuf {
        root.join("datasets").join(name)
    }

    /// Opens dataset `name` under `root` for writing, creating it if needed: takes the lock,
    /// checks that `spec` matches the dataset's, removes `.partial` files, verifies the newest
    /// version and publishes any committed but unpublished episodes as a new version.
    pub fn create_or_open(
        root: &Path,
        name: &str,
        spec: &EnvSpec,
        info: WriterInfo,
    ) -> Result<Writer> {
        if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
            return Err(Error::NotFound(format!(
                "{name:?} is not a valid dataset name"
            )));
        }
        Writer::open(&Self::dir(root, name), spec, info)
    }
}

/// The one writer of a dataset (holds its lock until dropped).
pub struct Writer {
    pub(crate) dir: PathBuf,
    pub(crate) spec: EnvSpec,
    pub(crate) info: WriterInfo,
    _lock: DatasetLock,
    pub(crate) committed: HashMap<Uuid, CommitInfo>,
    pub(crate) published: Option<Published>,
    /// Committed, not yet in a version, in commit order.
    pub(crate) pending: Vec<(Uuid, Assigned, u64)>,
    pub(crate) next_episode: u64,
    pub(crate) next_index: u64,
}

impl Writer {
    /// Opens (creating if needed) the dataset in folder `dir`; see [`Dataset::create_or_open`].
    pub fn open(dir: &Path, spec: &EnvSpec, info: WriterInfo) -> Result<Self> {
        validate_spec(spec)?;
        for d in [dir.to_path_buf(), dir.join("raw"), dir.join("versions")] {
            std::fs::create_dir_all(&d).at(&d, "creating directory")?;
        }
        let lock = DatasetLock::acquire(dir, &info.label())?;
        let ds_path = dir.join("dataset.json");
        let ds_spec = match std::fs::read(&ds_path) {
            Ok(bytes) => {
                let ds: DatasetFile =
                    serde_json::from_slice(&bytes).map_err(|e| Error::corrupt(&ds_path, e))?;
                crate::check_schema_version(&ds_path, &ds.schema_version)?;
                let differences = ds.spec.differences(spec);
                if !differences.is_empty() {
                    return Err(Error::SpecMismatch {
                        path: ds_path,
                        differences,
                    });
                }
                ds.spec
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let ds = DatasetFile {
                    schema_version: crate::SCHEMA_VERSION.into(),
                    created_by: info.label(),
                    spec: spec.clone(),
                };
                let bytes =
                    serde_json::to_vec_pretty(&ds).map_err(|e| Error::corrupt(&ds_path, e))?;
                fsutil::replace_atomically(&ds_path, &bytes)?;
                fsutil::fsync_dir(dir.parent().unwrap_or(Path::new(".")))?;
                ds.spec
            }
            Err(e) => return Err(Error::io(&ds_path, "reading", e)),
        };
        let mut w = Writer {
            dir: dir.to_path_buf(),
            spec: ds_spec,
            info,
            _lock: lock,
            committed: HashMap::new(),
            published: None,
            pending: Vec::new(),
            next_episode: 0,
            next_index: 0,
        };
        crate::recover::recover(&mut w)?;
        if !w.pending.is_empty() {
            w.cut_version(Provenance {
                reason: "recovery".into(),
                ..Default::default()
            })?;
        }
        Ok(w)
    }

    /// The dataset folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The dataset's env spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The newest published version, if any.
    pub fn current_version(&self) -> Option<VersionId> {
        self.published.as_ref().map(|p| p.id)
    }

    /// Episodes committed (published or not).
    pub fn episode_count(&self) -> u64 {
        self.next_episode
    }

    /// Whether an episode with this uuid is committed (published or pending).
    pub fn is_committed(&self, uuid: &uuid::Uuid) -> bool {
        self.committed.contains_key(uuid)
    }

    /// Episodes committed but not yet in a version.
    pub fn pending_count(&self) -> usize {
        self.pending.len()
    }

    /// Stores `ep` durably as `raw/<uuid>.mcap` and assigns its `episode_index` and frame
    /// indexes. Committing a uuid that is already stored writes nothing and returns the
    /// original assignment with `duplicate: true`.
    pub fn commit_episode(&mut self, ep: &Episode) -> Result<CommitInfo> {
        if let Some(c) = self.committed.get(&ep.meta.uuid) {
            if c.to_index - c.from_index != ep.len() as u64 {
                return Err(Error::InvalidEpisode {
                    uuid: ep.meta.uuid.to_string(),
                    problem: format!(
                        "this uuid is already committed with {} steps; this one has {}",
                        c.to_index - c.from_index,
                        ep.len()
                    ),
                });
            }
            return Ok(CommitInfo {
                duplicate: true,
                ..c.clone()
            });
        }
        ep.validate(&self.spec)?;
        let assigned = Assigned {
            episode_index: self.next_episode,
            from_index: self.next_index,
        };
        let path = mcap::raw_path(&self.dir.join("raw"), &ep.meta.uuid);
        mcap::write_episode(
            &path,
            ep,
            &self.spec,
            assigned,
            self.info.images,
            &self.info.label(),
        )?;
        let info = CommitInfo {
            uuid: ep.meta.uuid,
            episode_index: assigned.episode_index,
            from_index: assigned.from_index,
            to_index: assigned.from_index + ep.len() as u64,
            path,
            duplicate: false,
        };
        self.next_episode += 1;
        self.next_index = info.to_index;
        self.pending.push((ep.meta.uuid, assigned, ep.len() as u64));
        self.committed.insert(ep.meta.uuid, info.clone());
        Ok(info)
    }

    /// Publishes every pending episode as a new immutable version and points `CURRENT` at it.
    /// With nothing pending it returns the current version (`created: false`); on a dataset
    /// with no episodes at all it fails with [`Error::Empty`].
    pub fn cut_version(&mut self, provenance: Provenance) -> Result<CutInfo> {
        if self.pending.is_empty() {
            return match &self.published {
                Some(p) => Ok(CutInfo {
                    version: p.id,
                    new_episodes: 0,
                    created: false,
                }),
                None => Err(Error::Empty {
                    path: self.dir.clone(),
                }),
            };
        }
        let n = self.pending.len() as u64;
        let published = crate::version::cut(self, provenance)?;
        let id = published.id;
        self.published = Some(published);
        self.pending.clear();
        Ok(CutInfo {
            version: id,
            new_episodes: n,
            created: true,
        })
    }
}
