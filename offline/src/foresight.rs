//! Visual-foresight evaluation (appendix, "Downstream Planning"): at each of `replans` stages,
//! CEM (2 iterations, 200 samples of 10-step sequences, refit to the top 40, execute the best)
//! scores action sequences by rolling SV2P out from the latest context frames and comparing the
//! predicted last frame with the goal image (mean squared pixel distance) or by the reward
//! classifier; the 10 planned actions are executed, 5 times per 50-step trial. Success comes from
//! the task's predicate; the rate over N trials gets a Wilson 95% interval.

use crate::data::resize;
use crate::error::Result;
use crate::models::reward::{RewardNet, REWARD_IMAGE};
use crate::models::sv2p::Sv2p;
use bee::planner::cem::{self, CemConfig, Pick};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// An environment a trial runs in: square RGB frames (HWC u8) and a success judgement.
pub trait TrialEnv {
    /// Starts a trial.
    fn reset(&mut self, seed: u64) -> Result<Vec<u8>>;
    /// Applies one action and returns the next frame.
    fn step(&mut self, action: &[f32]) -> Result<Vec<u8>>;
    /// Whether the trial so far succeeded (judged from its start to now).
    fn success(&self) -> bool;
    /// Side of the frames.
    fn image_size(&self) -> usize;
    /// Action dimensions.
    fn action_dim(&self) -> usize;
}

/// A `sim` downstream task as a [`TrialEnv`]. Not `Send` (the env owns a GL context).
pub struct SimTrial {
    env: sim::TabletopEnv,
    task: sim::DownstreamTask,
    start: sim::TaskState,
    /// The task's goal image (HWC u8), rendered once.
    pub goal: Vec<u8>,
}

impl SimTrial {
    /// Builds the task's env with `base` settings and renders its goal image.
    pub fn new(task: sim::DownstreamTask, base: &sim::SimConfig) -> Result<Self> {
        use sim::Env;
        let mut env = task.make_env(base)?;
        let goal = env.goal(&task)?.image;
        let start = env.task_state();
        Ok(SimTrial {
            env,
            task,
            start,
            goal,
        })
    }
}

impl TrialEnv for SimTrial {
    fn reset(&mut self, seed: u64) -> Result<Vec<u8>> {
        use sim::Env;
        let obs = self.env.reset(seed)?;
        self.start = self.env.task_state();
        Ok(obs.image)
    }
    fn step(&mut self, action: &[f32]) -> Result<Vec<u8>> {
        use sim::Env;
        Ok(self.env.step(action)?.obs.image)
    }
    fn success(&self) -> bool {
        use sim::Env;
        self.task.success.check(&self.start, &self.env.task_state())
    }
    fn image_size(&self) -> usize {
        self.env.config().image.width as usize
    }
    fn action_dim(&self) -> usize {
        sim::env::ACTION_DIM
    }
}

/// What a plan is scored by.
pub enum Cost<'a> {
    /// Mean squared pixel distance of the predicted last frame to this goal (`[3,S,S]` in
    /// [0, 1] at the model's side).
    Pixel(Tensor),
    /// The reward classifier's success logit of the predicted last frame.
    Reward(&'a RewardNet),
}

/// How actions are chosen.
pub enum Policy<'a> {
    /// Visual foresight with an SV2P model.
    Foresight {
        /// The video prediction model.
        model: &'a Sv2p,
        /// The planning cost.
        cost: Cost<'a>,
    },
    /// Uniformly random actions in [−1, 1] (the baseline).
    Random,
}

/// Trial and planner settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForesightConfig {
    /// CEM settings (paper: 200 samples, horizon 10, 2 iterations, 40 elites, best).
    pub cem: CemConfig,
    /// Plans per trial, each executed in full (paper: 5, so 50 steps).
    pub replans: usize,
}

impl Default for ForesightConfig {
    fn default() -> Self {
        ForesightConfig {
            cem: CemConfig {
                samples: 200,
                horizon: 10,
                iterations: 2,
                elites: 40,
                pick: Pick::Best,
            },
            replans: 5,
        }
    }
}

/// One trial's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Trial number.
    pub trial: usize,
    /// The task's predicate at the end.
    pub success: bool,
    /// Score of the last plan (higher is better; none for random actions).
    pub last_plan_score: Option<f64>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Frames (HWC u8, side `size`) as `[3,s,s]` in [0, 1] at side `s`.
fn frame(img: &[u8], size: usize, s: i64) -> Tensor {
    let t = bee::models::images_to_tensor(img, 1, size, size, Device::Cpu);
    resize(&t, s).squeeze_dim(0)
}

/// Runs one trial with `policy`; `seed` fixes the env reset, CEM samples and latents.
pub fn run_trial(
    env: &mut dyn TrialEnv,
    policy: &Policy,
    cfg: &ForesightConfig,
    trial: usize,
    seed: u64,
) -> Result<TrialResult> {
    let t0 = Instant::now();
    tch::manual_seed(seed as i64);
    let mut rng = StdRng::seed_from_u64(seed);
    let size = env.image_size();
    let adim = env.action_dim();
    let first = env.reset(seed)?;
    let mut last_score = None;
    let steps = cfg.replans * cfg.cem.horizon;
    match policy {
        Policy::Random => {
            for _ in 0..steps {
                let a: Vec<f32> = (0..adim).map(|_| rng.gen_range(-1.0..=1.0)).collect();
                env.step(&a)?;
            }
        }
        Policy::Foresight { model, cost } => {
            let s = model.cfg.image_size;
            let c = model.cfg.context;
            let mut frames = vec![frame(&first, size, s)];
            let mut actions: Vec<Tensor> = Vec::new();
            for _ in 0..cfg.replans {
                // Context: the last c frames, padded at the start by repeating the first frame
                // (with zero actions between the repeats) when the trial is younger than that.
                let n = frames.len();
                let ctx: Vec<Tensor> = (0..c)
                    .map(|i| frames[(n + i).saturating_sub(c)].shallow_clone())
                    .collect();
                let ca: Vec<Tensor> = (0..c - 1)
                    .map(|i| {
                        let k = (n + i) as i64 - c as i64; // index of the action after ctx[i]
                        if k >= 0 {
                            actions[k as usize].shallow_clone()
                        } else {
                            Tensor::zeros([adim as i64], (Kind::Float, Device::Cpu))
                        }
                    })
                    .collect();
                let ctx = Tensor::stack(&ctx, 0).unsqueeze(0);
                let ca = if c > 1 {
                    Tensor::stack(&ca, 0).unsqueeze(0)
                } else {
                    Tensor::zeros([1, 0, adim as i64], (Kind::Float, Device::Cpu))
                };
                let plan = cem::plan(&cfg.cem, adim, -1.0, 1.0, Device::Cpu, |seqs: &Tensor| {
                    let m = seqs.size()[0];
                    let cs = ctx.size();
                    let ctx_m = ctx.expand([m, cs[1], cs[2], cs[3], cs[4]], false);
                    let ca_m = ca.expand([m, ca.size()[1], adim as i64], false);
                    let z = model.prior_sample(m, Device::Cpu);
                    let pred = model.predict(&ctx_m, &ca_m, seqs, &z);
                    let last = pred.select(1, seqs.size()[1] - 1);
                    match cost {
                        Cost::Pixel(goal) => -(last - goal.unsqueeze(0)).square().mean_dim(
                            [1i64, 2, 3].as_slice(),
                            false,
                            Kind::Float,
                        ),
                        Cost::Reward(net) => net.forward(&resize(&last, REWARD_IMAGE)),
                    }
                });
                last_score = Some(plan.score);
                for t in 0..cfg.cem.horizon as i64 {
                    let a = plan.actions.get(t);
                    let v: Vec<f32> = Vec::<f32>::try_from(&a).expect("f32 actions");
                    let img = env.step(&v)?;
                    frames.push(frame(&img, size, s));
                    actions.push(a);
                }
            }
        }
    }
    Ok(TrialResult {
        trial,
        success: env.success(),
        last_plan_score: last_score,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Wilson score interval at 95% (shared with `beed compare`'s tables).
pub use plot::stats::wilson;

/// One row of the results table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// What was evaluated (model folder, or "random actions").
    pub policy: String,
    /// Training datasets and versions, joined by ` + ` (`drawer-bee@v000001`), if any.
    pub dataset: String,
    /// Task name.
    pub task: String,
    /// `pixel`, `reward` or `-`.
    pub cost: String,
    /// Trials run.
    pub trials: usize,
    /// Successful trials.
    pub successes: usize,
    /// successes / trials.
    pub rate: f64,
    /// Wilson 95% lower bound.
    pub ci_low: f64,
    /// Wilson 95% upper bound.
    pub ci_high: f64,
    /// Mean seconds per trial.
    pub seconds_per_trial: f64,
}

impl EvalRow {
    /// The row summarising `results`.
    pub fn new(
        policy: &str,
        dataset: &str,
        task: &str,
        cost: &str,
        results: &[TrialResult],
    ) -> Self {
        let n = results.len();
        let k = results.iter().filter(|r| r.success).count();
        let (lo, hi) = wilson(k, n);
        EvalRow {
            policy: policy.into(),
            dataset: dataset.into(),
            task: task.into(),
            cost: cost.into(),
            trials: n,
            successes: k,
            rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
            ci_low: lo,
            ci_high: hi,
            seconds_per_trial: results.iter().map(|r| r.seconds).sum::<f64>() / n.max(1) as f64,
        }
    }
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[EvalRow]) -> String {
    let mut s = String::from("| policy | dataset | task | cost | trials | successes | success rate | 95% CI (Wilson) | s/trial |\n|---|---|---|---|---:|---:|---:|---|---:|\n");
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} | [{:.3}, {:.3}] | {:.1} |\n",
            r.policy,
            r.dataset,
            r.task,
            r.cost,
            r.trials,
            r.successes,
            r.rate,
            r.ci_low,
            r.ci_high,
            r.seconds_per_trial
        );
    }
    s
}

/// One CSV field: quoted, with its quotes doubled, where it holds a comma or a quote.
pub(crate) fn csv_field(x: &str) -> String {
    if x.contains([',', '"']) {
        format!("\"{}\"", x.replace('"', "\"\""))
    } else {
        x.to_string()
    }
}

/// The rows as CSV (header included).
pub fn csv(rows: &[EvalRow]) -> String {
    let mut s = String::from(
        "policy,dataset,task,cost,trials,successes,rate,ci_low,ci_high,seconds_per_trial\n",
    );
    let q = csv_field;
    for r in rows {
        s += &format!(
            "{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.3}\n",
            q(&r.policy),
            q(&r.dataset),
            q(&r.task),
            q(&r.cost),
            r.trials,
            r.successes,
            r.rate,
            r.ci_low,
            r.ci_high,
            r.seconds_per_trial
        );
    }
    s
}
