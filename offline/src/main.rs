//! `bee-offline`: the offline half of the framework. It reads collected datasets through
//! `schema`'s reader (pinned to a version), trains SV2P video prediction and reward classifiers on
//! them, and measures visual-foresight success on `sim`'s downstream tasks with `bee`'s CEM planner.

use clap::Parser;

/// bee-offline: train models on collected BEE datasets and evaluate them downstream.
///
/// The training and evaluation commands arrive with the offline issue; today this binary only
/// reports its version.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {}

fn main() {
    let _cli = Cli::parse();
    println!(
        "bee-offline {}: no commands yet (see `bee-offline --help`)",
        env!("CARGO_PKG_VERSION")
    );
}
