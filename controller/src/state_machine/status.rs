//! What a tick reports: the controller's state, the reason for its command, and the
//! command.

use crate::action::Action;
use crate::messages::{MessageError, Millis};
use crate::observation::{Observation, ObservationError};
use crate::perception::Role;
use crate::shield::Verdict;

/// The controller's states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum JoinState {
    /// ACC on the current lane, no join requested.
    Cruising,
    /// Policy decisions towards a lane change.
    Joining,
    /// Lane change commanded, not yet on the platoon lane.
    ChangingLane,
    /// On the platoon lane behind the target, CACC closing the gap.
    GapClosing,
    /// Gap closed; CACC member of the platoon.
    Platooning,
    /// The join was given up this tick; Cruising next.
    Abandoned,
}

impl JoinState {
    /// Every state, in [`JoinState::code`] order.
    pub const ALL: [JoinState; 6] = [
        JoinState::Cruising,
        JoinState::Joining,
        JoinState::ChangingLane,
        JoinState::GapClosing,
        JoinState::Platooning,
        JoinState::Abandoned,
    ];

    /// A stable numeric code for logs and CAN frames (the DBC's `State` value table).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            JoinState::Cruising => "Cruising",
            JoinState::Joining => "Joining",
            JoinState::ChangingLane => "ChangingLane",
            JoinState::GapClosing => "GapClosing",
            JoinState::Platooning => "Platooning",
            JoinState::Abandoned => "Abandoned",
        }
    }
}

/// Data problems that force the safe fallback.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Fault {
    /// No ego state yet, or it is older than the sensor timeout.
    EgoStale,
    /// A sensor role's data is missing or older than the sensor timeout.
    SensorStale(Role),
    /// A V2V role's beacon is older than the V2V timeout (but not yet forgotten).
    V2vStale(Role),
    /// A message was rejected.
    Rejected(MessageError),
    /// The observation could not be built.
    Observation(ObservationError),
    /// The policy returned a NaN or infinite output (e.g. weights that overflow), so its
    /// argmax means nothing.
    PolicyOutput,
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Fault::EgoStale => write!(f, "ego state stale"),
            Fault::SensorStale(r) => write!(f, "sensor data for `{}` stale", r.short_name()),
            Fault::V2vStale(r) => write!(f, "V2V data for `{}` stale", r.short_name()),
            Fault::Rejected(e) => write!(f, "message rejected: {e}"),
            Fault::Observation(e) => write!(f, "observation: {e}"),
            Fault::PolicyOutput => write!(f, "policy output is not finite"),
        }
    }
}

/// Why a join was given up.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum AbandonCause {
    /// The shield (veto mode) refused the policy's action.
    ShieldVeto(Verdict),
    /// More decisions than `max_decisions` without a lane change.
    DecisionLimit,
    /// The lane change did not complete in time.
    LaneChangeTimeout,
    /// The target platoon's tail is not (or no longer) heard.
    TargetLost,
    /// The planner cancelled.
    Cancelled,
    /// Too many fallback ticks in a row.
    PersistentFault(Fault),
}

/// Why this tick's command is what it is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Reason {
    /// Cruising with ACC.
    Cruise,
    /// A policy decision, allowed by the shield.
    Decision(Action),
    /// A policy decision replaced by the shield.
    Substituted {
        /// What the policy asked for.
        requested: Action,
        /// What is applied.
        applied: Action,
        /// Why the request was refused.
        verdict: Verdict,
    },
    /// Between decisions: the last action's acceleration is held.
    Holding(Action),
    /// The lane change is under way.
    ChangingLane,
    /// CACC closing the gap.
    GapClosing,
    /// CACC in the platoon.
    Platooning,
    /// The join was abandoned.
    Abandoned(AbandonCause),
    /// Safe fallback (no lane change, ACC).
    Fallback(Fault),
}

impl Reason {
    /// A stable numeric code for logs and CAN frames.
    pub const fn code(&self) -> u8 {
        match self {
            Reason::Cruise => 0,
            Reason::Decision(_) => 1,
            Reason::Substituted { .. } => 2,
            Reason::Holding(_) => 3,
            Reason::ChangingLane => 4,
            Reason::GapClosing => 5,
            Reason::Platooning => 6,
            Reason::Abandoned(AbandonCause::ShieldVeto(_)) => 10,
            Reason::Abandoned(AbandonCause::DecisionLimit) => 11,
            Reason::Abandoned(AbandonCause::LaneChangeTimeout) => 12,
            Reason::Abandoned(AbandonCause::TargetLost) => 13,
            Reason::Abandoned(AbandonCause::Cancelled) => 14,
            Reason::Abandoned(AbandonCause::PersistentFault(_)) => 15,
            Reason::Fallback(Fault::EgoStale) => 20,
            Reason::Fallback(Fault::SensorStale(_)) => 21,
            Reason::Fallback(Fault::V2vStale(_)) => 22,
            Reason::Fallback(Fault::Rejected(_)) => 23,
            Reason::Fallback(Fault::Observation(_)) => 24,
            Reason::Fallback(Fault::PolicyOutput) => 25,
        }
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Reason::Cruise => write!(f, "cruising (ACC)"),
            Reason::Decision(a) => write!(f, "policy chose {a:?}, shield allowed"),
            Reason::Substituted {
                requested,
                applied,
                verdict,
            } if requested == applied => write!(
                f,
                "policy chose {requested:?}, shield refused it on the current state \
                 ({verdict}) but kept it as the safest over the decision interval"
            ),
            Reason::Substituted {
                requested,
                applied,
                verdict,
            } => write!(
                f,
                "policy chose {requested:?}, shield refused ({verdict}), applied {applied:?}"
            ),
            Reason::Holding(a) => write!(f, "holding {a:?} until the next decision"),
            Reason::ChangingLane => write!(f, "lane change under way"),
            Reason::GapClosing => write!(f, "CACC closing the gap"),
            Reason::Platooning => write!(f, "CACC in the platoon"),
            Reason::Abandoned(AbandonCause::ShieldVeto(v)) => {
                write!(f, "abandoned: shield vetoed ({v})")
            }
            Reason::Abandoned(AbandonCause::PersistentFault(fault)) => {
                write!(f, "abandoned: persistent fault ({fault})")
            }
            Reason::Abandoned(cause) => write!(f, "abandoned: {cause:?}"),
            Reason::Fallback(fault) => write!(f, "fallback to ACC: {fault}"),
        }
    }
}

/// A policy decision as the controller made it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastDecision {
    /// The tick it was made at.
    pub time_ms: Millis,
    /// What the policy saw.
    pub observation: Observation,
    /// What it asked for (the shield may have refused it: see the tick's [`Reason`]).
    pub requested: Action,
}

/// What the controller asks of the vehicle for the next 100 ms.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Commanded longitudinal acceleration, m/s² (after jerk and vType limits).
    pub acceleration: f32,
    /// Change to this lane, if any.
    pub lane_change: Option<u8>,
    /// The state after this tick.
    pub state: JoinState,
    /// Why.
    pub reason: Reason,
}

impl Command {
    /// A command without a lane change.
    pub(crate) const fn keep_lane(state: JoinState, acceleration: f32, reason: Reason) -> Self {
        Command {
            acceleration,
            lane_change: None,
            state,
            reason,
        }
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::shield::Rule;

    #[test]
    fn state_names_are_the_variant_names() {
        for s in JoinState::ALL {
            assert_eq!(s.name(), format!("{s:?}"));
        }
    }

    #[test]
    fn state_codes_count_up_in_the_order_of_all() {
        for (i, s) in JoinState::ALL.iter().enumerate() {
            assert_eq!(usize::from(s.code()), i, "{s:?}");
        }
    }

    #[test]
    fn faults_and_reasons_read_as_sentences() {
        let verdict = Verdict {
            rule: Rule::LaneChangeTtc,
            vehicle: Some(Role::FollowerPlatoon),
            measured: 1.5,
            required: 2.0,
        };
        let cases: [(Reason, &str); 8] = [
            (
                Reason::Fallback(Fault::EgoStale),
                "fallback to ACC: ego state stale",
            ),
            (
                Reason::Fallback(Fault::SensorStale(Role::PredecessorMixed)),
                "fallback to ACC: sensor data for `pm` stale",
            ),
            (
                Reason::Fallback(Fault::V2vStale(Role::Target)),
                "fallback to ACC: V2V data for `target` stale",
            ),
            (
                Reason::Fallback(Fault::Rejected(MessageError::Outdated)),
                "fallback to ACC: message rejected: ",
            ),
            (
                Reason::Fallback(Fault::PolicyOutput),
                "fallback to ACC: policy output is not finite",
            ),
            (
                Reason::Substituted {
                    requested: Action::Accelerate2,
                    applied: Action::Hold,
                    verdict,
                },
                "policy chose Accelerate2, shield refused (",
            ),
            (
                Reason::Substituted {
                    requested: Action::Hold,
                    applied: Action::Hold,
                    verdict,
                },
                "policy chose Hold, shield refused it on the current state (",
            ),
            (
                Reason::Abandoned(AbandonCause::PersistentFault(Fault::EgoStale)),
                "abandoned: persistent fault (ego state stale)",
            ),
        ];
        for (reason, start) in cases {
            let text = reason.to_string();
            assert!(
                text.starts_with(start),
                "{text:?} should start with {start:?}"
            );
        }
        let kept = Reason::Substituted {
            requested: Action::Hold,
            applied: Action::Hold,
            verdict,
        }
        .to_string();
        assert!(
            kept.ends_with("kept it as the safest over the decision interval"),
            "{kept}"
        );
        assert!(!kept.contains("applied"), "{kept}");
    }
}
