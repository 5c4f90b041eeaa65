//! The on-disk run folders: `<data dir>/runs/<run-id>/` holds `config.toml` (as resolved),
//! `state.json` (status and progress, replaced atomically), `checkpoint/` (models, optimizers),
//! `examples/` (the example images used), `metrics.csv`, `interaction.png`, `losses.png` and
//! `last-episode.png` (a strip of the last episode's frames).
//!
//! With a bucket as the data location, the folder is a local working copy mirrored to
//! `runs/<run-id>/` in the bucket after each write: files are put whole (a `metrics.csv`
//! append becomes a rewrite of the object), and a checkpoint goes to a new prefix
//! `checkpoints/<n>/` that the pointer `checkpoint.json` then names (the atomic swap of the
//! local folder becomes new prefix + pointer). A collector rescheduled onto another machine
//! pulls the folder back and resumes from that checkpoint.

pub mod checkpoint;
pub mod config;
mod state;

pub use state::{ActingState, LearnerState, RunState, RunStatus};

use crate::location::DataDir;
use anyhow::{Context, Result};
use config::RunConfig;
use schema::store::Store;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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

/// A valid run id or dataset name: one path component, not hidden.
pub fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 128
        && !s.starts_with('.')
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b))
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
    /// `<data dir>/runs/<run-id>` (for a bucket, the local working copy).
    pub path: PathBuf,
    /// The bucket the folder is mirrored to, and its key prefix `runs/<run-id>`.
    remote: Option<(Arc<dyn Store>, String)>,
}

/// Key (under a run's prefix) of the pointer to its newest complete checkpoint.
use checkpoint::CHECKPOINT_POINTER;

impl RunDir {
    /// The folder of run `id` under the local `data_dir`.
    pub fn new(data_dir: &Path, id: &str) -> Self {
        Self {
            path: data_dir.join("runs").join(id),
            remote: None,
        }
    }

    /// The folder of run `id` in `data`: local, or a working copy mirrored to the bucket.
    pub fn in_data(data: &DataDir, id: &str) -> Self {
        let mut r = Self::new(data.local_root(), id);
        r.remote = data.remote().map(|s| (s.clone(), format!("runs/{id}")));
        r
    }

    /// The run id: the folder's name.
    pub fn id(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Whether the run exists (its config is stored, in the bucket when remote).
    pub fn exists(&self) -> Result<bool> {
        match &self.remote {
            None => Ok(self.path.join("config.toml").exists()),
            Some((s, p)) => Ok(s.head(&format!("{p}/config.toml"))?.is_some()),
        }
    }

    /// Creates the folder and stores the resolved config; fails if the run already exists.
    pub fn create(data: &DataDir, cfg: &RunConfig) -> Result<Self> {
        let dir = Self::in_data(data, &cfg.run_id);
        let exists = || {
            anyhow::anyhow!(
                "run {} already exists in {data}: resume it instead",
                cfg.run_id
            )
        };
        if dir.exists()? {
            return Err(exists());
        }
        if dir.remote.is_some() {
            // A stale working copy of an earlier run with this id (removed from the bucket).
            let _ = fs::remove_dir_all(&dir.path);
        }
        fs::create_dir_all(&dir.path)
            .with_context(|| format!("creating {}", dir.path.display()))?;
        let text = toml::to_string(cfg)?;
        if let Some((s, p)) = &dir.remote {
            // Two machines creating one run id: exactly one wins.
            if s.put_if_absent(&format!("{p}/config.toml"), text.as_bytes())?
                .is_none()
            {
                return Err(exists());
            }
        }
        write_atomic(&dir.path.join("config.toml"), text.as_bytes())?;
        Ok(dir)
    }

    /// Removes the run: its folder, and its objects in the bucket when remote.
    pub fn remove(&self) -> Result<()> {
        if let Some((s, p)) = &self.remote {
            for o in s.list(&format!("{p}/"))? {
                s.delete(&o.key)?;
            }
        }
        match fs::remove_dir_all(&self.path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(e).with_context(|| format!("removing {}", self.path.display()))
            }
            _ => Ok(()),
        }
    }

    /// Copies the file `rel` of the working copy to the bucket (nothing when local).
    pub fn push(&self, rel: &str) -> Result<()> {
        let Some((s, p)) = &self.remote else {
            return Ok(());
        };
        let path = self.path.join(rel);
        let bytes = fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        s.put(&format!("{p}/{rel}"), &bytes)
            .with_context(|| format!("mirroring {} to the bucket", path.display()))?;
        Ok(())
    }

    /// Copies every file of the folder `rel` of the working copy to the bucket.
    pub fn push_dir(&self, rel: &str) -> Result<()> {
        if self.remote.is_none() {
            return Ok(());
        }
        for e in fs::read_dir(self.path.join(rel))? {
            let e = e?;
            if e.file_type()?.is_file() {
                self.push(&format!("{rel}/{}", e.file_name().to_string_lossy()))?;
            }
        }
        Ok(())
    }

    /// Makes the working copy the bucket's run folder (on a new machine, or after another
    /// machine ran it): every file but checkpoints, then the checkpoint the pointer names.
    /// Nothing when local.
    pub fn pull(&self) -> Result<()> {
        let Some((s, p)) = &self.remote else {
            return Ok(());
        };
        let _ = fs::remove_dir_all(&self.path);
        fs::create_dir_all(&self.path)?;
        let ckpt = self.remote_checkpoint()?;
        for o in s.list(&format!("{p}/"))? {
            let rel = o.key[p.len() + 1..].to_string();
            let local = match (rel.strip_prefix("checkpoints/"), &ckpt) {
                (None, _) if rel == CHECKPOINT_POINTER => continue,
                (None, _) => self.path.join(&rel),
                (Some(_), Some(c)) if rel.starts_with(&format!("{c}/")) => {
                    self.checkpoint().join(&rel[c.len() + 1..])
                }
                (Some(_), _) => continue,
            };
            let (bytes, _) = s
                .get(&o.key)?
                .with_context(|| format!("{} vanished while pulling the run", o.key))?;
            if let Some(d) = local.parent() {
                fs::create_dir_all(d)?;
            }
            write_atomic(&local, &bytes)?;
        }
        Ok(())
    }

    /// The stored config.
    pub fn config(&self) -> Result<RunConfig> {
        let p = self.path.join("config.toml");
        let text = fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        RunConfig::from_stored_toml(&text).with_context(|| format!("in {}", p.display()))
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

    /// Replaces the state atomically (and mirrors it).
    pub fn save_state(&self, s: &RunState) -> Result<()> {
        write_atomic(
            &self.path.join("state.json"),
            &serde_json::to_vec_pretty(s)?,
        )?;
        self.push("state.json")
    }

    /// Marks `state` failed with `e` and saves it, best effort: the error being reported
    /// matters more than a second one from saving.
    pub fn save_failure(&self, state: &mut RunState, e: &anyhow::Error) {
        state.status = RunStatus::Failed;
        state.error = Some(format!("{e:#}"));
        state.updated_unix = now_unix();
        let _ = self.save_state(state);
    }

    /// The checkpoint folder.
    pub fn checkpoint(&self) -> PathBuf {
        self.path.join("checkpoint")
    }

    /// Where the run keeps the policy files it acts with or publishes (a scratch folder).
    pub fn policy_dir(&self) -> PathBuf {
        self.path.join("policy")
    }

    /// Per-episode metrics.
    pub fn metrics_csv(&self) -> PathBuf {
        self.path.join("metrics.csv")
    }

    /// The interaction-rate plot.
    pub fn plot(&self) -> PathBuf {
        self.path.join("interaction.png")
    }

    /// The loss plot.
    pub fn losses_plot(&self) -> PathBuf {
        self.path.join("losses.png")
    }

    /// The encoder-and-reward health plot.
    pub fn health_plot(&self) -> PathBuf {
        self.path.join("health.png")
    }

    /// The last episode's frames, as a strip (the dashboard shows it).
    pub fn last_frames(&self) -> PathBuf {
        self.path.join("last-episode.png")
    }

    /// The example images used by the run.
    pub fn examples(&self) -> PathBuf {
        self.path.join("examples")
    }

    /// Generated examples no model trains on, for the state reward's held-out ROC AUC.
    pub fn held_out_examples(&self) -> PathBuf {
        self.path.join("examples-held-out")
    }
}

/// Every run in `data` (its local folder, or the working copies of a bucket), sorted by id.
pub fn list(data: &DataDir) -> Result<Vec<RunDir>> {
    let root = data.local_root().join("runs");
    let mut out = Vec::new();
    match fs::read_dir(&root) {
        Ok(rd) => {
            for e in rd {
                let e = e?;
                if e.path().join("config.toml").exists() {
                    out.push(RunDir::in_data(data, &e.file_name().to_string_lossy()));
                }
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("listing {}", root.display())),
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}
