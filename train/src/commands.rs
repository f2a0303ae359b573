//! What `train eval` and `train bench-env` do, on the real environment.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use controller::policy::Policy;
use controller::shield::{ShieldConfig, TtcThresholds};
use controller::{Action, ControllerConfig, Observation};
use indicatif::ProgressBar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sim_bridge::bare::{self, TraciTiming};
use sim_bridge::scenario::{LoadPair, Scenario, ScenarioConfig};
use sim_bridge::sil::faults::{FaultCounts, FaultSpec};
use sim_bridge::sil::frame_faults::FrameFaultSpec;
use sim_bridge::sil::socket::{SocketCounts, SocketSettings};
use sim_bridge::sil::SilConfig;
use sim_bridge::world::{GuiConfig, Screenshot};
use std::collections::BTreeMap;
use train::bench::{self, Breakdown, Comparison};
use train::env::{
    run_parallel, run_parallel_until, Agent, Budget, EnvConfig, EnvError, EnvJob, EnvRun,
    EventCounts, ManeuverSettings, Outcome, Step,
};
use train::output::OutputDir;
use train::report::{self, EvalOutputs, EventRecord, LoadSummary, OutcomeKind, WorldHealth};
use train::seed::{derive, Stream};
use train::sil::{BusCounts, CarRun};

use train::cli::{BenchArgs, EvalArgs, EvalPolicy, PolicyKind, ReplayArgs, Runtime, ShowArgs};

/// A command failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The environment cannot go on.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// The outputs could not be written.
    #[error(transparent)]
    Report(#[from] report::ReportError),
    /// Timing bare SUMO failed.
    #[error(transparent)]
    Bench(#[from] bare::BareError),
    /// The bare-SUMO scenario could not be generated.
    #[error(transparent)]
    Scenario(#[from] sim_bridge::scenario::ScenarioError),
    /// A model blob could not be used.
    #[error("model {path:?}: {message}")]
    Model {
        /// The blob's file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A later load pair failed; the pairs before it are saved.
    #[error("{source} (the {saved} of {total} load pairs finished before are saved in {dir:?})")]
    Unfinished {
        /// Load pairs finished and saved.
        saved: usize,
        /// Load pairs asked for.
        total: usize,
        /// Where they are.
        dir: std::path::PathBuf,
        /// What failed.
        source: Box<RunError>,
    },
    /// Stopped by a signal; the pairs finished before are saved.
    #[error("interrupted: {saved} of {total} load pairs finished and saved in {dir:?}")]
    Interrupted {
        /// Load pairs finished and saved.
        saved: usize,
        /// Load pairs asked for.
        total: usize,
        /// Where they are.
        dir: std::path::PathBuf,
    },
    /// The arguments do not go together.
    #[error("{0}")]
    Arguments(String),
    /// A trace file could not be written.
    #[error("trace {path:?}: {source}")]
    Trace {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The event records and the environment's own counters disagree.
    #[error("event bookkeeping mismatch at load {load}: the run recorded {ours:?}, the environment counted {env:?}")]
    Bookkeeping {
        /// Load pair.
        load: LoadPair,
        /// Our counts (success, failure, collision, abandoned, fault, interrupted).
        ours: [u64; 6],
        /// The environment's.
        env: [u64; 6],
    },
}

/// A `model:` policy's network, as its blob holds it: `f32` (`controller::blob`) or the
/// int8 variant (`controller::quant`).
#[derive(Debug, Clone)]
pub enum Model {
    /// The trained network.
    F32(Box<controller::Mlp>),
    /// The quantised one.
    Int8(Box<controller::quant::QuantMlp>),
}

impl Policy for Model {
    fn decide(&self, observation: &Observation) -> controller::Decision {
        match self {
            Model::F32(m) => m.decide(observation),
            Model::Int8(q) => q.decide(observation),
        }
    }
}

/// A fixed policy (`train eval`, the benches): for the environment an [`Agent`], for the
/// car's controller a `controller::Policy` (decided on `&self`: the random one keeps its
/// generator behind a `RefCell`). Both draw the same random actions from the same seed.
enum FixedPolicy {
    Scripted(controller::baseline::Baseline),
    Random(Box<std::cell::RefCell<ChaCha8Rng>>),
    Model(Model),
}

impl FixedPolicy {
    fn for_eval(policy: &EvalPolicy, model: Option<&Model>, seed: u64) -> Self {
        match (policy, model) {
            (EvalPolicy::Model(_), Some(m)) => FixedPolicy::Model(m.clone()),
            (EvalPolicy::Random, _) => FixedPolicy::new(PolicyKind::Random, seed),
            _ => FixedPolicy::new(PolicyKind::Scripted, seed),
        }
    }

    fn new(kind: PolicyKind, seed: u64) -> Self {
        match kind {
            PolicyKind::Scripted => {
                FixedPolicy::Scripted(controller::baseline::Baseline::default())
            }
            PolicyKind::Random => FixedPolicy::Random(Box::new(std::cell::RefCell::new(
                ChaCha8Rng::seed_from_u64(seed),
            ))),
        }
    }
}

impl Policy for FixedPolicy {
    fn decide(&self, observation: &Observation) -> controller::Decision {
        match self {
            FixedPolicy::Scripted(b) => b.decide(observation),
            FixedPolicy::Model(m) => m.decide(observation),
            FixedPolicy::Random(rng) => {
                let index = rng
                    .borrow_mut()
                    .gen_range(0..controller::action::ACTION_COUNT);
                controller::Decision {
                    action: Action::from_index(index).unwrap_or(Action::Hold),
                    outputs: [0.0; controller::action::ACTION_COUNT],
                }
            }
        }
    }
}

impl Agent for FixedPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        self.decide(observation).action
    }
}

/// A joiner policy that also writes down every event of its environment (for `train eval`).
struct Recorder {
    policy: FixedPolicy,
    load: LoadPair,
    records: Vec<EventRecord>,
}

impl Agent for Recorder {
    fn act(&mut self, observation: &Observation) -> Action {
        self.policy.decide(observation).action
    }

    fn observe(&mut self, step: &Step) {
        if let Some(record) = EventRecord::of_step(self.load, step) {
            self.records.push(record);
        } else if step.truncated {
            // The episode ended with this event still running (docs/MDP.md: counted, never
            // dropped); it is not one of the N finished events.
            self.records.push(EventRecord {
                load: self.load,
                outcome: OutcomeKind::Interrupted,
                decision_steps: step.info.event_decision_step,
                join_distance_m: None,
                failure_reason: None,
                veto: None,
                maneuver: step.info.maneuver,
            });
        }
    }
}

/// What a `model:` policy's blob says about itself.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// The blob's file.
    pub path: std::path::PathBuf,
    /// dqn, ddqn or ppo-actor.
    pub kind: &'static str,
    /// f32 (`controller::blob`) or int8 (`controller::quant`).
    pub format: &'static str,
    /// The name stored in the blob.
    pub name: String,
    /// Decision steps it was trained for.
    pub decision_steps: u64,
    /// The source revision that trained it.
    pub source_revision: String,
}

/// Reads and checks a flash blob, `f32` or int8 (told apart by the magic).
fn load_model(path: &std::path::Path) -> Result<(Model, ModelSummary), RunError> {
    let bytes = std::fs::read(path).map_err(|e| RunError::Model {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let invalid = |e: controller::blob::BlobError| RunError::Model {
        path: path.to_path_buf(),
        message: format!("not a valid model blob: {e}"),
    };
    let (model, info, format) = if bytes.starts_with(&controller::quant::MAGIC) {
        let (q, info) = controller::quant::load(&bytes).map_err(invalid)?;
        (Model::Int8(Box::new(q)), info, "int8")
    } else {
        let (mlp, info) = controller::blob::load(&bytes).map_err(invalid)?;
        (Model::F32(Box::new(mlp)), info, "f32")
    };
    let kind = match info.kind {
        controller::blob::ModelKind::Dqn => "dqn",
        controller::blob::ModelKind::Ddqn => "ddqn",
        controller::blob::ModelKind::PpoActor => "ppo-actor",
    };
    Ok((
        model,
        ModelSummary {
            path: path.to_path_buf(),
            kind,
            format,
            name: info.name.to_string(),
            decision_steps: info.training.decision_steps,
            source_revision: info.training.source_revision.to_string(),
        },
    ))
}

/// The shield an evaluation ran with, as the reports record it.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ShieldSettings {
    /// off, veto or substitute.
    pub mode: &'static str,
    /// The rule set (ttc, paper-ttc, rss, both).
    pub rules: &'static str,
    /// Least TTC before a lane change, s.
    pub ttc_lane_change_s: f32,
    /// Least TTC before a lane-keeping action, s.
    pub ttc_keep_lane_s: f32,
    /// Least gap to the landing neighbours before a lane change (ttc, both), m.
    pub lane_change_min_gap_m: f32,
}

impl ShieldSettings {
    fn of(config: &ShieldConfig) -> ShieldSettings {
        ShieldSettings {
            mode: config.mode.name(),
            rules: config.rules.name(),
            ttc_lane_change_s: config.ttc.lane_change,
            ttc_keep_lane_s: config.ttc.keep_lane,
            lane_change_min_gap_m: config.lane_change_min_gap,
        }
    }
}

/// What `train eval --json` prints and `summary.json` holds.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    /// "eval".
    pub command: &'static str,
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
    /// Master seed.
    pub seed: u64,
    /// Finished events asked for per load pair.
    pub events_per_load: u64,
    /// Environments run in parallel per load pair (they share the events).
    pub envs: u16,
    /// Most simulation steps per TraCI round trip (`null`: the world's default, 5).
    pub coarse_steps: Option<u32>,
    /// Results per load pair.
    pub loads: Vec<LoadSummary>,
    /// Load pairs asked for but not (yet) run: empty once the evaluation is complete.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub unfinished_loads: Vec<LoadPair>,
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
    fn add(&mut self, other: &CarReport) {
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

/// The ECU program's settings for `--runtime vcan`, checked before anything runs.
fn socket_settings(args: &EvalArgs) -> Result<SocketSettings, RunError> {
    let policy = match &args.policy {
        EvalPolicy::Scripted => "scripted".to_owned(),
        EvalPolicy::Model(path) => format!("model:{}", path.display()),
        EvalPolicy::Random => {
            return Err(RunError::Arguments(
                "--runtime vcan runs scripted or model:PATH policies (the ECU's random draws are not the run's)".to_owned(),
            ))
        }
    };
    let ecu = match &args.ecu {
        Some(path) => path.clone(),
        None => std::env::current_exe()
            .map_err(|e| RunError::Arguments(format!("finding pj-ecu next to this program: {e}")))?
            .with_file_name("pj-ecu"),
    };
    if !ecu.is_file() {
        return Err(RunError::Arguments(format!(
            "the ECU program {} is missing: build it with `cargo build --release -p hil-ecu` or give --ecu",
            ecu.display()
        )));
    }
    let interface = &args.can_interface;
    if !std::path::Path::new("/sys/class/net")
        .join(interface)
        .exists()
    {
        return Err(RunError::Arguments(format!(
            "no CAN interface {interface}: this kernel may have no SocketCAN; run inside `bash hil/vm/vcan-vm.sh -- ...`"
        )));
    }
    if let Some(dir) = &args.can_log {
        std::fs::create_dir_all(dir)
            .map_err(|e| RunError::Arguments(format!("--can-log {}: {e}", dir.display())))?;
    }
    Ok(SocketSettings {
        interface: interface.clone(),
        ecu,
        policy,
        log: None,
        // Generous: in the VM the CPU is emulated.
        deadline: std::time::Duration::from_secs(2),
    })
}

/// The window of `--gui`, checked before anything runs: a display, sumo-gui, the
/// screenshot's file name and folder.
fn gui_settings(args: &EvalArgs) -> Result<Option<GuiConfig>, RunError> {
    if !args.gui {
        return Ok(None);
    }
    if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        return Err(RunError::Arguments(
            "--gui opens a sumo-gui window, and DISPLAY is not set: run it in a desktop session, or on a virtual display with `xvfb-run -a train eval ...` (as scripts/gui-screenshot.sh does)".to_owned(),
        ));
    }
    sim_bridge::sumo::find_sumo_gui().map_err(|e| RunError::Arguments(format!("--gui: {e}")))?;
    // The scenario every environment of `train eval` runs (the default step length).
    let mut gui = GuiConfig::real_time(EnvConfig::default().scenario.step_length_s);
    if let Some(ms) = args.gui_delay_ms {
        gui.step_delay = Duration::from_millis(ms);
    }
    if let Some(file) = &args.gui_screenshot {
        let bad = |what: String| {
            RunError::Arguments(format!("--gui-screenshot {}: {what}", file.display()))
        };
        if file.to_str().is_none() {
            return Err(bad("sumo-gui takes UTF-8 file names only".to_owned()));
        }
        let file = std::path::absolute(file).map_err(|e| bad(e.to_string()))?;
        if let Some(dir) = file.parent() {
            std::fs::create_dir_all(dir).map_err(|e| bad(format!("its folder: {e}")))?;
        }
        gui.screenshot = Some(Screenshot {
            file,
            after_join_s: f64::from(args.gui_screenshot_after),
            size: Screenshot::FIGURE_SIZE,
        });
    }
    Ok(Some(gui))
}

/// Runs `train eval`. The output folder is checked before anything runs, and the outputs
/// are written again after every finished load pair, so a failure or an interruption
/// (`cancel` set, e.g. by SIGINT) later keeps every pair already done; the report's
/// `unfinished_loads` lists the rest.
pub fn eval(
    args: &EvalArgs,
    show_progress: bool,
    cancel: &AtomicBool,
) -> Result<EvalReport, RunError> {
    let started = Instant::now();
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
    let socket = if args.runtime == Runtime::Vcan {
        Some(socket_settings(args)?)
    } else {
        None
    };
    if args.frame_faults.is_some() && !matches!(args.runtime, Runtime::Can | Runtime::Vcan) {
        return Err(RunError::Arguments(
            "--frame-faults sit on the CAN bus: it needs --runtime can or vcan".to_owned(),
        ));
    }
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
    let loads = &args.loads.0;
    let bar = train::progress::bar(args.events * loads.len() as u64, "events", show_progress);
    let mut records = Vec::new();
    let mut decision_steps = 0;
    let mut health = Vec::new();
    let shield = ShieldConfig {
        mode: args.shield,
        rules: args.shield_rules,
        ttc: TtcThresholds {
            lane_change: args.ttc_lane_change,
            keep_lane: args.ttc_keep_lane,
        },
        lane_change_min_gap: args.lane_change_min_gap,
        ..ShieldConfig::DEFAULT
    };
    let title = format!(
        "{} policy, shield {} ({}): outcome rates",
        args.policy.name(),
        args.shield.name(),
        args.shield_rules.name()
    );
    let save = |records: &[EventRecord],
                health: &[(LoadPair, WorldHealth)],
                decision_steps: u64,
                car: &CarReport|
     -> Result<EvalReport, RunError> {
        let mut summaries = report::summarize(records);
        let mut world = WorldHealth::default();
        for (load, h) in health {
            if let Some(s) = summaries.iter_mut().find(|s| s.load == *load) {
                s.world = *h;
            }
            world.add(h);
        }
        let mut eval_report = EvalReport {
            command: "eval",
            policy: args.policy.clone(),
            runtime: args.runtime,
            gap_closing_s: args.gap_closing_s,
            settle_s: ManeuverSettings::DEFAULT.settle_s,
            model: model_summary.clone(),
            shield: ShieldSettings::of(&shield),
            seed: args.seed,
            events_per_load: args.events,
            envs: args.envs,
            coarse_steps: args.coarse_steps,
            loads: summaries,
            unfinished_loads: loads.get(health.len()..).unwrap_or_default().to_vec(),
            decision_steps,
            other_collisions: world.other_collisions,
            world,
            wall_s: started.elapsed().as_secs_f64(),
            car: args.runtime.is_car().then(|| car.clone()),
            outputs: None,
        };
        let outputs =
            report::write_eval_outputs(&out, records, &eval_report.loads, &eval_report, &title)?;
        eval_report.outputs = Some(outputs);
        Ok(eval_report)
    };
    let unfinished = |source: RunError, saved: usize| RunError::Unfinished {
        saved,
        total: loads.len(),
        dir: out.path().to_path_buf(),
        source: Box::new(source),
    };
    let mut last_saved = None;
    let mut car_report = CarReport {
        faults: args.faults.unwrap_or(FaultSpec::NONE).to_string(),
        ..CarReport::default()
    };
    for (index, &load) in loads.iter().enumerate() {
        bar.set_message(load.to_string());
        let seed = derive(args.seed, Stream::LoadPair, index as u64);
        let config = EnvConfig {
            seed,
            loads: load,
            controller: ControllerConfig {
                shield,
                ..ControllerConfig::DEFAULT
            },
            max_coarse_steps: args.coarse_steps,
            maneuver: ManeuverSettings {
                gap_closing_limit_s: args.gap_closing_s,
                ..ManeuverSettings::DEFAULT
            },
            ..EnvConfig::default()
        };
        // Environment i and its policy take the i-th seeds of their streams: a run with one
        // environment is the first environment of a run with more.
        let mut jobs = EnvJob::split(&config, usize::from(args.envs), Budget::Events(args.events));
        if let (Some(gui), Some(first)) = (&gui, jobs.first_mut()) {
            let mut gui = gui.clone();
            // One picture: of the first load pair's first join.
            if index > 0 {
                gui.screenshot = None;
            }
            first.config.gui = Some(gui);
        }
        let (pair_records, counts, pair_car) = match args.runtime {
            Runtime::Env => {
                let runs = run_parallel_until(
                    jobs,
                    |i| Recorder {
                        policy: FixedPolicy::for_eval(
                            &args.policy,
                            model.as_ref(),
                            derive(seed, Stream::Policy, i as u64),
                        ),
                        load,
                        records: Vec::new(),
                    },
                    |_, step| {
                        if step.outcome.is_some() {
                            bar.inc(1);
                        }
                    },
                    cancel,
                )
                .map_err(|e| unfinished(e.into(), index))?;
                let mut counts = EventCounts::default();
                let mut pair_records = Vec::new();
                for run in runs {
                    counts.add(&run.counts);
                    pair_records.extend(run.agent.records);
                }
                (pair_records, counts, CarReport::default())
            }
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
                    .map_err(|e| unfinished(e, index))?
            }
        };
        if cancel.load(Ordering::Relaxed) {
            // This pair was cut short: only the finished ones count.
            bar.finish_and_clear();
            return Err(RunError::Interrupted {
                saved: index,
                total: loads.len(),
                dir: out.path().to_path_buf(),
            });
        }
        car_report.add(&pair_car);
        let first = records.len();
        records.extend(pair_records);
        check_bookkeeping(load, records.get(first..).unwrap_or_default(), &counts)
            .map_err(|e| unfinished(e, index))?;
        decision_steps += counts.decision_steps;
        health.push((load, WorldHealth::of(&counts)));
        last_saved = Some(save(&records, &health, decision_steps, &car_report)?);
        tracing::info!(%load, decision_steps = counts.decision_steps, episodes = counts.episodes, "load pair done");
    }
    bar.finish_and_clear();
    match last_saved {
        Some(report) => Ok(report),
        None => save(&records, &health, decision_steps, &car_report),
    }
}

/// What every environment of a run through the car's controller shares.
struct CarSettings<'a> {
    policy: &'a EvalPolicy,
    model: Option<&'a Model>,
    /// Where the traces go, if recorded.
    trace: Option<&'a std::path::Path>,
    /// The message faults.
    faults: FaultSpec,
    /// The controller behind the CAN bus (`Runtime::Can`).
    bus: bool,
    /// The frame faults on that bus.
    frame_faults: FrameFaultSpec,
    /// The ECU program on a SocketCAN bus (`Runtime::Vcan`).
    socket: Option<SocketSettings>,
    /// Where the candump logs of that bus go.
    can_log: Option<&'a std::path::Path>,
}

/// One load pair through the car's controller: environment `i` of `jobs` runs its
/// scenarios (its seed) in its own thread until its budget of finished events.
fn run_car_pair(
    jobs: Vec<EnvJob>,
    car: &CarSettings<'_>,
    seed: u64,
    load: LoadPair,
    bar: &ProgressBar,
    cancel: &AtomicBool,
) -> Result<(Vec<EventRecord>, EventCounts, CarReport), RunError> {
    let results = std::thread::scope(|scope| {
        let handles: Vec<_> = jobs
            .into_iter()
            .enumerate()
            .map(|(i, job)| {
                scope.spawn(move || {
                    run_car_env(
                        job,
                        car,
                        (i, derive(seed, Stream::Policy, i as u64)),
                        load,
                        bar,
                        cancel,
                    )
                })
            })
            .collect();
        handles
            .into_iter()
            .enumerate()
            .map(|(i, h)| h.join().unwrap_or(Err(RunError::Env(EnvError::Worker(i)))))
            .collect::<Vec<_>>()
    });
    let mut records = Vec::new();
    let mut counts = EventCounts::default();
    let mut car_report = CarReport::default();
    for result in results {
        let (r, c, car) = result?;
        records.extend(r);
        counts.add(&c);
        car_report.add(&car);
    }
    Ok((records, counts, car_report))
}

/// One environment of [`run_car_pair`]: events until its budget of finished ones, each
/// recorded (an interrupted one too, as the environment's runs record it).
fn run_car_env(
    job: EnvJob,
    car: &CarSettings<'_>,
    (env_index, policy_seed): (usize, u64),
    load: LoadPair,
    bar: &ProgressBar,
    cancel: &AtomicBool,
) -> Result<(Vec<EventRecord>, EventCounts, CarReport), RunError> {
    let policy = FixedPolicy::for_eval(car.policy, car.model, policy_seed);
    let mut run = CarRun::new(job.config, SilConfig::DEFAULT, policy);
    run.set_faults(car.faults);
    run.set_bus(car.bus);
    run.set_frame_faults(car.frame_faults);
    run.set_socket(car.socket.clone().map(|mut s| {
        s.log = car.can_log.map(|dir| {
            dir.join(format!(
                "can-{}-{}-env{env_index}.log",
                load.mixed_veh_per_h, load.platoon_veh_per_h
            ))
        });
        s
    }));
    if car.trace.is_some() {
        run.record_trace(&car.policy.name());
    }
    let wanted = match job.budget {
        Budget::Events(n) => n,
        Budget::DecisionSteps(_) => u64::MAX,
    };
    let mut records = Vec::new();
    let mut finished = 0u64;
    while finished < wanted && !cancel.load(Ordering::Relaxed) {
        let event = run.next_event()?;
        let steps = u32::try_from(event.decisions.len()).unwrap_or(u32::MAX);
        match event.outcome {
            Some(outcome) => {
                let mut record = EventRecord::of(load, &outcome, steps);
                if outcome == Outcome::Abandoned {
                    record.veto = event.veto.as_ref().map(report::veto_text);
                }
                record.maneuver = Some(event.maneuver);
                records.push(record);
                finished += 1;
                bar.inc(1);
            }
            // Cut off by the episode's end: counted, never an outcome.
            None => records.push(EventRecord {
                load,
                outcome: OutcomeKind::Interrupted,
                decision_steps: steps,
                join_distance_m: None,
                failure_reason: None,
                veto: None,
                maneuver: Some(event.maneuver),
            }),
        }
    }
    run.close();
    if let (Some(dir), Some(bytes)) = (car.trace, run.take_trace()) {
        let path = dir.join(format!(
            "trace-{}-{}-env{env_index}.pjt",
            load.mixed_veh_per_h, load.platoon_veh_per_h
        ));
        train::report::write_atomic(&path, &bytes)?;
    }
    let car_report = CarReport {
        faults: car.faults.to_string(),
        injected: run.fault_counts(),
        fallback_ticks: run.fallback_ticks(),
        bus: (car.bus || car.socket.is_some()).then(|| run.bus_counts()),
        frame_faults: (car.bus || car.socket.is_some()).then(|| car.frame_faults.to_string()),
        socket: car.socket.is_some().then(|| run.socket_counts()),
    };
    Ok((records, *run.counters(), car_report))
}

/// What `train replay` found: the trace replayed to the same commands.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    /// The policy replayed with.
    pub policy: String,
    /// Controllers (join attempts) in the trace.
    pub controllers: u32,
    /// Ticks replayed.
    pub ticks: u64,
    /// Messages fed.
    pub messages: u64,
}

/// What `train show` wrote.
#[derive(Debug, Serialize)]
pub struct ShowReport {
    /// Ticks of the event.
    pub ticks: usize,
    /// When the joiner reached the platoon lane, s after its selection.
    pub landing_s: Option<f64>,
    /// The figure.
    pub svg: std::path::PathBuf,
    /// Its PNG.
    pub png: std::path::PathBuf,
    /// The series.
    pub csv: std::path::PathBuf,
}

/// `train show`: one event of a trace as a figure and a CSV.
pub fn show(args: &ShowArgs) -> Result<ShowReport, RunError> {
    let bytes = std::fs::read(&args.trace).map_err(|source| RunError::Trace {
        path: args.trace.clone(),
        source,
    })?;
    let bad = |message: String| RunError::Trace {
        path: args.trace.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, message),
    };
    let series = train::show::read_event(&bytes, args.event).map_err(|e| bad(e.to_string()))?;
    let platoon_lane = ControllerConfig::DEFAULT.road.platoon_lane;
    let svg = train::show::event_svg(&series, platoon_lane)
        .map_err(|e| RunError::Arguments(format!("drawing the event: {e}")))?;
    std::fs::create_dir_all(&args.out).map_err(|source| RunError::Trace {
        path: args.out.clone(),
        source,
    })?;
    let stem = format!("event-{}", args.event);
    let svg_path = args.out.join(format!("{stem}.svg"));
    let csv_path = args.out.join(format!("{stem}.csv"));
    let png = train::figure::write_svg_and_png(&svg_path, &svg)?;
    train::report::write_atomic(&csv_path, train::show::series_csv(&series).as_bytes())?;
    Ok(ShowReport {
        ticks: series.samples.len(),
        landing_s: series.landing_s(platoon_lane),
        svg: svg_path,
        png,
        csv: csv_path,
    })
}

/// Runs `train replay`: every controller of the trace again, each command compared bit
/// for bit; a difference is an error naming the tick and both commands.
pub fn replay(args: &ReplayArgs) -> Result<ReplayReport, RunError> {
    use controller::trace::{Record, TraceReader};
    let bytes = std::fs::read(&args.trace).map_err(|source| RunError::Trace {
        path: args.trace.clone(),
        source,
    })?;
    let bad = |e: controller::trace::TraceError| RunError::Trace {
        path: args.trace.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()),
    };
    let named = match TraceReader::new(&bytes).map_err(bad)?.next() {
        Some(Ok(Record::Policy(name))) => Some(name.to_string()),
        _ => None,
    };
    let policy = match (&args.policy, &named) {
        (Some(p), _) => p.clone(),
        (None, Some(name)) => train::cli::parse_policy(name).map_err(|e| {
            RunError::Arguments(format!(
                "the trace names the policy {name:?}: {e}; give --policy"
            ))
        })?,
        (None, None) => {
            return Err(RunError::Arguments(
                "the trace names no policy: give --policy".into(),
            ))
        }
    };
    let model = match &policy {
        EvalPolicy::Random => {
            return Err(RunError::Arguments(
                "a random policy's draws are not in the trace: it cannot be replayed".into(),
            ))
        }
        EvalPolicy::Model(path) => Some(load_model(path)?.0),
        EvalPolicy::Scripted => None,
    };
    let car = FixedPolicy::for_eval(&policy, model.as_ref(), 0);
    let replayed = controller::trace::replay(&bytes, &car).map_err(bad)?;
    if let Some(d) = replayed.first_difference {
        return Err(RunError::Arguments(format!(
            "tick {} (t = {} ms) commands {:?}; the trace holds {:?}",
            d.tick, d.now_ms, d.replayed, d.recorded
        )));
    }
    Ok(ReplayReport {
        policy: policy.name(),
        controllers: replayed.controllers,
        ticks: replayed.ticks,
        messages: replayed.messages,
    })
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
    /// Policy.
    pub policy: PolicyKind,
    /// Environments in parallel (independent, one thread and one SUMO each).
    pub envs: u16,
    /// Environment i and its SUMO pinned to CPU i.
    pub pinned: bool,
    /// The next episode was prepared in the background.
    pub prefetch: bool,
    /// Most simulation steps per TraCI round trip (`null`: the world's default, 5).
    pub coarse_steps: Option<u32>,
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
pub fn bench_env(args: &BenchArgs, show_progress: bool) -> Result<BenchReport, RunError> {
    let config = EnvConfig {
        seed: args.seed,
        loads: args.loads,
        prefetch_episode: !args.no_prefetch,
        max_coarse_steps: args.coarse_steps,
        ..EnvConfig::default()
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
        policy: args.policy,
        envs: args.envs,
        pinned: args.pin,
        prefetch: !args.no_prefetch,
        coarse_steps: args.coarse_steps,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_policy_is_seeded_and_covers_all_actions() {
        let observation = Observation::default();
        let run = |seed| {
            let mut policy = FixedPolicy::new(PolicyKind::Random, seed);
            (0..600)
                .map(|_| policy.act(&observation))
                .collect::<Vec<_>>()
        };
        let actions = run(3);
        assert_eq!(actions, run(3));
        assert_ne!(actions, run(4));
        for action in Action::ALL {
            let share = actions.iter().filter(|&&a| a == action).count() as f64 / 600.0;
            // 1/6 each; 600 draws keep every share within 0.1 of it with overwhelming odds.
            assert!((share - 1.0 / 6.0).abs() < 0.1, "{action:?}: {share}");
        }
    }

    #[test]
    fn bookkeeping_mismatch_is_an_error() {
        let load = LoadPair::new(500, 500);
        let records = vec![EventRecord {
            load,
            outcome: OutcomeKind::Success,
            decision_steps: 3,
            join_distance_m: Some(11.0),
            failure_reason: None,
            veto: None,
            maneuver: None,
        }];
        let mut counts = EventCounts {
            success: 1,
            ..EventCounts::default()
        };
        check_bookkeeping(load, &records, &counts).unwrap();
        counts.collision = 1;
        assert!(matches!(
            check_bookkeeping(load, &records, &counts),
            Err(RunError::Bookkeeping { .. })
        ));
    }
}
