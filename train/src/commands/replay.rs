//! `train replay`: a trace of the car's controller replayed, every command compared bit
//! for bit. This module owns the replay, [`ReplayReport`] and its summary line.

use train::cli::{EvalPolicy, ReplayArgs};

use super::policies::{load_model, FixedPolicy};
use super::{to_json, CommandResult, Context, RunError};

/// Runs `train replay` and prints what it found.
pub fn run(args: &ReplayArgs, _: &Context) -> CommandResult {
    let report = replay(args)?;
    println!(
        "{}: {} controllers, {} ticks, {} messages: every command the same",
        args.trace.display(),
        report.controllers,
        report.ticks,
        report.messages
    );
    to_json(&report)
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

/// Runs `train replay`: every controller of the trace again, each command compared bit
/// for bit; a difference is an error naming the tick and both commands.
fn replay(args: &ReplayArgs) -> Result<ReplayReport, RunError> {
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
