//! The command line: argument definitions and the thin glue from flags to the library.

use anyhow::{bail, Context, Result};
use bee::{DeviceKind, Precision};
use clap::{Args, Parser, Subcommand};
use offline::data::{DatasetArg, DatasetRef, Sequences};
use offline::models::sv2p::Sv2pConfig;
use offline::train::{save_sv2p, train_sv2p, TrainOptions};
use std::path::PathBuf;

mod foresight;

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
    /// Train the reward classifier (success logit of a 64×64 frame), from PNG folders or from
    /// dataset frames labelled by a sim task's success predicate.
    Reward(TrainReward),
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Visual-foresight control on a sim downstream task: CEM over SV2P rollouts, success rate
    /// over N trials with a Wilson 95% interval, as foresight.md and foresight.csv.
    Foresight(foresight::EvalForesight),
}

#[derive(Args)]
struct TrainReward {
    /// Folder of positive (task solved) 64×64 RGB PNGs; needs --negatives.
    #[arg(long, requires = "negatives", conflicts_with_all = ["dataset", "task"])]
    positives: Option<PathBuf>,
    /// Folder of negative 64×64 RGB PNGs; needs --positives.
    #[arg(long, requires = "positives")]
    negatives: Option<PathBuf>,
    /// Data folder of --dataset.
    #[arg(long, default_value = "data")]
    data_dir: PathBuf,
    /// Label the frames of this dataset version (NAME or NAME@vN) with --task's success
    /// predicate, judged on the recorded environment state from each episode's first frame.
    #[arg(long, requires = "task")]
    dataset: Option<String>,
    /// Downstream task whose predicate labels the frames: open-drawer, blue-block-right,
    /// green-block-left, door-5, door-3.
    #[arg(long)]
    task: Option<String>,
    /// At most this many frames of the dataset, evenly spaced.
    #[arg(long, default_value_t = 20_000)]
    max_frames: usize,
    /// Training iterations (balanced batches).
    #[arg(long, default_value_t = 600)]
    iterations: usize,
    /// Checkpoint folder to write (model.safetensors, model.json, loss.csv, loss.png).
    #[arg(long)]
    out: PathBuf,
    /// Overwrite an existing checkpoint in --out.
    #[arg(long)]
    force: bool,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    compute: ComputeArgs,
}

/// Where the data is and which version to read.
#[derive(Args)]
struct DataArgs {
    /// Data folder that holds datasets/<name>/ (the --data-dir of `beed collect`), or
    /// s3://bucket/prefix (the version is pulled into ~/.cache/beed/pulled/ first).
    #[arg(long, default_value = "data")]
    data_dir: PathBuf,
    /// Dataset and version: NAME (the CURRENT version) or NAME@vN, e.g. drawer-bee@v3
    /// (v3 and v000003 are the same version); or the path of a version folder made by
    /// `beed pull` (then --data-dir is not used). Repeat it to train on the union, e.g. a
    /// method's three seeds plus a random dataset of half their episodes (the paper's recipe);
    /// each contributes its last episodes to the validation split, in proportion to its size.
    #[arg(long, required = true)]
    dataset: Vec<String>,
}

/// How to compute.
#[derive(Args)]
struct ComputeArgs {
    /// libtorch threads (0 = every core). Default 1 leaves the machine to other work.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Device: cpu or cuda (cuda needs a GPU build of libtorch).
    #[arg(long, default_value = "cpu")]
    device: DeviceKind,
    /// What the convolutions compute in: fp32, bf16 (bfloat16 over fp32 master weights, AMX
    /// where the CPU has it; falls back to fp32 with a warning where it has no native bf16) or
    /// auto (bf16 where native). The checkpoint holds fp32 weights either way.
    #[arg(long, default_value = "fp32")]
    precision: Precision,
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
        Cmd::Train(TrainCmd::Reward(a)) => train_reward_cmd(a),
        Cmd::Eval(EvalCmd::Foresight(a)) => foresight::run(a),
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

/// The precision to train in on this machine, with a warning where bf16 falls back.
fn resolve(precision: Precision, device: DeviceKind) -> Precision {
    let r = bee::resolve_precision(precision, device, bee::cpu_has_bf16());
    if let Some(w) = r.warning {
        eprintln!("warning: {w}");
    }
    r.precision
}

fn train_sv2p_cmd(a: TrainSv2p) -> Result<()> {
    refuse_overwrite(&a.out, a.force)?;
    let threads = bee::set_torch_threads(a.compute.threads);
    let device = bee::select_device(a.compute.device)?;
    let mut readers = Vec::new();
    for d in &a.data.dataset {
        let arg: DatasetArg = d.parse()?;
        let reader = arg.open(&a.data.data_dir)?;
        readers.push((arg.name, reader));
    }
    let action_dim = readers[0].1.spec().action_dim() as i64;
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
    let mut seqs: Option<Sequences> = None;
    let mut refs = Vec::new();
    for (name, reader) in &readers {
        let part = Sequences::load(reader, name, cfg.seq_len())?;
        match seqs.as_mut() {
            None => seqs = Some(part),
            Some(s) => s.append(part, name)?,
        }
        refs.push(DatasetRef::of(name, reader));
    }
    let seqs = seqs.expect("clap requires one --dataset");
    let domains: std::collections::BTreeSet<_> = refs.iter().map(|r| &r.domain).collect();
    if domains.len() > 1 {
        bail!("the datasets come from different domains ({domains:?}): train one model per domain");
    }
    let holdout = a.holdout_episodes.unwrap_or(if seqs.episodes() >= 10 {
        seqs.episodes() / 10
    } else {
        0
    });
    let names: Vec<String> = refs
        .iter()
        .map(|r| format!("{}@{}", r.name, r.version))
        .collect();
    eprintln!(
        "training SV2P ({} preset) on {}: {} episodes ({:?} per dataset, {} held out), {} windows of {} frames, {} iterations",
        cfg.preset, names.join(" + "), seqs.episodes(), seqs.parts(), holdout, seqs.windows(), cfg.seq_len(), cfg.iterations
    );
    let opts = TrainOptions {
        seed: a.compute.seed,
        progress: !a.quiet,
        device,
        holdout_episodes: holdout,
        threads,
        precision: resolve(a.compute.precision, a.compute.device),
    };
    let trained = train_sv2p(&seqs, &cfg, &opts)?;
    save_sv2p(&a.out, &trained, refs)?;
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

fn train_reward_cmd(a: TrainReward) -> Result<()> {
    use offline::reward::{from_dataset, from_folders, save_reward, train_reward, RewardConfig};
    refuse_overwrite(&a.out, a.force)?;
    let threads = bee::set_torch_threads(a.compute.threads);
    let device = bee::select_device(a.compute.device)?;
    let (set, dref) = match (&a.positives, &a.negatives, &a.dataset, &a.task) {
        (Some(p), Some(n), None, _) => (from_folders(p, n)?, None),
        (None, None, Some(d), Some(t)) => {
            let arg: DatasetArg = d.parse()?;
            let r = arg.open(&a.data_dir)?;
            let task = sim::DownstreamTask::by_name(t)?;
            (
                from_dataset(&r, &arg.name, &task, a.max_frames)?,
                Some(DatasetRef::of(&arg.name, &r)),
            )
        }
        _ => {
            bail!("give either --positives DIR --negatives DIR, or --dataset NAME[@vN] --task TASK")
        }
    };
    let (p, n) = set.counts();
    eprintln!(
        "training the reward classifier on {p} positives and {n} negatives ({})",
        set.description
    );
    let cfg = RewardConfig {
        iterations: a.iterations,
        ..Default::default()
    };
    let precision = resolve(a.compute.precision, a.compute.device);
    let t = train_reward(
        &set,
        &cfg,
        a.compute.seed,
        device,
        !a.quiet,
        threads,
        precision,
    )?;
    save_reward(&a.out, &t, &cfg, &set, dref)?;
    println!(
        "trained in {:.1} s; balanced accuracy on every 10th frame of each class (held out) {:.3}; checkpoint {}",
        t.info.seconds,
        t.heldout_accuracy,
        a.out.display()
    );
    Ok(())
}
