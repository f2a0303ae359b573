//! The arithmetic of `train bench-env`: raw durations of the environment and of bare SUMO
//! on the same scenario ([`sim_bridge::bare`]: same load pair, same seed, the same number
//! of simulation steps) turned into the figures the report prints.
//!
//! The headline ratio is environment wall time over bare SUMO's (TraCI, start-up plus
//! stepping) for the same simulated time: 1.0 would mean our side costs nothing, 2.0 that
//! it costs as much as SUMO itself.

use std::time::Duration;

use serde::Serialize;
use sim_bridge::bare::TraciTiming;

/// `count / seconds`, 0 when no time passed (nothing to divide).
pub fn rate(count: f64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        count / seconds
    } else {
        0.0
    }
}

/// Where one environment's time went, in seconds.
///
/// The environment measures its TraCI round trips as a whole (SUMO computing, the socket,
/// our encoding and decoding) and reads the SUMO process's CPU time. SUMO's simulating
/// share is estimated by bare SUMO running the same number of steps as a plain process
/// (start-up included, so the estimate is high and the exchange estimate low); the rest of
/// the round-trip time is what the environment adds: the exchange (subscriptions,
/// commands, their bytes, the round trips themselves) and the extra simulation work SUMO
/// does for it (ACC/CACC controllers, the context subscription), which the SUMO CPU time
/// shows apart from the socket.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Breakdown {
    /// Wall time of the run.
    pub wall_s: f64,
    /// Inside TraCI round trips.
    pub traci_s: f64,
    /// CPU time of the environment's SUMO processes (measured, /proc; 0 where unknown).
    pub sumo_cpu_s: f64,
    /// Of the round trips, SUMO simulating (bare process time, capped at the round-trip time).
    pub sumo_estimate_s: Option<f64>,
    /// Of that, the rest: the exchange our messages add.
    pub exchange_estimate_s: Option<f64>,
    /// World bookkeeping (platoons, joiner selection, perception).
    pub world_s: f64,
    /// Environment logic (shield, observation, reward, events) and SUMO start-up
    /// (scenario generation, process start).
    pub env_s: f64,
    /// The rest: policy, the benchmark loop, thread hand-over (never negative).
    pub other_s: f64,
    /// Simulation steps per decision step (warm-up and idle steps between events included).
    pub sim_steps_per_decision: f64,
    /// TraCI round trips that stepped the simulation, per decision step.
    pub step_round_trips_per_decision: f64,
}

impl Breakdown {
    /// Splits `wall` given the environment's timing and, if timed, bare SUMO's time for the
    /// same number of steps.
    pub fn new(wall: Duration, timing: &join_env::Timing, bare_stepping: Option<Duration>) -> Self {
        let traci = timing.traci;
        let sumo = bare_stepping.map(|bare| bare.min(traci));
        Breakdown {
            wall_s: wall.as_secs_f64(),
            traci_s: traci.as_secs_f64(),
            sumo_cpu_s: timing.sumo_cpu.as_secs_f64(),
            sumo_estimate_s: sumo.map(|d| d.as_secs_f64()),
            exchange_estimate_s: sumo.map(|d| (traci - d).as_secs_f64()),
            world_s: timing.world.as_secs_f64(),
            env_s: timing.env.as_secs_f64(),
            other_s: wall
                .saturating_sub(traci + timing.world + timing.env)
                .as_secs_f64(),
            sim_steps_per_decision: rate(timing.sim_steps as f64, timing.decision_steps as f64),
            step_round_trips_per_decision: rate(
                timing.step_round_trips as f64,
                timing.decision_steps as f64,
            ),
        }
    }

    /// `part` as a share of the wall time.
    pub fn share(&self, part: f64) -> f64 {
        rate(part, self.wall_s)
    }
}

/// Environment figures against bare SUMO.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Comparison {
    /// Decision steps per second of the environment(s), all together.
    pub env_decision_steps_per_s: f64,
    /// Simulation steps per second of one environment (start-up and warm-up included).
    pub env_sim_steps_per_s: f64,
    /// Bare SUMO (TraCI stepping) simulation steps per second, start-up excluded.
    pub bare_sim_steps_per_s: f64,
    /// Bare SUMO in decision steps per second (one per `steps_per_decision` simulation
    /// steps): the ceiling of one environment.
    pub bare_decision_steps_per_s: f64,
    /// One environment's wall time over bare SUMO's (start-up plus stepping) for the same
    /// simulated time.
    pub env_over_bare_time: f64,
}

impl Comparison {
    /// `env_wall` ran `env_sim_steps` in one environment and `decision_steps` over all
    /// environments; `bare` stepped the same number of simulation steps.
    pub fn new(
        decision_steps: u64,
        env_sim_steps: u64,
        env_wall: Duration,
        bare: &TraciTiming,
        steps_per_decision: u32,
    ) -> Self {
        let env_wall_s = env_wall.as_secs_f64();
        let bare_sim_steps_per_s = bare.steps_per_s();
        Comparison {
            env_decision_steps_per_s: rate(decision_steps as f64, env_wall_s),
            env_sim_steps_per_s: rate(env_sim_steps as f64, env_wall_s),
            bare_sim_steps_per_s,
            bare_decision_steps_per_s: rate(bare_sim_steps_per_s, f64::from(steps_per_decision)),
            env_over_bare_time: rate(env_wall_s, bare.startup_s + bare.stepping_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn breakdown_splits_wall_time() {
        let ms = Duration::from_millis;
        let timing = |traci, world, env| join_env::Timing {
            traci: ms(traci),
            sumo_cpu: ms(400),
            background: Duration::ZERO,
            world: ms(world),
            env: ms(env),
            sim_steps: 700,
            step_round_trips: 250,
            decision_steps: 100,
        };
        let b = Breakdown::new(ms(1000), &timing(600, 100, 150), Some(ms(450)));
        assert_eq!(b.sumo_cpu_s, 0.4);
        assert_eq!(b.sim_steps_per_decision, 7.0);
        assert_eq!(b.step_round_trips_per_decision, 2.5);
        assert!((b.other_s - 0.15).abs() < 1e-9);
        assert_eq!(b.sumo_estimate_s, Some(0.45));
        assert!((b.exchange_estimate_s.unwrap() - 0.15).abs() < 1e-9);
        assert!((b.share(b.traci_s) - 0.6).abs() < 1e-9);
        // Bare stepping slower than the round trips (noise): SUMO's share is capped.
        let capped = Breakdown::new(ms(1000), &timing(400, 0, 0), Some(ms(450)));
        assert_eq!(capped.sumo_estimate_s, Some(0.4));
        assert_eq!(capped.exchange_estimate_s, Some(0.0));
        // Measured parts over the wall (clock granularity) leave no negative rest.
        let over = Breakdown::new(ms(10), &timing(11, 0, 0), None);
        assert_eq!(over.other_s, 0.0);
        assert_eq!(over.sumo_estimate_s, None);
    }

    #[test]
    fn comparison_against_bare_sumo() {
        // Bare: 0.5 s start-up, 12000 steps in 2 s = 6000 steps/s = 1200 decision steps/s.
        let bare = TraciTiming {
            sim_steps: 12_000,
            startup_s: 0.5,
            stepping_s: 2.0,
        };
        // Env: 12000 sim steps and 2000 decision steps in 5 s.
        let c = Comparison::new(2000, 12_000, Duration::from_secs(5), &bare, 5);
        assert_eq!(c.bare_sim_steps_per_s, 6000.0);
        assert_eq!(c.bare_decision_steps_per_s, 1200.0);
        assert_eq!(c.env_decision_steps_per_s, 400.0);
        assert_eq!(c.env_sim_steps_per_s, 2400.0);
        assert_eq!(c.env_over_bare_time, 2.0);
        assert_eq!(rate(5.0, 0.0), 0.0);
    }
}
