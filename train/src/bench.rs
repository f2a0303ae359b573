//! Timing pieces of `train bench-env`: bare SUMO on the same scenario, and the arithmetic
//! that turns raw durations into the figures the report prints.
//!
//! Bare SUMO is measured two ways, both on the scenario the environment runs (same load
//! pair, same seed) for the same number of simulation steps:
//! - through our TraCI client, stepping only (one round trip per step, no subscriptions):
//!   the floor any TraCI-driven environment can reach; start-up is timed apart;
//! - as a plain `sumo -c ... --end T` child process: SUMO's own speed, no socket at all,
//!   start-up included (it cannot be separated from outside).
//!
//! The headline ratio is environment wall time over bare SUMO's (TraCI, start-up plus
//! stepping) for the same simulated time: 1.0 would mean our side costs nothing, 2.0 that
//! it costs as much as SUMO itself.

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;
use sim_bridge::traci::{Client, SumoConfig};

/// Bare SUMO could not be timed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The TraCI client failed.
    #[error("bare SUMO via TraCI: {0}")]
    Traci(#[from] sim_bridge::traci::Error),
    /// The sumo binary is missing.
    #[error(transparent)]
    Find(#[from] sim_bridge::sumo::FindError),
    /// The child process could not be run.
    #[error("cannot run sumo: {0}")]
    Spawn(std::io::Error),
    /// The child process failed.
    #[error("sumo exited with {status}: {stderr}")]
    Exit {
        /// Exit status.
        status: String,
        /// The end of its standard error.
        stderr: String,
    },
}

/// Bare SUMO stepped through TraCI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BareTraciTiming {
    /// Simulation steps run.
    pub sim_steps: u64,
    /// Spawn and connect, s.
    pub startup_s: f64,
    /// The stepping loop, s.
    pub stepping_s: f64,
}

impl BareTraciTiming {
    /// Simulation steps per second of the stepping loop.
    pub fn steps_per_s(&self) -> f64 {
        rate(self.sim_steps as f64, self.stepping_s)
    }
}

/// `count / seconds`, 0 when no time passed (nothing to divide).
pub fn rate(count: f64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        count / seconds
    } else {
        0.0
    }
}

/// Steps SUMO `sim_steps` times through TraCI with nothing else in the messages.
pub fn time_bare_sumo_traci(
    sumocfg: &Path,
    seed: u64,
    sim_steps: u64,
) -> Result<BareTraciTiming, BenchError> {
    let mut config = SumoConfig::new(sumocfg);
    config.seed = Some(sim_bridge::scenario::sumo_seed(seed));
    // Time the simulation, not the writing of collision/braking warnings to the log.
    config.no_warnings = true;
    let start = Instant::now();
    let mut client = Client::spawn(&config)?;
    let started = Instant::now();
    for _ in 0..sim_steps {
        client.step()?;
    }
    let stepping = started.elapsed();
    client.close()?;
    Ok(BareTraciTiming {
        sim_steps,
        startup_s: (started - start).as_secs_f64(),
        stepping_s: stepping.as_secs_f64(),
    })
}

/// Steps `processes` bare SUMOs through TraCI at the same time, one thread each (seeds
/// `seed + i`): what the machine gives K environments' SUMOs when nothing else runs.
pub fn time_bare_sumo_traci_concurrent(
    sumocfg: &Path,
    seed: u64,
    sim_steps: u64,
    processes: usize,
) -> Result<Vec<BareTraciTiming>, BenchError> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..processes)
            .map(|i| {
                scope.spawn(move || {
                    time_bare_sumo_traci(sumocfg, seed.wrapping_add(i as u64), sim_steps)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(BenchError::Spawn(std::io::Error::other(
                        "bare SUMO thread panicked",
                    )))
                })
            })
            .collect()
    })
}

/// Runs `sumo -c sumocfg --end <sim_steps * step>` as a plain child process; the wall time
/// of the whole run (start-up included).
pub fn time_bare_sumo_process(
    sumocfg: &Path,
    seed: u64,
    sim_steps: u64,
    step_length_s: f64,
) -> Result<Duration, BenchError> {
    let sumo = sim_bridge::sumo::find_sumo()?;
    let end = sim_steps as f64 * step_length_s;
    let start = Instant::now();
    let output = sim_bridge::sumo::command(&sumo)
        .arg("-c")
        .arg(sumocfg)
        .args(["--end", &format!("{end}"), "--seed", &seed.to_string()])
        .args(["--no-step-log", "true", "--no-warnings", "true"])
        .output()
        .map_err(BenchError::Spawn)?;
    let elapsed = start.elapsed();
    if output.status.success() {
        Ok(elapsed)
    } else {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(10).collect();
        Err(BenchError::Exit {
            status: output.status.to_string(),
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        })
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
    pub fn new(
        wall: Duration,
        timing: &crate::env::Timing,
        bare_stepping: Option<Duration>,
    ) -> Self {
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
        bare: &BareTraciTiming,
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
        let timing = |traci, world, env| crate::env::Timing {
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
        let bare = BareTraciTiming {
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

    #[test]
    fn bare_sumo_runs_on_the_real_scenario() {
        use sim_bridge::scenario::{LoadPair, Scenario, ScenarioConfig};
        let scenario = Scenario::generate(&ScenarioConfig {
            load: LoadPair::new(1000, 1000),
            ..ScenarioConfig::default()
        })
        .unwrap();
        let traci = time_bare_sumo_traci(&scenario.files().sumocfg, 3, 600).unwrap();
        assert_eq!(traci.sim_steps, 600);
        assert!(traci.stepping_s > 0.0 && traci.steps_per_s() > 0.0);
        let both = time_bare_sumo_traci_concurrent(&scenario.files().sumocfg, 3, 300, 2).unwrap();
        assert_eq!(both.len(), 2);
        assert!(both
            .iter()
            .all(|t| t.sim_steps == 300 && t.stepping_s > 0.0));
        let process = time_bare_sumo_process(&scenario.files().sumocfg, 3, 600, 0.1).unwrap();
        assert!(process > Duration::ZERO);
    }
}
