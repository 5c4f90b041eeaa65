//! The libtorch calls that tch does not wrap, implemented in `csrc/shim.cpp`.

use std::ffi::{c_char, c_int, c_void};
use tch::Tensor;

extern "C" {
    fn beed_fused_adam(
        params: *const *mut c_void,
        grads: *const *mut c_void,
        exp_avgs: *const *mut c_void,
        exp_avg_sqs: *const *mut c_void,
        steps: *const *mut c_void,
        n: c_int,
        lr: f64,
        beta1: f64,
        beta2: f64,
        eps: f64,
        err: *mut c_char,
        err_len: c_int,
    ) -> c_int;
    fn beed_lstm_cell(
        gates: *mut c_void,
        c: *mut c_void,
        h: *mut c_void,
        c2: *mut c_void,
        err: *mut c_char,
        err_len: c_int,
    ) -> c_int;
}

/// Turns the shim's return code and message buffer into a `Result`.
fn checked(rc: c_int, err: &[c_char]) -> Result<(), String> {
    if rc == 0 {
        Ok(())
    } else {
        // SAFETY: the shim wrote a NUL-terminated message into the buffer.
        let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
        Err(msg.to_string_lossy().into_owned())
    }
}

/// The LSTM cell's pointwise half in one pass (`csrc/lstm.cpp`): gates `[.., 4H]` (fp32 or bf16,
/// chunks i, f, g, o) and cell state `c [.., H]` (fp32) give `h [.., H]` in the gates' kind and
/// `c' [.., H]` in fp32: `c' = σ(f)·c + σ(i)·tanh(g)`, `h = σ(o)·tanh(c')`. No autograd.
pub(crate) fn lstm_cell(gates: &Tensor, c: &Tensor) -> Result<(Tensor, Tensor), String> {
    let gates = gates.contiguous();
    let c = c.contiguous();
    let h = Tensor::empty(c.size(), (gates.kind(), c.device()));
    let c2 = Tensor::empty(c.size(), (tch::Kind::Float, c.device()));
    let mut err = vec![0 as c_char; 512];
    // SAFETY: the four handles point at live tensors for the duration of the call; the shim
    // checks their shapes, kinds and contiguity before it writes into `h` and `c2`.
    let rc = unsafe {
        beed_lstm_cell(
            gates.as_ptr() as *mut c_void,
            c.as_ptr() as *mut c_void,
            h.as_ptr() as *mut c_void,
            c2.as_ptr() as *mut c_void,
            err.as_mut_ptr(),
            err.len() as c_int,
        )
    };
    checked(rc, &err).map(|_| (h, c2))
}

fn handles(ts: &[&Tensor]) -> Vec<*mut c_void> {
    ts.iter().map(|t| t.as_ptr() as *mut c_void).collect()
}

/// One `torch.optim.Adam(fused=True)` step: increments every `steps[i]`, then updates
/// `params[i]`, `exp_avgs[i]` and `exp_avg_sqs[i]` from `grads[i]` in one pass per tensor.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fused_adam(
    params: &[&Tensor],
    grads: &[&Tensor],
    exp_avgs: &[&Tensor],
    exp_avg_sqs: &[&Tensor],
    steps: &[&Tensor],
    lr: f64,
    betas: (f64, f64),
    eps: f64,
) -> Result<(), String> {
    let n = params.len();
    assert!(
        [grads.len(), exp_avgs.len(), exp_avg_sqs.len(), steps.len()]
            .iter()
            .all(|&k| k == n),
        "fused_adam: one gradient, moment pair and step per parameter"
    );
    if n == 0 {
        return Ok(());
    }
    let (p, g, m, v, s) = (
        handles(params),
        handles(grads),
        handles(exp_avgs),
        handles(exp_avg_sqs),
        handles(steps),
    );
    let mut err = vec![0 as c_char; 512];
    // SAFETY: every handle points at a live at::Tensor borrowed for the call; the shim reads
    // them, updates the tensors' storage in place and keeps no reference after it returns.
    let rc = unsafe {
        beed_fused_adam(
            p.as_ptr(),
            g.as_ptr(),
            m.as_ptr(),
            v.as_ptr(),
            s.as_ptr(),
            n as c_int,
            lr,
            betas.0,
            betas.1,
            eps,
            err.as_mut_ptr(),
            err.len() as c_int,
        )
    };
    checked(rc, &err)
}
