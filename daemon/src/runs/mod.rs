//! The on-disk run folders: `<data dir>/runs/<run-id>/` holds `config.toml` (as resolved),
//! `state.json` (status and progress, replaced atomically), `checkpoint/` (models, optimizers),
//! `examples/` (the example images used), `metrics.csv` and `interaction.png`.

mod state;

pub use state::{RunState, RunStatus};

use crate::collect::config::RunConfig;
use anyhow::{Context, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` through a temporary file, fsync and rename, then fsyncs the folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().context("path has no parent")?;
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("file")
    ));
    {
        let mut f =
            fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("fsync {}", tmp.display()))?;
    }
    fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))?;
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("fsync {}", dir.display()))?;
    Ok(())
}

/// Seconds since the Unix epoch.
pub fn now_unix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// One run's folder.
#[derive(Clone, Debug)]
pub struct RunDir {
    /// `<data dir>/runs/<run-id>`.
    pub path: PathBuf,
}

impl RunDir {
    /// The folder of run `id` under `data_dir`.
    pub fn new(data_dir: &Path, id: &str) -> Self {
        Self {
            path: data_dir.join("runs").join(id),
        }
    }

    /// Creates the folder and stores the resolved config; fails if the run already exists.
    pub fn create(data_dir: &Path, cfg: &RunConfig) -> Result<Self> {
        let dir = Self::new(data_dir, &cfg.run_id);
        if dir.path.join("config.toml").exists() {
            anyhow::bail!(
                "run {} already exists in {}: resume it instead",
                cfg.run_id,
                dir.path.display()
            );
        }
        fs::create_dir_all(&dir.path)
            .with_context(|| format!("creating {}", dir.path.display()))?;
        write_atomic(
            &dir.path.join("config.toml"),
            toml::to_string(cfg)?.as_bytes(),
        )?;
        Ok(dir)
    }

    /// The stored config.
    pub fn config(&self) -> Result<RunConfig> {
        let p = self.path.join("config.toml");
        let text = fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        RunConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))
    }

    /// The stored state, if any.
    pub fn state(&self) -> Result<Option<RunState>> {
        let p = self.path.join("state.json");
        match fs::read(&p) {
            Ok(b) => Ok(Some(
                serde_json::from_slice(&b)
                    .with_context(|| format!("{} is corrupt", p.display()))?,
            )),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
        }
    }

    /// Replaces the state atomically.
    pub fn save_state(&self, s: &RunState) -> Result<()> {
        write_atomic(
            &self.path.join("state.json"),
            &serde_json::to_vec_pretty(s)?,
        )
    }

    /// The checkpoint folder.
    pub fn checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint")
    }

    /// Per-episode metrics.
    pub fn metrics_csv(&self) -> PathBuf {
        self.path.join("metrics.csv")
    }

    /// The interaction-rate plot.
    pub fn plot(&self) -> PathBuf {
        self.path.join("interaction.png")
    }

    /// The example images used by the run.
    pub fn examples(&self) -> PathBuf {
        self.path.join("examples")
    }
}

/// Every run under `data_dir`, sorted by id.
pub fn list(data_dir: &Path) -> Result<Vec<RunDir>> {
    let root = data_dir.join("runs");
    let mut out = Vec::new();
    match fs::read_dir(&root) {
        Ok(rd) => {
            for e in rd {
                let e = e?;
                if e.path().join("config.toml").exists() {
                    out.push(RunDir { path: e.path() });
                }
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("listing {}", root.display())),
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}
