//! Adam with its moment estimates held in tensors we own, so that a checkpoint can save and
//! restore them (tch's optimizers do not expose their state). It is `torch.optim.Adam(fused=True)`
//! without weight decay or amsgrad: gradients come from `autograd.grad` (no zeroing, no
//! accumulation into `.grad`), and one fused kernel per tensor updates the parameter and both
//! moments in a single pass (`csrc/shim.cpp`).

use std::collections::BTreeMap;
use tch::nn::VarStore;
use tch::{Kind, TchError, Tensor};

/// Adam over every trainable variable of one `VarStore`.
pub struct Adam {
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// One float step counter per parameter, as the fused kernel wants them (all equal).
    steps: Vec<Tensor>,
    step: i64,
    /// Learning rate.
    pub lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Adam with PyTorch's defaults (β = (0.9, 0.999), ε = 1e-8) over `vs`'s trainable variables.
    pub fn new(vs: &VarStore, lr: f64) -> Self {
        let vars = vs.variables();
        let mut params: Vec<(String, Tensor)> = vars
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let steps = params
            .iter()
            .map(|(_, p)| Tensor::zeros([], (Kind::Float, p.device())))
            .collect();
        Self {
            params,
            m,
            v,
            steps,
            step: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// Back-propagates `loss` to the parameters and applies one Adam step.
    pub fn backward_step(&mut self, loss: &Tensor) {
        let grads = Tensor::run_backward(&[loss], &self.inputs(), false, false);
        self.step += 1;
        // A parameter the loss does not reach has no gradient: it is left as it is.
        let used: Vec<usize> = (0..grads.len()).filter(|&i| grads[i].defined()).collect();
        let pick = |ts: &[Tensor]| {
            used.iter()
                .map(|&i| ts[i].shallow_clone())
                .collect::<Vec<_>>()
        };
        let params: Vec<Tensor> = used.iter().map(|&i| self.params[i].1.detach()).collect();
        let (g, m, v, s) = (
            pick(&grads),
            pick(&self.m),
            pick(&self.v),
            pick(&self.steps),
        );
        fn refs(ts: &[Tensor]) -> Vec<&Tensor> {
            ts.iter().collect()
        }
        crate::ffi::fused_adam(
            &refs(&params),
            &refs(&g),
            &refs(&m),
            &refs(&v),
            &refs(&s),
            self.lr,
            (self.beta1, self.beta2),
            self.eps,
        )
        .unwrap_or_else(|e| panic!("Adam step: {e}"));
    }

    fn inputs(&self) -> Vec<&Tensor> {
        self.params.iter().map(|(_, p)| p).collect()
    }

    /// Steps taken so far.
    pub fn steps(&self) -> i64 {
        self.step
    }

    /// The state as named tensors (`m.<var>`, `v.<var>`, `step`, and `step.<var>` for each
    /// parameter: one the loss did not reach in some step has taken fewer), for a checkpoint.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("m.{name}"), self.m[i].shallow_clone()));
            out.push((format!("v.{name}"), self.v[i].shallow_clone()));
            out.push((format!("step.{name}"), self.steps[i].shallow_clone()));
        }
        out.push(("step".into(), Tensor::from(self.step)));
        out
    }

    /// Restores a state saved by [`Adam::state`]; fails if a variable is missing or mis-shaped.
    pub fn load_state(&mut self, state: Vec<(String, Tensor)>) -> Result<(), TchError> {
        let map: BTreeMap<String, Tensor> = state.into_iter().collect();
        let step = map
            .get("step")
            .ok_or_else(|| TchError::Kind("optimizer state has no step".into()))?;
        for (i, (name, p)) in self.params.iter().enumerate() {
            for (key, slot) in [
                (format!("m.{name}"), &mut self.m[i]),
                (format!("v.{name}"), &mut self.v[i]),
            ] {
                let t = map
                    .get(&key)
                    .ok_or_else(|| TchError::Kind(format!("optimizer state lacks {key}")))?;
                if t.size() != p.size() {
                    return Err(TchError::Shape(format!(
                        "{key}: {:?} vs {:?}",
                        t.size(),
                        p.size()
                    )));
                }
                tch::no_grad(|| slot.copy_(t));
            }
        }
        self.step = step.int64_value(&[]);
        for (i, (name, _)) in self.params.iter().enumerate() {
            // Checkpoints from before per-parameter counters hold only the common one.
            match map.get(&format!("step.{name}")) {
                Some(t) => tch::no_grad(|| self.steps[i].copy_(t)),
                None => {
                    let _ = self.steps[i].fill_(self.step as f64);
                }
            }
        }
        Ok(())
    }
}
