//! `run_parallel` runs each environment exactly as a lone `Env` would (same seed, same
//! actions), and the episode prefetch does not change a trajectory.

use std::sync::Mutex;

use controller::{Action, Observation};
use sim_bridge::scenario::LoadPair;
use train::env::{run_parallel, Agent, Budget, Env, EnvConfig, EnvJob, Step};
use train::seed::{derive, Stream};

static SUMO: Mutex<()> = Mutex::new(());

fn cfg(seed: u64, prefetch: bool) -> EnvConfig {
    EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed,
        episode_decision_steps: Some(30),
        prefetch_episode: prefetch,
        ..EnvConfig::default()
    }
}

const PLAN: [Action; 6] = [
    Action::Hold,
    Action::Accelerate1,
    Action::Brake1,
    Action::Hold,
    Action::ChangeLane,
    Action::Brake2,
];

/// Plays PLAN in order and writes down what it sees.
struct Player {
    next: usize,
    seen: Vec<Observation>,
}

impl Agent for Player {
    fn act(&mut self, observation: &Observation) -> Action {
        self.seen.push(*observation);
        let a = PLAN[self.next % PLAN.len()];
        self.next += 1;
        a
    }
}

/// The observations acted on by a lone environment over `steps` decision steps.
fn lone(config: EnvConfig, steps: usize) -> Vec<Observation> {
    let mut e = Env::new(config).unwrap();
    let mut obs = e.reset().unwrap();
    let mut seen = Vec::new();
    for i in 0..steps {
        seen.push(obs);
        let s: Step = e.step(PLAN[i % PLAN.len()]).unwrap();
        obs = if s.truncated {
            e.reset().unwrap()
        } else {
            s.observation
        };
    }
    seen
}

#[test]
fn parallel_envs_match_lone_envs_and_prefetch_changes_nothing() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    // 35 steps per env: one reset after 30 (a prefetched episode), odd total split 36 + 35.
    let jobs = EnvJob::split(&cfg(20, true), 2, Budget::DecisionSteps(71));
    let runs = run_parallel(
        jobs,
        |_| Player {
            next: 0,
            seen: Vec::new(),
        },
        |_, _| {},
    )
    .unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0].counts.decision_steps, 36);
    assert_eq!(runs[1].counts.decision_steps, 35);
    assert_eq!(runs[0].counts.episodes, 2);
    assert!(runs[0].timing.background > std::time::Duration::ZERO);
    // Environment i runs the i-th environment seed of the set's seed.
    let env_seed = |i| derive(20, Stream::Environment, i);
    assert_eq!(runs[0].agent.seen, lone(cfg(env_seed(0), false), 36));
    assert_eq!(runs[1].agent.seen, lone(cfg(env_seed(1), true), 35));
    assert_ne!(runs[0].agent.seen[..35], runs[1].agent.seen[..]);
}

#[test]
fn an_event_budget_stops_after_that_many_outcomes() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let jobs = vec![EnvJob {
        config: cfg(5, true),
        budget: Budget::Events(3),
    }];
    let runs = run_parallel(jobs, |_| |_: &Observation| Action::ChangeLane, |_, _| {}).unwrap();
    let c = runs[0].counts;
    assert_eq!(c.finished(), 3);
    // The step that ended the third event already started the next one.
    assert_eq!(c.started, 4);
    assert!(c.decision_steps >= 3);
}
