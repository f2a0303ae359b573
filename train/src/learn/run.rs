//! What every learning run shares: the environments it steps, the run folder, the training
//! curves, checkpoints, periodic evaluation and the progress bar.
//!
//! The run folder (`--out`):
//! - `config.toml`: the resolved configuration (the command line's overrides included);
//! - `machine.txt`: the machines the run trained on ([`crate::machine`]);
//! - `metrics.csv` and `metrics.jsonl`: one row per log interval (see [`MetricsRow`]);
//! - `checkpoints/step-<n>/` (`tensors.ot` with networks, optimiser moments and the replay
//!   buffer; `state.json` with counters, RNG positions and the curves' windows) and
//!   `checkpoints/latest` naming the newest; written into a temporary folder, renamed, then
//!   `latest` replaced atomically, so a run killed at any moment has a whole checkpoint;
//! - `policy-last.blob` and `policy-best.blob`: the acting network as the controller's
//!   flash blob, after every evaluation (best by success minus collisions);
//! - `eval/step-<n>/`: the evaluation reports.
//!
//! Resuming (`--resume`) loads `latest`, keeps the metrics rows up to its step (so the
//! curves have no gap and no duplicate) and goes on. The environments cannot be
//! checkpointed (a SUMO's state is not saved): the resumed run starts new episodes, with
//! seeds that depend on the resume count, so it never replays the episodes it already saw.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use controller::shield::ShieldMode;
use controller::{Action, Mlp, Observation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sim_bridge::scenario::LoadPair;

use super::config::{Algo, LearnConfig};
use crate::report::{self, ReportError};
use join_env::seed::{derive, Stream};
use join_env::{EnvConfig, EnvError, EventCounts, Outcome, VecEnv, VecStep};

/// Several environments stepped together (the [`VecEnv`] in training, a toy in tests).
pub trait Environments {
    /// Number of environments.
    fn len(&self) -> usize;
    /// True without environments.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// First observations of all.
    fn reset(&mut self) -> Result<Vec<Observation>, EnvError>;
    /// One decision step of each; truncated ones reset on their own.
    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError>;
}

impl Environments for VecEnv {
    fn len(&self) -> usize {
        VecEnv::len(self)
    }
    fn reset(&mut self) -> Result<Vec<Observation>, EnvError> {
        VecEnv::reset(self)
    }
    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        VecEnv::step(self, actions)
    }
}

/// A learning run failed.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// The environment cannot go on.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// The configuration is not usable.
    #[error(transparent)]
    Config(#[from] super::ConfigError),
    /// Writing outputs failed.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A file of the run folder could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file in the run folder.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(String),
    /// The run was asked to stop ([`super::trainer::Steering::stop`]); its checkpoint holds
    /// the moment it stopped.
    #[error("stopped at decision step {decision_steps}; `train learn --algo {algo} --out {} --resume` continues it", path.display())]
    Stopped {
        /// The learner.
        algo: super::Algo,
        /// The run folder.
        path: PathBuf,
        /// Decision steps trained.
        decision_steps: u64,
    },
    /// `--resume` without a checkpoint, or a checkpoint that does not fit.
    #[error("cannot resume from {path}: {message}")]
    Resume {
        /// The run folder.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

impl LearnError {
    /// An I/O error about `path`.
    pub fn io(path: &Path, err: impl std::fmt::Display) -> LearnError {
        LearnError::Io {
            path: path.to_path_buf(),
            message: err.to_string(),
        }
    }
}

/// A file that could not be written (its path is in the message).
impl From<std::io::Error> for LearnError {
    fn from(e: std::io::Error) -> Self {
        LearnError::Report(ReportError::Write(e))
    }
}

impl From<tch::TchError> for LearnError {
    fn from(e: tch::TchError) -> Self {
        LearnError::Torch(e.to_string())
    }
}

/// The environment configuration of a run (its `[env]` settings, checked when the
/// configuration was), master seed `seed`; the load pair is the schedule's.
pub fn env_config(cfg: &LearnConfig, seed: u64) -> Result<EnvConfig, LearnError> {
    // The load pair is a placeholder: each episode's comes from the schedule.
    cfg.env
        .config(seed, EnvConfig::default().loads)
        .map_err(|e| {
            LearnError::from(super::ConfigError::Invalid {
                key: format!("env.{}", e.field),
                message: e.message,
            })
        })
}

/// The training environments: `cfg.envs` of them, loads from the curriculum at the
/// progress `progress` (decision steps so far) shows.
pub fn training_envs(
    cfg: &LearnConfig,
    seed: u64,
    progress: Arc<AtomicU64>,
) -> Result<VecEnv, LearnError> {
    let fixed = cfg.curriculum.fixed()?;
    let env_cfg = env_config(cfg, seed)?;
    let grid = LoadPair::grid();
    let budget = cfg.decision_steps.max(1);
    let curriculum = cfg.curriculum.clone();
    Ok(VecEnv::with_schedules(env_cfg, cfg.envs, move |i| {
        let progress = Arc::clone(&progress);
        let grid = grid.clone();
        let curriculum = curriculum.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, Stream::Curriculum, i as u64));
        Some(Box::new(move |_episode: u64| {
            if let Some(load) = fixed {
                return load;
            }
            let p = progress.load(Ordering::Relaxed) as f64 / budget as f64;
            let weights = curriculum.weights_at(p);
            let total: f64 = weights.iter().sum();
            let mut x = rng.gen_range(0.0..total.max(f64::MIN_POSITIVE));
            for (w, load) in weights.iter().zip(&grid) {
                if x < *w {
                    return *load;
                }
                x -= w;
            }
            grid.last().copied().unwrap_or(LoadPair::new(2000, 2000))
        }) as Box<dyn join_env::LoadSchedule>)
    })?)
}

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

/// The run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The run folder.
    pub dir: PathBuf,
}

impl RunDir {
    /// The folder (created).
    pub fn create(dir: &Path) -> Result<RunDir, LearnError> {
        std::fs::create_dir_all(dir.join("checkpoints")).map_err(|e| LearnError::io(dir, e))?;
        Ok(RunDir {
            dir: dir.to_path_buf(),
        })
    }

    /// `metrics.csv`.
    pub fn metrics_csv(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }

    /// `metrics.jsonl`.
    pub fn metrics_jsonl(&self) -> PathBuf {
        self.dir.join("metrics.jsonl")
    }

    /// The metrics rows written so far (none when there is no file).
    pub fn read_metrics(&self) -> Result<Vec<MetricsRow>, LearnError> {
        let path = self.metrics_jsonl();
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(Vec::new());
        };
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).map_err(|e| LearnError::io(&path, e)))
            .collect()
    }

    /// Rewrites both metrics files with `rows` (atomically).
    pub fn write_metrics(&self, rows: &[MetricsRow]) -> Result<(), LearnError> {
        let mut jsonl = String::new();
        for r in rows {
            jsonl.push_str(
                &serde_json::to_string(r).map_err(|e| LearnError::io(&self.metrics_jsonl(), e))?,
            );
            jsonl.push('\n');
        }
        join_env::write_atomic(&self.metrics_jsonl(), jsonl.as_bytes())?;
        let mut writer = csv::Writer::from_writer(Vec::new());
        for r in rows {
            writer
                .serialize(r)
                .map_err(|e| LearnError::io(&self.metrics_csv(), e))?;
        }
        let bytes = writer
            .into_inner()
            .map_err(|e| LearnError::io(&self.metrics_csv(), e))?;
        join_env::write_atomic(&self.metrics_csv(), &bytes)?;
        Ok(())
    }

    /// Writes a checkpoint (see the module docs) and makes it `latest`; older ones but the
    /// previous are removed.
    pub fn save_checkpoint(
        &self,
        step: u64,
        tensors: &[(String, tch::Tensor)],
        state: &serde_json::Value,
    ) -> Result<(), LearnError> {
        let root = self.dir.join("checkpoints");
        let name = format!("step-{step}");
        let tmp = root.join(format!("{name}.tmp"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(|e| LearnError::io(&tmp, e))?;
        let named: Vec<(&str, &tch::Tensor)> =
            tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        tch::Tensor::save_multi(&named, tmp.join("tensors.ot"))?;
        let json = serde_json::to_vec_pretty(state).map_err(|e| LearnError::io(&tmp, e))?;
        join_env::write_atomic(&tmp.join("state.json"), &json)?;
        let done = root.join(&name);
        let _ = std::fs::remove_dir_all(&done);
        std::fs::rename(&tmp, &done).map_err(|e| LearnError::io(&done, e))?;
        let previous = std::fs::read_to_string(root.join("latest")).ok();
        join_env::write_atomic(&root.join("latest"), name.as_bytes())?;
        // Keep the newest two.
        if let Ok(entries) = std::fs::read_dir(&root) {
            for entry in entries.flatten() {
                let n = entry.file_name().to_string_lossy().into_owned();
                let keep = n == name
                    || Some(n.trim()) == previous.as_deref().map(str::trim)
                    || n == "latest";
                if !keep && n.starts_with("step-") {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
            }
        }
        Ok(())
    }

    /// The latest checkpoint: its tensors and state.
    pub fn load_checkpoint(
        &self,
    ) -> Result<(Vec<(String, tch::Tensor)>, serde_json::Value), LearnError> {
        let root = self.dir.join("checkpoints");
        let resume = |message: String| LearnError::Resume {
            path: self.dir.clone(),
            message,
        };
        let name = std::fs::read_to_string(root.join("latest"))
            .map_err(|e| resume(format!("no checkpoints/latest ({e})")))?;
        let dir = root.join(name.trim());
        let tensors = tch::Tensor::load_multi(dir.join("tensors.ot"))
            .map_err(|e| resume(format!("{}: {e}", dir.display())))?;
        let text = std::fs::read_to_string(dir.join("state.json"))
            .map_err(|e| resume(format!("{}: {e}", dir.display())))?;
        let state = serde_json::from_str(&text).map_err(|e| resume(format!("state.json: {e}")))?;
        Ok((tensors, state))
    }

    /// Writes the acting network as a flash blob `policy-<which>.blob`.
    pub fn write_policy(
        &self,
        which: &str,
        mlp: &Mlp,
        algo: Algo,
        steps: u64,
    ) -> Result<PathBuf, LearnError> {
        let path = self.dir.join(format!("policy-{which}.blob"));
        let bytes = policy_blob(mlp, algo, &format!("{}-{which}", algo.name()), steps)
            .map_err(|e| LearnError::io(&path, e))?;
        join_env::write_atomic(&path, &bytes)?;
        Ok(path)
    }
}

/// Writes named tensors as safetensors (for PyTorch users).
pub fn write_safetensors(tensors: &[(String, tch::Tensor)], path: &Path) -> Result<(), LearnError> {
    let named: Vec<(&str, &tch::Tensor)> = tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
    tch::Tensor::write_safetensors(&named, path).map_err(LearnError::from)
}

/// The controller blob of a trained network.
pub fn policy_blob(mlp: &Mlp, algo: Algo, name: &str, steps: u64) -> Result<Vec<u8>, String> {
    use controller::blob::{ModelInfo, ModelKind, TrainingMetadata};
    let kind = match algo {
        Algo::Dqn => ModelKind::Dqn,
        Algo::Ddqn => ModelKind::Ddqn,
        Algo::Ppo => ModelKind::PpoActor,
    };
    let mut short = String::new();
    for c in name.chars() {
        if short.len() + c.len_utf8() > controller::blob::NAME_CAPACITY {
            break;
        }
        short.push(c);
    }
    let revision = source_revision();
    let info = ModelInfo {
        kind,
        name: controller::blob::ModelName::try_from(short.as_str()).unwrap_or_default(),
        training: TrainingMetadata {
            decision_steps: steps,
            source_revision: controller::blob::SourceRevision::try_from(revision.as_str())
                .unwrap_or_default(),
        },
    };
    controller::blob::to_vec(mlp, &info).map_err(|e| format!("{e:?}"))
}

/// `git rev-parse --short HEAD` of the working directory, or `unknown`.
pub fn source_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string())
}

/// An RNG's position, for checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    word_pos: u128,
}

impl RngState {
    /// The state of `rng`.
    pub fn of(rng: &ChaCha8Rng) -> RngState {
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// The RNG back.
    pub fn restore(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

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
    evaluate_policy(
        cfg,
        mlp,
        "policy under training",
        &loads,
        cfg.evaluation.events_per_load,
        cfg.evaluation.seed,
        out,
    )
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

/// Runs `mlp` greedily, shield off, for `events` finished events per load pair and writes
/// the reports into `out`; `policy` names it in them.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_policy(
    cfg: &LearnConfig,
    mlp: &Mlp,
    policy: &str,
    loads: &[LoadPair],
    events: u64,
    seed: u64,
    out: &Path,
) -> Result<Vec<report::LoadSummary>, LearnError> {
    use join_env::{run_parallel, Budget, EnvJob};
    let mut records = Vec::new();
    let mut health = Vec::new();
    for (index, &load) in loads.iter().enumerate() {
        let mut env = env_config(cfg, derive(seed, Stream::LoadPair, index as u64))?;
        env.loads = load;
        env.controller.shield.mode = ShieldMode::Off;
        let jobs = EnvJob::split(&env, cfg.envs, Budget::Events(events));
        let runs = run_parallel(
            jobs,
            |_| EvalAgent {
                mlp: mlp.clone(),
                load,
                records: Vec::new(),
            },
            |_, _| {},
        )?;
        let mut counts = EventCounts::default();
        for run in runs {
            counts.add(&run.counts);
            records.extend(run.agent.records);
        }
        health.push((load, report::WorldHealth::of(&counts)));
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
        &crate::output::OutputDir::prepare(out)?,
        &records,
        &summaries,
        &summary,
        &format!("{policy}: outcome rates"),
    )?;
    Ok(summaries)
}

struct EvalAgent {
    mlp: Mlp,
    load: LoadPair,
    records: Vec<report::EventRecord>,
}

impl join_env::Agent for EvalAgent {
    fn act(&mut self, observation: &Observation) -> Action {
        use controller::Policy as _;
        self.mlp.decide(observation).action
    }
    fn observe(&mut self, step: &join_env::Step) {
        self.records
            .extend(report::EventRecord::of_step(self.load, step));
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

/// The time since `start`.
pub fn since(start: Instant) -> Duration {
    start.elapsed()
}
