//! The `train` binary: parses the command line (`train::cli`), sets up logging and runs the
//! command, one module each under `commands` (see `train --help`).
//!
//! Logs go to stderr (tracing; by default warnings only, and the progress record too for
//! `learn`, `bench-learn` and `study`: `Cli::log_filter`), progress bars to stderr when it
//! is a terminal, the human summary to stdout; with `--json` the last stdout line is one
//! JSON object with the results, or `{"error": ...}` on failure, bad arguments included.
//! Exit status: 0 done, 1 failed, 2 usage error (arguments, log filter), 130 stopped by a
//! signal (`eval`, `learn`, `study`: what was done is kept).

mod commands;

use std::io::IsTerminal as _;
use std::process::ExitCode;

use clap::Parser as _;
use tracing_subscriber::EnvFilter;

use commands::{Context, Failure};
use train::cli::{Cli, Command};

fn main() -> ExitCode {
    // `--json` asks for a JSON line even when the arguments themselves are wrong.
    let json_wanted = std::env::args_os().any(|a| a == "--json");
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) => {
            use clap::error::ErrorKind;
            if json_wanted
                && !matches!(
                    err.kind(),
                    ErrorKind::DisplayHelp | ErrorKind::DisplayVersion
                )
            {
                let _ = err.print();
                println!(
                    "{}",
                    serde_json::json!({ "error": err.render().to_string() })
                );
                return ExitCode::from(2);
            }
            err.exit();
        }
    };
    let filter = match log_filter(cli.log_filter()) {
        Ok(filter) => filter,
        Err(message) => {
            eprintln!("error: {message}");
            if cli.json {
                println!("{}", serde_json::json!({ "error": message }));
            }
            return ExitCode::from(2);
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // The environments run on threads named `env-<index>` (the `env` of events.csv), so
        // a line of their logs is traced to its environment.
        .with_thread_names(true)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    let ctx = Context {
        show_progress: std::io::stderr().is_terminal(),
    };

    let result = match &cli.command {
        Command::Eval(args) => commands::eval::run(args, &ctx),
        Command::Compare(args) => commands::compare::run(args, &ctx),
        Command::Replay(args) => commands::replay::run(args, &ctx),
        Command::Show(args) => commands::show::run(args, &ctx),
        Command::Generalise(args) => commands::generalise::run(args, &ctx),
        Command::BenchEnv(args) => commands::bench_env::run(args, &ctx),
        Command::Quantise(args) => commands::quantise::run(args, &ctx),
        Command::Learn(args) => commands::learn::run(args, &ctx),
        Command::BenchLearn(args) => commands::learn::run_bench(args, &ctx),
        Command::Plot(args) => commands::plot::run(args, &ctx),
        Command::Export(args) => commands::export::run(args, &ctx),
        Command::Study(args) => commands::study::run(args, &ctx),
    };
    match result {
        Ok(json) => {
            if cli.json {
                println!("{json}");
            }
            ExitCode::SUCCESS
        }
        Err(failure) => {
            fail(cli.json, &failure);
            match failure {
                Failure::Failed(_) => ExitCode::FAILURE,
                Failure::Stopped(_) => ExitCode::from(130),
            }
        }
    }
}

/// The log filter: `RUST_LOG` when it is set, else `--log`; either must parse.
fn log_filter(flag: &str) -> Result<EnvFilter, String> {
    match std::env::var("RUST_LOG") {
        Ok(text) if !text.is_empty() => EnvFilter::try_new(&text)
            .map_err(|e| format!("RUST_LOG={text:?} is not a log filter: {e}")),
        _ => {
            EnvFilter::try_new(flag).map_err(|e| format!("--log {flag:?} is not a log filter: {e}"))
        }
    }
}

/// Logs the failure (a stop asked for by a signal as a warning: no fault, what was done
/// is kept) and, with `--json`, prints it as the `{"error": ...}` line.
fn fail(json: bool, failure: &Failure) {
    let message = failure.message();
    match failure {
        Failure::Failed(_) => tracing::error!("{message}"),
        Failure::Stopped(_) => tracing::warn!("{message}"),
    }
    if json {
        println!("{}", serde_json::json!({ "error": message }));
    }
}
