//! Checkpoints are folders: `model.safetensors` (the weights) and `model.json` (kind, format,
//! the config, the dataset name and version it was trained on, and training figures), plus the
//! loss curve (`loss.csv`, `loss.png`) written by training.

use crate::data::DatasetRef;
use crate::error::{io, OfflineError, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::nn::VarStore;

/// Version of the `model.json` layout; loading refuses other values.
pub const FORMAT: u32 = 1;
/// The sidecar's file name.
pub const META_FILE: &str = "model.json";
/// The weights' file name.
pub const WEIGHTS_FILE: &str = "model.safetensors";

/// How a model was trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// Iterations run.
    pub iterations: usize,
    /// Wall-clock seconds of training.
    pub seconds: f64,
    /// Mean loss over the last iterations.
    pub final_loss: f64,
    /// libtorch threads used.
    pub threads: usize,
    /// Seed of the run.
    pub seed: u64,
    /// What the convolutions computed in (`fp32` or `bf16`; checkpoints from before the
    /// switch were fp32). The weights are fp32 either way.
    #[serde(default = "fp32")]
    pub precision: String,
}

fn fp32() -> String {
    "fp32".into()
}

/// The sidecar of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta<C> {
    /// `"sv2p"` or `"reward"`.
    pub kind: String,
    /// [`FORMAT`].
    pub format: u32,
    /// The model's settings.
    pub config: C,
    /// The dataset version it was trained on (None for a reward model from PNG folders); the
    /// first of them when it was trained on several.
    pub dataset: Option<DatasetRef>,
    /// The other dataset versions it was trained on, when several (SV2P on a method's seeds
    /// plus random data, as the paper trains it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_datasets: Vec<DatasetRef>,
    /// What the labels were (reward models), e.g. "success of open-drawer".
    pub labels: Option<String>,
    /// Training figures.
    pub training: TrainingInfo,
    /// Program and version that wrote it.
    pub written_by: String,
}

/// Writes `meta` and the variables of `vs` into folder `dir` (created if needed).
pub fn save<C: Serialize>(dir: &Path, meta: &Meta<C>, vs: &VarStore) -> Result<()> {
    io(dir, std::fs::create_dir_all(dir))?;
    vs.save(dir.join(WEIGHTS_FILE))?;
    let p = dir.join(META_FILE);
    let text = serde_json::to_string_pretty(meta).expect("checkpoint metadata serialises");
    io(&p, std::fs::write(&p, text + "\n"))
}

fn bad(dir: &Path, problem: impl Into<String>) -> OfflineError {
    OfflineError::Checkpoint {
        path: dir.to_path_buf(),
        problem: problem.into(),
    }
}

/// Reads the sidecar of the checkpoint in `dir`, which must be of `kind`.
pub fn load_meta<C: DeserializeOwned>(dir: &Path, kind: &str) -> Result<Meta<C>> {
    let p = dir.join(META_FILE);
    if !dir.is_dir() {
        return Err(bad(
            dir,
            format!("no such folder; give the folder `bee-offline train {kind} --out` wrote"),
        ));
    }
    let text = std::fs::read_to_string(&p).map_err(|e| {
        bad(
            dir,
            format!("cannot read {META_FILE} ({e}); is this a checkpoint folder?"),
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad(dir, format!("{META_FILE} is not JSON: {e}")))?;
    let found = v.get("kind").and_then(|k| k.as_str()).unwrap_or("?");
    if found != kind {
        return Err(bad(
            dir,
            format!("it holds a '{found}' model, this needs a '{kind}' model"),
        ));
    }
    let format = v.get("format").and_then(|f| f.as_u64()).unwrap_or(0);
    if format != FORMAT as u64 {
        return Err(bad(
            dir,
            format!(
                "format {format} is not the supported {FORMAT}; retrain it with this bee-offline"
            ),
        ));
    }
    serde_json::from_value(v)
        .map_err(|e| bad(dir, format!("{META_FILE} does not fit a {kind} model: {e}")))
}

/// Loads the weights of the checkpoint in `dir` into `vs` (every variable must be present with
/// its shape).
pub fn load_weights(dir: &Path, vs: &mut VarStore) -> Result<()> {
    let p: PathBuf = dir.join(WEIGHTS_FILE);
    if !p.is_file() {
        return Err(bad(
            dir,
            format!("{WEIGHTS_FILE} is missing; the checkpoint is incomplete, retrain it"),
        ));
    }
    vs.load(&p).map_err(|e| {
        bad(
            dir,
            format!("{WEIGHTS_FILE} does not match the config in {META_FILE}: {e}"),
        )
    })
}
