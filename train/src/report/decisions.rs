//! Every decision of an evaluation, one row each (`decisions.csv`, `train eval
//! --decisions`): what the policy asked for, what the shield let through and why not, the
//! reward, and the outcome on the decision that ended its event. A row names its
//! environment and event as `events.csv` does (`env`, `event`), so an event's decisions are
//! found without reading logs.
//!
//! Invariants: an event's rows are its decision steps in order (`decision` 1, 2, ...); the
//! last carries the event's outcome (or none, when the episode cut the event off); the
//! rows whose `applied` differs from `requested` are its `shield_substitutions`.

use controller::shield::Verdict;
use controller::Action;
use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use super::OutcomeKind;

/// One decision of an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionRecord {
    /// The load pair it ran under.
    pub load: LoadPair,
    /// Its environment among the pair's (the `--envs` index).
    pub env: u16,
    /// Its event among the environment's (0-based, every event counted).
    pub event: u64,
    /// Its place in the event (1 = the first).
    pub decision: u32,
    /// Simulation time at the end of its step, s.
    pub sim_time_s: f64,
    /// What the policy asked for.
    pub requested: Action,
    /// What the joiner did (`None`: the shield vetoed it and the event was abandoned).
    pub applied: Option<Action>,
    /// Why the shield refused, when it did.
    pub verdict: Option<Verdict>,
    /// The step's reward.
    pub reward: f32,
    /// The event's outcome, on the decision that ended it.
    pub outcome: Option<OutcomeKind>,
}

impl DecisionRecord {
    /// The record of `step`, a step of environment `env` under `load`.
    pub fn of_step(load: LoadPair, env: u16, step: &join_env::Step) -> DecisionRecord {
        DecisionRecord {
            load,
            env,
            event: step.info.event,
            decision: step.info.event_decision_step,
            sim_time_s: step.info.sim_time,
            requested: step.info.requested,
            applied: step.info.applied,
            verdict: step.info.shield_verdict,
            reward: step.reward,
            outcome: step.outcome.as_ref().map(OutcomeKind::of),
        }
    }
}

/// One flat CSV row of a [`DecisionRecord`].
#[derive(Debug, Serialize)]
pub(super) struct DecisionRow {
    load_mixed_veh_per_h: u32,
    load_platoon_veh_per_h: u32,
    env: u16,
    event: u64,
    decision: u32,
    sim_time_s: f64,
    requested: Action,
    applied: Option<Action>,
    /// The rule that refused it (`lane-change gap`, ...).
    shield_rule: Option<&'static str>,
    /// The vehicle the rule failed against (`pp`, ...; `joiner` for the joiner's own
    /// state).
    shield_vehicle: Option<&'static str>,
    /// The measured value and the threshold it had to reach (s, m or m/s²).
    shield_measured: Option<f32>,
    shield_required: Option<f32>,
    reward: f32,
    outcome: Option<&'static str>,
}

impl From<&DecisionRecord> for DecisionRow {
    fn from(r: &DecisionRecord) -> Self {
        DecisionRow {
            load_mixed_veh_per_h: r.load.mixed_veh_per_h,
            load_platoon_veh_per_h: r.load.platoon_veh_per_h,
            env: r.env,
            event: r.event,
            decision: r.decision,
            sim_time_s: r.sim_time_s,
            requested: r.requested,
            applied: r.applied,
            shield_rule: r.verdict.map(|v| v.rule.name()),
            shield_vehicle: r.verdict.as_ref().map(Verdict::vehicle_name),
            shield_measured: r.verdict.map(|v| v.measured),
            shield_required: r.verdict.map(|v| v.required),
            reward: r.reward,
            outcome: r.outcome.map(OutcomeKind::name),
        }
    }
}

/// The decisions CSV.
pub fn decisions_csv(records: &[DecisionRecord]) -> Result<String, super::ReportError> {
    super::render::to_csv(
        records.iter().map(DecisionRow::from),
        std::path::Path::new("decisions.csv"),
    )
}
