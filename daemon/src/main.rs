//! `beed`, the BEE collection daemon: it runs exploration *runs* on a simulator or a real Panda,
//! commits every episode crash-safely into versioned datasets, and serves them over HTTP.
//! This binary owns the collection loop, run lifecycle and persistence, the HTTP API and the
//! Panda backend; the algorithm lives in `bee`, the environments in `sim`, the files in `schema`.

mod doctor;

use clap::{Parser, Subcommand};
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
    /// Check the installation: libtorch (and CUDA), headless MuJoCo rendering, versions, paths.
    ///
    /// Every failed check prints how to fix it; the exit code is non-zero if any check failed.
    Doctor {
        /// Folder for the rendered check frame (doctor-frame.png).
        #[arg(long, default_value = "data/doctor")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Doctor { out } => doctor::run(&out),
    }
}
