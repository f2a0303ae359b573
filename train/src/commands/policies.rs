//! What several commands share about policies: the `model:` policy's network read from its
//! blob ([`load_model`], [`Model`], [`ModelSummary`]), the fixed policies an evaluation or a
//! benchmark runs ([`FixedPolicy`], the same decisions for the environment and the car's
//! controller), the [`Recorder`] that writes down every event, and the shield settings as
//! the reports record them ([`ShieldSettings`]).

use controller::policy::Policy;
use controller::shield::ShieldConfig;
use controller::{Action, Observation};
use join_env::{Agent, Env, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sim_bridge::scenario::LoadPair;
use train::cli::{EvalPolicy, PolicyKind};
use train::report::{DecisionRecord, EventOrigin, EventRecord};

use super::RunError;

/// A `model:` policy's network, as its blob holds it: `f32` (`controller::blob`) or the
/// int8 variant (`controller::quant`).
#[derive(Debug, Clone)]
pub enum Model {
    /// The trained network.
    F32(Box<controller::Mlp>),
    /// The quantised one.
    Int8(Box<controller::quant::QuantMlp>),
}

impl Policy for Model {
    fn decide(&self, observation: &Observation) -> controller::Decision {
        match self {
            Model::F32(m) => m.decide(observation),
            Model::Int8(q) => q.decide(observation),
        }
    }
}

/// A fixed policy (`train eval`, the benches): for the environment an [`Agent`], for the
/// car's controller a `controller::Policy` (decided on `&self`: the random one keeps its
/// generator behind a `RefCell`). Both draw the same random actions from the same seed.
pub enum FixedPolicy {
    /// The scripted baseline.
    Scripted(controller::baseline::Baseline),
    /// Uniformly random actions from a seeded generator.
    Random(Box<std::cell::RefCell<ChaCha8Rng>>),
    /// A trained network.
    Model(Model),
}

impl FixedPolicy {
    /// The policy `train eval` evaluates: `model` for a `model:` policy, else the
    /// scripted or the random one (seeded with `seed`).
    pub fn for_eval(policy: &EvalPolicy, model: Option<&Model>, seed: u64) -> Self {
        match (policy, model) {
            (EvalPolicy::Model(_), Some(m)) => FixedPolicy::Model(m.clone()),
            (EvalPolicy::Random, _) => FixedPolicy::new(PolicyKind::Random, seed),
            _ => FixedPolicy::new(PolicyKind::Scripted, seed),
        }
    }

    /// The scripted or the random policy (seeded with `seed`).
    pub fn new(kind: PolicyKind, seed: u64) -> Self {
        match kind {
            PolicyKind::Scripted => {
                FixedPolicy::Scripted(controller::baseline::Baseline::default())
            }
            PolicyKind::Random => FixedPolicy::Random(Box::new(std::cell::RefCell::new(
                ChaCha8Rng::seed_from_u64(seed),
            ))),
        }
    }
}

impl Policy for FixedPolicy {
    fn decide(&self, observation: &Observation) -> controller::Decision {
        match self {
            FixedPolicy::Scripted(b) => b.decide(observation),
            FixedPolicy::Model(m) => m.decide(observation),
            FixedPolicy::Random(rng) => {
                let index = rng
                    .borrow_mut()
                    .gen_range(0..controller::action::ACTION_COUNT);
                controller::Decision {
                    action: Action::from_index(index).unwrap_or(Action::Hold),
                    outputs: [0.0; controller::action::ACTION_COUNT],
                }
            }
        }
    }
}

impl Agent for FixedPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        self.decide(observation).action
    }
}

/// A joiner policy that also writes down every event of its environment (for `train eval`).
pub struct Recorder {
    /// The policy that decides.
    pub policy: FixedPolicy,
    /// The load pair its events run in.
    pub load: LoadPair,
    /// Its environment's index among its load pair's (`--envs`).
    pub env: u16,
    /// The events so far.
    pub records: Vec<EventRecord>,
    /// Every decision so far, when recorded.
    pub decisions: Option<Vec<DecisionRecord>>,
}

impl Agent for Recorder {
    fn act(&mut self, observation: &Observation) -> Action {
        self.policy.decide(observation).action
    }

    fn observe(&mut self, step: &Step, env: &Env) {
        if let Some(decisions) = &mut self.decisions {
            decisions.push(DecisionRecord::of_step(self.load, self.env, step));
        }
        if let Some(record) = EventRecord::of_step(self.load, step, self.env, env) {
            self.records.push(record);
        } else if step.truncated {
            // The episode ended with this event still running (docs/MDP.md: counted, never
            // dropped); it is not one of the N finished events.
            self.records.push(EventRecord::interrupted(
                self.load,
                step.info.event_decision_step,
                step.info.maneuver,
                EventOrigin::last_of(self.env, env, step),
            ));
        }
    }
}

/// What a `model:` policy's blob says about itself.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// The blob's file.
    pub path: std::path::PathBuf,
    /// dqn, ddqn or ppo-actor.
    pub kind: &'static str,
    /// f32 (`controller::blob`) or int8 (`controller::quant`).
    pub format: &'static str,
    /// The name stored in the blob.
    pub name: String,
    /// Decision steps it was trained for.
    pub decision_steps: u64,
    /// The source revision that trained it.
    pub source_revision: String,
}

/// Reads and checks a flash blob, `f32` or int8 (told apart by the magic).
pub fn load_model(path: &std::path::Path) -> Result<(Model, ModelSummary), RunError> {
    let bytes = std::fs::read(path).map_err(|e| RunError::Model {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let invalid = |e: controller::blob::BlobError| RunError::Model {
        path: path.to_path_buf(),
        message: format!("not a valid model blob: {e}"),
    };
    let (model, info, format) = if bytes.starts_with(&controller::quant::MAGIC) {
        let (q, info) = controller::quant::load(&bytes).map_err(invalid)?;
        (Model::Int8(Box::new(q)), info, "int8")
    } else {
        let (mlp, info) = controller::blob::load(&bytes).map_err(invalid)?;
        (Model::F32(Box::new(mlp)), info, "f32")
    };
    let kind = match info.kind {
        controller::blob::ModelKind::Dqn => "dqn",
        controller::blob::ModelKind::Ddqn => "ddqn",
        controller::blob::ModelKind::PpoActor => "ppo-actor",
    };
    Ok((
        model,
        ModelSummary {
            path: path.to_path_buf(),
            kind,
            format,
            name: info.name.to_string(),
            decision_steps: info.training.decision_steps,
            source_revision: info.training.source_revision.to_string(),
        },
    ))
}

/// The shield an evaluation ran with, as the reports record it.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ShieldSettings {
    /// off, veto or substitute.
    pub mode: &'static str,
    /// The rule set (ttc, paper-ttc, rss, both).
    pub rules: &'static str,
    /// The keep-lane braking rule's model of the joiner (immediate, lagged).
    pub braking: &'static str,
    /// Least TTC before a lane change, s.
    pub ttc_lane_change_s: f32,
    /// Least TTC before a lane-keeping action, s.
    pub ttc_keep_lane_s: f32,
    /// Least gap to the landing neighbours before a lane change (ttc, both), m.
    pub lane_change_min_gap_m: f32,
}

impl ShieldSettings {
    /// The settings of `config`.
    pub fn of(config: &ShieldConfig) -> ShieldSettings {
        ShieldSettings {
            mode: config.mode.name(),
            rules: config.rules.name(),
            braking: config.braking.name(),
            ttc_lane_change_s: config.ttc.lane_change,
            ttc_keep_lane_s: config.ttc.keep_lane,
            lane_change_min_gap_m: config.lane_change_min_gap,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_policy_is_seeded_and_covers_all_actions() {
        let observation = Observation::default();
        let run = |seed| {
            let mut policy = FixedPolicy::new(PolicyKind::Random, seed);
            (0..600)
                .map(|_| policy.act(&observation))
                .collect::<Vec<_>>()
        };
        let actions = run(3);
        assert_eq!(actions, run(3));
        assert_ne!(actions, run(4));
        for action in Action::ALL {
            let share = actions.iter().filter(|&&a| a == action).count() as f64 / 600.0;
            // 1/6 each; 600 draws keep every share within 0.1 of it with overwhelming odds.
            assert!((share - 1.0 / 6.0).abs() < 0.1, "{action:?}: {share}");
        }
    }
}
