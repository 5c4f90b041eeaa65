//! A dataset writer's state: its store and key prefix, the spec and identity it writes with,
//! and the published version it knows. The protocol's modules work on it (`claim`, `cut`,
//! `recover`, `build`, `published`); `writer` is its public API. Keeping the state apart keeps
//! those modules from importing each other in a circle.

use crate::lerobot::EpisodeInfo;
use crate::manifest::{Manifest, VersionId};
use crate::mcap::McapImage;
use crate::spec::EnvSpec;
use crate::store::Store;
use crate::video::VideoCodec;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::sync::Arc;
use std::time::Duration;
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
    /// How versions store the camera: `None` PNG frames in Parquet, or a video codec. Recorded
    /// in `dataset.json` by the dataset's first writer; every later writer must agree.
    pub video: Option<VideoCodec>,
}

impl WriterInfo {
    /// A writer called `name` at `version`, storing raw rgb8 images.
    pub fn new(name: impl Into<String>, version: impl Into<String>) -> Self {
        WriterInfo {
            name: name.into(),
            version: version.into(),
            images: McapImage::Raw,
            video: None,
        }
    }

    /// The same writer, storing the camera of new datasets as `video` (`None`: PNG frames).
    pub fn with_video(mut self, video: Option<VideoCodec>) -> Self {
        self.video = video;
        self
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
    /// The camera's video codec; absent: PNG frames (every dataset before schema 1.4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video: Option<VideoCodec>,
}

/// The result of cutting a version.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CutInfo {
    /// The newest version after the cut.
    pub version: VersionId,
    /// Episodes added by the version this cut made (0: no version was made).
    pub new_episodes: u64,
    /// Whether this writer created a new version.
    pub created: bool,
}

/// A published version, as a writer knows it.
#[derive(Clone, Debug)]
pub(crate) struct Published {
    pub id: VersionId,
    pub manifest: Manifest,
    pub rows: Vec<EpisodeInfo>,
    pub tasks: Vec<String>,
}

/// One writer of a dataset (others may write it at the same time).
pub struct Writer {
    pub(crate) store: Arc<dyn Store>,
    pub(crate) prefix: String,
    pub(crate) spec: EnvSpec,
    pub(crate) info: WriterInfo,
    /// This writer's id: in its commit stamps and its claims.
    pub(crate) id: String,
    pub(crate) seq: u64,
    pub(crate) last_ms: u64,
    pub(crate) lease: Duration,
    pub(crate) published: Option<Published>,
    /// The uuids of `published`.
    pub(crate) in_published: HashSet<Uuid>,
}
