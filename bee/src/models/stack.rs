//! Ensembles of small networks as one batched chain, for planning: the K dynamics models (one for
//! BEE and SMM, five for Disagreement) and the D discriminators each become one `baddbmm` per
//! layer instead of K or D separate ones. The weights are frozen copies in the compute precision
//! (spectral normalisation applied), made once after each round of training and reused by every
//! plan of the episode.

use super::cast;
use super::discriminator::Discriminator;
use super::dynamics::Dynamics;
use tch::{Kind, Tensor};

/// `[K, in, out]` weights and `[K, 1, out]` biases of one batched layer.
struct Layer {
    w: Tensor,
    b: Tensor,
}

impl Layer {
    /// Stacks per-member `(weight [out, in], bias [out])` pairs.
    fn stack(parts: &[(Tensor, Tensor)], kind: Kind) -> Self {
        let w: Vec<Tensor> = parts.iter().map(|(w, _)| w.tr()).collect();
        let b: Vec<Tensor> = parts.iter().map(|(_, b)| b.unsqueeze(0)).collect();
        Self {
            w: cast(&Tensor::stack(&w, 0), kind).contiguous(),
            b: cast(&Tensor::stack(&b, 0), kind).contiguous(),
        }
    }

    /// `x [K, N, in]` → `[K, N, out]`.
    fn forward(&self, x: &Tensor) -> Tensor {
        self.b.baddbmm(x, &self.w, 1.0, 1.0)
    }
}

/// Runs `x [K, N, in]` through `layers` with ReLU between.
fn mlp(layers: &[Layer], x: &Tensor) -> Tensor {
    let mut h = x.shallow_clone();
    let last = layers.len() - 1;
    for (i, l) in layers.iter().enumerate() {
        h = l.forward(&h);
        if i != last {
            h = h.relu_();
        }
    }
    h
}

/// K dynamics models, frozen, for rollouts.
pub struct DynamicsStack {
    lstm: Option<Layer>,
    /// Zero columns that round the LSTM's input `[z, a, h]` up to a multiple of 32, where
    /// oneDNN's AMX bf16 kernels need no tail handling (389 → 416 is 25–30% faster here).
    pad: i64,
    head: Vec<Layer>,
    hidden: i64,
    kind: Kind,
}

/// Columns that round `n` up to a multiple of 32.
fn pad_to_32(n: i64) -> i64 {
    (32 - n % 32) % 32
}

impl DynamicsStack {
    /// A frozen copy of `models` computing in `kind`.
    pub fn new(models: &[&Dynamics], kind: Kind) -> Self {
        tch::no_grad(|| {
            let mut pad = 0;
            let lstm = models[0].lstm().map(|_| {
                let parts: Vec<(Tensor, Tensor)> = models
                    .iter()
                    .map(|m| {
                        let (w, b) = m.lstm().expect("every member has an LSTM").fused();
                        let w = w.tr(); // [4H, in]
                        pad = pad_to_32(w.size()[1]);
                        let zeros = Tensor::zeros([w.size()[0], pad], (w.kind(), w.device()));
                        (Tensor::cat(&[&w, &zeros], 1), b)
                    })
                    .collect();
                Layer::stack(&parts, kind)
            });
            let head = (0..models[0].head_layers().len())
                .map(|i| {
                    let parts: Vec<(Tensor, Tensor)> = models
                        .iter()
                        .map(|m| {
                            let (w, b) = &m.head_layers()[i];
                            (w.shallow_clone(), b.shallow_clone())
                        })
                        .collect();
                    Layer::stack(&parts, kind)
                })
                .collect();
            Self {
                lstm,
                pad,
                head,
                hidden: models[0].hidden(),
                kind,
            }
        })
    }

    /// Open-loop rollouts of every model from `z0 [1, L]` through actions `[M, T, A]`:
    /// `[K, M, T, L]` in the compute kind.
    pub fn rollout(&self, z0: &Tensor, actions: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let k = self.head[0].w.size()[0];
            let (m, t) = (actions.size()[0], actions.size()[1]);
            let actions = cast(actions, self.kind);
            let mut z = cast(z0, self.kind)
                .view([1, 1, -1])
                .expand([k, m, z0.size()[1]], false);
            let dev = z0.device();
            let mut state = self.lstm.as_ref().map(|_| {
                let zero = || Tensor::zeros([k, m, self.hidden], (Kind::Float, dev));
                (cast(&zero(), self.kind), zero())
            });
            let pad = Tensor::zeros([k, m, self.pad], (self.kind, dev));
            let mut out = Vec::with_capacity(t as usize);
            for i in 0..t {
                let a = actions.select(1, i).unsqueeze(0).expand([k, m, -1], false);
                let x = match (&self.lstm, state.take()) {
                    (Some(l), Some((h, c))) => {
                        // The cell's pointwise half in one fused pass, in fp32: the cell
                        // state accumulates over the horizon.
                        let gates = l.forward(&Tensor::cat(&[&z, &a, &h, &pad], 2));
                        let (h2, c2) = crate::ffi::lstm_cell(&gates, &c)
                            .unwrap_or_else(|e| panic!("fused LSTM cell: {e}"));
                        state = Some((h2.shallow_clone(), c2));
                        h2
                    }
                    _ => Tensor::cat(&[&z, &a], 2),
                };
                z = mlp(&self.head, &x);
                out.push(z.shallow_clone());
            }
            Tensor::stack(&out, 2)
        })
    }
}

/// D discriminators, frozen and spectrally normalised, for scoring.
pub struct DiscriminatorStack {
    layers: Vec<Layer>,
    kind: Kind,
}

impl DiscriminatorStack {
    /// A frozen copy of `members` (weights divided by their current σ) computing in `kind`.
    pub fn new(members: &[&Discriminator], kind: Kind) -> Self {
        tch::no_grad(|| {
            let layers = (0..members[0].layers().len())
                .map(|i| {
                    let parts: Vec<(Tensor, Tensor)> = members
                        .iter()
                        .map(|m| {
                            let l = &m.layers()[i];
                            (&l.weight / l.sigma(false), l.bias.shallow_clone())
                        })
                        .collect();
                    Layer::stack(&parts, kind)
                })
                .collect();
            Self { layers, kind }
        })
    }

    /// Probabilities `[D, N]` (fp32) for latents `[N, L]`.
    pub fn probs(&self, z: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let d = self.layers[0].w.size()[0];
            let n = z.size()[0];
            let x = cast(z, self.kind).unsqueeze(0).expand([d, n, -1], false);
            mlp(&self.layers, &x)
                .squeeze_dim(-1)
                .to_kind(Kind::Float)
                .sigmoid()
        })
    }
}
