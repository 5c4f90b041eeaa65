//! `beed export minari`: one dataset version as a Minari dataset. The version is pulled (and
//! checked against its manifest) from a daemon, a data folder or a bucket into a staging folder,
//! then written by `scripts/export/to_minari.py` through Minari's own API, so the output stays
//! what the installed Minari reads.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The exporter, embedded so that the binary works outside the repository.
const TO_MINARI: &str = include_str!("../../../scripts/export/to_minari.py");

/// The formats `beed export` writes.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Format {
    /// A Minari dataset (Farama's offline-RL format: d3rlpy, TorchRL and AgileRL read it).
    Minari,
}

/// `beed export`'s arguments.
#[derive(Args)]
pub struct ExportArgs {
    /// What to write.
    pub format: Format,
    /// http://HOST:PORT of a `beed serve`, a data folder, or s3://bucket/prefix.
    pub source: String,
    /// NAME (its CURRENT version) or NAME@vN.
    pub dataset: String,
    /// Output folder: Minari's datasets root (load with MINARI_DATASETS_PATH=OUT).
    pub out: PathBuf,
    /// The Minari dataset id (default beed/<domain>/<name>-v<N>).
    #[arg(long)]
    pub dataset_id: Option<String>,
    /// A Python with minari 0.5 and gymnasium (default: $BEED_PYTHON, else the test venv of
    /// `scripts/setup.sh --test`, else python3).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// File holding the daemon's bearer token (needed with token_protects_reads).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
}

/// The Python to run the exporter with.
fn python(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os("BEED_PYTHON") {
        return p.into();
    }
    let cache = std::env::var_os("BEED_CACHE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache/beed")));
    match cache.map(|c| c.join("venv-test/bin/python")) {
        Some(p) if p.is_file() => p,
        _ => "python3".into(),
    }
}

/// Runs `beed export`.
pub fn command(a: &ExportArgs) -> Result<()> {
    let Format::Minari = a.format;
    let token = a
        .token_file
        .as_deref()
        .map(crate::serve::server::read_token)
        .transpose()?
        .map(|t| t.to_string());
    let src = super::pull::Source::parse(&a.source, token)?;
    let (name, v) = super::pull::parse_dataset(&a.dataset)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    // Staged as datasets/<name>/versions/<v>, the layout the exporter names its id from.
    let staging = tempfile::Builder::new()
        .prefix(".beed-export-")
        .tempdir_in(&a.out)
        .with_context(|| format!("a staging folder in {}", a.out.display()))?;
    let probe = super::pull::pull(&src, &name, v, &staging.path().join("pulled"), false)?;
    let dir = staging
        .path()
        .join("datasets")
        .join(&name)
        .join("versions")
        .join(probe.version.to_string());
    std::fs::create_dir_all(dir.parent().expect("a versions folder"))?;
    std::fs::rename(staging.path().join("pulled"), &dir)?;
    let script = staging.path().join("to_minari.py");
    std::fs::write(&script, TO_MINARI)?;
    let py = python(a.python.as_deref());
    let mut cmd = Command::new(&py);
    cmd.arg(&script).arg(&dir).arg(&a.out);
    if let Some(id) = &a.dataset_id {
        cmd.args(["--dataset-id", id]);
    }
    let status = cmd.status().with_context(|| {
        format!(
            "running {} (set --python or BEED_PYTHON to a Python with minari 0.5 and gymnasium)",
            py.display()
        )
    })?;
    if !status.success() {
        bail!(
            "the Minari exporter failed ({status}) with {}: see its message above",
            py.display()
        );
    }
    Ok(())
}
