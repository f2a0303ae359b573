//! `train bench-env`: the environment's speed with a fixed policy, where its time goes,
//! against bare SUMO on the same scenario and against the car's controller on it. This
//! module owns the runs; the report and its summary are [`super::bench_env_report`]'s.

use std::time::{Duration, Instant};

use indicatif::ProgressBar;
use join_env::car::CarRun;
use join_env::seed::{derive, Stream};
use join_env::{run_parallel, Budget, EnvConfig, EnvJob, EnvRun, EnvSettings};
use sim_bridge::bare::{self, TraciTiming};
use sim_bridge::scenario::{Scenario, ScenarioConfig, ScenarioFile};
use sim_bridge::sil::SilConfig;
use train::cli::{BenchArgs, EvalPolicy, PolicyKind};
use train::report::bench::{self, Breakdown, Comparison};

use super::bench_env_report::{
    print_bench, BareReport, BenchReport, ControllerLoopBench, EnvBench, SingleBaseline,
};
use super::policies::FixedPolicy;
use super::{to_json, CommandResult, Context, RunError};

/// Runs `train bench-env` and prints its summary.
pub fn run(args: &BenchArgs, ctx: &Context) -> CommandResult {
    let report = bench_env(args, ctx.show_progress)?;
    print_bench(&report);
    to_json(&report)
}

/// Times the car's controller driving `config`'s scenarios for `decision_steps`
/// decisions (one environment; it steps SUMO once per tick).
fn bench_controller_loop(
    config: &EnvConfig,
    policy: PolicyKind,
    decision_steps: u64,
    bar: &ProgressBar,
) -> Result<(u64, u64, Duration), RunError> {
    let eval_policy = match policy {
        PolicyKind::Scripted => EvalPolicy::Scripted,
        PolicyKind::Random => EvalPolicy::Random,
    };
    let car = FixedPolicy::for_eval(&eval_policy, None, derive(config.seed, Stream::Policy, 0));
    let mut run = CarRun::new(config.clone(), SilConfig::DEFAULT, car);
    let started = Instant::now();
    let mut events = 0;
    while run.counters().decision_steps < decision_steps {
        let before = run.counters().decision_steps;
        run.next_event()?;
        events += 1;
        bar.inc(run.counters().decision_steps - before);
    }
    run.close();
    Ok((run.counters().decision_steps, events, started.elapsed()))
}

/// Runs `train bench-env`.
fn bench_env(args: &BenchArgs, show_progress: bool) -> Result<BenchReport, RunError> {
    let scenario = args.scenario.clone().unwrap_or_else(ScenarioFile::paper);
    let settings = args.world.apply(EnvSettings::default());
    let config = EnvConfig {
        prefetch_episode: !args.no_prefetch,
        ..settings
            .config(&scenario.config, args.seed, args.loads)
            .map_err(|e| RunError::Arguments(e.to_string()))?
    };
    let envs = usize::from(args.envs);
    let mut jobs = EnvJob::split(&config, envs, Budget::DecisionSteps(args.decision_steps));
    if args.pin {
        let cpus = std::thread::available_parallelism().map_or(1, usize::from);
        for (i, job) in jobs.iter_mut().enumerate() {
            job.config.pin_cpu = Some(i % cpus);
        }
    }

    let single_env = match (envs > 1 && !args.no_baseline, jobs.first()) {
        (true, Some(job)) => {
            tracing::info!("one environment alone first, for the scaling");
            let bar = train::progress::bar(job_steps(job), "decision steps (1 env)", show_progress);
            let runs = run_bench(vec![job.clone()], args.policy, &bar)?;
            bar.finish_and_clear();
            runs.first().map(|r| SingleBaseline {
                decision_steps: r.counts.decision_steps,
                wall_s: r.wall.as_secs_f64(),
                decision_steps_per_s: bench::rate(
                    r.counts.decision_steps as f64,
                    r.wall.as_secs_f64(),
                ),
            })
        }
        _ => None,
    };

    let bar = train::progress::bar(args.decision_steps, "decision steps", show_progress);
    let jobs_first = jobs.first().cloned();
    let started = Instant::now();
    let runs = run_bench(jobs, args.policy, &bar)?;
    let wall = started.elapsed();
    bar.finish_and_clear();
    let decision_steps: u64 = runs.iter().map(|r| r.counts.decision_steps).sum();
    let decision_steps_per_s = bench::rate(decision_steps as f64, wall.as_secs_f64());

    let sim_steps = runs.first().map_or(0, |r| r.timing.sim_steps);
    let bare = if args.no_bare_sumo || sim_steps == 0 {
        None
    } else {
        Some(time_bare(&config, sim_steps, envs)?)
    };
    let bare_stepping = bare
        .as_ref()
        .map(|b| Duration::from_secs_f64(b.process_wall_s));
    let per_env: Vec<EnvBench> = runs
        .iter()
        .map(|r| EnvBench {
            decision_steps: r.counts.decision_steps,
            sim_steps: r.timing.sim_steps,
            wall_s: r.wall.as_secs_f64(),
            decision_steps_per_s: bench::rate(r.counts.decision_steps as f64, r.wall.as_secs_f64()),
            // Bare process time scaled to this environment's own number of steps.
            breakdown: Breakdown::new(
                r.wall,
                &r.timing,
                bare_stepping
                    .map(|b| b.mul_f64(bench::rate(r.timing.sim_steps as f64, sim_steps as f64))),
            ),
        })
        .collect();
    // The environment alone, one SUMO: the single baseline, or environment 0 itself.
    let env_alone = single_env
        .as_ref()
        .map(|s| s.decision_steps_per_s)
        .or_else(|| (envs == 1).then(|| per_env.first().map_or(0.0, |e| e.decision_steps_per_s)));
    let controller_loop = match (args.no_controller_loop, env_alone, jobs_first) {
        (false, Some(env_rate), Some(job)) => {
            tracing::info!("the car's controller on the same scenarios");
            let steps = job_steps(&job);
            let bar = train::progress::bar(steps, "decisions (controller)", show_progress);
            let (decisions, events, wall) =
                bench_controller_loop(&job.config, args.policy, steps, &bar)?;
            bar.finish_and_clear();
            let rate = bench::rate(decisions as f64, wall.as_secs_f64());
            Some(ControllerLoopBench {
                decision_steps: decisions,
                events,
                wall_s: wall.as_secs_f64(),
                decision_steps_per_s: rate,
                env_decision_steps_per_s: env_rate,
                ratio: bench::rate(rate, env_rate),
            })
        }
        _ => None,
    };
    let comparison = match (&bare, runs.first()) {
        (Some(b), Some(r)) => Some(Comparison::new(
            r.counts.decision_steps,
            sim_steps,
            r.wall,
            &b.traci,
            config.decision_interval(),
        )),
        _ => None,
    };
    Ok(BenchReport {
        command: "bench-env",
        load: args.loads,
        scenario: scenario.name.clone(),
        policy: args.policy,
        envs: args.envs,
        pinned: args.pin,
        prefetch: !args.no_prefetch,
        coarse_steps: Some(args.world.coarse_steps),
        release_guard_s: config.release_guard_s.unwrap_or_default() as f32,
        mixed_cav_floor: args.world.mixed_cav_floor,
        decision_steps,
        sim_steps,
        wall_s: wall.as_secs_f64(),
        decision_steps_per_s,
        breakdown: per_env.iter().map(|e| e.breakdown).collect(),
        per_env,
        scaling: single_env
            .as_ref()
            .map(|s| bench::rate(decision_steps_per_s, s.decision_steps_per_s)),
        single_env,
        bare_sumo: bare,
        comparison,
        events: runs.iter().map(|r| r.counts.finished()).sum(),
        controller_loop,
    })
}

fn job_steps(job: &EnvJob) -> u64 {
    match job.budget {
        Budget::DecisionSteps(n) | Budget::Events(n) => n,
    }
}

fn run_bench(
    jobs: Vec<EnvJob>,
    policy: PolicyKind,
    bar: &ProgressBar,
) -> Result<Vec<EnvRun<FixedPolicy>>, RunError> {
    let seeds: Vec<u64> = jobs.iter().map(|j| j.config.seed).collect();
    let runs = run_parallel(
        jobs,
        |i| FixedPolicy::new(policy, seeds.get(i).copied().unwrap_or_default()),
        |_, _| bar.inc(1),
    )?;
    Ok(runs)
}

fn time_bare(config: &EnvConfig, sim_steps: u64, processes: usize) -> Result<BareReport, RunError> {
    // The same scenario the environment ran: its road and vehicles, the same load pair.
    let scenario_config = ScenarioConfig {
        load: config.loads,
        seed: config.seed,
        demand_duration_s: config
            .scenario
            .demand_duration_s
            .max(sim_steps as f64 * config.scenario.step_length_s + 60.0),
        ..config.scenario.clone()
    };
    let scenario = Scenario::generate(&scenario_config)?;
    let sumocfg = &scenario.files().sumocfg;
    let traci = bare::time_traci(sumocfg, config.seed, sim_steps)?;
    let concurrent = if processes > 1 {
        let timings = bare::time_traci_concurrent(sumocfg, config.seed, sim_steps, processes)?;
        Some(timings.iter().map(TraciTiming::steps_per_s).collect())
    } else {
        None
    };
    let process = bare::time_process(
        sumocfg,
        config.seed,
        sim_steps,
        scenario_config.step_length_s,
    )?;
    Ok(BareReport {
        traci_sim_steps_per_s: traci.steps_per_s(),
        traci,
        concurrent_sim_steps_per_s: concurrent,
        process_wall_s: process.as_secs_f64(),
    })
}
