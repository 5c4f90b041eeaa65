//! `schema` owns every byte beed writes for users: step and episode types, spaces, the on-disk
//! dataset layout (raw MCAP per episode, immutable LeRobot v3.0 Parquet versions with manifests),
//! and the reader that training pipelines use.
//!
//! Storage: a dataset lives in a [`store::Store`], a local folder or an S3-compatible bucket,
//! with the same layout in both. Writing: [`Dataset::open_in`] (or [`Dataset::create_or_open`]
//! for a local folder) checks the env spec and recovers from a crash, returning a [`Writer`];
//! any number of writers may write one dataset at once. [`Writer::commit_episode`] stores one
//! episode exactly once in `raw/<uuid>.mcap`; [`Writer::cut_version`] publishes everything
//! committed as a new immutable LeRobot v3.0 version through a claim with a lease (see
//! `cut`). Reading: [`DatasetReader::open`] at `CURRENT` or a pinned version. The commit
//! protocol and its invariants are in `log`; the layout and every column are described in
//! `schema/DATASET.md`.

pub mod episode;
pub mod error;
mod final_obs;
pub mod fsutil;
pub mod image;
pub mod lerobot;
mod log;
pub mod manifest;
pub mod mcap;
pub mod pull;
pub mod reader;
pub mod snapshot;
pub mod spec;
pub mod stats;
pub mod store;
mod tables;
pub mod verify;
pub mod video;
pub mod writer;

// The commit protocol's modules, at the paths the crate and its users know them by.
use log::{build, claim, cut, handle, recover};
pub use log::{layout, published, retention};

pub use claim::DEFAULT_LEASE;
pub use episode::{Episode, EpisodeMeta, FinalObservation, PolicyRef, Step};
pub use error::{Error, Result};
pub use lerobot::{EpisodeInfo, VideoSpan};
pub use manifest::{FileEntry, Manifest, Provenance, VersionId};
pub use mcap::{CommitStamp, McapImage, RawEpisode};
pub use reader::{DatasetReader, VersionSel, Window};
pub use recover::ABANDONED_AFTER;
pub use snapshot::{SnapshotId, SnapshotStatus, Snapshots};
pub use spec::{EnvSpec, FeatureSpec, ImageSpec};
pub use video::VideoCodec;
pub use writer::{CommitInfo, CutInfo, Dataset, Writer, WriterInfo};

/// Semver of the on-disk format this build writes; it reads any version with the same major.
/// 1.1 added the final observation of each episode (MCAP `/final/*`, `meta/final_observations/`).
/// 1.2 assigns `episode_index` at the cut: raw MCAP files carry a commit stamp instead.
/// 1.3 names the model snapshot that acted in each episode (`policy_run`, `policy_seq`,
/// `policy_sha256` in the MCAP metadata and the episodes table).
/// 1.4 may store the camera as video (`videos/`, a dataset's `video` option); a version
/// without video is unchanged.
pub const SCHEMA_VERSION: &str = "1.4.0";

/// Major version of [`SCHEMA_VERSION`].
pub const SCHEMA_MAJOR: u64 = 1;

/// Minor version of [`SCHEMA_VERSION`].
pub const SCHEMA_MINOR: u64 = 4;

/// True when `found` (a semver already checked by [`check_schema_version`]) has this build's
/// major and a higher minor: written by a newer build that only added optional data.
pub(crate) fn is_newer_minor(found: &str) -> bool {
    let mut parts = found.split('.').map(|p| p.parse::<u64>().ok());
    matches!(
        (parts.next(), parts.next()),
        (Some(Some(SCHEMA_MAJOR)), Some(Some(minor))) if minor > SCHEMA_MINOR
    )
}

/// Fails with [`Error::UnsupportedSchema`] unless `found` is a semver with this build's major.
pub(crate) fn check_schema_version(path: &std::path::Path, found: &str) -> Result<()> {
    let major = found.split('.').next().and_then(|m| m.parse::<u64>().ok());
    let well_formed =
        found.split('.').count() == 3 && found.split('.').all(|p| p.parse::<u64>().is_ok());
    if major == Some(SCHEMA_MAJOR) && well_formed {
        Ok(())
    } else {
        Err(Error::UnsupportedSchema {
            path: path.to_path_buf(),
            found: found.to_string(),
            supported: SCHEMA_MAJOR,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_version_constants_agree_and_minor_order() {
        assert_eq!(SCHEMA_VERSION, format!("{SCHEMA_MAJOR}.{SCHEMA_MINOR}.0"));
        assert!(!is_newer_minor(SCHEMA_VERSION));
        assert!(!is_newer_minor("1.0.0"));
        assert!(!is_newer_minor("1.1.0"));
        assert!(!is_newer_minor("1.2.0"));
        assert!(!is_newer_minor("1.3.0"));
        assert!(is_newer_minor("1.5.0"));
        assert!(!is_newer_minor("2.5.0"));
    }
}
