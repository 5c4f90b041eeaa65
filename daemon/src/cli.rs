//! The `beed` command line (clap): the commands, and the arguments of those whose body is
//! `main.rs` or a small tool; `collect`'s and `fake-bridge`'s arguments live beside their
//! bodies. `main.rs` parses and dispatches; nothing else imports this module.

use crate::collect::args::{CollectArgs, COLLECT_AFTER_HELP};
use crate::tools::export::ExportArgs;
use crate::tools::fake_bridge::FakeBridgeArgs;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// beed: collect robot exploration data with BEE (Batch Exploration with Examples) into
/// versioned LeRobot-compatible datasets.
#[derive(Parser)]
#[command(version, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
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
    /// Train one method's models for collectors that act with them: follow a dataset, train on
    /// every episode committed to it, publish the weights after each as a model snapshot.
    ///
    /// Takes `beed collect`'s flags and run.toml (method, [bee] settings, seed, dataset;
    /// --episodes is how many episodes to train on in total). Its collectors run
    /// `beed collect --learner <this run id>` with the same settings. Snapshots go to
    /// DATA_DIR/models/<run-id>/ (pruned to --keep-snapshots, never one an episode names or a
    /// collector acts with), its checkpoint and metrics.csv (the losses) to
    /// DATA_DIR/runs/<run-id>/; its state.json says how busy it is and whether it is the
    /// bottleneck. Ctrl-C stops after the episode in training; `--resume <run-id>` continues.
    #[command(after_help = COLLECT_AFTER_HELP)]
    Learn(Box<CollectArgs>),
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
    /// standard-error band, or a 95% t-interval with --band t95) and OUT/<domain>-losses.png,
    /// and prints each run's final rate with its 95% Wilson interval and each group's mean ±
    /// standard error over seeds.
    Compare {
        /// Data folder holding the runs named by id.
        #[arg(long, default_value = "data", value_parser = crate::location::parse_data_dir)]
        data_dir: PathBuf,
        /// Folder for the PNGs.
        #[arg(long, default_value = "comparison")]
        out: PathBuf,
        /// `name`: runs whose names differ only by a -s<seed> suffix form one group (mean over
        /// seeds); `run` (default): every run alone.
        #[arg(long, default_value = "run")]
        group_by: crate::tools::compare::GroupBy,
        /// The band around each group's mean curve: `se` (default), one standard error over
        /// seeds; `t95`, the 95% t-interval over seeds (t(0.975, seeds − 1) standard errors),
        /// the statistic of docs/results/PROTOCOL.md. Wide with few seeds: 12.7 s.e. for two,
        /// 4.3 for three.
        #[arg(long, default_value = "se")]
        band: crate::tools::compare::BandKind,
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
    /// Write one dataset version in another tool's format: `beed export minari SOURCE NAME[@vN] OUT`.
    ///
    /// The version is pulled and checked like `beed pull`, then written with Minari's own API
    /// (a Python with minari 0.5 and gymnasium: --python, $BEED_PYTHON or the test venv). Each
    /// episode keeps its T + 1 observations; load it with MINARI_DATASETS_PATH=OUT and
    /// minari.load_dataset("beed/<domain>/<name>-v<N>").
    Export(ExportArgs),
    /// Publish everything committed to a dataset (by any writer) as a new version, and print it.
    ///
    /// For launchers that run many `beed collect --worker` processes: after they end, one cut
    /// makes sure the last version holds every committed episode.
    Cut {
        /// Data location (datasets/ lives under it): a folder or s3://bucket/prefix.
        #[arg(value_parser = crate::location::parse_location)]
        data_dir: schema::store::Location,
        /// Dataset name.
        dataset: String,
    },
    /// Check a dataset's versions against their manifests: every file's size and sha256.
    ///
    /// Names every bad file; the exit code is non-zero if any version fails.
    Verify {
        /// Data location (datasets/ lives under it): a folder or s3://bucket/prefix.
        #[arg(value_parser = crate::location::parse_location)]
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
pub struct ServeArgs {
    /// Data location: a folder (datasets/, runs/ and example-sets/ live under it), or
    /// s3://bucket/prefix (datasets and run folders in the bucket; run working copies and
    /// example sets under ~/.cache/beed/s3/; endpoint and credentials from AWS_*).
    #[arg(long, default_value = "data", value_parser = crate::location::parse_dir_or_bucket)]
    pub data_dir: crate::location::DataDir,
    /// Address to listen on (loopback by default; port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:7878")]
    pub listen: std::net::SocketAddr,
    /// File holding a bearer token; when given, mutating routes require it.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// daemon.toml with the daemon's settings (defaults: README, "HTTP API").
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum BenchCommand {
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
