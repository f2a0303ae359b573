//! What a step returns, and where an environment's time went.

use std::time::Duration;

use controller::shield::Verdict;
use controller::{Action, Observation};

use super::Outcome;
use crate::reward::RewardTerms;

/// Where the wall-clock time went (for `bench-env`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timing {
    /// Inside TraCI round trips: SUMO computing its steps, the socket, our encode/decode.
    pub traci: Duration,
    /// CPU time of the SUMO processes (part of `traci`; `traci - sumo_cpu` is the
    /// exchange); zero where `/proc` is not available.
    pub sumo_cpu: Duration,
    /// In the world's bookkeeping around the round trips.
    pub world: Duration,
    /// In the environment (shield, observation, reward, events) and SUMO start-up
    /// (scenario generation, process start) outside round trips.
    pub env: Duration,
    /// Preparing episodes in the background (scenario, SUMO start, warm-up), wall time;
    /// its round trips and steps are in `traci` and `sim_steps` only when done in the
    /// foreground (without prefetch).
    pub background: Duration,
    /// Simulation steps run (warm-up and idle steps included).
    pub sim_steps: u64,
    /// TraCI round trips that ran simulation steps (fewer than `sim_steps` thanks to the
    /// world's coarse windows).
    pub step_round_trips: u64,
    /// Decision steps taken.
    pub decision_steps: u64,
}

/// Extra facts about a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Event id (0-based over the environment's life) the action belonged to.
    pub event: u64,
    /// Decision step of the event (1 = its first).
    pub event_decision_step: u32,
    /// The action the agent asked for.
    pub requested: Action,
    /// The action applied (`None` after a veto).
    pub applied: Option<Action>,
    /// The shield refused the requested action.
    pub shield_refused: bool,
    /// Why, when it did: the rule, the vehicle, the measured and required values.
    pub shield_verdict: Option<Verdict>,
    /// The reward by term.
    pub terms: RewardTerms,
    /// Simulation time at the end of the step, s.
    pub sim_time: f64,
}

/// What one decision step gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The observation to act on next (see [`Env::step`](super::Env::step)).
    pub observation: Observation,
    /// The reward of this step (docs/MDP.md, reward).
    pub reward: f32,
    /// Set exactly when the event ended at this step.
    pub outcome: Option<Outcome>,
    /// The event ended (success, failure, collision, abandonment): do not bootstrap.
    pub terminated: bool,
    /// The episode ended (decision-step budget or a fault): bootstrap (unless `fault`),
    /// then [`Env::reset`](super::Env::reset).
    pub truncated: bool,
    /// The simulator failed during the step: not a transition (see the module docs); the
    /// observation is the stale one from before the step. Always with `truncated`.
    pub fault: bool,
    /// Details.
    pub info: StepInfo,
}
