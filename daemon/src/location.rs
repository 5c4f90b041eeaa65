//! Data locations as the command line gives them: a local folder, or `s3://bucket/prefix`
//! where a command supports object storage. Another URL scheme (`gs://…`) is refused with a
//! clear message instead of becoming a local folder named after the scheme.

use anyhow::{bail, Context, Result};
use schema::store::{Location, Store};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where `beed collect` and `beed serve` keep datasets and run folders.
#[derive(Clone, Debug)]
pub enum DataDir {
    /// A local folder.
    Local(PathBuf),
    /// A bucket: datasets are written there directly; each run folder is a local working copy
    /// under `work` mirrored to `runs/<id>/` in the bucket after every write.
    Remote {
        /// The location as given.
        loc: Location,
        /// Its store.
        store: Arc<dyn Store>,
        /// Local working copies of run folders, and pulled versions
        /// (`<cache>/s3/<bucket>/<prefix>`).
        work: PathBuf,
    },
}

impl std::fmt::Display for DataDir {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DataDir::Local(p) => write!(f, "{}", p.display()),
            DataDir::Remote { loc, .. } => write!(f, "{loc}"),
        }
    }
}

pub use schema::store::cache_dir;

impl DataDir {
    /// Parses a folder path or `s3://bucket/prefix` (its client built from the `AWS_*`
    /// variables).
    pub fn parse(s: &str) -> Result<Self> {
        match s.parse::<Location>()? {
            Location::Local(p) => Ok(DataDir::Local(p)),
            loc @ Location::S3 { .. } => {
                let store = loc.open()?;
                let Location::S3 { bucket, prefix } = &loc else {
                    unreachable!()
                };
                let work = cache_dir().join("s3").join(bucket).join(prefix);
                Ok(DataDir::Remote { loc, store, work })
            }
        }
    }

    /// The local root: the folder itself, or the working copy of a bucket.
    pub fn local_root(&self) -> &Path {
        match self {
            DataDir::Local(p) => p,
            DataDir::Remote { work, .. } => work,
        }
    }

    /// The bucket's store, when remote.
    pub fn remote(&self) -> Option<&Arc<dyn Store>> {
        match self {
            DataDir::Local(_) => None,
            DataDir::Remote { store, .. } => Some(store),
        }
    }

    /// The store datasets and model snapshots live in: the bucket, or the local folder.
    pub fn store(&self) -> Arc<dyn Store> {
        match self {
            DataDir::Local(p) => Arc::new(schema::store::LocalStore::new(p)),
            DataDir::Remote { store, .. } => store.clone(),
        }
    }

    /// The model snapshots of run `run` in this location's store.
    pub fn snapshots(&self, run: &str) -> Result<schema::Snapshots> {
        Ok(schema::Snapshots::new(self.store(), run)?)
    }

    /// Opens dataset `name` for writing.
    pub fn open_writer(
        &self,
        name: &str,
        spec: &schema::EnvSpec,
        info: schema::WriterInfo,
    ) -> Result<schema::Writer> {
        let w = match self {
            DataDir::Local(p) => schema::Dataset::create_or_open(p, name, spec, info),
            DataDir::Remote { store, .. } => {
                schema::Dataset::open_in(store.clone(), name, spec, info)
            }
        };
        w.with_context(|| format!("opening dataset '{name}' in {self}"))
    }

    /// Opens the version `CURRENT` names of dataset `name` for reading (pulled into the
    /// working copy first, when remote).
    pub fn open_reader(&self, name: &str) -> Result<schema::DatasetReader> {
        let r = match self {
            DataDir::Local(p) => schema::DatasetReader::open(p, name, schema::VersionSel::Current),
            DataDir::Remote { loc, .. } => schema::DatasetReader::open_location(
                loc,
                name,
                schema::VersionSel::Current,
                &cache_dir().join("pulled"),
            ),
        };
        r.with_context(|| format!("reading dataset '{name}' in {self}"))
    }
}

/// A `clap` value parser for `--data-dir` of `beed collect` and `beed serve`: a folder or
/// `s3://bucket/prefix`.
pub fn parse_dir_or_bucket(s: &str) -> Result<DataDir, String> {
    DataDir::parse(s).map_err(|e| format!("{e:#}"))
}

/// The local folder `s` names, or an error if `s` is a URL.
pub fn local_path(s: &str) -> Result<PathBuf> {
    if let Some((scheme, _)) = s.split_once("://") {
        if scheme.eq_ignore_ascii_case("s3") {
            bail!(
                "'{s}': this command keeps its data in a local folder (s3:// works with \
                 beed collect, serve, pull, verify and cut, and bee-offline); give a local path"
            );
        }
        bail!("'{s}': unknown location scheme '{scheme}://'; give a local folder path");
    }
    if s.is_empty() {
        bail!("the data location is empty; give a folder path");
    }
    Ok(PathBuf::from(s))
}

/// A `clap` value parser for a data location that may be a bucket: a folder or
/// `s3://bucket/prefix` (other schemes are refused).
pub fn parse_location(s: &str) -> Result<schema::store::Location, String> {
    s.parse().map_err(|e: schema::Error| e.to_string())
}

/// A `clap` value parser for `--data-dir`.
pub fn parse_data_dir(s: &str) -> Result<PathBuf, String> {
    local_path(s).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_refused_and_paths_kept() {
        assert_eq!(local_path("data").unwrap(), PathBuf::from("data"));
        assert_eq!(local_path("/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        let e = local_path("s3://bucket/prefix").unwrap_err().to_string();
        assert!(e.contains("local folder"), "{e}");
        let e = local_path("gs://b").unwrap_err().to_string();
        assert!(e.contains("unknown location scheme 'gs://'"), "{e}");
        assert!(local_path("").is_err());
    }
}
