//! Adam with its moment estimates held in tensors we own, so that a checkpoint can save and
//! restore them (tch's optimizers do not expose their state). Matches PyTorch's `torch.optim.Adam`
//! without weight decay or amsgrad.

use std::collections::BTreeMap;
use tch::nn::VarStore;
use tch::{TchError, Tensor};

/// Adam over every trainable variable of one `VarStore`.
pub struct Adam {
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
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
        Self {
            params,
            m,
            v,
            step: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// Clears gradients, back-propagates `loss`, and applies one Adam step.
    pub fn backward_step(&mut self, loss: &Tensor) {
        for (_, p) in &self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        loss.backward();
        self.step += 1;
        let bc1 = 1.0 - self.beta1.powi(self.step as i32);
        let bc2 = 1.0 - self.beta2.powi(self.step as i32);
        tch::no_grad(|| {
            for (i, (_, p)) in self.params.iter().enumerate() {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let m = &mut self.m[i];
                let v = &mut self.v[i];
                let _ = m
                    .g_mul_scalar_(self.beta1)
                    .g_add_(&(&g * (1.0 - self.beta1)));
                let _ = v
                    .g_mul_scalar_(self.beta2)
                    .g_add_(&(g.square() * (1.0 - self.beta2)));
                let denom = (&*v / bc2).sqrt() + self.eps;
                let update = (&*m / bc1) / denom * self.lr;
                let _ = p.shallow_clone().g_sub_(&update);
            }
        });
    }

    /// Steps taken so far.
    pub fn steps(&self) -> i64 {
        self.step
    }

    /// The state as named tensors (`m.<var>`, `v.<var>`, `step`), for a checkpoint.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("m.{name}"), self.m[i].shallow_clone()));
            out.push((format!("v.{name}"), self.v[i].shallow_clone()));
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
        Ok(())
    }
}
