//! The training curves (one [`MetricsRow`] per log interval, kept by a [`Tracker`]) and
//! where the wall time went ([`Interval`]).

use std::collections::VecDeque;
use std::time::Duration;

use join_env::{Outcome, VecStep};
use serde::{Deserialize, Serialize};

/// One row of the training curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    /// Decision steps so far, all environments.
    pub decision_steps: u64,
    /// Join events finished so far.
    pub events: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Over the last 100 events: success rate.
    pub success_rate: Option<f64>,
    /// ... failure rate.
    pub failure_rate: Option<f64>,
    /// ... collision rate.
    pub collision_rate: Option<f64>,
    /// ... abandonment rate.
    pub abandonment_rate: Option<f64>,
    /// Mean unscaled reward of the last 20 finished episodes.
    pub episode_reward: Option<f64>,
    /// Mean decision steps per event, last 100 events.
    pub decision_steps_per_event: Option<f64>,
    /// Mean events per episode, last 20 episodes.
    pub events_per_episode: Option<f64>,
    /// The learner's losses and statistics of the interval (by name).
    pub policy_loss: Option<f64>,
    /// Value loss (PPO) or TD loss (DQN).
    pub value_loss: Option<f64>,
    /// Policy entropy (PPO).
    pub entropy: Option<f64>,
    /// Exploration rate (DQN).
    pub epsilon: Option<f64>,
    /// Wall time since the run began (resumes included), s.
    pub wall_s: f64,
    /// Share of the interval's wall time spent stepping the environments.
    pub env_share: f64,
    /// Share spent in learner updates (weight copies included).
    pub learn_share: f64,
    /// Share spent copying weights into the acting network (part of `learn_share`).
    #[serde(default)]
    pub copy_share: f64,
    /// Decision steps per second over the interval.
    pub steps_per_s: f64,
}

/// The running statistics behind the curves.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Tracker {
    /// Decision steps so far.
    pub decision_steps: u64,
    /// Events finished.
    pub events: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Outcomes of the last 100 events: 0 success, 1 failure, 2 collision, 3 abandoned.
    outcomes: VecDeque<u8>,
    /// Decision steps of the last 100 events.
    event_steps: VecDeque<u32>,
    /// (reward, events) of the last 20 episodes.
    episode_stats: VecDeque<(f64, u32)>,
    /// Per environment: reward and events of the running episode.
    running: Vec<(f64, u32)>,
    /// Wall time of earlier sessions of this run, s.
    pub wall_before_s: f64,
}

const OUTCOME_WINDOW: usize = 100;
const EPISODE_WINDOW: usize = 20;

impl Tracker {
    /// A tracker for `envs` environments.
    pub fn new(envs: usize) -> Tracker {
        Tracker {
            running: vec![(0.0, 0); envs],
            ..Tracker::default()
        }
    }

    /// Takes in environment `env`'s step result.
    pub fn record(&mut self, env: usize, step: &VecStep) {
        let s = &step.step;
        self.decision_steps += 1;
        if self.running.len() <= env {
            self.running.resize(env + 1, (0.0, 0));
        }
        if let Some(run) = self.running.get_mut(env) {
            run.0 += f64::from(s.reward);
        }
        if let Some(outcome) = s.outcome {
            let code = match outcome {
                Outcome::Success { .. } => Some(0),
                Outcome::Failure(_) => Some(1),
                Outcome::Collision => Some(2),
                Outcome::Abandoned => Some(3),
                Outcome::Fault => None,
            };
            if let Some(code) = code {
                self.events += 1;
                push_window(&mut self.outcomes, code, OUTCOME_WINDOW);
                push_window(
                    &mut self.event_steps,
                    s.info.event_decision_step,
                    OUTCOME_WINDOW,
                );
                if let Some(run) = self.running.get_mut(env) {
                    run.1 += 1;
                }
            }
        }
        if s.truncated {
            self.episodes += 1;
            if let Some(run) = self.running.get_mut(env) {
                push_window(&mut self.episode_stats, *run, EPISODE_WINDOW);
                *run = (0.0, 0);
            }
        }
    }

    /// Success rate over the last 100 events.
    pub fn success_rate(&self) -> Option<f64> {
        self.rate(0)
    }

    fn rate(&self, code: u8) -> Option<f64> {
        let n = self.outcomes.len();
        (n > 0).then(|| self.outcomes.iter().filter(|&&c| c == code).count() as f64 / n as f64)
    }

    /// A metrics row with these learner figures.
    pub fn row(&self, learner: &LearnerStats, wall: f64, interval: &Interval) -> MetricsRow {
        let mean = |v: &mut dyn Iterator<Item = f64>| {
            let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
            (n > 0).then(|| sum / n as f64)
        };
        let total = interval.wall.as_secs_f64().max(1e-9);
        MetricsRow {
            decision_steps: self.decision_steps,
            events: self.events,
            episodes: self.episodes,
            success_rate: self.rate(0),
            failure_rate: self.rate(1),
            collision_rate: self.rate(2),
            abandonment_rate: self.rate(3),
            episode_reward: mean(&mut self.episode_stats.iter().map(|e| e.0)),
            decision_steps_per_event: mean(&mut self.event_steps.iter().map(|&s| f64::from(s))),
            events_per_episode: mean(&mut self.episode_stats.iter().map(|e| f64::from(e.1))),
            policy_loss: learner.policy_loss,
            value_loss: learner.value_loss,
            entropy: learner.entropy,
            epsilon: learner.epsilon,
            wall_s: self.wall_before_s + wall,
            env_share: interval.env.as_secs_f64() / total,
            learn_share: interval.learn.as_secs_f64() / total,
            copy_share: interval.copy.as_secs_f64() / total,
            steps_per_s: interval.steps as f64 / total,
        }
    }
}

fn push_window<T>(q: &mut VecDeque<T>, x: T, n: usize) {
    if q.len() >= n {
        q.pop_front();
    }
    q.push_back(x);
}

/// The learner's figures of one log interval (means over its updates).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearnerStats {
    /// PPO's clipped surrogate loss.
    pub policy_loss: Option<f64>,
    /// PPO's value loss or DQN's TD loss.
    pub value_loss: Option<f64>,
    /// PPO's policy entropy.
    pub entropy: Option<f64>,
    /// DQN's exploration rate at the end of the interval.
    pub epsilon: Option<f64>,
}

/// Where the time of one log interval went.
#[derive(Debug, Clone, Copy, Default)]
pub struct Interval {
    /// Wall time.
    pub wall: Duration,
    /// In environment steps.
    pub env: Duration,
    /// In learner updates and weight copies.
    pub learn: Duration,
    /// In weight copies into the acting `controller::Mlp` (part of `learn`).
    pub copy: Duration,
    /// Decision steps.
    pub steps: u64,
}
