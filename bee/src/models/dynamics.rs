//! Latent dynamics `z_{t+1} = f(z_t, a_t)`, trained open-loop over a horizon H with MSE to the
//! encoded next latents.
//!
//! Two architectures: the paper's LSTM [128] followed by FC [128,128,128,L] (the default), and the
//! released code's non-recurrent MLP (L+A)→128→128→128→L (`dynamics = "mlp"`).

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, RNN};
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
    /// LSTM hidden and cell state.
    Lstm(nn::LSTMState),
    /// No state.
    None,
}

/// One dynamics model.
pub struct Dynamics {
    kind: DynamicsKind,
    lstm: Option<nn::LSTM>,
    head: nn::Sequential,
    hidden: i64,
}

impl Dynamics {
    /// Builds a model under `p` for latents of size `latent` and actions of size `action`.
    pub fn new(p: nn::Path, kind: DynamicsKind, latent: i64, action: i64, hidden: i64) -> Self {
        let (lstm, head_in) = match kind {
            DynamicsKind::Lstm => (
                Some(nn::lstm(
                    &p / "lstm",
                    latent + action,
                    hidden,
                    Default::default(),
                )),
                hidden,
            ),
            DynamicsKind::Mlp => (None, latent + action),
        };
        let head = nn::seq()
            .add(nn::linear(&p / "fc0", head_in, hidden, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "fc1", hidden, hidden, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "fc2", hidden, hidden, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::linear(&p / "fc3", hidden, latent, Default::default()));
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
            Some(l) => DynState::Lstm(l.zero_state(n)),
            None => DynState::None,
        }
    }

    /// One step: `[N, L]` latents and `[N, A]` actions → next latents and the new state.
    pub fn step(&self, z: &Tensor, a: &Tensor, state: &DynState) -> (Tensor, DynState) {
        let x = Tensor::cat(&[z, a], 1);
        match (&self.lstm, state) {
            (Some(l), DynState::Lstm(s)) => {
                let s2 = l.step(&x, s);
                (
                    self.head.forward(&s2.h().squeeze_dim(0)),
                    DynState::Lstm(s2),
                )
            }
            _ => (self.head.forward(&x), DynState::None),
        }
    }

    /// Open-loop rollout from `z0 [N, L]` through actions `[N, T, A]`: predicted `[N, T, L]`.
    pub fn rollout(&self, z0: &Tensor, actions: &Tensor) -> Tensor {
        let t = actions.size()[1];
        let mut state = self.initial_state(z0.size()[0]);
        let mut z = z0.shallow_clone();
        let mut out = Vec::with_capacity(t as usize);
        for i in 0..t {
            let (zn, s) = self.step(&z, &actions.select(1, i), &state);
            state = s;
            out.push(zn.shallow_clone());
            z = zn;
        }
        Tensor::stack(&out, 1)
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
        .var_dim([0i64].as_slice(), false, false)
        .mean_dim([-1i64].as_slice(), false, Kind::Float)
}
