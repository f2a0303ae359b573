//! What `train bench-env` reports: [`BenchReport`] and its parts (each environment, one
//! environment alone, bare SUMO, the car's controller in the loop), and the human summary
//! of it ([`print_bench`]).

use serde::Serialize;
use sim_bridge::bare::TraciTiming;
use sim_bridge::scenario::LoadPair;
use train::cli::PolicyKind;
use train::report::bench::{Breakdown, Comparison};

/// Bare-SUMO figures of a benchmark.
#[derive(Debug, Serialize)]
pub struct BareReport {
    /// Through TraCI, stepping only, one process alone.
    pub traci: TraciTiming,
    /// Simulation steps per second of that.
    pub traci_sim_steps_per_s: f64,
    /// K processes stepped through TraCI at the same time (K = the number of
    /// environments; absent for one): each one's simulation steps per second.
    pub concurrent_sim_steps_per_s: Option<Vec<f64>>,
    /// As a plain process, start-up included, s.
    pub process_wall_s: f64,
}

/// One environment of a benchmark.
#[derive(Debug, Serialize)]
pub struct EnvBench {
    /// Decision steps it ran.
    pub decision_steps: u64,
    /// Simulation steps it ran (warm-up and idle steps between events included).
    pub sim_steps: u64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Its decision steps per second.
    pub decision_steps_per_s: f64,
    /// Where its time went.
    pub breakdown: Breakdown,
}

/// One environment alone, run first when the benchmark has several, for the scaling.
#[derive(Debug, Serialize)]
pub struct SingleBaseline {
    /// Decision steps (those of environment 0 of the parallel run, same seed).
    pub decision_steps: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Decision steps per second.
    pub decision_steps_per_s: f64,
}

/// What `train bench-env --json` prints.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    /// "bench-env".
    pub command: &'static str,
    /// Load pair.
    pub load: LoadPair,
    /// The scenario's name (`paper`: the built-in default).
    pub scenario: String,
    /// Policy.
    pub policy: PolicyKind,
    /// Environments in parallel (independent, one thread and one SUMO each).
    pub envs: u16,
    /// Environment i and its SUMO pinned to CPU i.
    pub pinned: bool,
    /// The next episode was prepared in the background.
    pub prefetch: bool,
    /// Most simulation steps per TraCI round trip (`null` in summaries written before it was
    /// always recorded: the world's default, 5).
    pub coarse_steps: Option<u32>,
    /// The world's release guard, s (0: none, the paper's world).
    pub release_guard_s: f32,
    /// Whether the world's floor for every mixed-lane CAV was on (it steps singly then).
    pub mixed_cav_floor: bool,
    /// Decision steps run, all environments.
    pub decision_steps: u64,
    /// Simulation steps run by environment 0.
    pub sim_steps: u64,
    /// Wall time of the environment run, s.
    pub wall_s: f64,
    /// Decision steps per second, all environments.
    pub decision_steps_per_s: f64,
    /// Decision steps per second, per environment.
    pub per_env: Vec<EnvBench>,
    /// Where each environment's time went (the same as in `per_env`).
    pub breakdown: Vec<Breakdown>,
    /// With several environments: one alone on environment 0's work (absent with
    /// `--no-baseline` or one environment).
    pub single_env: Option<SingleBaseline>,
    /// `decision_steps_per_s` over the single environment's.
    pub scaling: Option<f64>,
    /// Bare SUMO on the same scenario for the same simulated time.
    pub bare_sumo: Option<BareReport>,
    /// Environment 0 against bare SUMO.
    pub comparison: Option<Comparison>,
    /// Events finished during the run, all environments.
    pub events: u64,
    /// The car's controller on environment 0's scenarios, alone (absent with
    /// `--no-controller-loop`).
    pub controller_loop: Option<ControllerLoopBench>,
}

/// The car's controller in the loop, timed on the environment's scenarios.
#[derive(Debug, Serialize)]
pub struct ControllerLoopBench {
    /// Policy decisions the controller took.
    pub decision_steps: u64,
    /// Join attempts.
    pub events: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Decisions per second.
    pub decision_steps_per_s: f64,
    /// The RL environment's decision steps per second, one environment alone on the same
    /// seed (environment 0 of the run, or the single-environment baseline).
    pub env_decision_steps_per_s: f64,
    /// `decision_steps_per_s` over `env_decision_steps_per_s`.
    pub ratio: f64,
}

/// Prints `train bench-env`'s summary: the rates, where the time went, bare SUMO.
pub fn print_bench(report: &BenchReport) {
    println!(
        "load {}, {} env(s), {} policy: {} decision steps in {:.2} s = {:.0} decision steps/s",
        report.load,
        report.envs,
        match report.policy {
            PolicyKind::Scripted => "scripted",
            PolicyKind::Random => "random",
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
            train::report::bench::rate(bare.traci_sim_steps_per_s, report.per_env.first().map_or(0.0, |e| e.breakdown.sim_steps_per_decision)),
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
                train::report::bench::rate(concurrent.iter().sum(), bare.traci_sim_steps_per_s)
            );
        }
        println!(
            "env 0: {:.0} sim steps/s vs bare {:.0}: env time / bare time = {:.2}",
            c.env_sim_steps_per_s, c.bare_sim_steps_per_s, c.env_over_bare_time
        );
    }
}
