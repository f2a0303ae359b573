//! `train eval`: a fixed policy (scripted, random or a `model:` blob) over load pairs,
//! finished events counted per outcome. This module owns the run over the load pairs
//! (through the RL environment here, through the car's controller in [`super::eval_car`])
//! and the event bookkeeping check; what it reports is [`super::eval_report`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use join_env::car::faults::FaultSpec;
use join_env::car::frame_faults::FrameFaultSpec;
use join_env::seed::{derive, Stream};
use join_env::{run_parallel_until, Budget, EnvConfig, EnvJob, EnvSettings, EventCounts};
use sim_bridge::scenario::{LoadPair, ScenarioFile};
use train::cli::{EvalArgs, EvalPolicy, Runtime};
use train::report::output::OutputDir;
use train::report::{
    self, CollisionRecord, EvalRows, EventOrigin, EventRecord, OutcomeKind, WorldHealth,
};

use super::eval_car::{gui_settings, run_car_pair, socket_settings, CarSettings, PairOutput};
use super::eval_report::{print_car_report, CarReport, EvalReport, Saver};
use super::policies::{load_model, FixedPolicy, Model, Recorder};
use super::{stop_flag_on_signals, to_json, CommandResult, Context, Failure, RunError};

/// Runs `train eval` and prints its summary; a signal stops it with the finished load
/// pairs saved.
pub fn run(args: &EvalArgs, ctx: &Context) -> CommandResult {
    let interrupted = stop_flag_on_signals()?;
    let report = eval(args, ctx.show_progress, &interrupted).map_err(|err| match err {
        RunError::Interrupted { .. } => Failure::Stopped(err.to_string()),
        err => Failure::from(err),
    })?;
    print!("{}", report::summary_markdown(&report.loads));
    if let Some(car) = &report.car {
        print_car_report(car);
    }
    if let Some(outputs) = &report.outputs {
        println!("outputs in {}", outputs.dir.display());
    }
    to_json(&report)
}

/// Runs `train eval`. The output folder is checked before anything runs, and the outputs
/// are written again after every finished load pair, so a failure or an interruption
/// (`cancel` set, e.g. by SIGINT) later keeps every pair already done; the report's
/// `unfinished_loads` lists the rest.
pub(super) fn eval(
    args: &EvalArgs,
    show_progress: bool,
    cancel: &AtomicBool,
) -> Result<EvalReport, RunError> {
    let started = Instant::now();
    check_runtime_flags(args)?;
    let pairs = args.pairs_to_run().map_err(RunError::Arguments)?;
    let socket = if args.runtime == Runtime::Vcan {
        Some(socket_settings(args)?)
    } else {
        None
    };
    let gui = gui_settings(args)?;
    let out = OutputDir::prepare(&args.out)?;
    if let Some(dir) = &args.trace {
        std::fs::create_dir_all(dir).map_err(|source| RunError::Trace {
            path: dir.clone(),
            source,
        })?;
    }
    let (model, model_summary) = match &args.policy {
        EvalPolicy::Model(path) => {
            let (model, summary) = load_model(path)?;
            (Some(model), Some(summary))
        }
        _ => (None, None),
    };
    let scenario = args.scenario.clone().unwrap_or_else(ScenarioFile::paper);
    // Every load pair is checked against the scenario now, before anything runs; each sets
    // its own seed and loads below.
    let settings = env_settings(args);
    let check = |load: LoadPair| {
        settings
            .config(&scenario.config, args.seed, load)
            .map_err(|e| {
                RunError::Arguments(format!(
                    "load pair {load} in scenario {}: {e}",
                    scenario.name
                ))
            })
    };
    let (first, rest) = args
        .loads
        .0
        .split_first()
        .ok_or_else(|| RunError::Arguments("no load pair given".into()))?;
    let base = check(*first)?;
    for &load in rest {
        check(load)?;
    }
    let saver = Saver {
        args,
        scenario,
        base,
        model: model_summary,
        out,
        started,
        source_revision: train::revision::source_revision(),
    };
    let bar = train::progress::bar(args.events * pairs.len() as u64, "events", show_progress);
    let mut records = Vec::new();
    let mut collisions = Vec::new();
    let mut decisions = Vec::new();
    let mut decision_steps = 0;
    let mut health = Vec::new();
    let unfinished = |source: RunError, saved: usize| RunError::Unfinished {
        saved,
        total: pairs.len(),
        dir: saver.out.path().to_path_buf(),
        source: Box::new(source),
    };
    let mut last_saved = None;
    let mut car_report = CarReport {
        faults: args.faults.unwrap_or(FaultSpec::NONE).to_string(),
        ..CarReport::default()
    };
    for (done, &(index, load)) in pairs.iter().enumerate() {
        bar.set_message(load.to_string());
        let seed = derive(args.seed, Stream::LoadPair, index as u64);
        let config = EnvConfig {
            seed,
            loads: load,
            ..saver.base.clone()
        };
        // Environment i and its policy take the i-th seeds of their streams: a run with one
        // environment is the first environment of a run with more.
        let mut jobs = EnvJob::split(&config, usize::from(args.envs), Budget::Events(args.events));
        if let (Some(gui), Some(first)) = (&gui, jobs.first_mut()) {
            let mut gui = gui.clone();
            // One picture: of the first load pair's first join.
            if done > 0 {
                gui.screenshot = None;
            }
            first.config.gui = Some(gui);
        }
        let pair = PairRun {
            decisions: args.decisions,
            policy: &args.policy,
            model: model.as_ref(),
            seed,
            load,
            bar: &bar,
            cancel,
        };
        let pair_output = match args.runtime {
            Runtime::Env => pair.run_env(jobs).map_err(|e| unfinished(e, done))?,
            Runtime::Controller | Runtime::Can | Runtime::Vcan => {
                let car = CarSettings {
                    policy: &args.policy,
                    model: model.as_ref(),
                    trace: args.trace.as_deref(),
                    faults: args.faults.unwrap_or(FaultSpec::NONE),
                    bus: args.runtime == Runtime::Can,
                    frame_faults: args.frame_faults.unwrap_or(FrameFaultSpec::NONE),
                    socket: socket.clone(),
                    can_log: args.can_log.as_deref(),
                };
                run_car_pair(jobs, &car, seed, load, &bar, cancel)
                    .map_err(|e| unfinished(e, done))?
            }
        };
        if cancel.load(Ordering::Relaxed) {
            // This pair was cut short: only the finished ones count.
            bar.finish_and_clear();
            return Err(RunError::Interrupted {
                saved: done,
                total: pairs.len(),
                dir: saver.out.path().to_path_buf(),
            });
        }
        let PairOutput {
            records: pair_records,
            counts,
            car: pair_car,
            collisions: pair_collisions,
            decisions: pair_decisions,
        } = pair_output;
        car_report.add(&pair_car);
        collisions.extend(pair_collisions);
        decisions.extend(pair_decisions);
        let first = records.len();
        records.extend(pair_records);
        check_bookkeeping(load, records.get(first..).unwrap_or_default(), &counts)
            .map_err(|e| unfinished(e, done))?;
        decision_steps += counts.decision_steps;
        health.push((
            load,
            WorldHealth::of(&counts, args.ssm, args.world.mixed_cav_floor),
        ));
        let rows = EvalRows {
            events: &records,
            collisions: &collisions,
            decisions: args.decisions.then_some(&decisions[..]),
        };
        last_saved = Some(saver.save(rows, &health, decision_steps, &car_report)?);
        tracing::info!(%load, decision_steps = counts.decision_steps, episodes = counts.episodes, "load pair done");
    }
    bar.finish_and_clear();
    match last_saved {
        Some(report) => Ok(report),
        // No pair to run: the empty set.
        None => {
            let rows = EvalRows {
                events: &[],
                collisions: &[],
                decisions: args.decisions.then_some(&[]),
            };
            saver.save(rows, &health, decision_steps, &car_report)
        }
    }
}

/// Flags that only one runtime takes, refused with the runtime they need.
fn check_runtime_flags(args: &EvalArgs) -> Result<(), RunError> {
    if args.runtime != Runtime::Controller {
        // The bus stamps every input with the step's clock: message timestamps, and with
        // them message-level faults and traces, do not cross it.
        for (given, what) in [
            (args.trace.is_some(), "--trace records the car's controller"),
            (
                args.faults.is_some(),
                "--faults sit between the world and the car's controller",
            ),
        ] {
            if given {
                return Err(RunError::Arguments(format!(
                    "{what}: it needs --runtime controller"
                )));
            }
        }
    }
    if args.decisions && args.runtime.is_car() {
        return Err(RunError::Arguments(
            "--decisions records the environment runtime's decisions: it needs --runtime env \
             (the car's controller records its own with --trace)"
                .to_owned(),
        ));
    }
    if args.frame_faults.is_some() && !matches!(args.runtime, Runtime::Can | Runtime::Vcan) {
        return Err(RunError::Arguments(
            "--frame-faults sit on the CAN bus: it needs --runtime can or vcan".to_owned(),
        ));
    }
    Ok(())
}

/// The environment every load pair runs, built the one way every front end builds it.
fn env_settings(args: &EvalArgs) -> EnvSettings {
    EnvSettings {
        shield: args.shield.name().into(),
        shield_rules: args.rules.shield_rules.name().into(),
        shield_braking: args.rules.braking().name().into(),
        ttc_lane_change_s: args.ttc_lane_change,
        ttc_keep_lane_s: args.ttc_keep_lane,
        lane_change_min_gap_m: args.lane_change_min_gap,
        gap_closing_limit_s: args.gap_closing_s,
        ssm: args.ssm,
        ..args.world.for_evaluation().apply(EnvSettings::default())
    }
}

/// One load pair's run through the RL environment.
struct PairRun<'a> {
    /// Record every decision.
    decisions: bool,
    policy: &'a EvalPolicy,
    model: Option<&'a Model>,
    seed: u64,
    load: LoadPair,
    bar: &'a indicatif::ProgressBar,
    cancel: &'a AtomicBool,
}

impl PairRun<'_> {
    /// Runs `jobs` in parallel, the policy of environment i on the i-th policy seed; the
    /// records of every finished event and the environments' counters together.
    fn run_env(&self, jobs: Vec<EnvJob>) -> Result<PairOutput, RunError> {
        let runs = run_parallel_until(
            jobs,
            |i| Recorder {
                policy: FixedPolicy::for_eval(
                    self.policy,
                    self.model,
                    derive(self.seed, Stream::Policy, i as u64),
                ),
                load: self.load,
                env: EventOrigin::env_index(i),
                records: Vec::new(),
                decisions: self.decisions.then(Vec::new),
            },
            |_, step| {
                if step.outcome.is_some() {
                    self.bar.inc(1);
                }
            },
            self.cancel,
        )?;
        let mut pair = PairOutput::default();
        for (i, run) in runs.into_iter().enumerate() {
            pair.counts.add(&run.counts);
            pair.records.extend(run.agent.records);
            pair.decisions
                .extend(run.agent.decisions.unwrap_or_default());
            pair.collisions
                .extend(CollisionRecord::of_env(self.load, i, &run.collisions));
        }
        Ok(pair)
    }
}

/// Our event records of one load pair must agree with the environment's own counters:
/// every event ended in exactly one outcome and none went missing.
fn check_bookkeeping(
    load: LoadPair,
    records: &[EventRecord],
    env: &EventCounts,
) -> Result<(), RunError> {
    let mut ours = [0u64; 6];
    for record in records {
        let index = OutcomeKind::ALL.iter().position(|&k| k == record.outcome);
        if let Some(count) = index.and_then(|i| ours.get_mut(i)) {
            *count += 1;
        }
    }
    let env_counts = [
        env.success,
        env.failure,
        env.collision,
        env.abandoned,
        env.fault,
        env.interrupted,
    ];
    if ours == env_counts {
        Ok(())
    } else {
        Err(RunError::Bookkeeping {
            load,
            ours,
            env: env_counts,
        })
    }
}

#[cfg(test)]
mod tests;
