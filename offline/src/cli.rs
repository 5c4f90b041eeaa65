//! The command line: argument definitions and the thin glue from flags to the library.

use anyhow::{bail, Context, Result};
use bee::DeviceKind;
use clap::{Args, Parser, Subcommand};
use offline::data::{DatasetArg, DatasetRef, Sequences};
use offline::models::sv2p::Sv2pConfig;
use offline::train::{save_sv2p, train_sv2p, TrainOptions};
use std::path::PathBuf;

/// bee-offline: train SV2P video prediction and reward classifiers on collected datasets, and
/// evaluate visual-foresight control on the sim's downstream tasks.
#[derive(Parser)]
#[command(version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train a model on a dataset version.
    #[command(subcommand)]
    Train(TrainCmd),
    /// Evaluate trained models.
    #[command(subcommand)]
    Eval(EvalCmd),
}

#[derive(Subcommand)]
enum TrainCmd {
    /// Train SV2P (action-conditioned stochastic video prediction) on a dataset version.
    Sv2p(TrainSv2p),
}

#[derive(Subcommand)]
enum EvalCmd {}

/// Where the data is and which version to read.
#[derive(Args)]
struct DataArgs {
    /// Data folder that holds datasets/<name>/ (the --data-dir of `beed collect`).
    #[arg(long, default_value = "data")]
    data_dir: PathBuf,
    /// Dataset and version: NAME (the CURRENT version) or NAME@vN, e.g. drawer-bee@v3
    /// (v3 and v000003 are the same version).
    #[arg(long)]
    dataset: String,
}

/// How to compute.
#[derive(Args)]
struct ComputeArgs {
    /// libtorch threads (0 = all cores but one). Default 1 leaves the machine to other work.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Device: cpu or cuda (cuda needs a GPU build of libtorch).
    #[arg(long, default_value = "cpu")]
    device: DeviceKind,
    /// Seed of initialisation, batches and samples.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Args)]
struct TrainSv2p {
    #[command(flatten)]
    data: DataArgs,
    /// Model and schedule preset: cpu (32×32 frames, 2 context → 10 predicted, 1500
    /// iterations; minutes on two cores) or paper (64×64, 5 → 15, 100k iterations).
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// Checkpoint folder to write (model.safetensors, model.json, loss.csv, loss.png,
    /// validation.json).
    #[arg(long)]
    out: PathBuf,
    /// Override the preset's iteration count; the phase boundaries scale with it.
    #[arg(long)]
    iterations: Option<usize>,
    /// Override the preset's batch size.
    #[arg(long)]
    batch: Option<usize>,
    /// Episodes held out for the validation error (default: a tenth of them, at least 1 when
    /// there are 10 or more).
    #[arg(long)]
    holdout_episodes: Option<usize>,
    /// Overwrite an existing checkpoint in --out.
    #[arg(long)]
    force: bool,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    compute: ComputeArgs,
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Train(TrainCmd::Sv2p(a)) => train_sv2p_cmd(a),
        Cmd::Eval(e) => match e {},
    }
}

fn refuse_overwrite(out: &std::path::Path, force: bool) -> Result<()> {
    if out.join(offline::ckpt::META_FILE).exists() && !force {
        bail!(
            "{} already holds a checkpoint; pass --force to overwrite it or choose another --out",
            out.display()
        );
    }
    Ok(())
}

fn train_sv2p_cmd(a: TrainSv2p) -> Result<()> {
    refuse_overwrite(&a.out, a.force)?;
    let threads = bee::set_torch_threads(a.compute.threads);
    let device = bee::select_device(a.compute.device)?;
    let arg: DatasetArg = a.data.dataset.parse()?;
    let reader = arg.open(&a.data.data_dir)?;
    let action_dim = reader.spec().action_dim() as i64;
    let mut cfg = Sv2pConfig::preset(&a.preset, action_dim)
        .with_context(|| format!("unknown --preset '{}': use cpu or paper", a.preset))?;
    if let Some(n) = a.iterations {
        let f = n as f64 / cfg.iterations as f64;
        cfg.phase1 = (cfg.phase1 as f64 * f) as usize;
        cfg.phase2 = (cfg.phase2 as f64 * f) as usize;
        cfg.anneal_end = (cfg.anneal_end as f64 * f) as usize;
        cfg.ss_k = (cfg.ss_k * f).max(1.0);
        cfg.iterations = n;
    }
    if let Some(b) = a.batch {
        cfg.batch = b;
    }
    let seqs = Sequences::load(&reader, &arg.name, cfg.seq_len())?;
    let holdout = a.holdout_episodes.unwrap_or(if seqs.episodes() >= 10 {
        seqs.episodes() / 10
    } else {
        0
    });
    let dref = DatasetRef::of(&arg.name, &reader);
    eprintln!(
        "training SV2P ({} preset) on {}@{}: {} episodes ({} held out), {} windows of {} frames, {} iterations",
        cfg.preset, dref.name, dref.version, seqs.episodes(), holdout, seqs.windows(), cfg.seq_len(), cfg.iterations
    );
    let opts = TrainOptions {
        seed: a.compute.seed,
        progress: !a.quiet,
        device,
        holdout_episodes: holdout,
        threads,
    };
    let trained = train_sv2p(&seqs, &cfg, &opts)?;
    save_sv2p(&a.out, &trained, dref)?;
    let v = trained.validation;
    println!(
        "trained in {:.1} s; validation mse {:.5} vs copy-last-frame {:.5} ({} windows); checkpoint {}",
        trained.info.seconds,
        v.model,
        v.copy_last,
        v.windows,
        a.out.display()
    );
    Ok(())
}
