//! Training SV2P on a dataset version: the three phases (deterministic, latent without KL,
//! latent with a linearly annealed KL), scheduled sampling, a progress bar, the loss curve as
//! CSV and PNG, a validation comparison with the copy-last-frame baseline, and the checkpoint.

use crate::ckpt::{self, Meta, TrainingInfo};
use crate::data::{resize, DatasetRef, Sequences};
use crate::error::{io, OfflineError, Result};
use crate::models::sv2p::{kl_to_prior, sample, Sv2p, Sv2pConfig};
use bee::optim::Adam;
use bee::Precision;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// How to run a training.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Seed of batches, initialisation and latent samples.
    pub seed: u64,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Where tensors live.
    pub device: Device,
    /// Episodes held out for validation (the last ones of the version).
    pub holdout_episodes: usize,
    /// libtorch threads (recorded in the checkpoint).
    pub threads: usize,
    /// What the convolutions compute in: `Fp32` or `Bf16` (resolved, see
    /// [`bee::resolve_precision`]); recorded in the checkpoint.
    pub precision: Precision,
}

/// Mean squared pixel error of predicted frames against the truth, for the model and for the
/// copy-last-frame baseline, on the same windows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionError {
    /// SV2P (latent from the prior, no ground truth after the context).
    pub model: f64,
    /// Repeating the last context frame.
    pub copy_last: f64,
    /// Windows evaluated.
    pub windows: usize,
}

/// One row of the loss history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossRow {
    /// Iteration.
    pub iteration: usize,
    /// Training phase (1, 2, 3).
    pub phase: u8,
    /// Mean squared pixel error of the predicted frames.
    pub mse: f64,
    /// KL of the posterior to the prior (0 in phase 1).
    pub kl: f64,
    /// KL weight used.
    pub beta: f64,
    /// mse + beta · kl.
    pub loss: f64,
}

/// What a training produced.
pub struct Trained {
    /// The model (in eval use: no gradients needed).
    pub model: Sv2p,
    /// Its variables.
    pub vs: VarStore,
    /// Loss per iteration.
    pub history: Vec<LossRow>,
    /// Validation error (held-out episodes, or training windows when none are held out).
    pub validation: PredictionError,
    /// Training figures.
    pub info: TrainingInfo,
}

/// Frames `[B,T,3,H,W]` resized to the model's side.
pub fn to_model_frames(frames: &Tensor, size: i64) -> Tensor {
    let s = frames.size();
    resize(&frames.view([s[0] * s[1], s[2], s[3], s[4]]), size).view([s[0], s[1], s[2], size, size])
}

/// Model and copy-last errors over windows `idx` of `seqs` (in batches of `batch`).
pub fn prediction_error(
    model: &Sv2p,
    seqs: &Sequences,
    idx: &[usize],
    device: Device,
) -> PredictionError {
    let c = model.cfg.context as i64;
    let (mut sm, mut sb, mut n) = (0.0, 0.0, 0usize);
    tch::no_grad(|| {
        for chunk in idx.chunks(32) {
            let (f, a) = seqs.batch(chunk, device);
            let f = to_model_frames(&f, model.cfg.image_size);
            let t = f.size()[1];
            let b = chunk.len() as i64;
            let ctx = f.narrow(1, 0, c);
            let truth = f.narrow(1, c, t - c);
            let z = model.prior_sample(b, device);
            let pred = model.predict(&ctx, &a.narrow(1, 0, c - 1), &a.narrow(1, c - 1, t - c), &z);
            let copy = ctx.narrow(1, c - 1, 1).expand_as(&truth);
            let mse = |x: &Tensor| (x - &truth).square().mean(Kind::Float).double_value(&[]);
            sm += mse(&pred) * b as f64;
            sb += mse(&copy) * b as f64;
            n += chunk.len();
        }
    });
    PredictionError {
        model: sm / n.max(1) as f64,
        copy_last: sb / n.max(1) as f64,
        windows: n,
    }
}

/// Trains SV2P with `cfg` on `seqs` (loaded with `cfg.seq_len()` frames per window).
pub fn train_sv2p(seqs: &Sequences, cfg: &Sv2pConfig, opts: &TrainOptions) -> Result<Trained> {
    cfg.validate().map_err(OfflineError::Config)?;
    if seqs.seq_len != cfg.seq_len() || seqs.action_dim as i64 != cfg.action_dim {
        return Err(OfflineError::Config(format!(
            "windows of {} frames × {} action dims do not fit the config's {} × {}",
            seqs.seq_len,
            seqs.action_dim,
            cfg.seq_len(),
            cfg.action_dim
        )));
    }
    tch::manual_seed(opts.seed as i64);
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let vs = VarStore::new(opts.device);
    let model = Sv2p::with_kind(&vs.root(), cfg, opts.precision.kind());
    let mut adam = Adam::new(&vs, cfg.lr);
    let (mut train_idx, mut val_idx) = seqs.split(opts.holdout_episodes);
    if train_idx.is_empty() {
        train_idx = val_idx.clone();
    }
    if val_idx.is_empty() {
        // No held-out episodes: validate on a fixed sample of the training windows.
        val_idx = train_idx
            .iter()
            .step_by((train_idx.len() / 64).max(1))
            .copied()
            .collect();
    }
    val_idx.truncate(128);
    let bar = progress_bar(opts.progress, cfg.iterations as u64);
    let started = Instant::now();
    let mut history = Vec::with_capacity(cfg.iterations);
    let c = cfg.context as i64;
    let b = cfg.batch as i64;
    for it in 0..cfg.iterations {
        let idx: Vec<usize> = (0..cfg.batch)
            .map(|_| train_idx[rng.gen_range(0..train_idx.len())])
            .collect();
        let (f, a) = seqs.batch(&idx, opts.device);
        let f = to_model_frames(&f, cfg.image_size);
        let t = f.size()[1];
        let phase = cfg.phase(it);
        let (z, kl) = if phase == 1 {
            (
                model.prior_sample(b, opts.device).zeros_like(),
                Tensor::zeros([b], (Kind::Float, opts.device)),
            )
        } else {
            let (mean, logvar) = model.posterior(&f);
            (sample(&mean, &logvar), kl_to_prior(&mean, &logvar))
        };
        let n_truth = (b as f64 * cfg.ground_truth_share(it)).round() as i64;
        let perm = Tensor::randperm(b, (Kind::Int64, opts.device));
        let use_truth = perm.lt(n_truth);
        let pred = model.unroll(&f, &a, &z, &use_truth);
        let mse = (pred.narrow(1, c - 1, t - c) - f.narrow(1, c, t - c))
            .square()
            .mean(Kind::Float);
        let kl = kl.mean(Kind::Float);
        let beta = cfg.beta_at(it);
        let loss = &mse + &kl * beta;
        adam.backward_step(&loss);
        let row = LossRow {
            iteration: it,
            phase,
            mse: mse.double_value(&[]),
            kl: kl.double_value(&[]),
            beta,
            loss: loss.double_value(&[]),
        };
        if !row.loss.is_finite() {
            return Err(OfflineError::Config(format!(
                "the loss became {} at iteration {it}; lower lr ({})",
                row.loss, cfg.lr
            )));
        }
        history.push(row);
        if it % 10 == 0 {
            bar.set_message(format!(
                "phase {phase}  mse {:.5}  kl {:.2}",
                row.mse, row.kl
            ));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let validation = prediction_error(&model, seqs, &val_idx, opts.device);
    let tail = &history[history.len().saturating_sub(50)..];
    let info = TrainingInfo {
        iterations: cfg.iterations,
        seconds,
        final_loss: tail.iter().map(|r| r.loss).sum::<f64>() / tail.len().max(1) as f64,
        threads: opts.threads,
        seed: opts.seed,
        precision: opts.precision.as_str().into(),
    };
    Ok(Trained {
        model,
        vs,
        history,
        validation,
        info,
    })
}

/// An indicatif bar on stderr, hidden when `show` is false.
pub fn progress_bar(show: bool, len: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len}  {msg}  eta {eta}",
        )
        .expect("valid template"),
    );
    bar
}

/// The `model.json` extra of an SV2P checkpoint: the validation figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sv2pExtra {
    /// Validation error vs copy-last-frame.
    pub validation: PredictionError,
}

/// Saves a trained SV2P into `out`: weights, `model.json`, `loss.csv` and `loss.png`.
pub fn save_sv2p(out: &Path, t: &Trained, datasets: Vec<DatasetRef>) -> Result<()> {
    let mut datasets = datasets.into_iter();
    let meta = Meta {
        kind: "sv2p".into(),
        format: ckpt::FORMAT,
        config: t.model.cfg.clone(),
        dataset: datasets.next(),
        more_datasets: datasets.collect(),
        labels: None,
        training: t.info.clone(),
        written_by: format!("bee-offline {}", env!("CARGO_PKG_VERSION")),
    };
    ckpt::save(out, &meta, &t.vs)?;
    let v = out.join("validation.json");
    io(
        &v,
        std::fs::write(
            &v,
            serde_json::to_string_pretty(&Sv2pExtra {
                validation: t.validation,
            })
            .expect("json"),
        ),
    )?;
    let mut csv = String::from("iteration,phase,mse,kl,beta,loss\n");
    for r in &t.history {
        csv += &format!(
            "{},{},{},{},{},{}\n",
            r.iteration, r.phase, r.mse, r.kl, r.beta, r.loss
        );
    }
    let p = out.join("loss.csv");
    io(&p, std::fs::write(&p, csv))?;
    let mse: Vec<f64> = t.history.iter().map(|r| r.mse).collect();
    let kl: Vec<f64> = t.history.iter().map(|r| r.kl.max(1e-6) * 1e-3).collect();
    plot::line_chart(
        &out.join("loss.png"),
        &plot::Chart {
            title: "SV2P training",
            x_label: "iteration",
            y_label: "loss (log)",
            y_range: None,
            log_y: true,
            integer_x: true,
            ..Default::default()
        },
        &[
            plot::Series {
                label: "pixel MSE (mean of 20)".into(),
                points: plot::rolling_mean(&mse, 20),
            },
            plot::Series {
                label: "KL × 1e-3 (mean of 20)".into(),
                points: plot::rolling_mean(&kl, 20),
            },
        ],
    )?;
    Ok(())
}

/// Loads an SV2P checkpoint folder for inference on `device`, its convolutions computing in
/// `kind` (`Float` or `BFloat16`; a checkpoint loads into either).
pub fn load_sv2p(
    dir: &Path,
    device: Device,
    kind: Kind,
) -> Result<(Sv2p, VarStore, Meta<Sv2pConfig>)> {
    let meta: Meta<Sv2pConfig> = ckpt::load_meta(dir, "sv2p")?;
    meta.config
        .validate()
        .map_err(|e| OfflineError::Checkpoint {
            path: dir.to_path_buf(),
            problem: format!("its config is invalid: {e}"),
        })?;
    let mut vs = VarStore::new(device);
    let model = Sv2p::with_kind(&vs.root(), &meta.config, kind);
    ckpt::load_weights(dir, &mut vs)?;
    vs.freeze();
    Ok((model, vs, meta))
}
