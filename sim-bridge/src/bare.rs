//! Bare SUMO on a scenario, timed: the floor any TraCI-driven environment can reach, for
//! benchmarks to compare against. Two ways, both for a given number of simulation steps:
//! - through the TraCI client, stepping only (one round trip per step, no subscriptions);
//!   start-up is timed apart;
//! - as a plain `sumo -c ... --end T` child process: SUMO's own speed, no socket at all,
//!   start-up included (it cannot be separated from outside).

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::traci::{Client, SumoConfig};

/// Bare SUMO could not be timed.
#[derive(Debug, thiserror::Error)]
pub enum BareError {
    /// The TraCI client failed.
    #[error("bare SUMO via TraCI: {0}")]
    Traci(#[from] crate::traci::Error),
    /// The sumo binary is missing.
    #[error(transparent)]
    Find(#[from] crate::sumo::FindError),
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
pub struct TraciTiming {
    /// Simulation steps run.
    pub sim_steps: u64,
    /// Spawn and connect, s.
    pub startup_s: f64,
    /// The stepping loop, s.
    pub stepping_s: f64,
}

impl TraciTiming {
    /// Simulation steps per second of the stepping loop.
    pub fn steps_per_s(&self) -> f64 {
        if self.stepping_s > 0.0 {
            self.sim_steps as f64 / self.stepping_s
        } else {
            0.0
        }
    }
}

/// Steps SUMO `sim_steps` times through TraCI with nothing else in the messages.
pub fn time_traci(sumocfg: &Path, seed: u64, sim_steps: u64) -> Result<TraciTiming, BareError> {
    let mut config = SumoConfig::new(sumocfg);
    config.seed = Some(crate::scenario::sumo_seed(seed));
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
    Ok(TraciTiming {
        sim_steps,
        startup_s: (started - start).as_secs_f64(),
        stepping_s: stepping.as_secs_f64(),
    })
}

/// Steps `processes` bare SUMOs through TraCI at the same time, one thread each (seeds
/// `seed + i`): what the machine gives K environments' SUMOs when nothing else runs.
pub fn time_traci_concurrent(
    sumocfg: &Path,
    seed: u64,
    sim_steps: u64,
    processes: usize,
) -> Result<Vec<TraciTiming>, BareError> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..processes)
            .map(|i| {
                scope.spawn(move || time_traci(sumocfg, seed.wrapping_add(i as u64), sim_steps))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(BareError::Spawn(std::io::Error::other(
                        "bare SUMO thread panicked",
                    )))
                })
            })
            .collect()
    })
}

/// Runs `sumo -c sumocfg --end <sim_steps * step>` as a plain child process; the wall time
/// of the whole run (start-up included).
pub fn time_process(
    sumocfg: &Path,
    seed: u64,
    sim_steps: u64,
    step_length_s: f64,
) -> Result<Duration, BareError> {
    let sumo = crate::sumo::find_sumo()?;
    let end = sim_steps as f64 * step_length_s;
    let start = Instant::now();
    let output = crate::sumo::command(&sumo)
        .arg("-c")
        .arg(sumocfg)
        .args([
            "--end",
            &format!("{end}"),
            "--seed",
            &crate::scenario::sumo_seed(seed).to_string(),
        ])
        .args(["--no-step-log", "true", "--no-warnings", "true"])
        .output()
        .map_err(BareError::Spawn)?;
    let elapsed = start.elapsed();
    if output.status.success() {
        Ok(elapsed)
    } else {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(10).collect();
        Err(BareError::Exit {
            status: output.status.to_string(),
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bare_sumo_runs_on_the_real_scenario() {
        use crate::scenario::{LoadPair, Scenario, ScenarioConfig};
        let scenario = Scenario::generate(&ScenarioConfig {
            load: LoadPair::new(1000, 1000),
            ..ScenarioConfig::default()
        })
        .unwrap();
        let traci = time_traci(&scenario.files().sumocfg, 3, 600).unwrap();
        assert_eq!(traci.sim_steps, 600);
        assert!(traci.stepping_s > 0.0 && traci.steps_per_s() > 0.0);
        let both = time_traci_concurrent(&scenario.files().sumocfg, 3, 300, 2).unwrap();
        assert_eq!(both.len(), 2);
        assert!(both
            .iter()
            .all(|t| t.sim_steps == 300 && t.stepping_s > 0.0));
        let process = time_process(&scenario.files().sumocfg, 3, 600, 0.1).unwrap();
        assert!(process > Duration::ZERO);
    }
}
