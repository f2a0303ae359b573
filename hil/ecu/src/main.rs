//! `pj-ecu`: the platoon-joining controller as an ECU on a SocketCAN interface.
//!
//! It opens the interface, prints `ready` on stdout, and then runs the controller's bus
//! node (`can::Ecu`, docs/CAN.md): every received frame goes through the receive checks;
//! each good `SimClock` frame ticks the controller, and the `ControlCommand` and
//! `ControllerStatus` frames go out. It stops when its standard input closes (the
//! bridge that started it is done) or after `--ticks` ticks, and then prints `report `
//! and one JSON line: ticks run, frames received, dropped by reason, and what the node did not pass
//! on. With `--measure` each tick also prints `tick ` and its full command and decision
//! as JSON (`can::measure`). Exit codes: 0 done, 1 a bad argument or policy file, 2 the interface failed.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use can::measure::{MeasuredTick, TICK_PREFIX};
use can::rx::DropReason;
use can::socket::Bus;
use can::Ecu;
use clap::Parser;
use controller::trace::{Record, TraceReader};
use controller::{Baseline, Controller, ControllerConfig, Decision, Mlp, Observation, Policy};

/// The prefix of the final report line.
const REPORT_PREFIX: &str = "report ";

/// The controller as an ECU on a SocketCAN interface.
#[derive(Debug, Parser)]
#[command(name = "pj-ecu", version)]
struct Args {
    /// The SocketCAN interface, e.g. vcan0.
    #[arg(long)]
    interface: String,
    /// The policy: scripted (the rule-based baseline) or model:PATH (a flash blob).
    #[arg(long, default_value = "scripted", value_name = "scripted|model:PATH")]
    policy: String,
    /// The controller's configuration: a trace file (`controller::trace`; its first start
    /// record's configuration, as `train eval --runtime vcan` writes it) or JSON
    /// (`controller::ControllerConfig`, finite values only); the default without it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop after this many ticks (default: when standard input closes).
    #[arg(long, value_name = "N")]
    ticks: Option<u64>,
    /// Also write each tick's full command and decision to stdout, one `tick {json}` line
    /// after the tick's frames (`can::measure`: the bench's measurement channel).
    #[arg(long)]
    measure: bool,
}

/// The policies an ECU can run.
enum EcuPolicy {
    Scripted(Baseline),
    Model(Box<Mlp>),
}

impl Policy for EcuPolicy {
    fn decide(&self, observation: &Observation) -> Decision {
        match self {
            EcuPolicy::Scripted(b) => b.decide(observation),
            EcuPolicy::Model(m) => m.decide(observation),
        }
    }
}

fn policy(spec: &str) -> Result<EcuPolicy, String> {
    if spec == "scripted" {
        return Ok(EcuPolicy::Scripted(Baseline::default()));
    }
    let path = spec
        .strip_prefix("model:")
        .ok_or_else(|| format!("--policy {spec}: expected scripted or model:PATH"))?;
    let bytes = std::fs::read(path).map_err(|e| format!("--policy {spec}: reading {path}: {e}"))?;
    let (mlp, _) = controller::blob::load(&bytes)
        .map_err(|e| format!("--policy {spec}: {path} is not a model blob: {e}"))?;
    Ok(EcuPolicy::Model(Box::new(mlp)))
}

fn config(path: Option<&PathBuf>) -> Result<ControllerConfig, String> {
    let Some(path) = path else {
        return Ok(ControllerConfig::DEFAULT);
    };
    let what = |e: &dyn std::fmt::Display| format!("--config {}: {e}", path.display());
    let bytes = std::fs::read(path).map_err(|e| what(&e))?;
    // A trace (`controller::trace`): the configuration of its first start record.
    if let Ok(reader) = TraceReader::new(&bytes) {
        for record in reader {
            if let Record::Start(config) = record.map_err(|e| what(&e))? {
                return Ok(config);
            }
        }
        return Err(what(&"the trace has no controller start record"));
    }
    serde_json::from_slice(&bytes).map_err(|e| what(&e))
}

fn main() {
    let args = Args::parse();
    let (policy, config) = match (policy(&args.policy), config(args.config.as_ref())) {
        (Ok(p), Ok(c)) => (p, c),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("pj-ecu: {e}");
            std::process::exit(1);
        }
    };
    if let Err(e) = run(&args, Controller::new(config, policy)) {
        eprintln!("pj-ecu: {e}");
        std::process::exit(2);
    }
}

fn run(args: &Args, controller: Controller<EcuPolicy>) -> std::io::Result<()> {
    let mut bus = Bus::open(&args.interface)?;
    let mut node = Ecu::new(controller);
    let stop = Arc::new(AtomicBool::new(false));
    if args.ticks.is_none() {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            // Lines are ignored; the end of the input is the signal.
            for _ in std::io::stdin().lock().lines() {}
            stop.store(true, Ordering::Relaxed);
        });
    }
    println!("ready");
    std::io::stdout().flush()?;
    let (mut ticks, mut received) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed) && args.ticks.is_none_or(|n| ticks < n) {
        let Some(frame) = bus.receive(Duration::from_millis(100))? else {
            continue;
        };
        received += 1;
        if let Some(out) = node.receive(&frame) {
            ticks += 1;
            if let Some((command, status)) = out.frames {
                bus.send(&command)?;
                bus.send(&status)?;
            }
            if args.measure {
                let tick =
                    MeasuredTick::new(out.time_ms, out.command, node.controller().last_decision());
                let json = serde_json::to_string(&tick).map_err(std::io::Error::other)?;
                let mut stdout = std::io::stdout().lock();
                writeln!(stdout, "{TICK_PREFIX}{json}")?;
                stdout.flush()?;
            }
        }
    }
    let dropped: serde_json::Map<String, serde_json::Value> = DropReason::ALL
        .iter()
        .map(|&r| (r.name().to_owned(), node.dropped(r).into()))
        .collect();
    let counts = node.counts();
    let report = serde_json::json!({
        "ticks": ticks,
        "frames_received": received,
        "frames_skipped": bus.skipped(),
        "dropped": dropped,
        "undecodable": counts.undecodable,
        "overflow": counts.overflow,
        "rejected": counts.rejected,
        "unencodable": counts.unencodable,
        "saturated": counts.saturated,
    });
    println!("{REPORT_PREFIX}{report}");
    Ok(())
}
