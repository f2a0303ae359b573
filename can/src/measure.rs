//! The ECU's measurement channel (feature `std`): what a tick decided, beyond the two
//! frames it sent, for the evaluation that drives the loop. Not on the bus: a test bench
//! reads it the way a calibration tool reads an ECU over its debug link (XCP and the like),
//! while the car is driven only by what crosses the bus.
//!
//! `pj-ecu --measure` writes one line per tick, `tick ` and the JSON of a
//! [`MeasuredTick`]; the simulation's bridge reads it after the tick's frames.

use controller::state_machine::LastDecision;
use controller::{Action, Command, Observation, OBSERVATION_LEN};

/// The prefix of a measurement line.
pub const TICK_PREFIX: &str = "tick ";

/// One tick: its time, the controller's full command and the decision it made on it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasuredTick {
    /// The tick's time, ms.
    pub time_ms: u64,
    /// The controller's command (state, reason, acceleration, lane change).
    pub command: Command,
    /// The controller's last decision, if it made one on this tick.
    pub decision: Option<MeasuredDecision>,
}

/// A policy decision: what the policy saw and asked for.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasuredDecision {
    /// When, ms.
    pub time_ms: u64,
    /// The observation.
    pub observation: [f32; OBSERVATION_LEN],
    /// The policy's request.
    pub requested: Action,
}

impl MeasuredTick {
    /// The measurement of a tick at `time_ms` with `command`; `last` is the controller's
    /// last decision (kept only when made on this tick).
    pub fn new(time_ms: u64, command: Command, last: Option<&LastDecision>) -> Self {
        MeasuredTick {
            time_ms,
            command,
            decision: last
                .filter(|d| d.time_ms == time_ms)
                .map(|d| MeasuredDecision {
                    time_ms: d.time_ms,
                    observation: d.observation.0,
                    requested: d.requested,
                }),
        }
    }
}

impl MeasuredDecision {
    /// As the controller reports it.
    pub fn to_last_decision(&self) -> LastDecision {
        LastDecision {
            time_ms: self.time_ms,
            observation: Observation(self.observation),
            requested: self.requested,
        }
    }
}
