//! A linear layer with spectral normalisation (Miyato et al., 2018), written here because tch has
//! none: the weight is divided by an estimate of its largest singular value, kept up to date by
//! one power iteration per training forward pass. The left singular vector estimate `u` is a
//! non-trainable variable, so it is saved and restored with the checkpoint.

use tch::nn::{self, Init};
use tch::{Kind, Tensor};

/// `y = x · (W/σ(W))ᵀ + b`.
pub struct SnLinear {
    /// Raw weight `[out, in]`.
    pub weight: Tensor,
    /// Bias `[out]`.
    pub bias: Tensor,
    u: Tensor,
}

fn normalize(v: &Tensor) -> Tensor {
    v / (v.norm() + 1e-12)
}

impl SnLinear {
    /// Builds the layer under `p` with PyTorch's default linear initialisation.
    pub fn new(p: nn::Path, input: i64, output: i64) -> Self {
        let bound = 1.0 / (input as f64).sqrt();
        let weight = p.var(
            "weight",
            &[output, input],
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        let bias = p.var(
            "bias",
            &[output],
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        let u = p
            .var(
                "sn_u",
                &[output],
                Init::Randn {
                    mean: 0.0,
                    stdev: 1.0,
                },
            )
            .set_requires_grad(false);
        tch::no_grad(|| {
            let n = normalize(&u);
            u.shallow_clone().copy_(&n);
        });
        Self { weight, bias, u }
    }

    /// The current estimate of σ(W); with `update`, one power iteration refines `u` first.
    pub fn sigma(&self, update: bool) -> Tensor {
        let (u, v) = tch::no_grad(|| {
            let v = normalize(&self.weight.tr().mv(&self.u));
            if update {
                let u = normalize(&self.weight.mv(&v));
                self.u.shallow_clone().copy_(&u);
            }
            (self.u.shallow_clone(), v)
        });
        // σ = uᵀ W v, differentiable in W (u, v are constants as in the reference method).
        u.dot(&self.weight.mv(&v))
    }

    /// Applies the layer; `train` runs the power iteration.
    pub fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let w = &self.weight / self.sigma(train);
        // One fused op (matmul + bias), as torch.nn.functional.linear.
        x.linear(&w, Some(&self.bias))
    }

    /// The exact largest singular value of the normalised weight (for tests and diagnostics).
    pub fn normalized_spectral_norm(&self) -> f64 {
        tch::no_grad(|| {
            let w = &self.weight / self.sigma(false);
            let (_, s, _) = w.svd(true, false);
            f64::try_from(s.max().to_kind(Kind::Double)).unwrap_or(f64::NAN)
        })
    }
}
