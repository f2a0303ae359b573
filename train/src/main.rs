//! The `train` binary: `train eval`, `train compare`, `train bench-env`, and with the `training` feature
//! `train learn`, `train plot` and `train export` (see `train --help`).
//!
//! Logs go to stderr (tracing; by default warnings only, and the progress record too for
//! `learn`, `bench-learn` and `study`: `Cli::log_filter`), progress bars to stderr when it
//! is a terminal, the human summary to stdout; with `--json` the last stdout line is one
//! JSON object with the results, or `{"error": ...}` on failure, bad arguments included.
//! Exit status: 0 done, 1 failed, 2 usage error (arguments, log filter).

mod commands;
mod learning;

use std::io::IsTerminal as _;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::Parser as _;
use tracing_subscriber::EnvFilter;

use train::cli::{self, Cli, Command};
use train::report;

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
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    let show_progress = std::io::stderr().is_terminal();

    let result = match &cli.command {
        Command::Eval(args) => {
            let interrupted = match stop_flag_on_signals() {
                Ok(flag) => flag,
                Err(err) => return fail(cli.json, &format!("cannot handle signals: {err}")),
            };
            let result = commands::eval(args, show_progress, &interrupted);
            if let Err(err @ commands::RunError::Interrupted { .. }) = &result {
                fail(cli.json, &err.to_string());
                return ExitCode::from(130);
            }
            result.map(|report| {
                print!("{}", report::summary_markdown(&report.loads));
                if let Some(car) = &report.car {
                    let fallbacks: Vec<String> = car
                        .fallback_ticks
                        .iter()
                        .map(|(reason, n)| format!("{reason}: {n}"))
                        .collect();
                    let fallbacks =
                        if fallbacks.is_empty() { "none".to_string() } else { fallbacks.join(", ") };
                    if car.bus.is_none() {
                        println!(
                            "faults {}: {} of {} messages dropped, {} frozen, {} corrupted, {} set back, {} duplicated, {} reordered; fallback ticks: {fallbacks}",
                            car.faults,
                            car.injected.dropped,
                            car.injected.messages,
                            car.injected.frozen,
                            car.injected.corrupted,
                            car.injected.clock_back,
                            car.injected.duplicated,
                            car.injected.reordered,
                        );
                    } else {
                        // Message faults cannot be set behind the bus; its own line follows.
                        println!("fallback ticks: {fallbacks}");
                    }
                    if let (Some(bus), Some(spec)) = (&car.bus, &car.frame_faults) {
                        let i = &bus.injected;
                        let dropped: Vec<String> = bus
                            .dropped_by_reason
                            .iter()
                            .map(|(reason, n)| format!("{reason} {n}"))
                            .collect();
                        println!(
                            "bus, frame faults {spec}: {} frames to the ECU, {} back; injected: {} dropped, {} stopped, {} CRC, {} counter repeated, {} skipped, {} bit flips, {} duplicated, {} reordered; the ECU dropped {} ({}); {} ticks without a command",
                            bus.frames_to_ecu,
                            bus.frames_from_ecu,
                            i.dropped,
                            i.stopped,
                            i.crc,
                            i.repeated,
                            i.skipped,
                            i.flipped,
                            i.duplicated,
                            i.reordered,
                            bus.dropped_by_ecu,
                            if dropped.is_empty() { "none".to_string() } else { dropped.join(", ") },
                            bus.missing_commands,
                        );
                    }
                    if let Some(s) = &car.socket {
                        println!(
                            "SocketCAN: {} ECUs started, {} steps, {} deadline misses; step to status frame {:.2} ms mean, {:.2} ms max",
                            s.ecus_started, s.steps, s.deadline_misses, s.latency_ms_mean, s.latency_ms_max
                        );
                    }
                }
                if let Some(outputs) = &report.outputs {
                    println!("outputs in {}", outputs.dir.display());
                }
                serde_json::to_value(&report)
            })
        }
        Command::Compare(args) => compare(args).map(|(table, outputs)| {
            print!("{table}");
            println!("outputs in {}", args.out.display());
            serde_json::to_value(&outputs)
        }),
        Command::Replay(args) => commands::replay(args).map(|report| {
            println!(
                "{}: {} controllers, {} ticks, {} messages: every command the same",
                args.trace.display(),
                report.controllers,
                report.ticks,
                report.messages
            );
            serde_json::to_value(&report)
        }),
        Command::Show(args) => commands::show(args).map(|report| {
            println!(
                "{}: event {}, {} ticks, landing {}; figure {}",
                args.trace.display(),
                args.event,
                report.ticks,
                report
                    .landing_s
                    .map_or_else(|| "none".to_string(), |t| format!("at {t:.1} s")),
                report.png.display()
            );
            serde_json::to_value(&report)
        }),
        Command::BenchEnv(args) => commands::bench_env(args, show_progress).map(|report| {
            print_bench(&report);
            serde_json::to_value(&report)
        }),
        Command::Learn(args) => {
            let stop = match stop_flag_on_signals() {
                Ok(flag) => flag,
                Err(err) => return fail(cli.json, &format!("cannot handle signals: {err}")),
            };
            let result = learning::learn(args, show_progress, &stop);
            if let (Err(message), true) = (&result, stop.load(std::sync::atomic::Ordering::Relaxed))
            {
                fail(cli.json, message);
                return ExitCode::from(130);
            }
            return finish(cli.json, result);
        }
        Command::Study(args) => {
            let stop = match stop_flag_on_signals() {
                Ok(flag) => flag,
                Err(err) => return fail(cli.json, &format!("cannot handle signals: {err}")),
            };
            let result = learning::study(args, &stop);
            if let (Err(message), true) = (&result, stop.load(std::sync::atomic::Ordering::Relaxed))
            {
                fail(cli.json, message);
                return ExitCode::from(130);
            }
            return finish(cli.json, result);
        }
        Command::Plot(args) => return finish(cli.json, learning::plot(args)),
        Command::BenchLearn(args) => return finish(cli.json, learning::bench_learn(args)),
        Command::Export(args) => return finish(cli.json, learning::export(args)),
        Command::Quantise(args) => {
            let request = train::quantise::QuantiseRequest {
                model: args.model.clone(),
                calibration: args.calibration.clone(),
                measure: args.measure.clone(),
                out: args.out.clone(),
                name: args.name.clone(),
            };
            train::quantise::quantise(&request)
                .map_err(|e| commands::RunError::Arguments(e.to_string()))
                .map(|r| {
                    println!(
                        "{}: {} bytes (f32: {}); calibrated on {} observations of {} traces; \
                         {} of {} decisions equal ({:.2} %) on {} other traces, outputs within {:.4}",
                        r.out.display(),
                        r.int8_blob_bytes,
                        r.f32_blob_bytes,
                        r.calibration_observations,
                        r.calibration_traces,
                        r.equal_decisions,
                        r.measured_observations,
                        100.0 * r.share_equal,
                        r.measured_traces,
                        r.max_output_difference
                    );
                    serde_json::to_value(&r)
                })
        }
    };
    match result {
        Ok(Ok(json)) => {
            if cli.json {
                println!("{json}");
            }
            ExitCode::SUCCESS
        }
        Ok(Err(err)) => fail(
            cli.json,
            &format!("cannot encode the result as JSON: {err}"),
        ),
        Err(err) => fail(cli.json, &err.to_string()),
    }
}

fn compare(
    args: &cli::CompareArgs,
) -> Result<(String, train::compare::ComparisonOutputs), commands::RunError> {
    let evaluations = args
        .evals
        .iter()
        .map(|dir| train::compare::Evaluation::read(dir))
        .collect::<Result<Vec<_>, _>>()?;
    let outputs = train::compare::write_comparison(&args.out, &evaluations)?;
    Ok((train::compare::compare_markdown(&evaluations), outputs))
}

/// A flag that SIGINT and SIGTERM set (the run then stops cleanly and keeps what is done);
/// a second signal ends the process at once.
fn stop_flag_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as the previous signal left it.
        signal_hook::flag::register_conditional_shutdown(signal, 130, Arc::clone(&flag))?;
        signal_hook::flag::register(signal, Arc::clone(&flag))?;
    }
    Ok(flag)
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

fn finish(json: bool, result: Result<serde_json::Value, String>) -> ExitCode {
    match result {
        Ok(value) => {
            if json {
                println!("{value}");
            }
            ExitCode::SUCCESS
        }
        Err(message) => fail(json, &message),
    }
}

fn fail(json: bool, message: &str) -> ExitCode {
    tracing::error!("{message}");
    if json {
        println!("{}", serde_json::json!({ "error": message }));
    }
    ExitCode::FAILURE
}

fn print_bench(report: &commands::BenchReport) {
    println!(
        "load {}, {} env(s), {} policy: {} decision steps in {:.2} s = {:.0} decision steps/s",
        report.load,
        report.envs,
        match report.policy {
            cli::PolicyKind::Scripted => "scripted",
            cli::PolicyKind::Random => "random",
        },
        report.decision_steps,
        report.wall_s,
        report.decision_steps_per_s
    );
    if let Some(car) = &report.controller_loop {
        println!(
            "the car's controller on env 0's scenarios: {} decisions in {:.2} s = {:.0} decisions/s, {:.2}x the environment alone ({:.0})",
            car.decision_steps, car.wall_s, car.decision_steps_per_s, car.ratio, car.env_decision_steps_per_s
        );
    }
    if let (Some(single), Some(scaling)) = (&report.single_env, report.scaling) {
        println!(
            "one env alone on env 0's work: {:.0} decision steps/s; {} envs: {:.2}x",
            single.decision_steps_per_s, report.envs, scaling
        );
    }
    for (i, e) in report.per_env.iter().enumerate() {
        let b = &e.breakdown;
        let part = |seconds: f64| format!("{:.2} s ({:.0} %)", seconds, 100.0 * b.share(seconds));
        let estimate = |value: Option<f64>| value.map_or_else(|| "-".to_string(), part);
        println!(
            "env {i}: {:.0} decision steps/s, {:.1} sim steps and {:.1} stepping round trips per decision step; TraCI round trips {} [bare-SUMO work ~{}, the rest ~{} (exchange and SUMO's extra work for us); SUMO CPU {}], world {}, env {}, other {}",
            e.decision_steps_per_s,
            b.sim_steps_per_decision,
            b.step_round_trips_per_decision,
            part(b.traci_s),
            estimate(b.sumo_estimate_s),
            estimate(b.exchange_estimate_s),
            part(b.sumo_cpu_s),
            part(b.world_s),
            part(b.env_s),
            part(b.other_s),
        );
    }
    if let (Some(bare), Some(c)) = (&report.bare_sumo, &report.comparison) {
        println!(
            "bare SUMO, same scenario, {} steps: TraCI stepping {:.0} steps/s (= {:.0} decision steps/s at 5 steps each, {:.0} at env 0's {:.1}), start-up {:.2} s; plain process {:.2} s",
            bare.traci.sim_steps,
            bare.traci_sim_steps_per_s,
            c.bare_decision_steps_per_s,
            train::bench::rate(bare.traci_sim_steps_per_s, report.per_env.first().map_or(0.0, |e| e.breakdown.sim_steps_per_decision)),
            report.per_env.first().map_or(0.0, |e| e.breakdown.sim_steps_per_decision),
            bare.traci.startup_s,
            bare.process_wall_s
        );
        if let Some(concurrent) = &bare.concurrent_sim_steps_per_s {
            let rates: Vec<String> = concurrent.iter().map(|r| format!("{r:.0}")).collect();
            println!(
                "bare SUMO, {} processes at once: {} steps/s each ({:.2}x one alone in total)",
                concurrent.len(),
                rates.join(", "),
                train::bench::rate(concurrent.iter().sum(), bare.traci_sim_steps_per_s)
            );
        }
        println!(
            "env 0: {:.0} sim steps/s vs bare {:.0}: env time / bare time = {:.2}",
            c.env_sim_steps_per_s, c.bare_sim_steps_per_s, c.env_over_bare_time
        );
    }
}
