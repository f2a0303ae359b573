//! What `train eval` reports: [`EvalReport`] (`summary.json`, `--json`) with what the
//! car-in-the-loop runs add ([`CarReport`], and its lines of the human summary,
//! [`print_car_report`]), and the saver that writes the outputs of the load pairs finished
//! so far.

use std::collections::BTreeMap;
use std::time::Instant;

use join_env::car::faults::FaultCounts;
use join_env::car::socket::SocketCounts;
use join_env::car::BusCounts;
use join_env::EnvConfig;
use serde::Serialize;
use sim_bridge::scenario::{LoadPair, ScenarioFile};
use train::cli::{EvalArgs, EvalPolicy, Runtime};
use train::report::output::OutputDir;
use train::report::{self, EvalOutputs, LoadSummary, WorldHealth};

use super::policies::{ModelSummary, ShieldSettings};
use super::RunError;

/// What `train eval --json` prints and `summary.json` holds.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    /// "eval".
    pub command: &'static str,
    /// The git revision of the checkout it ran in ([`train::revision`]).
    pub source_revision: String,
    /// The policy evaluated.
    pub policy: EvalPolicy,
    /// What ran the joins.
    pub runtime: Runtime,
    /// The gap-closing limit: an event whose gap did not close this long after the
    /// landing failed, s.
    pub gap_closing_s: f32,
    /// The platoon band must hold this long for a completed join, s.
    pub settle_s: f32,
    /// The model's name and training metadata, for `model:` policies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelSummary>,
    /// The shield: mode, rules, thresholds.
    pub shield: ShieldSettings,
    /// The traffic: the scenario's name, its file and every field of it.
    pub scenario: ScenarioFile,
    /// Master seed.
    pub seed: u64,
    /// Finished events asked for per load pair.
    pub events_per_load: u64,
    /// Environments run in parallel per load pair (they share the events).
    pub envs: u16,
    /// Most simulation steps per TraCI round trip (`null`: the car's runtime, one step per
    /// tick; in summaries written before it was recorded, the world's default, 5).
    pub coarse_steps: Option<u32>,
    /// The world's release guard, s (`--release-guard`; a summary written before it was
    /// recorded ran 0: SUMO's ACC takes a released joiner at once).
    #[serde(default)]
    pub release_guard_s: f32,
    /// Whether the world's floor for every mixed-lane CAV was on (`--mixed-cav-floor`;
    /// false, also in summaries written before it was recorded: SUMO's ACC alone).
    #[serde(default)]
    pub mixed_cav_floor: bool,
    /// Whether SUMO's SSM device ran (`--ssm`; false in summaries written before it was
    /// recorded): the `ssm` figures of `world` are its.
    #[serde(default)]
    pub ssm: bool,
    /// Results per load pair.
    pub loads: Vec<LoadSummary>,
    /// Load pairs asked for but not (yet) run: empty once the evaluation is complete.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub unfinished_loads: Vec<LoadPair>,
    /// With `--only`: the whole `--loads` list, each pair run on the seed of its place in
    /// it (absent: the pairs asked for are `--loads` itself).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub seeds_from_loads: Vec<LoadPair>,
    /// Decision steps run, all load pairs.
    pub decision_steps: u64,
    /// Collisions between vehicles other than the joiner, all load pairs.
    pub other_collisions: u64,
    /// The world's health over all load pairs (per pair in `loads`).
    pub world: WorldHealth,
    /// Wall time, s.
    pub wall_s: f64,
    /// With the controller runtime: the message faults asked for, what they did and the
    /// controller's fallbacks, all load pairs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub car: Option<CarReport>,
    /// Files written (absent in `summary.json` itself, which is written before).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs: Option<EvalOutputs>,
}

/// Writes the evaluation's outputs so far (after every finished load pair).
pub(super) struct Saver<'a> {
    pub(super) args: &'a EvalArgs,
    pub(super) scenario: ScenarioFile,
    pub(super) base: EnvConfig,
    pub(super) model: Option<ModelSummary>,
    pub(super) out: OutputDir,
    pub(super) started: Instant,
    /// Read once when the run starts: every save names the same source.
    pub(super) source_revision: String,
}

impl Saver<'_> {
    /// The report of the events so far, written to the output folder.
    pub(super) fn save(
        &self,
        rows: report::EvalRows<'_>,
        health: &[(LoadPair, WorldHealth)],
        decision_steps: u64,
        car: &CarReport,
    ) -> Result<EvalReport, RunError> {
        let args = self.args;
        let mut summaries = report::summarize(rows.events);
        let mut world = WorldHealth::default();
        for (load, h) in health {
            if let Some(s) = summaries.iter_mut().find(|s| s.load == *load) {
                s.world = *h;
            }
            world.add(h);
        }
        let mut eval_report = EvalReport {
            command: "eval",
            source_revision: self.source_revision.clone(),
            policy: args.policy.clone(),
            runtime: args.runtime,
            gap_closing_s: self.base.maneuver.gap_closing_limit_s,
            settle_s: self.base.maneuver.settle_s,
            model: self.model.clone(),
            shield: ShieldSettings::of(&self.base.controller.shield),
            scenario: self.scenario.clone(),
            seed: args.seed,
            events_per_load: args.events,
            envs: args.envs,
            // The car's runtime steps the simulation once per tick.
            coarse_steps: (!args.runtime.is_car()).then_some(args.world.coarse_steps),
            release_guard_s: self.base.release_guard_s.unwrap_or_default() as f32,
            mixed_cav_floor: args.world.mixed_cav_floor,
            ssm: args.ssm,
            loads: summaries,
            unfinished_loads: args
                .pairs_to_run()
                .unwrap_or_default()
                .get(health.len()..)
                .unwrap_or_default()
                .iter()
                .map(|&(_, load)| load)
                .collect(),
            seeds_from_loads: if args.only.is_some() {
                args.loads.0.clone()
            } else {
                Vec::new()
            },
            decision_steps,
            other_collisions: world.other_collisions,
            world,
            wall_s: self.started.elapsed().as_secs_f64(),
            car: args.runtime.is_car().then(|| car.clone()),
            outputs: None,
        };
        let title = format!(
            "{} policy, shield {} ({}): outcome rates",
            args.policy.name(),
            args.shield.name(),
            args.rules.shield_rules.name()
        );
        let outputs =
            report::write_eval_outputs(&self.out, rows, &eval_report.loads, &eval_report, &title)?;
        eval_report.outputs = Some(outputs);
        Ok(eval_report)
    }
}

/// What the car-in-the-loop runs add to an evaluation's report.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CarReport {
    /// The message faults (`none`: no fault).
    pub faults: String,
    /// What the faults did.
    pub injected: FaultCounts,
    /// Ticks on which the controller fell back, by the fault it named.
    pub fallback_ticks: BTreeMap<String, u64>,
    /// With the controller behind the CAN bus: what the bus carried, the frame faults
    /// injected and the frames the ECU dropped by reason.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bus: Option<BusCounts>,
    /// With the controller behind the CAN bus: the frame faults (`none`: no fault).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame_faults: Option<String>,
    /// With the ECU program on a SocketCAN bus: deadline misses and latency.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub socket: Option<SocketCounts>,
}

impl CarReport {
    /// Adds `other` (a load pair, or an environment of one) to these totals.
    pub fn add(&mut self, other: &CarReport) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let CarReport {
            faults: _, // the same settings for every load pair
            injected,
            fallback_ticks,
            bus,
            frame_faults,
            socket,
        } = other;
        self.injected.add(injected);
        if let Some(b) = bus {
            self.bus.get_or_insert_with(BusCounts::default).add(b);
        }
        if self.frame_faults.is_none() {
            self.frame_faults.clone_from(frame_faults);
        }
        if let Some(s) = socket {
            self.socket.get_or_insert_with(SocketCounts::default).add(s);
        }
        for (reason, n) in fallback_ticks {
            *self.fallback_ticks.entry(reason.clone()).or_default() += n;
        }
    }
}

/// The car runs' lines of `train eval`'s human summary: the message faults or the bus, the
/// fallbacks, and the SocketCAN timing.
pub fn print_car_report(car: &CarReport) {
    let fallbacks: Vec<String> = car
        .fallback_ticks
        .iter()
        .map(|(reason, n)| format!("{reason}: {n}"))
        .collect();
    let fallbacks = if fallbacks.is_empty() {
        "none".to_string()
    } else {
        fallbacks.join(", ")
    };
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
