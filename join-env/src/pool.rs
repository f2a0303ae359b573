//! K environments run fully independently: one thread each, owning its [`Env`] (one SUMO)
//! and its own [`Agent`], results merged at the end.
//!
//! Unlike the lockstep [`super::VecEnv`], no environment ever waits for another (a 1200-step
//! warm-up after one env's reset stalls nobody), so K environments on K free cores run
//! about K times as fast as one. This suits every agent that decides per environment: the
//! random and scripted policies, or a training agent running `controller::Mlp` on a weight
//! snapshot. Each environment's run is deterministic (its seed, its agent), whatever the
//! thread timing; only the order in which `on_step` is called across threads varies.
//!
//! Choices: environment `i` of [`EnvJob::split`] gets the seed of environment `i` (as in
//! [`super::VecEnv`]); when one environment fails, the others stop at their next step and
//! the error of the lowest-numbered failed environment is returned.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use controller::{Action, Observation};

use crate::seed::{derive, Stream};

use super::{Env, EnvConfig, EnvError, EventCounts, PlacedCollision, Step, Timing};

/// Decides the actions of one environment.
pub trait Agent: Send {
    /// The action for `observation`.
    fn act(&mut self, observation: &Observation) -> Action;
    /// Sees every step result of its environment, and the environment after it (records,
    /// learning); nothing by default.
    fn observe(&mut self, _step: &Step, _env: &Env) {}
}

impl<F: FnMut(&Observation) -> Action + Send> Agent for F {
    fn act(&mut self, observation: &Observation) -> Action {
        self(observation)
    }
}

/// When one environment's run is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// After this many decision steps.
    DecisionSteps(u64),
    /// After this many events ended with an outcome (interrupted ones do not count).
    Events(u64),
}

impl Budget {
    /// This budget shared out over `k` environments as evenly as possible (the first ones
    /// get the remainder); the parts add up to the whole.
    pub fn split(self, k: usize) -> Vec<Budget> {
        let k = k.max(1) as u64;
        let part = |total: u64, i: u64| total / k + u64::from(i < total % k);
        (0..k)
            .map(|i| match self {
                Budget::DecisionSteps(n) => Budget::DecisionSteps(part(n, i)),
                Budget::Events(n) => Budget::Events(part(n, i)),
            })
            .collect()
    }
}

/// One environment's work in [`run_parallel`].
#[derive(Debug, Clone)]
pub struct EnvJob {
    /// Its configuration (seed included).
    pub config: EnvConfig,
    /// When it is done.
    pub budget: Budget,
}

impl EnvJob {
    /// `k` jobs sharing `total`: job `i` runs `config` with the seed of environment `i`
    /// ([`Stream::Environment`]).
    pub fn split(config: &EnvConfig, k: usize, total: Budget) -> Vec<EnvJob> {
        total
            .split(k)
            .into_iter()
            .enumerate()
            .map(|(i, budget)| EnvJob {
                config: EnvConfig {
                    seed: derive(config.seed, Stream::Environment, i as u64),
                    ..config.clone()
                },
                budget,
            })
            .collect()
    }
}

/// What one environment's run gave.
#[derive(Debug)]
pub struct EnvRun<A> {
    /// The agent, with whatever it recorded.
    pub agent: A,
    /// The environment's counters at the end.
    pub counts: EventCounts,
    /// Where its time went.
    pub timing: Timing,
    /// SUMO's record of the collisions in its worlds, each placed among their events.
    pub collisions: Vec<PlacedCollision>,
    /// Wall time of its run (start-up and resets included).
    pub wall: Duration,
}

/// Runs every job on its own thread until its budget is spent; `make_agent(i)` builds the
/// agent of job `i` on that thread, and `on_step(i, step)` sees every step (progress bars).
/// After a truncated step the environment is reset and the run goes on.
pub fn run_parallel<A, F, S>(
    jobs: Vec<EnvJob>,
    make_agent: F,
    on_step: S,
) -> Result<Vec<EnvRun<A>>, EnvError>
where
    A: Agent,
    F: Fn(usize) -> A + Sync,
    S: Fn(usize, &Step) + Sync,
{
    run_parallel_until(jobs, make_agent, on_step, &AtomicBool::new(false))
}

/// [`run_parallel`] that also stops every job after its current step once `cancel` is
/// set (a signal handler's flag); the runs then hold what was done until then, short of
/// their budgets.
pub fn run_parallel_until<A, F, S>(
    jobs: Vec<EnvJob>,
    make_agent: F,
    on_step: S,
    cancel: &AtomicBool,
) -> Result<Vec<EnvRun<A>>, EnvError>
where
    A: Agent,
    F: Fn(usize) -> A + Sync,
    S: Fn(usize, &Step) + Sync,
{
    let stop = AtomicBool::new(false);
    let results: Vec<Result<EnvRun<A>, EnvError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = jobs
            .into_iter()
            .enumerate()
            .map(|(i, job)| {
                let (make_agent, on_step, stop) = (&make_agent, &on_step, &stop);
                let stopped =
                    move || stop.load(Ordering::Relaxed) || cancel.load(Ordering::Relaxed);
                std::thread::Builder::new()
                    .name(format!("env-{i}"))
                    .spawn_scoped(scope, move || {
                        let run = run_one(job, make_agent(i), |s| on_step(i, s), stopped);
                        if run.is_err() {
                            stop.store(true, Ordering::Relaxed);
                        }
                        run
                    })
            })
            .collect();
        handles
            .into_iter()
            .enumerate()
            .map(|(i, handle)| match handle {
                Ok(h) => h.join().unwrap_or(Err(EnvError::Worker(i))),
                Err(_) => Err(EnvError::Worker(i)),
            })
            .collect()
    });
    results.into_iter().collect()
}

fn run_one<A: Agent>(
    job: EnvJob,
    mut agent: A,
    on_step: impl Fn(&Step),
    stopped: impl Fn() -> bool,
) -> Result<EnvRun<A>, EnvError> {
    let started = Instant::now();
    let mut env = Env::new(job.config)?;
    let (mut steps, mut events) = (0u64, 0u64);
    let done = |steps: u64, events: u64| match job.budget {
        Budget::DecisionSteps(n) => steps >= n,
        Budget::Events(n) => events >= n,
    };
    if !done(steps, events) {
        let mut observation = env.reset()?;
        while !done(steps, events) && !stopped() {
            let step = env.step(agent.act(&observation))?;
            steps += 1;
            events += u64::from(step.outcome.is_some());
            agent.observe(&step, &env);
            on_step(&step);
            observation = if step.truncated && !done(steps, events) {
                env.reset()?
            } else {
                step.observation
            };
        }
    }
    // Closing counts the last SUMO's log into the counters.
    env.close();
    Ok(EnvRun {
        agent,
        counts: *env.counters(),
        timing: env.timing(),
        collisions: env.sumo_collisions().to_vec(),
        wall: started.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_split_evenly_and_add_up() {
        assert_eq!(
            Budget::DecisionSteps(10).split(3),
            vec![
                Budget::DecisionSteps(4),
                Budget::DecisionSteps(3),
                Budget::DecisionSteps(3)
            ]
        );
        assert_eq!(
            Budget::Events(2)
                .split(4)
                .iter()
                .filter(|b| **b == Budget::Events(1))
                .count(),
            2
        );
        assert_eq!(Budget::Events(5).split(0), vec![Budget::Events(5)]);
        let jobs = EnvJob::split(
            &EnvConfig {
                seed: 7,
                ..EnvConfig::default()
            },
            2,
            Budget::Events(3),
        );
        assert_eq!(
            jobs.iter().map(|j| j.config.seed).collect::<Vec<_>>(),
            vec![
                derive(7, Stream::Environment, 0),
                derive(7, Stream::Environment, 1)
            ]
        );
        assert_eq!(
            jobs.iter().map(|j| j.budget).collect::<Vec<_>>(),
            vec![Budget::Events(2), Budget::Events(1)]
        );
    }
}
