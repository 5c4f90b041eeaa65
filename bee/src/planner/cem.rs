//! The cross-entropy method over action sequences, batched: every iteration samples all `M`
//! sequences at once and hands them to the scorer as one `[M, T, A]` tensor, so a latent rollout
//! is one batched pass per step, never a loop over samples.
//!
//! With one iteration it is the paper's random shooting for exploration (M = 1000, T = 10,
//! execute one of the top 5 at random); the downstream planner reuses it with 2 iterations,
//! 200 samples, refit to the top 40 and execute the best.

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

/// How the executed sequence is picked from the last iteration's samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pick {
    /// Uniformly at random among the `k` best (exploration: k = 5).
    UniformTopK(usize),
    /// The single best (downstream control).
    Best,
}

/// CEM settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CemConfig {
    /// Sequences sampled per iteration (M).
    pub samples: usize,
    /// Actions per sequence (T).
    pub horizon: usize,
    /// CEM iterations; 1 is random shooting.
    pub iterations: usize,
    /// Elites the Gaussian is refitted to between iterations.
    pub elites: usize,
    /// Which sequence to execute.
    pub pick: Pick,
}

impl Default for CemConfig {
    fn default() -> Self {
        Self {
            samples: 1000,
            horizon: 10,
            iterations: 1,
            elites: 5,
            pick: Pick::UniformTopK(5),
        }
    }
}

/// What a plan returns.
pub struct Plan {
    /// The chosen sequence, `[T, A]` on the CPU.
    pub actions: Tensor,
    /// Its score.
    pub score: f64,
    /// Mean score of the last iteration's samples (for diagnostics).
    pub mean_score: f64,
}

/// Plans in the box `[low, high]^A`; `score` maps `[M, T, A]` sequences to `[M]` scores (higher
/// is better). Runs without gradients.
pub fn plan(
    cfg: &CemConfig,
    action_dim: usize,
    low: f64,
    high: f64,
    device: Device,
    mut score: impl FnMut(&Tensor) -> Tensor,
) -> Plan {
    tch::no_grad(|| {
        let (m, t, a) = (cfg.samples as i64, cfg.horizon as i64, action_dim as i64);
        let opts = (Kind::Float, device);
        let mut mean = Tensor::full([t, a], (low + high) / 2.0, opts);
        let mut std = Tensor::full([t, a], (high - low) / 2.0, opts);
        let mut last: Option<(Tensor, Tensor)> = None;
        for it in 0..cfg.iterations.max(1) {
            let seqs = if it == 0 {
                Tensor::rand([m, t, a], opts) * (high - low) + low
            } else {
                (Tensor::randn([m, t, a], opts) * &std + &mean).clamp(low, high)
            };
            let s = score(&seqs).to_kind(Kind::Float).view([m]);
            let k = (cfg.elites.max(1) as i64).min(m);
            let (_, idx) = s.topk(k, 0, true, true);
            let elite = seqs.index_select(0, &idx);
            mean = elite.mean_dim([0i64].as_slice(), false, Kind::Float);
            std = if k > 1 {
                elite.std_dim([0i64].as_slice(), false, false)
            } else {
                std.zeros_like()
            } + 1e-6;
            last = Some((seqs, s));
        }
        let (seqs, s) = last.expect("at least one iteration");
        let k = match cfg.pick {
            Pick::UniformTopK(k) => (k.max(1) as i64).min(m),
            Pick::Best => 1,
        };
        let (top, idx) = s.topk(k, 0, true, true);
        let choice = if k > 1 {
            Tensor::randint(k, [1], (Kind::Int64, device)).int64_value(&[0])
        } else {
            0
        };
        let chosen = idx.int64_value(&[choice]);
        Plan {
            actions: seqs.select(0, chosen).to_device(Device::Cpu),
            score: top.double_value(&[choice]),
            mean_score: s.mean(Kind::Float).double_value(&[]),
        }
    })
}
