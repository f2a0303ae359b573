//! What a step returns, and where an environment's time went.

use std::time::Duration;

use controller::shield::Verdict;
use controller::{Action, Observation};

use sim_bridge::world::WorldTiming;

use super::ledger::WorldCost;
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
    /// Preparing episodes in the background (scenario, SUMO start, warm-up), wall time.
    /// Its round trips ran beside the environment, so their time is in `traci` and
    /// `world` only when done in the foreground (without prefetch); its steps and round
    /// trips are always in `sim_steps` and `step_round_trips`.
    pub background: Duration,
    /// Simulation steps run (warm-up and idle steps included).
    pub sim_steps: u64,
    /// TraCI round trips that ran simulation steps (fewer than `sim_steps` thanks to the
    /// world's coarse windows).
    pub step_round_trips: u64,
    /// Decision steps taken.
    pub decision_steps: u64,
}

impl Timing {
    /// The environment's own clock (`self`: `env` is the wall time of its calls,
    /// round trips included) together with its worlds' `cost`: the round trips and the
    /// world's bookkeeping are taken out of `env`, and those of worlds prepared in the
    /// `background` (which ran beside the environment, not inside its calls) out of
    /// `traci` and `world`.
    pub(crate) fn with_worlds(self, cost: WorldCost, background: WorldTiming) -> Timing {
        let traci = cost.timing.traci.saturating_sub(background.traci);
        let world = cost.timing.world.saturating_sub(background.world);
        Timing {
            traci,
            world,
            sumo_cpu: cost.sumo_cpu,
            sim_steps: cost.timing.steps,
            step_round_trips: cost.timing.step_round_trips,
            env: self.env.saturating_sub(traci + world),
            ..self
        }
    }
}

/// Extra facts about a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Event id (0-based over the environment's life) the action belonged to.
    pub event: u64,
    /// Decision step of the event (1 = its first).
    pub event_decision_step: u32,
    /// What the whole maneuver looked like, when the event ended at this step.
    pub maneuver: Option<super::ManeuverFacts>,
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
    /// The reward of this step (docs/MDP.md, Reward).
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    /// The worlds' round trips come out of the environment's wall time, background ones
    /// out of the round trips; steps and the environment's own counters are kept.
    #[test]
    fn worlds_time_is_taken_out_of_the_environments() {
        let own = Timing {
            env: 1_000 * MS,
            background: 70 * MS,
            decision_steps: 9,
            ..Timing::default()
        };
        let cost = WorldCost {
            timing: WorldTiming {
                traci: 300 * MS,
                world: 50 * MS,
                steps: 4_000,
                step_round_trips: 600,
            },
            sumo_cpu: 200 * MS,
        };
        let background = WorldTiming {
            traci: 100 * MS,
            world: 10 * MS,
            steps: 1_200,
            step_round_trips: 1,
        };
        let t = own.with_worlds(cost, background);
        assert_eq!(
            t,
            Timing {
                traci: 200 * MS,
                world: 40 * MS,
                sumo_cpu: 200 * MS,
                env: 760 * MS,
                background: 70 * MS,
                sim_steps: 4_000,
                step_round_trips: 600,
                decision_steps: 9,
            }
        );
        // More world time than wall time (clocks read at different points) is zero, not
        // an underflow.
        let short = Timing {
            env: 100 * MS,
            ..Timing::default()
        };
        assert_eq!(short.with_worlds(cost, background).env, Duration::ZERO);
    }
}
