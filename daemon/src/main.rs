//! The `beed` command line: `serve`, `collect`, `doctor`, `bench`, `compare`, `pull`, `verify`,
//! `cut`, `fake-bridge`. Each command's body lives beside its tool (`tools::*`,
//! `daemon::collect::cli`); this only parses and dispatches.

use clap::Parser;
use daemon::cli::{BenchCommand, Cli, Command};
use daemon::tools;
use std::process::ExitCode;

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
        } => tools::pull::command(&source, &dataset, &dir, token_file.as_deref(), quiet),
        Command::Verify { data_dir, dataset } => tools::verify::command(&data_dir, &dataset),
        Command::Export(a) => tools::export::command(&a),
        Command::Cut { data_dir, dataset } => tools::cut::command(&data_dir, &dataset),
        Command::Doctor { out, robot } => {
            let robot = match robot
                .map(|p| daemon::collect::cli::read_robot(&p))
                .transpose()
            {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    return ExitCode::FAILURE;
                }
            };
            return tools::doctor::run(&out, robot.as_ref());
        }
        Command::Collect(a) => daemon::collect::cli::command(*a),
        Command::Learn(a) => daemon::learn::command(*a),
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
            band,
            runs,
        } => tools::compare::compare(&data_dir, &runs, &out, group_by, band).map(|r| {
            print!("{}", tools::compare::markdown(&r));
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
        } => tools::bench::episode(tools::bench::EpisodeBench {
            threads,
            episodes,
            precision,
            method,
            pipeline: !sequential,
            compare,
        }),
        Command::Bench {
            what: BenchCommand::Bridge { bridge, steps, hz },
        } => tools::bench::bridge(bridge.as_deref(), steps, hz),
        Command::FakeBridge(a) => tools::fake_bridge::command(a),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
