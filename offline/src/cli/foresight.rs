//! `bee-offline eval foresight`: visual-foresight trials of SV2P models on a sim downstream
//! task, recorded trial by trial (`offline::trial_log`) so that an interrupted evaluation resumes.

use anyhow::{bail, Context, Result};
use bee::{DeviceKind, Precision};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub(super) struct EvalForesight {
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

/// The random-actions baseline's policy label.
const RANDOM_ACTIONS: &str = "random actions";

/// Runs the evaluation and writes its tables.
pub(super) fn run(a: EvalForesight) -> Result<()> {
    use offline::foresight::{
        csv, markdown, run_trial, Cost, EvalRow, ForesightConfig, Policy, SimTrial, TrialEnv,
        TrialResult,
    };
    use offline::train::load_sv2p;
    use offline::trial_log::{TrialLog, TrialSettings};
    bee::set_torch_threads(a.threads);
    let kind = super::resolve(a.precision, DeviceKind::Cpu).kind();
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
        // Every dataset the model was trained on (a union names all of them).
        let ds = (meta.dataset.iter().chain(&meta.more_datasets))
            .map(|d| format!("{}@{}", d.name, d.version))
            .collect::<Vec<_>>()
            .join(" + ");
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
