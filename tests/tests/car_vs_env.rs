//! The car's controller on SUMO (`join_env::car`) against the RL environment (`join_env`):
//! on the same seed and scenario, the rule-based policy makes the same decisions on the
//! same observations, decision by decision, until the first landing behind a target
//! (after it the car closes the gap with its own CACC, the environment hands the joiner to
//! SUMO at once, and the two worlds part).

use controller::{Action, Baseline, Observation, Policy};
use join_env::car::CarRun;
use join_env::{Env, EnvConfig, Outcome};
use sim_bridge::scenario::LoadPair;
use sim_bridge::sil::SilConfig;

fn config(seed: u64) -> EnvConfig {
    EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed,
        max_coarse_steps: Some(1), // the car ticks every step
        prefetch_episode: false,
        ..EnvConfig::default()
    }
}

type Decisions = Vec<(Observation, Action)>;

/// The environment's events, each as its decisions, up to and including the first
/// success (at most `events`).
fn env_events(seed: u64, events: usize) -> Vec<(Decisions, Outcome)> {
    let mut env = Env::new(config(seed)).unwrap();
    let mut obs = env.reset().unwrap();
    let policy = Baseline::default();
    let mut out = Vec::new();
    let mut current = Vec::new();
    while out.len() < events {
        let action = policy.decide(&obs).action;
        current.push((obs, action));
        let step = env.step(action).unwrap();
        assert!(!step.truncated, "the episode budget is far away");
        obs = step.observation;
        if let Some(o) = step.outcome {
            out.push((std::mem::take(&mut current), o));
            if matches!(o, Outcome::Success { .. }) {
                break;
            }
        }
    }
    out
}

/// Compares the runtimes on `seed`; returns the decisions compared.
fn compare(seed: u64) -> usize {
    let env = env_events(seed, 4);
    let mut car = CarRun::new(config(seed), SilConfig::DEFAULT, Baseline::default());
    let mut compared = 0;
    for (i, (env_decisions, env_outcome)) in env.iter().enumerate() {
        let event = car.next_event().unwrap();
        let car_decisions: Decisions = event
            .decisions
            .iter()
            .map(|d| (d.observation, d.requested))
            .collect();
        assert_eq!(
            car_decisions.len(),
            env_decisions.len(),
            "seed {seed}, event {i}: {:?} vs {:?}",
            event.outcome,
            env_outcome
        );
        for (k, (car_d, env_d)) in car_decisions.iter().zip(env_decisions).enumerate() {
            assert_eq!(car_d, env_d, "seed {seed}, event {i}, decision {k}");
            compared += 1;
        }
        assert_eq!(event.outcome, Some(*env_outcome), "seed {seed}, event {i}");
    }
    assert_eq!(car.counters().started, env.len() as u64);
    compared
}

#[test]
fn the_car_decides_as_the_environment_until_the_first_landing() {
    let compared: usize = [20_261_215, 7, 99, 4242].into_iter().map(compare).sum();
    assert!(compared >= 40, "only {compared} decisions compared");
}

/// As the environment's episodes do, the car's episode ends when its traffic's demand is
/// over and the candidates ran out: the run goes on in the next episode.
#[test]
fn the_car_goes_on_in_a_new_episode_when_the_demand_is_over() {
    let mut cfg = config(5);
    cfg.scenario.demand_duration_s =
        f64::from(cfg.warmup_steps) * cfg.scenario.step_length_s + 120.0;
    cfg.max_idle_steps = 3_000;
    let mut car = CarRun::new(cfg, SilConfig::DEFAULT, Baseline::default());
    while car.counters().episodes < 2 {
        let event = car.next_event().unwrap();
        assert!(event.outcome.is_some(), "every event ends");
        assert!(car.counters().started < 200, "the episode never ended");
    }
    assert!(car.counters().started >= 2, "{:?}", car.counters());
}
