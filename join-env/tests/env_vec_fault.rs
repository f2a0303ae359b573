//! VecEnv gives what separate Envs give; a SUMO that dies mid-event is a Fault, the episode
//! is truncated and the next reset goes on with a fresh SUMO.

use std::sync::Mutex;

use controller::{Action, Observation};
use join_env::seed::{derive, Stream};
use join_env::{Env, EnvConfig, Outcome, VecEnv};
use sim_bridge::scenario::LoadPair;

static SUMO: Mutex<()> = Mutex::new(());

fn cfg(seed: u64) -> EnvConfig {
    EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed,
        episode_decision_steps: Some(30),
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

fn single(seed: u64, steps: usize) -> Vec<Observation> {
    let mut e = Env::new(cfg(seed)).unwrap();
    let mut obs = vec![e.reset().unwrap()];
    for i in 0..steps {
        let s = e.step(PLAN[i % PLAN.len()]).unwrap();
        obs.push(s.observation);
        if s.truncated {
            obs.push(e.reset().unwrap());
        }
    }
    obs
}

/// Two environments in parallel, with an auto-reset after 30 steps, match two separate
/// environments with the set's environment seeds 0 and 1 observation for observation.
#[test]
fn vec_env_matches_separate_envs() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let steps = 35;
    let mut v = VecEnv::new(cfg(10), 2).unwrap();
    let mut got: Vec<Vec<Observation>> = v.reset().unwrap().into_iter().map(|o| vec![o]).collect();
    for i in 0..steps {
        let a = PLAN[i % PLAN.len()];
        for (k, s) in v.step(&[a, a]).unwrap().into_iter().enumerate() {
            got[k].push(s.step.observation);
            assert_eq!(s.reset_observation.is_some(), s.step.truncated);
            if let Some(o) = s.reset_observation {
                got[k].push(o);
            }
        }
    }
    let c = v.counters().unwrap();
    assert_eq!(c.decision_steps, 2 * steps as u64);
    assert_eq!(c.episodes, 4, "each env auto-reset once");
    assert!(matches!(
        v.step(&[Action::Hold]),
        Err(join_env::EnvError::ActionCount {
            expected: 2,
            got: 1
        })
    ));
    drop(v);
    assert_eq!(got[0], single(derive(10, Stream::Environment, 0), steps));
    assert_eq!(got[1], single(derive(10, Stream::Environment, 1), steps));
    assert_ne!(got[0], got[1]);
}

/// Killing SUMO during an event: that event ends as Fault, the step is truncated, counts
/// stay consistent and the next reset starts a new SUMO.
#[test]
fn sumo_death_is_a_fault_and_the_run_goes_on() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = Env::new(EnvConfig {
        episode_decision_steps: None,
        ..cfg(4)
    })
    .unwrap();
    e.reset().unwrap();
    e.step(Action::Hold).unwrap();
    let pid = e.world_mut().unwrap().sumo_pid().unwrap();
    let killed = std::process::Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let before = e.step(Action::Hold);
    let s = before.unwrap();
    assert_eq!(s.outcome, Some(Outcome::Fault));
    // No transition: marked, neither terminal nor a plain truncation to bootstrap from.
    assert!(s.fault && s.truncated && !s.terminated);
    assert_eq!(s.reward, 0.0);
    assert!(matches!(
        e.step(Action::Hold),
        Err(join_env::EnvError::NeedsReset)
    ));
    let c = *e.counters();
    assert_eq!((c.started, c.fault, c.finished()), (1, 1, 1));
    e.reset().unwrap();
    let s = e.step(Action::Hold).unwrap();
    assert_ne!(s.outcome, Some(Outcome::Fault));
    assert!(!s.fault);
    assert_eq!(e.counters().episodes, 2);
    assert_eq!(e.counters().started, 2);
}

/// A SUMO that dies between events (here right before a vetoed lane change, which ends
/// its event without simulated time, so the next look for a joiner is the first to touch
/// SUMO) is a SUMO failure outside any event: counted, the episode truncated.
#[test]
fn sumo_death_between_events_is_counted() {
    use controller::shield::{Shield, ShieldMode};
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut config = EnvConfig {
        episode_decision_steps: None,
        ..cfg(6)
    };
    config.controller.shield.mode = ShieldMode::Veto;
    let shield = Shield::new(config.controller.shield, config.decision_interval_s());
    let mut e = Env::new(config).unwrap();
    e.reset().unwrap();
    // Hold until a lane change would be vetoed.
    let mut vetoed = false;
    for _ in 0..400 {
        let p = e.perception().unwrap();
        if shield.check(&p, Action::ChangeLane).is_err() {
            vetoed = true;
            break;
        }
        let s = e.step(Action::Hold).unwrap();
        assert!(!s.truncated);
    }
    assert!(vetoed, "no state where a lane change is refused");
    let pid = e.world().unwrap().sumo_pid().unwrap();
    let killed = std::process::Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let s = e.step(Action::ChangeLane).unwrap();
    assert_eq!(s.outcome, Some(Outcome::Abandoned));
    assert!(s.truncated && !s.fault);
    let c = *e.counters();
    assert_eq!((c.sumo_failures, c.abandoned, c.fault), (1, 1, 0), "{c:?}");
}
