//! The `beed` command line: `serve`, `collect`, `doctor`, `bench`, `compare`, `fake-bridge`.

use anyhow::{Context, Result};
mod args;

use args::{BenchCommand, Cli, CollectArgs, Command, FakeBridgeArgs};
use clap::Parser;
use daemon::collect::{self, control::RunControl, RunEvent};
use daemon::runs::config::RunConfig;
use daemon::runs::{self, RunDir};
use std::process::ExitCode;

fn build_config(a: &CollectArgs) -> Result<RunConfig> {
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
    cfg.resolve_example_set(a.data_dir.local_root())?;
    cfg.resolve(runs::now_unix())?;
    Ok(cfg)
}

fn pull_cmd(
    source: &str,
    dataset: &str,
    dir: &std::path::Path,
    token_file: Option<&std::path::Path>,
    quiet: bool,
) -> Result<()> {
    use daemon::tools::pull;
    // The daemon's own token file format, read as `beed serve` reads it.
    let token = token_file
        .map(daemon::serve::server::read_token)
        .transpose()?
        .map(|t| t.to_string());
    let src = pull::Source::parse(source, token)?;
    let (name, v) = pull::parse_dataset(dataset)?;
    let r = pull::pull(&src, &name, v, dir, !quiet)?;
    println!(
        "pulled {name}@{}: {} files fetched ({} bytes), {} already in place; {}",
        r.version,
        r.fetched.len(),
        r.bytes,
        r.kept,
        dir.display()
    );
    if !r.unlisted.is_empty() {
        println!(
            "left alone, not in the manifest ({}): {}",
            r.unlisted.len(),
            r.unlisted.join(", ")
        );
    }
    Ok(())
}

fn cut_cmd(data_dir: &schema::store::Location, dataset: &str) -> Result<()> {
    let info = schema::WriterInfo::new("beed cut", env!("CARGO_PKG_VERSION"));
    let mut w = schema::Dataset::open_existing(data_dir.open()?, dataset, info)
        .with_context(|| format!("opening dataset '{dataset}' in {data_dir}"))?;
    // Opening already publishes what is pending (recovery); this cut catches the rest.
    let cut = w.cut_version(schema::Provenance {
        reason: "beed cut".into(),
        ..Default::default()
    })?;
    println!(
        "{dataset}@{} holds {} episodes (every committed episode)",
        cut.version,
        w.published_episodes()
    );
    Ok(())
}

fn verify_cmd(data_dir: &schema::store::Location, dataset: &str) -> Result<()> {
    let (name, v) = daemon::tools::pull::parse_dataset(dataset)?;
    let checks = daemon::tools::verify::verify(data_dir, &name, v)?;
    let mut bad = 0;
    for c in &checks {
        if c.problems.is_empty() {
            println!(
                "{name}@{}: ok ({} files, {} bytes)",
                c.version, c.files, c.bytes
            );
        } else {
            bad += 1;
            println!("{name}@{}: {} bad file(s)", c.version, c.problems.len());
            for p in &c.problems {
                println!("  {p}");
            }
        }
    }
    if checks.is_empty() {
        println!("{name}: no published version");
    }
    if bad > 0 {
        anyhow::bail!(
            "{bad} of {} version(s) of '{name}' failed verification",
            checks.len()
        );
    }
    Ok(())
}

fn read_robot(p: &std::path::Path) -> Result<robot::RobotConfig> {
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
fn worker_run(a: &CollectArgs, w: &str) -> Result<RunDir> {
    let n = worker_index(w)?;
    let Some(job) = &a.run_id else {
        anyhow::bail!("--worker needs --run-id: the job's name, shared by its workers");
    };
    let mut a2 = a.clone();
    a2.run_id = Some(format!("{job}-w{n}"));
    a2.seed = Some(a.seed.unwrap_or(0) + n);
    let cfg = build_config(&a2)?;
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

fn collect_cmd(a: CollectArgs) -> Result<()> {
    let run = match (&a.resume, &a.worker) {
        (Some(_), Some(_)) => anyhow::bail!("give --resume or --worker, not both"),
        (Some(id), None) => {
            let run = RunDir::in_data(&a.data_dir, id);
            if !run.exists()? {
                anyhow::bail!("no run '{id}' in {}", a.data_dir);
            }
            run.pull()?;
            run.config()
                .with_context(|| format!("reading run '{id}' in {}", a.data_dir))?;
            run
        }
        (None, Some(w)) => worker_run(&a, w)?,
        (None, None) => RunDir::create(&a.data_dir, &build_config(&a)?)?,
    };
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

fn fake_bridge_cmd(a: FakeBridgeArgs) -> Result<()> {
    use robot::fake::{FakeBridge, FakeConfig, Faults};
    let faults = Faults::parse(&a.faults).map_err(anyhow::Error::msg)?;
    let cfg = FakeConfig {
        listen: a.listen,
        hz: a.hz,
        faults,
        exit_process: true,
        ..FakeConfig::default()
    };
    if a.examples > 0 {
        let n = robot::fake::write_examples(&cfg, a.examples, &a.examples_out)?;
        println!("wrote {n} example photos to {}", a.examples_out.display());
        return Ok(());
    }
    let bridge = FakeBridge::spawn(cfg)?;
    eprintln!("fake bridge: listening on {}", bridge.addr);
    bridge.wait();
    Ok(())
}

/// Calls `f` on the first SIGINT/SIGTERM; a second one exits at once.
fn ctrlc_stop(f: impl Fn() + Send + 'static) {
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

fn main() -> ExitCode {
    bee::ensure_bounded_omp_spin();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Pull {
            source,
            dataset,
            dir,
            token_file,
            quiet,
        } => pull_cmd(&source, &dataset, &dir, token_file.as_deref(), quiet),
        Command::Verify { data_dir, dataset } => verify_cmd(&data_dir, &dataset),
        Command::Cut { data_dir, dataset } => cut_cmd(&data_dir, &dataset),
        Command::Doctor { out, robot } => {
            let robot = match robot.map(|p| read_robot(&p)).transpose() {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    return ExitCode::FAILURE;
                }
            };
            return daemon::tools::doctor::run(&out, robot.as_ref());
        }
        Command::Collect(a) => collect_cmd(*a),
        Command::Serve(a) => daemon::serve::server::serve(daemon::serve::server::ServeOptions {
            data_dir: a.data_dir,
            listen: a.listen,
            token_file: a.token_file,
            config: a.config,
        }),
        Command::Compare {
            data_dir,
            out,
            group_by,
            runs,
        } => daemon::tools::compare::compare(&data_dir, &runs, &out, group_by).map(|r| {
            print!("{}", daemon::tools::compare::markdown(&r));
            for f in &r.figures {
                println!("plot: {}", f.display());
            }
        }),
        Command::Bench {
            what:
                BenchCommand::Episode {
                    threads,
                    episodes,
                    precision,
                    method,
                    sequential,
                    compare,
                },
        } => daemon::tools::bench::episode(daemon::tools::bench::EpisodeBench {
            threads,
            episodes,
            precision,
            method,
            pipeline: !sequential,
            compare,
        }),
        Command::Bench {
            what: BenchCommand::Bridge { bridge, steps, hz },
        } => daemon::tools::bench::bridge(bridge.as_deref(), steps, hz),
        Command::FakeBridge(a) => fake_bridge_cmd(a),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
