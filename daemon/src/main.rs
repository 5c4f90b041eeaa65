//! The `beed` command line: `serve`, `collect`, `doctor`, `bench`, `compare`, `fake-bridge`.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use daemon::collect::{self, config::RunConfig, control::RunControl, RunEvent};
use daemon::runs::{self, RunDir};
use std::path::PathBuf;
use std::process::ExitCode;

/// beed: collect robot exploration data with BEE (Batch Exploration with Examples) into
/// versioned LeRobot-compatible datasets.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the HTTP API: start, watch and stop runs; pull datasets (see the README).
    ///
    /// Prints `beed serve: listening on http://ADDR` once bound. SIGTERM or Ctrl-C stops every
    /// run after its episode in flight (a second one abandons it), then exits.
    Serve(ServeArgs),
    /// Run one collection run in the foreground, with a progress bar.
    ///
    /// Episodes are committed to DATA_DIR/datasets/<dataset>/ as they finish (a version is cut
    /// every `version_every` episodes and at the end); models, metrics.csv and interaction.png go
    /// to DATA_DIR/runs/<run-id>/. Ctrl-C stops after the episode in flight; `--resume <run-id>`
    /// continues a stopped or interrupted run.
    #[command(after_help = COLLECT_AFTER_HELP)]
    Collect(Box<CollectArgs>),
    /// Check the installation: libtorch (and CUDA), headless MuJoCo rendering, versions, paths.
    ///
    /// Every failed check prints how to fix it; the exit code is non-zero if any check failed.
    Doctor {
        /// Folder for the rendered check frame (doctor-frame.png).
        #[arg(long, default_value = "data/doctor")]
        out: PathBuf,
        /// Also check this robot config's bridge and camera (commands nothing).
        #[arg(long, value_name = "PANDA_TOML")]
        robot: Option<PathBuf>,
    },
    /// Compare runs: per domain, the paper's interaction figure and the loss curves, plus a table
    /// of final rates.
    ///
    /// RUN is a run id in --data-dir or a run folder by path (any folder with metrics.csv and
    /// config.toml, e.g. docs/results/interaction/blocks/bee-s0). Writes OUT/<domain>.png (each
    /// group's interaction rate over the last 100 episodes; the mean over seeds with a
    /// standard-error band) and OUT/<domain>-losses.png, and prints each run's final rate with
    /// its 95% Wilson interval and each group's mean ± standard error over seeds.
    Compare {
        /// Data folder holding the runs named by id.
        #[arg(long, default_value = "data", value_parser = daemon::location::parse_data_dir)]
        data_dir: PathBuf,
        /// Folder for the PNGs.
        #[arg(long, default_value = "comparison")]
        out: PathBuf,
        /// `name`: runs whose names differ only by a -s<seed> suffix form one group (mean over
        /// seeds); `run` (default): every run alone.
        #[arg(long, default_value = "run")]
        group_by: daemon::tools::compare::GroupBy,
        /// Runs to compare (ids or folders).
        #[arg(required = true)]
        runs: Vec<String>,
    },
    /// Download one dataset version into DIR, checked file by file against its manifest.
    ///
    /// SOURCE is a daemon's base URL (http://HOST:PORT, as `beed serve` prints it), a local
    /// data folder, or s3://bucket/prefix (endpoint and credentials from AWS_ENDPOINT_URL,
    /// AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ALLOW_HTTP). DIR becomes a LeRobot root with the version's manifest.json (give it to
    /// `LeRobotDataset(root=DIR)` or `bee-offline train --version-dir DIR`). An interrupted pull
    /// resumes; files with wrong bytes are fetched again; files the manifest does not list are
    /// left alone and reported.
    Pull {
        /// http://HOST:PORT of a `beed serve`, a data folder, or s3://bucket/prefix.
        source: String,
        /// NAME (its CURRENT version) or NAME@vN.
        dataset: String,
        /// Destination folder.
        dir: PathBuf,
        /// File holding the daemon's bearer token (needed with token_protects_reads).
        #[arg(long)]
        token_file: Option<PathBuf>,
        /// Hide the progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Publish everything committed to a dataset (by any writer) as a new version, and print it.
    ///
    /// For launchers that run many `beed collect --worker` processes: after they end, one cut
    /// makes sure the last version holds every committed episode.
    Cut {
        /// Data location (datasets/ lives under it): a folder or s3://bucket/prefix.
        #[arg(value_parser = daemon::location::parse_location)]
        data_dir: schema::store::Location,
        /// Dataset name.
        dataset: String,
    },
    /// Check a dataset's versions against their manifests: every file's size and sha256.
    ///
    /// Names every bad file; the exit code is non-zero if any version fails.
    Verify {
        /// Data location (datasets/ lives under it): a folder or s3://bucket/prefix.
        #[arg(value_parser = daemon::location::parse_location)]
        data_dir: schema::store::Location,
        /// NAME (every version) or NAME@vN (that one).
        dataset: String,
    },
    /// Benchmarks that print their figures (never run in CI).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// A fake Panda bridge: speaks the real bridge protocol, backed by the MuJoCo drawer scene.
    ///
    /// For trying `beed collect --robot` without an arm, and for tests. It runs simulated time
    /// (one control period per command) and can inject faults. Prints
    /// `fake bridge: listening on ADDR` once it accepts connections.
    FakeBridge(FakeBridgeArgs),
}

#[derive(Args)]
struct FakeBridgeArgs {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: std::net::SocketAddr,
    /// Control rate in Hz (must match the robot config's control_hz).
    #[arg(long, default_value_t = 10)]
    hz: u32,
    /// Faults, name=value: latency_ms=30, drop_every=7, reflex_at=20,45, user_stop_at=150,
    /// gripper_stall_at=12, gripper_stall_steps=3, freeze_camera_at=40, exit_at=120. Counts are
    /// applied Step commands, from 1.
    #[arg(long = "fault", value_name = "NAME=VALUE")]
    faults: Vec<String>,
    /// Write this many example photos (renders of the scene's example states, at the camera's
    /// capture size) into --examples-out and exit.
    #[arg(long, default_value_t = 0)]
    examples: usize,
    /// Folder for --examples.
    #[arg(long, default_value = "data/fake-robot-examples")]
    examples_out: PathBuf,
}

/// `beed collect --help`'s closing text: the released code's variants, set in run.toml.
const COLLECT_AFTER_HELP: &str = r#"The authors' released code differs from the paper's text in places; each difference is an option
(defaults: the paper's). Set them in the run.toml given with --config (README, "run.toml"):
  [bee] smm_variant = "released"         SMM as released: density VAEs never train (swapped
                                         optimizers), reward 1000·SE_goal − SE_density
  [bee] discriminator_loss = "released"  clean BCE + 0.1 × output-consistency mixup, summed
                                         over the ensemble (refused together with mixup_weight)
  [bee] latent_input = "sample"          reward models train on and score posterior samples
                                         (planning still starts from the posterior mean)
  [bee] vae_loss = "released"            per-pixel mean error + β·per-dimension mean KL,
                                         reconstructing the uncropped frame
  [bee] smm_example_weight = W           weight of log p* (paper 1; released variant 1000)
  [bee] vae_lr = R                       the VAE's own Adam rate (not a released variant: at the
                                         paper's lr = 1e-3 the encoder died on the door)
  example_style = "released"             or --example-style released: the sim's examples as the
                                         released generator makes them (blocks moved in ±0.2 m,
                                         drawer open 5–14 cm); no effect with --examples-dir
  [bee] discriminator_schedule = "every_update"
                                         discriminators step in each of the U updates
  [bee] dynamics = "mlp"                 the released BEE's MLP dynamics"#;

#[derive(Args, Clone)]
struct CollectArgs {
    /// Data location (datasets/ and runs/ live under it): a folder, or s3://bucket/prefix
    /// (endpoint and credentials from AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID,
    /// AWS_SECRET_ACCESS_KEY, AWS_REGION, AWS_ALLOW_HTTP; run folders are then mirrored to the
    /// bucket from a working copy under ~/.cache/beed/s3/).
    #[arg(long, default_value = "data", value_parser = daemon::location::parse_dir_or_bucket)]
    data_dir: daemon::location::DataDir,
    /// A run.toml with any of the fields below (flags given here override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue the run with this id from its last checkpoint (other flags are ignored).
    #[arg(long, value_name = "RUN_ID")]
    resume: Option<String>,
    /// Domain: blocks, door or drawer.
    #[arg(long)]
    domain: Option<String>,
    /// Target block(s) of the blocks domain: pink, green, blue, or two comma-separated.
    #[arg(long, value_delimiter = ',')]
    target: Option<Vec<String>>,
    /// Exploration method: bee, disagreement, smm or random.
    #[arg(long)]
    method: Option<String>,
    /// Preset of model sizes and schedule: paper (default) or tiny (tests and demos).
    #[arg(long)]
    preset: Option<String>,
    /// Episodes to collect (paper: 300+ in sim for the interaction figure).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed of everything that can be seeded.
    #[arg(long)]
    seed: Option<u64>,
    /// Dataset name under DATA_DIR/datasets/ (default <domain>-<method>).
    #[arg(long)]
    dataset: Option<String>,
    /// Number of generated example images (paper: 100).
    #[arg(long)]
    examples: Option<usize>,
    /// Use the PNG files in this folder as examples instead of generating them.
    #[arg(long)]
    examples_dir: Option<PathBuf>,
    /// Generator of the sim's examples: paper (default, the appendix) or released (the authors'
    /// code: the target block moved anywhere in ±0.2 m, the drawer open 5–14 cm).
    #[arg(long)]
    example_style: Option<sim::examples::ExampleStyle>,
    /// Model updates after each episode (paper: 20).
    #[arg(long)]
    updates: Option<usize>,
    /// Control steps per episode (paper: 50 in sim, 100 on the real robot).
    #[arg(long)]
    episode_length: Option<usize>,
    /// Collect on a real robot: a TOML file with the robot settings (a bare table or a
    /// [robot] section: bridge address, limits, workspace box, camera). Needs --examples-dir.
    #[arg(long, value_name = "PANDA_TOML")]
    robot: Option<PathBuf>,
    /// Run id (default: <unix time>-<domain>-<method>-s<seed>).
    #[arg(long)]
    run_id: Option<String>,
    /// Worker N of a job (a Ray task, a Kubernetes Indexed Job, a Slurm array): the run id is
    /// <run-id>-w<N>, the seed is --seed + N, --episodes is per worker, and started again with
    /// the same arguments it resumes that run instead of refusing it. `auto` reads
    /// JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID. Needs --run-id (the job's name).
    #[arg(long, value_name = "N|auto")]
    worker: Option<String>,
}

#[derive(Args)]
struct ServeArgs {
    /// Data location: a folder (datasets/, runs/ and example-sets/ live under it), or
    /// s3://bucket/prefix (datasets and run folders in the bucket; run working copies and
    /// example sets under ~/.cache/beed/s3/; endpoint and credentials from AWS_*).
    #[arg(long, default_value = "data", value_parser = daemon::location::parse_dir_or_bucket)]
    data_dir: daemon::location::DataDir,
    /// Address to listen on (loopback by default; port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:7878")]
    listen: std::net::SocketAddr,
    /// File holding a bearer token; when given, mutating routes require it.
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// daemon.toml with the daemon's settings (defaults: README, "HTTP API").
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// One control step's round trip over the bridge protocol (Step + GetState with the frame):
    /// p50/p95/p99/max. Sends zero-velocity commands (the arm does not move). Without --bridge
    /// it measures the built-in fake bridge on loopback.
    Bridge {
        /// Bridge address host:port (default: an in-process fake bridge).
        #[arg(long)]
        bridge: Option<String>,
        /// Control steps to time.
        #[arg(long, default_value_t = 500)]
        steps: usize,
        /// Pace of a real-time bridge, Hz.
        #[arg(long, default_value_t = 10)]
        hz: u32,
    },
    /// One episode's learning compute (5 plans of 1000×10 + 20 updates), paper models, random
    /// data. The last line is `episode_compute_ms N`.
    Episode {
        /// libtorch threads (0 = every core; match it when comparing with PyTorch). With 2 or
        /// more, the updates run as the two-thread pipeline.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Measured episodes after one warm-up; the medians are printed.
        #[arg(long, default_value_t = 5)]
        episodes: usize,
        /// What the networks compute in: auto, bf16 or fp32.
        #[arg(long, default_value = "auto")]
        precision: bee::Precision,
        /// Exploration method: bee, disagreement or smm.
        #[arg(long, default_value = "bee")]
        method: bee::Method,
        /// Run the updates sequentially on all threads instead of as the two-thread pipeline.
        #[arg(long)]
        sequential: bool,
        /// Also run the eager PyTorch twin (bench/torch_episode.py, BEE only) in fp32 and under
        /// bf16 autocast, in the venv of `scripts/setup.sh --bench`, and print the ratios.
        #[arg(long)]
        compare: bool,
    },
}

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
