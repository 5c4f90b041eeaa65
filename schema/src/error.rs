//! The one error type of the crate. Every variant that concerns a file names it.

use std::path::PathBuf;

/// Everything that can go wrong while writing or reading a dataset.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A data location or object store failed; the message names the location and the key.
    #[error("{0}")]
    Store(String),
    /// An operating-system I/O error on a named file or directory.
    #[error("{}: {op}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done (e.g. "creating", "fsync").
        op: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An append whose env spec differs from the dataset's.
    #[error("{}: the run's env spec does not match the dataset's: {}", path.display(), differences.join("; "))]
    SpecMismatch {
        /// The dataset's `dataset.json`.
        path: PathBuf,
        /// One line per difference (dataset vs run).
        differences: Vec<String>,
    },
    /// An env spec that cannot describe a dataset (e.g. zero fps, mismatched action bounds).
    #[error("invalid env spec: {0}")]
    InvalidSpec(String),
    /// An episode that does not fit the dataset's spec, or has bad values.
    #[error("episode {uuid}: {problem}")]
    InvalidEpisode {
        /// The episode uuid.
        uuid: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A file whose content is malformed: truncated, unparsable, inconsistent.
    #[error("{}: corrupt or truncated: {problem}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A file whose sha256 or size differs from what its manifest records.
    #[error("{}: checksum mismatch: manifest says {expected}, file has {actual}", path.display())]
    ChecksumMismatch {
        /// The file.
        path: PathBuf,
        /// What the manifest records.
        expected: String,
        /// What the file has.
        actual: String,
    },
    /// An external program the dataset needs (ffmpeg for video) is missing or failed; the
    /// message says what to install or set.
    #[error("{0}")]
    Tool(String),
    /// A file the manifest (or the layout) requires is not there.
    #[error("{}: missing file", path.display())]
    Missing {
        /// The file that should exist.
        path: PathBuf,
    },
    /// A schema version this build cannot read (a different major version).
    #[error("{}: schema version {found} is not readable by this build (supports {supported}.x)", path.display())]
    UnsupportedSchema {
        /// The file declaring it.
        path: PathBuf,
        /// The version found.
        found: String,
        /// The major version this build reads.
        supported: u64,
    },
    /// A version name or episode that does not exist in this dataset.
    #[error("{0}")]
    NotFound(String),
    /// Cutting a version of a dataset that has no episodes at all.
    #[error("{}: nothing to publish: the dataset has no committed episodes", path.display())]
    Empty {
        /// The dataset directory.
        path: PathBuf,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path` while doing `op`.
    pub fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            op,
            source,
        }
    }

    /// A corrupt-file error on `path`.
    pub fn corrupt(path: impl Into<PathBuf>, problem: impl std::fmt::Display) -> Self {
        Error::Corrupt {
            path: path.into(),
            problem: problem.to_string(),
        }
    }
}

/// Adds the path to an `io::Result`.
pub(crate) trait IoContext<T> {
    /// Maps an I/O error to [`Error::Io`] naming `path`.
    fn at(self, path: &std::path::Path, op: &'static str) -> Result<T>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, path: &std::path::Path, op: &'static str) -> Result<T> {
        self.map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                Error::Missing {
                    path: path.to_path_buf(),
                }
            } else {
                Error::io(path, op, e)
            }
        })
    }
}
