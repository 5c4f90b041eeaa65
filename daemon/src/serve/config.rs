//! `daemon.toml`, the settings of `beed serve` (every key optional; the defaults are below).
//!
//! ```toml
//! max_concurrent_runs = 1          # runs collecting at once; a start beyond it gets 409
//! free_space_reserve_mib = 1024    # a run fails before an episode when less is free
//! keep_versions = 0                # per dataset, keep the newest N versions (0 = keep all)
//! token_protects_reads = false     # with --token-file: also require the token on GET routes
//! upload_limit_mib = 64            # largest request body (example-set uploads)
//! max_examples_per_set = 1000      # images in one example set
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The daemon's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    /// Runs collecting at once (each uses a worker thread and libtorch's thread pool).
    pub max_concurrent_runs: usize,
    /// Free space (MiB) the data folder must keep; checked before every episode.
    pub free_space_reserve_mib: u64,
    /// Retention: the newest N versions of each dataset are kept (0 keeps all). `CURRENT` and
    /// versions being downloaded are never removed.
    pub keep_versions: usize,
    /// When a token is configured, require it on read routes too (`/healthz` stays open).
    pub token_protects_reads: bool,
    /// Largest request body in MiB (example-set uploads are the big ones).
    pub upload_limit_mib: u64,
    /// Most images in one example set.
    pub max_examples_per_set: usize,
    /// Host names (besides localhost and the listen address) that requests may name in
    /// `Host`, for a daemon reached by name; any other name is refused (DNS rebinding).
    pub allowed_hosts: Vec<String>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            max_concurrent_runs: 1,
            free_space_reserve_mib: 1024,
            keep_versions: 0,
            token_protects_reads: false,
            upload_limit_mib: 64,
            max_examples_per_set: 1000,
            allowed_hosts: Vec::new(),
        }
    }
}

/// A `daemon.toml` that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML for the daemon (unknown keys included).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

impl DaemonConfig {
    /// Reads `path`, or returns the defaults when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let Some(p) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
            path: p.display().to_string(),
            source,
        })?;
        let cfg: Self = toml::from_str(&text).map_err(|e| ConfigError::Invalid {
            path: p.display().to_string(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|message| ConfigError::Invalid {
            path: p.display().to_string(),
            message,
        })?;
        Ok(cfg)
    }

    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), String> {
        if self.max_concurrent_runs == 0 {
            return Err("max_concurrent_runs must be at least 1".into());
        }
        if self.upload_limit_mib == 0 || self.max_examples_per_set == 0 {
            return Err("upload_limit_mib and max_examples_per_set must be > 0".into());
        }
        Ok(())
    }

    /// The reserve in bytes.
    pub fn reserve_bytes(&self) -> u64 {
        self.free_space_reserve_mib.saturating_mul(1 << 20)
    }
}
