//! Every failure of the offline crate; each message names what was wrong and what to do.

use std::path::PathBuf;

/// Errors of training, checkpoints and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// `--dataset` is not `NAME` or `NAME@vN`.
    #[error("bad --dataset '{0}': use NAME or NAME@vN (e.g. drawer-bee@v3 or drawer-bee@v000003)")]
    DatasetArg(String),
    /// The dataset or the version asked for could not be opened.
    #[error(
        "cannot open dataset '{name}' (version {version}) under {}: {err}. The datasets are the \
         folders in {}/datasets, their versions in datasets/{name}/versions (omit @vN for CURRENT)",
        root.display(),
        root.display()
    )]
    Dataset {
        /// Data root.
        root: PathBuf,
        /// Dataset name.
        name: String,
        /// The version asked for (`CURRENT` or `vN`).
        version: String,
        /// The reader's error.
        err: Box<schema::Error>,
    },
    /// The dataset does not fit what the model needs (image size, action size, episode length).
    #[error("dataset '{name}' cannot be used: {problem}")]
    Incompatible {
        /// Dataset name and version.
        name: String,
        /// What does not fit.
        problem: String,
    },
    /// A checkpoint folder is missing, incomplete, of another kind or another format.
    #[error("checkpoint {}: {problem}", path.display())]
    Checkpoint {
        /// The checkpoint folder.
        path: PathBuf,
        /// What is wrong and what to do.
        problem: String,
    },
    /// A labelled image folder is missing or holds a file that is not a 64×64 RGB PNG.
    #[error("labelled images {}: {problem}", path.display())]
    Images {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// The simulator failed.
    #[error("sim: {0}")]
    Sim(#[from] sim::EnvError),
    /// libtorch failed (shapes, I/O of tensors).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Plotting failed.
    #[error("plot: {0}")]
    Plot(#[from] plot::PlotError),
    /// A durable file operation of `schema::fsutil` failed (its message names the file).
    #[error("{0}")]
    Files(Box<schema::Error>),
    /// A file could not be read or written.
    #[error("{}: {err}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        err: std::io::Error,
    },
}

impl From<schema::Error> for OfflineError {
    fn from(e: schema::Error) -> Self {
        OfflineError::Files(Box::new(e))
    }
}

/// Result with [`OfflineError`].
pub type Result<T> = std::result::Result<T, OfflineError>;

/// Attaches a path to an I/O error.
pub(crate) fn io<T>(path: &std::path::Path, r: std::io::Result<T>) -> Result<T> {
    r.map_err(|err| OfflineError::Io {
        path: path.to_path_buf(),
        err,
    })
}
