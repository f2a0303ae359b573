//! Evaluations during training: greedy actions of the acting network on held-out seeds,
//! the shield off, written as `train eval` writes its reports; the best policy is chosen
//! by [`score`].

use std::path::Path;

use controller::shield::ShieldMode;
use controller::{Action, Mlp, Observation};
use join_env::seed::{derive, Stream};
use join_env::EventCounts;
use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use super::config::LearnConfig;
use super::envs::env_config;
use super::error::LearnError;
use crate::report;

/// The evaluation of a policy during training: events per load pair on held-out seeds,
/// greedy actions, the shield off.
pub fn evaluate(
    cfg: &LearnConfig,
    mlp: &Mlp,
    out: &Path,
) -> Result<Vec<report::LoadSummary>, LearnError> {
    let loads = join_env::loads::parse_loads(&cfg.evaluation.loads)
        .map_err(|e| LearnError::io(out, e))?
        .0;
    let protocol = Protocol {
        loads: &loads,
        events: cfg.evaluation.events_per_load,
        seed: cfg.evaluation.seed,
    };
    evaluate_policy(cfg, (mlp, "policy under training"), &protocol, out)
}

/// Which events an evaluation runs: `events` finished ones per load pair, on the seeds of
/// the master seed `seed`.
#[derive(Debug, Clone, Copy)]
pub struct Protocol<'a> {
    /// The load pairs.
    pub loads: &'a [LoadPair],
    /// Finished events per load pair.
    pub events: u64,
    /// The master seed.
    pub seed: u64,
}

/// What an evaluation's `summary.json` holds: the fields of `train eval`'s that apply
/// (so `train compare` reads both).
#[derive(Serialize)]
struct EvaluationSummary<'a> {
    command: &'static str,
    policy: &'a str,
    shield: ShieldSummary,
    seed: u64,
    events_per_load: u64,
    envs: usize,
    loads: &'a [report::LoadSummary],
}

#[derive(Serialize)]
struct ShieldSummary {
    mode: &'static str,
}

/// Runs the network of `(mlp, name)` greedily, shield off, in the environments of `cfg`
/// under `protocol`, and writes the reports into `out`; `name` names the policy in them.
pub fn evaluate_policy(
    cfg: &LearnConfig,
    (mlp, policy): (&Mlp, &str),
    protocol: &Protocol<'_>,
    out: &Path,
) -> Result<Vec<report::LoadSummary>, LearnError> {
    let Protocol {
        loads,
        events,
        seed,
    } = *protocol;
    use join_env::{run_parallel, Budget, EnvJob};
    let mut records = Vec::new();
    let mut collisions = Vec::new();
    let mut health = Vec::new();
    for (index, &load) in loads.iter().enumerate() {
        let mut env = env_config(cfg, derive(seed, Stream::LoadPair, index as u64))?;
        env.loads = load;
        env.controller.shield.mode = ShieldMode::Off;
        let jobs = EnvJob::split(&env, cfg.envs, Budget::Events(events));
        let runs = run_parallel(
            jobs,
            |i| EvalAgent {
                mlp: mlp.clone(),
                load,
                env: report::EventOrigin::env_index(i),
                records: Vec::new(),
            },
            |_, _| {},
        )?;
        let mut counts = EventCounts::default();
        for (i, run) in runs.into_iter().enumerate() {
            counts.add(&run.counts);
            records.extend(run.agent.records);
            collisions.extend(report::CollisionRecord::of_env(load, i, &run.collisions));
        }
        health.push((
            load,
            report::WorldHealth::of(&counts, env.ssm, env.mixed_cav_floor),
        ));
    }
    let mut summaries = report::summarize(&records);
    for s in &mut summaries {
        if let Some((_, h)) = health.iter().find(|(l, _)| *l == s.load) {
            s.world = *h;
        }
    }
    let summary = EvaluationSummary {
        command: "learn-eval",
        policy,
        shield: ShieldSummary {
            mode: ShieldMode::Off.name(),
        },
        seed,
        events_per_load: events,
        envs: cfg.envs,
        loads: &summaries,
    };
    report::write_eval_outputs(
        &crate::report::output::OutputDir::prepare(out)?,
        report::EvalRows {
            events: &records,
            collisions: &collisions,
            decisions: None,
        },
        &summaries,
        &summary,
        &format!("{policy}: outcome rates"),
    )?;
    Ok(summaries)
}

struct EvalAgent {
    mlp: Mlp,
    load: LoadPair,
    env: u16,
    records: Vec<report::EventRecord>,
}

impl join_env::Agent for EvalAgent {
    fn act(&mut self, observation: &Observation) -> Action {
        use controller::Policy as _;
        self.mlp.decide(observation).action
    }
    fn observe(&mut self, step: &join_env::Step, env: &join_env::Env) {
        if let Some(record) = report::EventRecord::of_step(self.load, step, self.env, env) {
            self.records.push(record);
        }
    }
}

/// Success minus collision rate over all events of an evaluation (the "best" criterion).
pub fn score(summaries: &[report::LoadSummary]) -> f64 {
    let (mut success, mut collision, mut n) = (0u64, 0u64, 0u64);
    for s in summaries {
        success += s.counts.success;
        collision += s.counts.collision;
        n += s.counts.finished();
    }
    if n == 0 {
        return f64::NEG_INFINITY;
    }
    (success as f64 - 10.0 * collision as f64) / n as f64
}
