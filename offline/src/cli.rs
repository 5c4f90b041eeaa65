//! The command line: argument definitions and the thin glue from flags to the library.

use anyhow::{bail, Context, Result};
use bee::{DeviceKind, Precision};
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
    /// Train the reward classifier (success logit of a 64×64 frame), from PNG folders or from
    /// dataset frames labelled by a sim task's success predicate.
    Reward(TrainReward),
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Visual-foresight control on a sim downstream task: CEM over SV2P rollouts, success rate
    /// over N trials with a Wilson 95% interval, as foresight.md and foresight.csv.
    Foresight(EvalForesight),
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

#[derive(Args)]
struct EvalForesight {
    /// SV2P checkpoint folder(s) from `train sv2p`; repeat to compare several in one table.
    #[arg(long, required = true)]
    model: Vec<PathBuf>,
    /// Downstream task: open-drawer, blue-block-right, green-block-left, door-5, door-3.
    #[arg(long)]
    task: String,
    /// Trials per model (paper: 1000).
    #[arg(long, default_value_t = 20)]
    trials: usize,
    /// Planning cost: pixel (mean squared distance of the predicted last frame to the goal
    /// image) or reward (the --reward classifier's success logit).
    #[arg(long, default_value = "pixel")]
    cost: String,
    /// Reward classifier checkpoint folder (for --cost reward).
    #[arg(long)]
    reward: Option<PathBuf>,
    /// Also run the same number of trials with uniformly random actions (a baseline row).
    #[arg(long)]
    random_baseline: bool,
    /// Sequences CEM samples per iteration (paper: 200).
    #[arg(long, default_value_t = 200)]
    samples: usize,
    /// CEM iterations (paper: 2).
    #[arg(long, default_value_t = 2)]
    iterations: usize,
    /// Elites CEM refits to (paper: 40).
    #[arg(long, default_value_t = 40)]
    elites: usize,
    /// Actions planned and executed per plan (paper: 10).
    #[arg(long, default_value_t = 10)]
    horizon: usize,
    /// Plans per trial (paper: 5, so 50-step trials).
    #[arg(long, default_value_t = 5)]
    replans: usize,
    /// Allow a model trained on another domain's data than the task's.
    #[arg(long)]
    allow_domain_mismatch: bool,
    /// Folder for foresight.md, foresight.csv and trials.csv. Each trial is appended to
    /// trials.csv as it ends, so the same command run again after an interruption keeps the
    /// finished trials and runs the rest (a larger --trials extends the evaluation); other
    /// settings need another folder.
    #[arg(long, default_value = "foresight")]
    out: PathBuf,
    /// libtorch threads (0 = every core).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// What the models' convolutions compute in: fp32, bf16 or auto (as for training; any
    /// checkpoint loads into either).
    #[arg(long, default_value = "fp32")]
    precision: Precision,
    /// Seed of trial t is seed + t (CEM samples and latents).
    #[arg(long, default_value_t = 0)]
    seed: u64,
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
        Cmd::Eval(EvalCmd::Foresight(a)) => foresight_cmd(a),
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

/// The random-actions baseline's policy label.
const RANDOM_ACTIONS: &str = "random actions";

fn foresight_cmd(a: EvalForesight) -> Result<()> {
    use offline::foresight::{
        csv, markdown, run_trial, Cost, EvalRow, ForesightConfig, Policy, SimTrial, TrialEnv,
        TrialResult,
    };
    use offline::train::load_sv2p;
    use offline::trial_log::{TrialLog, TrialSettings};
    bee::set_torch_threads(a.threads);
    let kind = resolve(a.precision, DeviceKind::Cpu).kind();
    let task = sim::DownstreamTask::by_name(&a.task)?;
    let cfg = ForesightConfig {
        cem: bee::planner::cem::CemConfig {
            samples: a.samples,
            horizon: a.horizon,
            iterations: a.iterations,
            elites: a.elites,
            pick: bee::planner::cem::Pick::Best,
        },
        replans: a.replans,
    };
    if a.trials == 0 || a.samples == 0 || a.horizon == 0 || a.replans == 0 {
        bail!("--trials, --samples, --horizon and --replans must be ≥ 1");
    }
    let reward = match (a.cost.as_str(), &a.reward) {
        ("pixel", None) => None,
        ("pixel", Some(_)) => bail!("--reward is only used with --cost reward"),
        ("reward", Some(r)) => Some(offline::reward::load_reward(r, tch::Device::Cpu, kind)?),
        ("reward", None) => {
            bail!("--cost reward needs --reward CKPT (from `bee-offline train reward`)")
        }
        (c, _) => bail!("unknown --cost '{c}': use pixel or reward"),
    };
    // Load every model first, so that a bad checkpoint fails before any trial runs.
    let mut models = Vec::new();
    for m in &a.model {
        let (model, vs, meta) = load_sv2p(m, tch::Device::Cpu, kind)?;
        if let Some(d) = meta.dataset.as_ref().and_then(|d| d.domain.as_deref()) {
            if d != task.domain && !a.allow_domain_mismatch {
                bail!(
                    "{} was trained on {d} data but task {} runs in the {} domain (pass \
                     --allow-domain-mismatch to evaluate it anyway)",
                    m.display(),
                    task.name,
                    task.domain
                );
            }
        }
        if meta.config.action_dim != sim::env::ACTION_DIM as i64 {
            bail!(
                "{} takes {}-D actions; the sim's are {}-D",
                m.display(),
                meta.config.action_dim,
                sim::env::ACTION_DIM
            );
        }
        models.push((m.clone(), model, vs, meta));
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let weights_sha = |dir: &std::path::Path| -> Result<String> {
        let p = dir.join(offline::ckpt::WEIGHTS_FILE);
        Ok(schema::fsutil::sha256_file(&p)
            .with_context(|| format!("hashing {}", p.display()))?
            .0)
    };
    let mut policies = Vec::new();
    for (path, ..) in &models {
        policies.push((path.display().to_string(), Some(weights_sha(path)?)));
    }
    if a.random_baseline {
        policies.push((RANDOM_ACTIONS.to_string(), None));
    }
    let settings = TrialSettings {
        task: task.name.to_string(),
        cost: a.cost.clone(),
        reward_sha256: a.reward.as_deref().map(weights_sha).transpose()?,
        planner: cfg.clone(),
        precision: format!("{kind:?}"),
        threads: a.threads,
        seed: a.seed,
        policies,
    };
    let mut log = TrialLog::open(&a.out, &settings)?;
    if !log.is_empty() {
        println!(
            "resuming: {} trials already in {}",
            log.len(),
            a.out.join(offline::trial_log::CSV_FILE).display()
        );
    }
    let mut env = SimTrial::new(task.clone(), &sim::SimConfig::default())?;
    let (goal_image, side) = (env.goal.clone(), env.image_size());
    let mut rows = Vec::new();
    let total = (a.trials * (models.len() + a.random_baseline as usize)) as u64;
    let bar = offline::train::progress_bar(true, total);
    // Every trial of one policy: those in the log from an earlier, interrupted run are kept.
    let mut trials = |label: &str, policy: &Policy| -> Result<Vec<TrialResult>> {
        let mut results: Vec<TrialResult> = Vec::new();
        for t in 0..a.trials {
            let r = match log.finished(label, t) {
                Some(r) => r.clone(),
                None => {
                    let r = run_trial(&mut env, policy, &cfg, t, a.seed + t as u64)?;
                    log.append(label, &r)?;
                    r
                }
            };
            results.push(r);
            let k = results.iter().filter(|r| r.success).count();
            bar.set_message(format!("{label}: {k}/{} solved", results.len()));
            bar.inc(1);
        }
        Ok(results)
    };
    for (path, model, _vs, meta) in &models {
        let goal = offline::data::resize(
            &bee::models::images_to_tensor(&goal_image, 1, side, side, tch::Device::Cpu),
            model.cfg.image_size,
        )
        .squeeze_dim(0);
        let cost = match &reward {
            Some((net, _, _)) => Cost::Reward(net),
            None => Cost::Pixel(goal),
        };
        let label = path.display().to_string();
        let results = trials(&label, &Policy::Foresight { model, cost })?;
        let ds = meta
            .dataset
            .as_ref()
            .map(|d| format!("{}@{}", d.name, d.version))
            .unwrap_or_default();
        rows.push(EvalRow::new(&label, &ds, task.name, &a.cost, &results));
    }
    if a.random_baseline {
        let results = trials(RANDOM_ACTIONS, &Policy::Random)?;
        rows.push(EvalRow::new(RANDOM_ACTIONS, "-", task.name, "-", &results));
    }
    bar.finish_and_clear();
    let md = markdown(&rows);
    let write = |name: &str, text: &str| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    write("foresight.md", &md)?;
    write("foresight.csv", &csv(&rows))?;
    log.finish()?;
    print!("{md}");
    println!(
        "tables: {}/foresight.md, foresight.csv, trials.csv",
        a.out.display()
    );
    Ok(())
}
