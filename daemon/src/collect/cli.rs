//! `beed collect`: the command-line arguments made into a run (new, resumed, or one worker's
//! of a job), then the run in the foreground with a progress bar; Ctrl-C finishes the episode
//! in flight and stops.

use super::args::CollectArgs;
use crate::collect::{self, control::RunControl, RunEvent};
use crate::runs::config::{Role, RunConfig};
use crate::runs::{self, RunDir};
use anyhow::{Context, Result};

/// The run config the flags (and `--config`) describe, resolved.
pub fn build_config(a: &CollectArgs, role: Role) -> Result<RunConfig> {
    let mut cfg = match &a.config {
        Some(p) => RunConfig::from_toml(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("in {}", p.display()))?,
        None => RunConfig::default(),
    };
    if let Some(v) = &a.domain {
        cfg.domain = v.clone();
    }
    if let Some(t) = &a.target {
        cfg.sim.blocks.targets = t.iter().map(|s| s.parse_color()).collect::<Result<_>>()?;
    }
    if let Some(v) = &a.method {
        cfg.method = v.parse().map_err(anyhow::Error::msg)?;
    }
    if let Some(v) = &a.preset {
        cfg.preset = toml::Value::String(v.clone())
            .try_into()
            .map_err(|_| anyhow::anyhow!("unknown preset '{v}': use paper or tiny"))?;
    }
    if let Some(v) = a.episodes {
        cfg.episodes = v;
    }
    if let Some(v) = a.seed {
        cfg.seed = v;
    }
    if let Some(v) = &a.dataset {
        cfg.dataset = v.clone();
    }
    if let Some(v) = a.examples {
        cfg.examples = v;
    }
    if let Some(v) = &a.examples_dir {
        cfg.examples_dir = Some(v.clone());
    }
    if let Some(v) = a.example_style {
        cfg.example_style = v;
    }
    if let Some(v) = a.updates {
        cfg.bee
            .insert("updates_per_episode".into(), toml::Value::Integer(v as i64));
    }
    if let Some(v) = &a.run_id {
        cfg.run_id = v.clone();
    }
    if let Some(v) = a.episode_length {
        cfg.episode_length = v;
    }
    if let Some(p) = &a.robot {
        cfg.robot = Some(read_robot(p)?);
    }
    if let Some(l) = &a.learner {
        cfg.learner = Some(l.clone());
    }
    if let Some(k) = a.max_policy_lag {
        cfg.max_policy_lag = k;
    }
    if let Some(v) = a.video {
        cfg.video = v;
    }
    if let Some(k) = a.keep_snapshots {
        cfg.keep_snapshots = k;
    }
    if cfg.role == Role::Learner && role != Role::Learner {
        anyhow::bail!("the config says role = \"learner\": start it with `beed learn`");
    }
    cfg.role = role;
    cfg.resolve_example_set(a.data_dir.local_root())?;
    cfg.resolve(runs::now_unix())?;
    Ok(cfg)
}

/// Reads a robot's TOML config (`--robot`).
pub fn read_robot(p: &std::path::Path) -> Result<robot::RobotConfig> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    robot::RobotConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))
}

trait ParseColor {
    fn parse_color(&self) -> Result<sim::BlockColor>;
}

impl ParseColor for String {
    fn parse_color(&self) -> Result<sim::BlockColor> {
        toml::Value::String(self.trim().to_string())
            .try_into()
            .map_err(|_| anyhow::anyhow!("unknown target '{self}': use pink, green or blue"))
    }
}

/// The worker index of `--worker N|auto`.
fn worker_index(w: &str) -> Result<u64> {
    if w != "auto" {
        return w
            .parse()
            .map_err(|_| anyhow::anyhow!("--worker '{w}' is not a number or 'auto'"));
    }
    for var in ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"] {
        if let Ok(v) = std::env::var(var) {
            return v
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("{var}={v:?} is not a worker index"));
        }
    }
    anyhow::bail!("--worker auto: neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set")
}

/// The run of `--worker`: an existing one to resume (after checking it is the same job's), or
/// a new one.
fn worker_run(a: &CollectArgs, w: &str, role: Role) -> Result<RunDir> {
    let n = worker_index(w)?;
    let Some(job) = &a.run_id else {
        anyhow::bail!("--worker needs --run-id: the job's name, shared by its workers");
    };
    let mut a2 = a.clone();
    a2.run_id = Some(format!("{job}-w{n}"));
    a2.seed = Some(a.seed.unwrap_or(0) + n);
    let cfg = build_config(&a2, role)?;
    let run = RunDir::in_data(&a.data_dir, &cfg.run_id);
    if !run.exists()? {
        return RunDir::create(&a.data_dir, &cfg);
    }
    run.pull()?;
    let old = run.config()?;
    for (what, was, now) in [
        ("domain", &old.domain, &cfg.domain),
        (
            "method",
            &old.method.as_str().to_string(),
            &cfg.method.as_str().to_string(),
        ),
        ("dataset", &old.dataset, &cfg.dataset),
        (
            "role",
            &old.role.as_str().to_string(),
            &cfg.role.as_str().to_string(),
        ),
        ("seed", &old.seed.to_string(), &cfg.seed.to_string()),
        (
            "episodes",
            &old.episodes.to_string(),
            &cfg.episodes.to_string(),
        ),
    ] {
        if was != now {
            anyhow::bail!(
                "run {} exists with {what} = {was}, and this worker asks for {now}: a job name \
                 is reused with other settings; give the job another --run-id",
                cfg.run_id
            );
        }
    }
    tracing::info!(run = %cfg.run_id, "worker {n}: resuming its existing run");
    Ok(run)
}

/// The run the flags name: `--resume`'s, `--worker`'s (new or resumed), or a new one, for a
/// command that runs `role` (`beed collect`, `beed learn`).
pub fn open_run(a: &CollectArgs, role: Role) -> Result<RunDir> {
    Ok(match (&a.resume, &a.worker) {
        (Some(_), Some(_)) => anyhow::bail!("give --resume or --worker, not both"),
        (Some(id), None) => {
            let run = RunDir::in_data(&a.data_dir, id);
            if !run.exists()? {
                anyhow::bail!("no run '{id}' in {}", a.data_dir);
            }
            run.pull()?;
            let cfg = run
                .config()
                .with_context(|| format!("reading run '{id}' in {}", a.data_dir))?;
            if cfg.role != role {
                anyhow::bail!(
                    "run '{id}' is a {}: resume it with `beed {} --resume {id}`",
                    cfg.role.as_str(),
                    cfg.role.command()
                );
            }
            run
        }
        (None, Some(w)) => worker_run(a, w, role)?,
        (None, None) => RunDir::create(&a.data_dir, &build_config(a, role)?)?,
    })
}

/// Runs `beed collect`.
pub fn command(a: CollectArgs) -> Result<()> {
    let run = open_run(&a, Role::Collector)?;
    let cfg = run.config()?;
    let control = std::sync::Arc::new(RunControl::default());
    let c2 = control.clone();
    ctrlc_stop(move || c2.request_stop(collect::control::StopMode::Finish));
    let bar = indicatif::ProgressBar::new(cfg.episodes as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} episodes  {msg}  eta {eta}",
        )
        .expect("template"),
    );
    println!(
        "run {}  ({} on {}, {} episodes) → dataset '{}'",
        cfg.run_id,
        cfg.method.as_str(),
        cfg.domain,
        cfg.episodes,
        cfg.dataset
    );
    let mut on_event = |ev: &RunEvent| match ev {
        RunEvent::Started { episode, .. } => bar.set_position(*episode as u64),
        RunEvent::Episode(r) => {
            bar.set_position(r.episode as u64 + 1);
            let rate = match r.interaction {
                Some(_) => format!("interaction(last 100) {:.2}", r.interaction_rate_100),
                None => "robot".to_string(),
            };
            bar.set_message(format!(
                "{rate}  plan {:.1}s step {:.1}s train {:.1}s",
                r.plan_s, r.step_s, r.train_s
            ));
        }
        RunEvent::Version {
            version,
            new_episodes,
        } => bar.println(format!(
            "cut dataset version {version} (+{new_episodes} episodes)"
        )),
    };
    let state = collect::run(&a.data_dir, &run, &control, &mut on_event).map_err(|e| {
        if disk_full(&e) {
            e.context(format!(
                "the disk under {} is full (nothing published is damaged): free some space, then resume with `beed collect --data-dir {} --resume {}`",
                a.data_dir, a.data_dir, cfg.run_id
            ))
        } else {
            e
        }
    })?;
    bar.finish();
    println!(
        "run {}: {:?}, {} of {} episodes, dataset '{}' version {}\n  metrics: {}\n  plots:   {} {}",
        state.run_id,
        state.status,
        state.episodes_done,
        state.episodes_total,
        state.dataset,
        state.last_version.as_deref().unwrap_or("-"),
        run.metrics_csv().display(),
        run.plot().display(),
        run.losses_plot().display()
    );
    if state.status == runs::RunStatus::Paused {
        anyhow::bail!(
            "{}\n  resume with: beed collect --data-dir {} --resume {}",
            state.error.as_deref().unwrap_or("paused"),
            a.data_dir,
            state.run_id
        );
    }
    Ok(())
}

/// Whether an error comes from a full disk (ENOSPC, or a quota: EDQUOT).
fn disk_full(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| matches!(io.raw_os_error(), Some(28 | 122)))
    }) || {
        // Library errors that carry the OS error as text.
        let text = format!("{e:#}");
        text.contains("os error 28") || text.contains("StorageFull")
    }
}

/// Calls `f` on the first SIGINT/SIGTERM; a second one exits at once.
pub(crate) fn ctrlc_stop(f: impl Fn() + Send + 'static) {
    let mut signals = signal_hook::iterator::Signals::new([
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
    ])
    .expect("signal handler");
    std::thread::spawn(move || {
        let mut n = 0;
        for _ in signals.forever() {
            n += 1;
            if n > 1 {
                std::process::exit(130);
            }
            eprintln!("stopping after the episode in flight (press Ctrl-C again to quit now)");
            f();
        }
    });
}
