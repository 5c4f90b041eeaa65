//! Test-only fault injection: each hook aborts the process at one point of the loop, as a
//! `kill -9` there would, when its variable holds the episode index
//! (`daemon/tests/integration/resume.rs`).

/// `BEED_FAULT_ABORT_AFTER_COMMIT=<i>`: right after episode `i` is committed, before its version
/// cut, training and checkpoint.
pub(super) fn after_commit(index: usize) {
    abort_if("BEED_FAULT_ABORT_AFTER_COMMIT", index);
}

/// `BEED_FAULT_ABORT_BEFORE_CHECKPOINT=<i>`: after episode `i`'s metrics row, before the
/// checkpoint that counts it.
pub(super) fn before_checkpoint(index: usize) {
    abort_if("BEED_FAULT_ABORT_BEFORE_CHECKPOINT", index);
}

/// `BEED_FAULT_ABORT_MID_PUBLISH=<seq>`: in `beed learn`, once snapshot `seq`'s files are
/// stored and before its manifest is.
pub(crate) fn mid_publish(seq: usize) {
    abort_if("BEED_FAULT_ABORT_MID_PUBLISH", seq);
}

/// Aborts the process when the variable `var` holds `index`.
fn abort_if(var: &str, index: usize) {
    if std::env::var(var).ok().and_then(|v| v.parse().ok()) == Some(index) {
        std::process::abort();
    }
}
