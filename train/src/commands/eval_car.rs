//! The car-in-the-loop runs of `train eval` (`--runtime controller`, `can`, `vcan`): the
//! car's controller drives each environment's scenarios, with message faults, the CAN bus
//! and its frame faults, or the ECU program on a SocketCAN bus. This module owns those
//! runs ([`run_car_pair`]) and the settings checked before anything runs
//! ([`socket_settings`], [`gui_settings`]); what they add to the report is
//! [`super::eval_report::CarReport`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::ProgressBar;
use join_env::car::faults::FaultSpec;
use join_env::car::frame_faults::FrameFaultSpec;
use join_env::car::socket::SocketSettings;
use join_env::car::CarRun;
use join_env::seed::{derive, Stream};
use join_env::{Budget, EnvConfig, EnvError, EnvJob, EventCounts, Outcome};
use sim_bridge::scenario::LoadPair;
use sim_bridge::sil::SilConfig;
use sim_bridge::world::{GuiConfig, Screenshot};
use train::cli::{EvalArgs, EvalPolicy};
use train::report::{self, CollisionRecord, DecisionRecord, EventOrigin, EventRecord};

use super::eval_report::CarReport;
use super::policies::{FixedPolicy, Model};
use super::RunError;

/// The ECU program's settings for `--runtime vcan`, checked before anything runs.
pub fn socket_settings(args: &EvalArgs) -> Result<SocketSettings, RunError> {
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
pub fn gui_settings(args: &EvalArgs) -> Result<Option<GuiConfig>, RunError> {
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

/// What every environment of a run through the car's controller shares.
pub struct CarSettings<'a> {
    /// The policy evaluated.
    pub policy: &'a EvalPolicy,
    /// Its network, for a `model:` policy.
    pub model: Option<&'a Model>,
    /// Where the traces go, if recorded.
    pub trace: Option<&'a std::path::Path>,
    /// The message faults.
    pub faults: FaultSpec,
    /// The controller behind the CAN bus (`Runtime::Can`).
    pub bus: bool,
    /// The frame faults on that bus.
    pub frame_faults: FrameFaultSpec,
    /// The ECU program on a SocketCAN bus (`Runtime::Vcan`).
    pub socket: Option<SocketSettings>,
    /// Where the candump logs of that bus go.
    pub can_log: Option<&'a std::path::Path>,
}

/// What one load pair's evaluation gave, over its environments.
#[derive(Debug, Default)]
pub struct PairOutput {
    /// Every event, finished or cut off.
    pub records: Vec<EventRecord>,
    /// The environments' counters, added up.
    pub counts: EventCounts,
    /// What the car-in-the-loop runtimes add (empty for the environment's).
    pub car: CarReport,
    /// SUMO's record of the collisions, environment by environment.
    pub collisions: Vec<CollisionRecord>,
    /// Every decision, when recorded (the environment runtime's).
    pub decisions: Vec<DecisionRecord>,
}

/// One load pair through the car's controller: environment `i` of `jobs` runs its
/// scenarios (its seed) in its own thread until its budget of finished events.
pub fn run_car_pair(
    jobs: Vec<EnvJob>,
    car: &CarSettings<'_>,
    seed: u64,
    load: LoadPair,
    bar: &ProgressBar,
    cancel: &AtomicBool,
) -> Result<PairOutput, RunError> {
    let results = std::thread::scope(|scope| {
        let handles: Vec<_> = jobs
            .into_iter()
            .enumerate()
            .map(|(i, job)| {
                // Named as the environment runtime's threads, so log lines name their
                // environment.
                std::thread::Builder::new()
                    .name(format!("env-{i}"))
                    .spawn_scoped(scope, move || {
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
            .map(|(i, h)| match h {
                Ok(h) => h.join().unwrap_or(Err(RunError::Env(EnvError::Worker(i)))),
                Err(_) => Err(RunError::Env(EnvError::Worker(i))),
            })
            .collect::<Vec<_>>()
    });
    let mut pair = PairOutput::default();
    for result in results {
        let env = result?;
        pair.records.extend(env.records);
        pair.counts.add(&env.counts);
        pair.car.add(&env.car);
        pair.collisions.extend(env.collisions);
    }
    Ok(pair)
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
) -> Result<PairOutput, RunError> {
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
    // The environment's events in order, one record each: the record's place is the
    // event's.
    let origin = |index: usize, event: &join_env::car::CarEvent| EventOrigin {
        env: EventOrigin::env_index(env_index),
        event: index as u64,
        joiner: event.joiner.clone(),
        ended_at_s: event.ended_at_s,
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
                record.origin = Some(origin(records.len(), &event));
                records.push(record);
                finished += 1;
                bar.inc(1);
            }
            // Cut off by the episode's end: counted, never an outcome.
            None => records.push(EventRecord::interrupted(
                load,
                steps,
                Some(event.maneuver),
                Some(origin(records.len(), &event)),
            )),
        }
    }
    run.close();
    if let (Some(dir), Some(bytes)) = (car.trace, run.take_trace()) {
        let path = dir.join(format!(
            "trace-{}-{}-env{env_index}.pjt",
            load.mixed_veh_per_h, load.platoon_veh_per_h
        ));
        join_env::write_atomic(&path, &bytes).map_err(train::report::ReportError::from)?;
    }
    let car_report = CarReport {
        faults: car.faults.to_string(),
        injected: run.fault_counts(),
        fallback_ticks: run.fallback_ticks(),
        bus: (car.bus || car.socket.is_some()).then(|| run.bus_counts()),
        frame_faults: (car.bus || car.socket.is_some()).then(|| car.frame_faults.to_string()),
        socket: car.socket.is_some().then(|| run.socket_counts()),
    };
    Ok(PairOutput {
        records,
        counts: *run.counters(),
        car: car_report,
        collisions: CollisionRecord::of_env(load, env_index, run.sumo_collisions()),
        decisions: Vec::new(),
    })
}
