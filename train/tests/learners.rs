//! The learners on something small and exact before SUMO: a four-state chain where
//! "accelerate +2" moves one state right and "change lane" in the last state is the join
//! (+100, the attempt ends); anything else costs the delay penalty. With gamma 0.9 the
//! only good policy walks right and then changes lanes. Each learner, from a fixed seed
//! and budget, must end up doing exactly that greedily, through the vehicle's forward
//! pass (`controller::Mlp`).
#![cfg(feature = "training")]

use std::sync::atomic::{AtomicBool, AtomicU64};

use controller::{Action, Observation, Policy as _, OBSERVATION_LEN};
use join_env::reward::RewardTerms;
use join_env::{EnvError, Outcome, Step, StepInfo, VecStep};
use train::learn::envs::Environments;
use train::learn::error::LearnError;
use train::learn::run_dir::RunDir;
use train::learn::trainer::Steering;
use train::learn::{trainer, Algo, LearnConfig};

const LAST: usize = 3;

static NEVER: AtomicBool = AtomicBool::new(false);

/// No stop request, no progress bar.
const QUIET: Steering<'static> = Steering {
    stop: &NEVER,
    show_progress: false,
};
const EPISODE: u32 = 20;

/// The chain's observation: the state one-hot in the first four values.
fn observe(state: usize) -> Observation {
    let mut v = [0.0; OBSERVATION_LEN];
    if let Some(x) = v.get_mut(state) {
        *x = 1.0;
    }
    Observation(v)
}

struct Chain {
    states: Vec<usize>,
    steps: Vec<u32>,
    /// Decision steps of the running attempt.
    attempt: Vec<u32>,
}

impl Chain {
    fn new(k: usize) -> Chain {
        Chain {
            states: vec![0; k],
            steps: vec![0; k],
            attempt: vec![0; k],
        }
    }
}

impl Environments for Chain {
    fn len(&self) -> usize {
        self.states.len()
    }
    fn reset(&mut self) -> Result<Vec<Observation>, EnvError> {
        self.states.iter_mut().for_each(|s| *s = 0);
        self.steps.iter_mut().for_each(|s| *s = 0);
        Ok(self.states.iter().map(|&s| observe(s)).collect())
    }
    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        let mut out = Vec::new();
        for (((state, steps), attempt), &action) in self
            .states
            .iter_mut()
            .zip(&mut self.steps)
            .zip(&mut self.attempt)
            .zip(actions)
        {
            *steps += 1;
            *attempt += 1;
            let event_decision_step = *attempt;
            let (reward, outcome) = match (action, *state) {
                (Action::ChangeLane, LAST) => (
                    100.0,
                    Some(Outcome::Success {
                        join_distance: 15.0,
                    }),
                ),
                (Action::Accelerate2, s) if s < LAST => {
                    *state += 1;
                    (-1.0, None)
                }
                _ => (-1.0, None),
            };
            if outcome.is_some() {
                *state = 0;
                *attempt = 0;
            }
            let truncated = *steps >= EPISODE;
            let observation = observe(*state);
            let reset_observation = truncated.then(|| {
                *state = 0;
                *steps = 0;
                *attempt = 0;
                observe(0)
            });
            out.push(VecStep {
                step: Step {
                    observation,
                    reward,
                    outcome,
                    terminated: outcome.is_some(),
                    truncated,
                    fault: false,
                    info: StepInfo {
                        event: 0,
                        event_decision_step,
                        maneuver: None,
                        requested: action,
                        applied: Some(action),
                        shield_refused: false,
                        shield_verdict: None,
                        terms: RewardTerms::default(),
                        sim_time: 0.0,
                    },
                },
                reset_observation,
            });
        }
        Ok(out)
    }
}

fn config(algo: Algo) -> LearnConfig {
    let mut c = LearnConfig {
        seed: 7,
        envs: 2,
        log_every: 500,
        checkpoint_every: 2_000,
        ..LearnConfig::default()
    };
    c.observation.enabled = false;
    c.evaluation.every = 0;
    match algo {
        Algo::Ppo => {
            // Whole rollouts (a run trains in whole rollouts, the budget rounded up).
            c.decision_steps = 60 * 512;
            c.log_every = 512;
            c.ppo.rollout = 512;
            c.ppo.minibatch = 128;
            c.ppo.actor_lr = 1e-3;
        }
        Algo::Dqn | Algo::Ddqn => {
            c.decision_steps = 6_000;
            c.dqn.warmup = 200;
            c.dqn.epsilon_decay_steps = 4_000;
            c.dqn.lr = 1e-3;
            c.dqn.tau = 0.01;
        }
    }
    c
}

/// The greedy walk from state 0: the actions until the join (at most 10).
fn greedy_walk(policy: &controller::Mlp) -> Vec<Action> {
    let mut state = 0;
    let mut walk = Vec::new();
    for _ in 0..10 {
        let a = policy.decide(&observe(state)).action;
        walk.push(a);
        match (a, state) {
            (Action::ChangeLane, LAST) => break,
            (Action::Accelerate2, s) if s < LAST => state += 1,
            _ => {}
        }
    }
    walk
}

fn learns_the_chain(algo: Algo) {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    let cfg = config(algo);
    let mut envs = Chain::new(cfg.envs);
    let summary =
        trainer::train_with(algo, &cfg, &run, None, &mut envs, &AtomicU64::new(0), QUIET).unwrap();
    assert_eq!(summary.decision_steps, cfg.decision_steps);
    let blob = std::fs::read(dir.path().join("policy-last.blob")).unwrap();
    let (policy, info) = controller::blob::load(&blob).unwrap();
    assert_eq!(info.training.decision_steps, cfg.decision_steps);
    let walk = greedy_walk(&policy);
    assert_eq!(
        walk,
        vec![
            Action::Accelerate2,
            Action::Accelerate2,
            Action::Accelerate2,
            Action::ChangeLane
        ],
        "{algo}: greedy walk {walk:?}"
    );
    // The curves were written, one row per log interval.
    let rows = run.read_metrics().unwrap();
    assert_eq!(rows.len() as u64, cfg.decision_steps / cfg.log_every);
    // At the end the attempts are (nearly) the shortest possible, 4 decisions.
    let last = rows.last().unwrap();
    assert!(
        last.decision_steps_per_event.unwrap() < 6.0,
        "{algo}: {last:?}"
    );
}

#[test]
fn ppo_learns_the_chain() {
    learns_the_chain(Algo::Ppo);
}

#[test]
fn dqn_learns_the_chain() {
    learns_the_chain(Algo::Dqn);
}

#[test]
fn ddqn_learns_the_chain() {
    learns_the_chain(Algo::Ddqn);
}

/// A run resumed from its checkpoint continues the curves without a gap or a duplicate
/// and ends with the same budget.
#[test]
fn a_resumed_run_continues_its_curves() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    let mut cfg = config(Algo::Dqn);
    cfg.decision_steps = 3_000;
    let mut envs = Chain::new(cfg.envs);
    trainer::train_with(
        Algo::Dqn,
        &cfg,
        &run,
        None,
        &mut envs,
        &AtomicU64::new(0),
        QUIET,
    )
    .unwrap();
    // Pretend the run died after the checkpoint at 2,000 with rows up to 3,000 written.
    let latest = dir.path().join("checkpoints/latest");
    std::fs::write(&latest, "step-2000").unwrap();
    assert!(dir.path().join("checkpoints/step-2000/tensors.ot").exists());
    cfg.decision_steps = 4_000;
    let resumed = run.load_checkpoint().unwrap();
    let mut envs = Chain::new(cfg.envs);
    let summary = trainer::train_with(
        Algo::Dqn,
        &cfg,
        &run,
        Some(resumed),
        &mut envs,
        &AtomicU64::new(0),
        QUIET,
    )
    .unwrap();
    assert_eq!(summary.decision_steps, 4_000);
    let steps: Vec<u64> = run
        .read_metrics()
        .unwrap()
        .iter()
        .map(|r| r.decision_steps)
        .collect();
    assert_eq!(steps, (1..=8).map(|i| i * 500).collect::<Vec<_>>());
    // The run names the machine it trained on, once though it ran on it twice.
    assert_eq!(
        train::machine::recorded(dir.path()).unwrap(),
        vec![train::machine::Machine::this().to_string()]
    );
    // A checkpoint of another algorithm is refused with a reason.
    let resumed = run.load_checkpoint().unwrap();
    let mut envs = Chain::new(cfg.envs);
    let err = trainer::train_with(
        Algo::Ppo,
        &cfg,
        &run,
        Some(resumed),
        &mut envs,
        &AtomicU64::new(0),
        QUIET,
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("dqn"), "{err}");
}

/// A stop request (a signal) ends the run after the current iteration with a checkpoint
/// of that moment, and a resume goes on from there to the budget.
#[test]
fn a_stopped_run_keeps_its_checkpoint_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    let mut cfg = config(Algo::Dqn);
    cfg.decision_steps = 3_000;
    cfg.checkpoint_every = 100_000;
    let stop = AtomicBool::new(true);
    let steering = Steering {
        stop: &stop,
        show_progress: false,
    };
    let mut envs = Chain::new(cfg.envs);
    let progress = AtomicU64::new(0);
    let err = trainer::train_with(Algo::Dqn, &cfg, &run, None, &mut envs, &progress, steering)
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("--algo dqn") && err.to_string().contains("--resume"),
        "{err}"
    );
    let LearnError::Stopped { decision_steps, .. } = err else {
        panic!("not a stop: {err}");
    };
    assert_eq!(decision_steps, cfg.log_every, "one iteration ran");
    let latest = std::fs::read_to_string(dir.path().join("checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), format!("step-{decision_steps}"));
    let resumed = run.load_checkpoint().unwrap();
    let mut envs = Chain::new(cfg.envs);
    let summary = trainer::train_with(
        Algo::Dqn,
        &cfg,
        &run,
        Some(resumed),
        &mut envs,
        &progress,
        QUIET,
    )
    .unwrap();
    assert_eq!(summary.decision_steps, cfg.decision_steps);
    let steps: Vec<u64> = run
        .read_metrics()
        .unwrap()
        .iter()
        .map(|r| r.decision_steps)
        .collect();
    assert_eq!(steps, (1..=6).map(|i| i * 500).collect::<Vec<_>>());
}
