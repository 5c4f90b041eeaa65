//! What an explorer writes to disk: a checkpoint (variables, optimizer state and the probe
//! set) or a policy (the variables alone), each network as safetensors.

use std::path::Path;
use tch::Tensor;

/// What a saved explorer holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Contents {
    /// A checkpoint: every network's variables, optimizer state and the probe set, so that
    /// training goes on exactly (a resumed run, a learner).
    Checkpoint,
    /// A policy: the variables alone, what planning and scoring read (a model snapshot that a
    /// collector acts with and an episode names).
    Policy,
}

/// Whether checkpoint file `name` is part of the policy ([`Contents::Policy`]): the networks'
/// variables, not their optimizer state or the probe set.
pub fn is_policy_file(name: &str) -> bool {
    name.ends_with(".safetensors") && !name.ends_with(".adam.safetensors") && name != PROBE_FILE
}

/// The probe set's file in a checkpoint.
pub(super) const PROBE_FILE: &str = "probe.safetensors";

/// Saves a network's variables (`<stem>.safetensors`) and, for a checkpoint, its optimizer
/// state (`<stem>.adam.safetensors`). Both are safetensors, written in Rust: libtorch's zip
/// writer (`.ot`) aborts the process when a write fails (its destructor throws on a full disk).
pub fn save_trained<M>(
    t: &crate::world::Trained<M>,
    stem: &Path,
    what: Contents,
) -> Result<(), tch::TchError> {
    t.vs.save(stem.with_extension("safetensors"))?;
    if what == Contents::Policy {
        return Ok(());
    }
    let state: Vec<(String, Tensor)> = t
        .opt
        .state()
        .into_iter()
        .map(|(k, v)| (k, v.to_device(tch::Device::Cpu).contiguous()))
        .collect();
    Tensor::write_safetensors(&state, stem.with_extension("adam.safetensors"))
}

/// Restores what [`save_trained`] wrote (or, from checkpoints of older builds, the optimizer
/// state in `<stem>.adam.ot`).
pub fn load_trained<M>(
    t: &mut crate::world::Trained<M>,
    stem: &Path,
    what: Contents,
) -> Result<(), tch::TchError> {
    t.vs.load(stem.with_extension("safetensors"))?;
    if what == Contents::Policy {
        return Ok(());
    }
    let st = stem.with_extension("adam.safetensors");
    let state = match st.exists() {
        true => Tensor::read_safetensors(st)?,
        false => Tensor::load_multi(stem.with_extension("adam.ot"))?,
    };
    t.opt.load_state(state)
}
