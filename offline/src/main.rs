//! `bee-offline`: the offline half of the framework. It reads collected datasets through
//! `schema`'s reader (pinned to a version), trains SV2P video prediction and reward classifiers on
//! them, and measures visual-foresight success on `sim`'s downstream tasks with `bee`'s CEM planner.

mod cli;

use clap::Parser;

fn main() {
    bee::ensure_bounded_omp_spin();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
