//! Latent dynamics `z_{t+1} = f(z_t, a_t)`, trained open-loop over a horizon H with MSE to the
//! encoded next latents.
//!
//! Two architectures: the paper's LSTM [128] followed by FC [128,128,128,L] (the default), and the
//! released code's non-recurrent MLP (L+A)→128→128→128→L (`dynamics = "mlp"`).
//!
//! The LSTM cell is written out (one `addmm` on `[x, h]` per step, PyTorch's gate order i, f, g,
//! o) instead of going through oneDNN's RNN primitive, which reorders the weights at every step
//! and falls back to its reference kernel for training. Its variables keep `nn::lstm`'s names,
//! so older checkpoints load.

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

/// Which dynamics network.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynamicsKind {
    /// LSTM [128] + FC [128,128,128,L] (paper).
    #[default]
    Lstm,
    /// MLP (L+A)→128→128→128→L (released code).
    Mlp,
}

/// The recurrent state carried through a rollout (empty for the MLP).
pub enum DynState {
    /// LSTM hidden and cell state, each `[N, hidden]`.
    Lstm(Tensor, Tensor),
    /// No state.
    None,
}

/// An LSTM layer's weights, named as `nn::lstm` names them.
pub struct LstmWeights {
    /// `[4H, in]`.
    pub w_ih: Tensor,
    /// `[4H, H]`.
    pub w_hh: Tensor,
    /// `[4H]`.
    pub b_ih: Tensor,
    /// `[4H]`.
    pub b_hh: Tensor,
}

impl LstmWeights {
    fn new(p: nn::Path, input: i64, hidden: i64) -> Self {
        let g = 4 * hidden;
        let k = nn::init::DEFAULT_KAIMING_UNIFORM;
        Self {
            w_ih: p.var("weight_ih_l0", &[g, input], k),
            w_hh: p.var("weight_hh_l0", &[g, hidden], k),
            b_ih: p.var("bias_ih_l0", &[g], nn::Init::Const(0.0)),
            b_hh: p.var("bias_hh_l0", &[g], nn::Init::Const(0.0)),
        }
    }

    /// `([W_ih, W_hh]ᵀ [in + H, 4H], b_ih + b_hh [4H])`: one matmul per step on `[x, h]`.
    pub fn fused(&self) -> (Tensor, Tensor) {
        (
            Tensor::cat(&[&self.w_ih, &self.w_hh], 1).tr(),
            &self.b_ih + &self.b_hh,
        )
    }
}

/// One LSTM step from the gate pre-activations `[.., 4H]`: the new `(h, c)`.
pub fn lstm_gates(gates: &Tensor, c: &Tensor) -> (Tensor, Tensor) {
    let g = gates.chunk(4, -1);
    let c2 = g[1].sigmoid() * c + g[0].sigmoid() * g[2].tanh();
    let h2 = g[3].sigmoid() * c2.tanh();
    (h2, c2)
}

/// One dynamics model.
pub struct Dynamics {
    kind: DynamicsKind,
    lstm: Option<LstmWeights>,
    /// FC layers `(weight [out, in], bias [out])`, ReLU between.
    head: Vec<(Tensor, Tensor)>,
    hidden: i64,
}

impl Dynamics {
    /// Builds a model under `p` for latents of size `latent` and actions of size `action`.
    pub fn new(p: nn::Path, kind: DynamicsKind, latent: i64, action: i64, hidden: i64) -> Self {
        let (lstm, head_in) = match kind {
            DynamicsKind::Lstm => (
                Some(LstmWeights::new(&p / "lstm", latent + action, hidden)),
                hidden,
            ),
            DynamicsKind::Mlp => (None, latent + action),
        };
        let sizes = [head_in, hidden, hidden, hidden, latent];
        let head = (0..4)
            .map(|i| {
                let l = nn::linear(
                    &p / format!("fc{i}"),
                    sizes[i],
                    sizes[i + 1],
                    Default::default(),
                );
                (l.ws, l.bs.expect("linear layers have a bias"))
            })
            .collect();
        Self {
            kind,
            lstm,
            head,
            hidden,
        }
    }

    /// A fresh state for a batch of `n` rollouts.
    pub fn initial_state(&self, n: i64) -> DynState {
        match &self.lstm {
            Some(_) => {
                let z = || Tensor::zeros([n, self.hidden], (Kind::Float, self.head[0].0.device()));
                DynState::Lstm(z(), z())
            }
            None => DynState::None,
        }
    }

    /// One step: `[N, L]` latents and `[N, A]` actions → next latents and the new state.
    pub fn step(&self, z: &Tensor, a: &Tensor, state: &DynState) -> (Tensor, DynState) {
        let fused = self.lstm.as_ref().map(|l| l.fused());
        self.step_fused(fused.as_ref(), z, a, state)
    }

    fn step_fused(
        &self,
        fused: Option<&(Tensor, Tensor)>,
        z: &Tensor,
        a: &Tensor,
        state: &DynState,
    ) -> (Tensor, DynState) {
        match (fused, state) {
            (Some((w, b)), DynState::Lstm(h, c)) => {
                let gates = b.addmm(&Tensor::cat(&[z, a, h], 1), w);
                let (h2, c2) = lstm_gates(&gates, c);
                (self.head_forward(&h2), DynState::Lstm(h2, c2))
            }
            _ => (self.head_forward(&Tensor::cat(&[z, a], 1)), DynState::None),
        }
    }

    /// Open-loop rollout from `z0 [N, L]` through actions `[N, T, A]`: predicted `[N, T, L]`.
    pub fn rollout(&self, z0: &Tensor, actions: &Tensor) -> Tensor {
        let t = actions.size()[1];
        let fused = self.lstm.as_ref().map(|l| l.fused());
        let mut state = self.initial_state(z0.size()[0]);
        let mut z = z0.shallow_clone();
        let mut out = Vec::with_capacity(t as usize);
        for i in 0..t {
            let (zn, s) = self.step_fused(fused.as_ref(), &z, &actions.select(1, i), &state);
            state = s;
            out.push(zn.shallow_clone());
            z = zn;
        }
        Tensor::stack(&out, 1)
    }

    /// The LSTM's weights (none for the MLP).
    pub fn lstm(&self) -> Option<&LstmWeights> {
        self.lstm.as_ref()
    }

    /// The head's `(weight [out, in], bias [out])` per layer, ReLU between.
    pub fn head_layers(&self) -> &[(Tensor, Tensor)] {
        &self.head
    }

    fn head_forward(&self, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        let last = self.head.len() - 1;
        for (i, (w, b)) in self.head.iter().enumerate() {
            h = h.linear(w, Some(b));
            if i != last {
                h = h.relu();
            }
        }
        h
    }

    /// Open-loop MSE over the horizon: latents `[N, H+1, L]` (encoded, no grad), actions `[N, H, A]`.
    pub fn loss(&self, latents: &Tensor, actions: &Tensor) -> Tensor {
        let h = actions.size()[1];
        let pred = self.rollout(&latents.select(1, 0), actions);
        pred.mse_loss(&latents.narrow(1, 1, h), tch::Reduction::Mean)
    }

    /// Which architecture this is.
    pub fn kind(&self) -> DynamicsKind {
        self.kind
    }

    /// Hidden width.
    pub fn hidden(&self) -> i64 {
        self.hidden
    }
}

/// Variance across an ensemble of predictions `[M, N, T, L]`, averaged over latent dims: `[N, T]`.
pub fn ensemble_variance(preds: &Tensor) -> Tensor {
    preds
        .to_kind(Kind::Float)
        .var_dim([0i64].as_slice(), false, false)
        .mean_dim([-1i64].as_slice(), false, Kind::Float)
}
