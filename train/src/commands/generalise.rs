//! `train generalise`: every policy in every cell of a scenario grid, each cell one
//! `train eval` run into its own folder, then the report (`train::report::generalise`).
//! A cell whose folder already holds a complete evaluation of the same policy, scenario,
//! loads, events, shield, seed, runtime and faults is not run again, so a stopped grid goes on where it
//! stopped; the report is written again after every finished cell.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde::Deserialize;
use sim_bridge::scenario::ScenarioFile;
use train::cli::{EvalArgs, EvalPolicy, GeneraliseArgs, Runtime, ShieldRuleArgs};
use train::report::generalise::{self, Cell, CellResult};
use train::report::{RecordedWorld, ReportError};

use super::{stop_flag_on_signals, to_json, CommandResult, Context, Failure, RunError};

/// Runs `train generalise` and prints its table.
pub fn run(args: &GeneraliseArgs, ctx: &Context) -> CommandResult {
    let interrupted = stop_flag_on_signals()?;
    let (table, outputs) =
        generalise(args, ctx.show_progress, &interrupted).map_err(|err| match err {
            RunError::Interrupted { .. } | RunError::Unfinished { .. } if is_set(&interrupted) => {
                Failure::Stopped(err.to_string())
            }
            err => Failure::from(err),
        })?;
    print!("{table}");
    println!("outputs in {}", args.out.join("report").display());
    to_json(&outputs)
}

fn is_set(flag: &AtomicBool) -> bool {
    flag.load(std::sync::atomic::Ordering::Relaxed)
}

/// The label a policy has in the report: the model file's stem, or the policy's name.
fn label(policy: &EvalPolicy) -> String {
    match policy {
        EvalPolicy::Model(path) => path
            .file_stem()
            .map_or_else(|| policy.name(), |s| s.to_string_lossy().into_owned()),
        other => other.name(),
    }
}

fn generalise(
    args: &GeneraliseArgs,
    show_progress: bool,
    cancel: &AtomicBool,
) -> Result<(String, generalise::GeneraliseOutputs), RunError> {
    if args.axes.len() > 2 {
        return Err(RunError::Arguments(format!(
            "{} grid axes given: the report draws one or two",
            args.axes.len()
        )));
    }
    let base = args.scenario.clone().unwrap_or_else(ScenarioFile::paper);
    let cells = generalise::cells(&base.config, &args.axes).map_err(RunError::Arguments)?;
    let labels: Vec<String> = args.policies.iter().map(label).collect();
    let mut results = Vec::new();
    let mut outputs = None;
    let runtime = match (args.runtime, &args.faults) {
        (Runtime::Env, _) => String::new(),
        (_, Some(faults)) => format!(", the car's controller with faults {faults}"),
        (_, None) => ", the car's controller".into(),
    };
    let world = args.world.for_evaluation();
    let title = format!(
        "completed joins, shield {} ({}, {} braking), release guard {} s{}, {} events per load pair{runtime}",
        args.shield.name(),
        args.rules.shield_rules.name(),
        args.rules.braking().name(),
        world.release_guard.unwrap_or_default(),
        if world.mixed_cav_floor { ", the floor" } else { "" },
        args.events
    );
    for cell in &cells {
        let cell_dir = args.out.join("cells").join(&cell.name);
        let scenario = write_cell_scenario(&cell_dir, cell, &base)?;
        for (policy, label) in args.policies.iter().zip(&labels) {
            let dir = cell_dir.join(label);
            let eval_args = cell_eval_args(args, policy, &scenario, &dir);
            if complete(&dir, &eval_args) {
                tracing::info!(cell = %cell.name, policy = %label, "already evaluated");
            } else {
                tracing::info!(cell = %cell.name, policy = %label, "evaluating");
                super::eval::eval(&eval_args, show_progress, cancel)?;
            }
            results.push(CellResult::read(&dir, label, cell)?);
            outputs = Some(generalise::write_report(
                &args.out, &args.axes, &labels, &results, &title,
            )?);
        }
    }
    let outputs = outputs.ok_or_else(|| RunError::Arguments("the grid has no cell".into()))?;
    Ok((generalise::markdown(&args.axes, &results), outputs))
}

/// Writes the cell's scenario as a scenario file beside its evaluations (so each cell can
/// be run again by hand) and returns it as the evaluations take it.
fn write_cell_scenario(
    dir: &Path,
    cell: &Cell,
    base: &ScenarioFile,
) -> Result<ScenarioFile, RunError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RunError::Report(ReportError::Io { path, source })
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join("scenario.toml");
    let text = format!(
        "# The cell {} of a `train generalise` grid over {}.\n{}",
        cell.name,
        base.name,
        cell.scenario
            .to_toml()
            .map_err(|e| RunError::Arguments(e.to_string()))?
    );
    join_env::write_atomic(&path, text.as_bytes()).map_err(io(&path))?;
    Ok(ScenarioFile {
        name: cell.name.clone(),
        path: Some(path),
        config: cell.scenario.clone(),
    })
}

/// The `train eval` arguments of one policy in one cell.
fn cell_eval_args(
    args: &GeneraliseArgs,
    policy: &EvalPolicy,
    scenario: &ScenarioFile,
    out: &Path,
) -> EvalArgs {
    let shield = controller::shield::ShieldConfig::DEFAULT;
    EvalArgs {
        policy: policy.clone(),
        loads: args.loads.clone(),
        scenario: Some(scenario.clone()),
        events: args.events,
        only: None,
        runtime: args.runtime,
        gap_closing_s: join_env::ManeuverSettings::DEFAULT.gap_closing_limit_s,
        trace: None,
        decisions: false,
        faults: args.faults,
        frame_faults: None,
        can_interface: "vcan0".into(),
        ecu: None,
        can_log: None,
        shield: args.shield,
        rules: ShieldRuleArgs {
            shield_braking: Some(args.rules.braking()),
            ..args.rules
        },
        ttc_lane_change: shield.ttc.lane_change,
        lane_change_min_gap: shield.lane_change_min_gap,
        ttc_keep_lane: shield.ttc.keep_lane,
        envs: args.envs,
        out: PathBuf::from(out),
        world: args.world,
        ssm: false,
        seed: args.seed,
        gui: false,
        gui_delay_ms: None,
        gui_screenshot: None,
        gui_screenshot_after: 5.0,
    }
}

/// The folder already holds this evaluation, finished: same policy, scenario, load pairs,
/// events, shield, world, seed, runtime and faults, no load pair left.
fn complete(dir: &Path, eval: &EvalArgs) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return false;
    };
    let Ok(summary) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    let loads: Vec<serde_json::Value> = eval
        .loads
        .0
        .iter()
        .filter_map(|l| serde_json::to_value(l).ok())
        .collect();
    let done: Vec<serde_json::Value> = summary["loads"]
        .as_array()
        .map(|a| a.iter().map(|l| l["load"].clone()).collect())
        .unwrap_or_default();
    let scenario = eval
        .scenario
        .as_ref()
        .and_then(|s| serde_json::to_value(&s.config).ok());
    let faults = eval
        .faults
        .map(|f| f.to_string())
        .unwrap_or_else(|| "none".into());
    let runtime_matches = serde_json::to_value(eval.runtime).ok().as_ref()
        == Some(&summary["runtime"])
        && (!eval.runtime.is_car() || summary["car"]["faults"] == faults.as_str());
    runtime_matches
        && summary["policy"] == eval.policy.name()
        && summary["events_per_load"] == eval.events
        && summary["seed"] == eval.seed
        && world_matches(&summary, eval)
        && summary.get("unfinished_loads").is_none()
        && Some(&summary["scenario"]["config"]) == scenario.as_ref()
        && done == loads
}

/// The summary's world is the one `eval` runs: shield (mode, rules, braking model),
/// release guard, floor and (in the environment's runtime) coarse steps, read as
/// [`RecordedWorld`] reads them.
fn world_matches(summary: &serde_json::Value, eval: &EvalArgs) -> bool {
    let Ok(recorded) = RecordedWorld::deserialize(summary) else {
        return false;
    };
    let world = eval.world.for_evaluation();
    recorded.shield.mode == eval.shield.name()
        && recorded.shield.rules.as_deref() == Some(eval.rules.shield_rules.name())
        && recorded.shield.braking() == eval.rules.braking().name()
        && Some(recorded.release_guard_s) == world.release_guard
        && recorded.mixed_cav_floor == world.mixed_cav_floor
        && (eval.runtime.is_car() || recorded.coarse_steps == Some(world.coarse_steps))
}
