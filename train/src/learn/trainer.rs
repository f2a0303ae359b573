//! `train learn`: one learning run from start (or its last checkpoint) to its budget, with
//! curves, checkpoints, evaluations, the best and the last policy (see `run_dir` for the run
//! folder). The environments are the real SUMO ones unless a caller hands in others.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use controller::Mlp;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use super::config::{Algo, LearnConfig};
use super::dqn::Dqn;
use super::envs::{self, Environments, Rollout};
use super::error::LearnError;
use super::evaluation;
use super::metrics::{Interval, LearnerStats, MetricsRow, Tracker};
use super::ppo::Ppo;
use super::run_dir::{self, RngState, RunDir};
use crate::report;
use join_env::seed::{derive, Stream};

/// The learner of a run.
pub enum Learner {
    /// PPO.
    Ppo(Box<Ppo>),
    /// DQN or Double DQN.
    Dqn(Box<Dqn>),
}

impl Learner {
    /// A fresh learner.
    pub fn new(algo: Algo, cfg: &LearnConfig) -> Learner {
        match algo {
            Algo::Ppo => Learner::Ppo(Box::new(Ppo::new(cfg, cfg.seed))),
            Algo::Dqn => Learner::Dqn(Box::new(Dqn::new(cfg, cfg.seed, false))),
            Algo::Ddqn => Learner::Dqn(Box::new(Dqn::new(cfg, cfg.seed, true))),
        }
    }

    /// The acting network (what the car would run).
    pub fn policy(&self) -> &Mlp {
        match self {
            Learner::Ppo(p) => &p.policy,
            Learner::Dqn(d) => &d.policy,
        }
    }

    /// One iteration: a PPO rollout and its update, or `log_every` decision steps of DQN.
    /// `progress` is the share of the decision-step budget done (learning-rate schedules).
    pub fn iteration(
        &mut self,
        cfg: &LearnConfig,
        progress: f64,
        rollout: &mut Rollout<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<LearnerStats, LearnError> {
        match self {
            Learner::Ppo(p) => p.iteration(cfg, progress, rollout, rng),
            Learner::Dqn(d) => {
                let k = rollout.envs.len().max(1) as u64;
                let vec_steps = (cfg.log_every / k).max(1) as usize;
                d.iteration(cfg, rollout, rng, vec_steps)
            }
        }
    }

    /// The checkpoint tensors.
    pub fn tensors(&self) -> Vec<(String, Tensor)> {
        match self {
            Learner::Ppo(p) => p.tensors(),
            Learner::Dqn(d) => d.tensors(),
        }
    }

    /// Restores a checkpoint.
    pub fn restore(&mut self, tensors: &[(String, Tensor)]) -> Result<(), String> {
        match self {
            Learner::Ppo(p) => p.restore(tensors),
            Learner::Dqn(d) => d.restore(tensors),
        }
    }

    /// The acting network's tensors by PyTorch name (export as safetensors).
    pub fn export_tensors(&self) -> Vec<(String, Tensor)> {
        match self {
            Learner::Ppo(p) => p.actor_tensors(),
            Learner::Dqn(d) => d.online_tensors(),
        }
    }
}

/// What a checkpoint's `state.json` holds besides the tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunState {
    /// The algorithm that wrote the checkpoint (a resume must use the same).
    pub algo: Algo,
    /// The curves' running statistics.
    pub tracker: Tracker,
    /// The learner's RNG.
    pub rng: RngState,
    /// Best evaluation score so far.
    pub best_score: Option<f64>,
    /// Times this run was resumed.
    pub resumes: u64,
}

/// What a finished run reports.
#[derive(Debug, Clone, Serialize)]
pub struct LearnSummary {
    /// "learn".
    pub command: &'static str,
    /// The algorithm trained.
    pub algo: Algo,
    /// Decision steps trained.
    pub decision_steps: u64,
    /// Events and episodes seen.
    pub events: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Wall time of the run, resumes included, s.
    pub wall_s: f64,
    /// The last metrics row.
    pub last: Option<MetricsRow>,
    /// The run folder.
    pub out: PathBuf,
    /// The last evaluation, per load pair.
    pub evaluation: Vec<report::LoadSummary>,
}

/// How a caller steers a run from outside.
#[derive(Debug, Clone, Copy)]
pub struct Steering<'a> {
    /// Set (by SIGINT or SIGTERM, say) to stop the run after the current iteration (a PPO
    /// rollout and its update, or a DQN log interval) with a checkpoint of that moment:
    /// the run ends with [`LearnError::Stopped`] and `--resume` continues it.
    pub stop: &'a AtomicBool,
    /// Draw a progress bar on stderr.
    pub show_progress: bool,
}

/// Runs (or resumes) a learning run into `out` on the real SUMO environments.
pub fn train(
    algo: Algo,
    cfg: &LearnConfig,
    out: &Path,
    resume: bool,
    steering: Steering<'_>,
) -> Result<LearnSummary, LearnError> {
    let run_dir = RunDir::create(out)?;
    let resumed = if resume {
        Some(run_dir.load_checkpoint()?)
    } else {
        None
    };
    let resumes = resumed
        .as_ref()
        .and_then(|(_, s)| s.get("resumes").and_then(serde_json::Value::as_u64))
        .map_or(0, |r| r + 1);
    let progress = Arc::new(AtomicU64::new(0));
    // A resumed run must not replay its first episodes: new seeds per resume.
    let env_seed = derive(cfg.seed, Stream::Resume, resumes);
    let mut envs = envs::training_envs(cfg, env_seed, Arc::clone(&progress))?;
    train_with(algo, cfg, &run_dir, resumed, &mut envs, &progress, steering)
}

/// [`train`] on given environments (tests use small ones).
pub fn train_with(
    algo: Algo,
    cfg: &LearnConfig,
    run_dir: &RunDir,
    resumed: Option<(Vec<(String, Tensor)>, serde_json::Value)>,
    envs: &mut dyn Environments,
    progress: &AtomicU64,
    steering: Steering<'_>,
) -> Result<LearnSummary, LearnError> {
    configure_threads(cfg.torch_threads);
    join_env::write_atomic(&run_dir.dir.join("config.toml"), cfg.to_toml().as_bytes())?;
    crate::machine::record(&run_dir.dir)?;
    let mut learner = Learner::new(algo, cfg);
    let mut tracker = Tracker::new(envs.len());
    let mut rng = ChaCha8Rng::seed_from_u64(derive(cfg.seed, Stream::Learner, 0));
    let mut best_score: Option<f64> = None;
    let mut resumes = 0;
    let mut rows: Vec<MetricsRow> = Vec::new();
    if let Some((tensors, state)) = resumed {
        let state: RunState = serde_json::from_value(state).map_err(|e| LearnError::Resume {
            path: run_dir.dir.clone(),
            message: format!("state.json: {e}"),
        })?;
        if state.algo != algo {
            return Err(LearnError::Resume {
                path: run_dir.dir.clone(),
                message: format!("the run trained {}, not {}", state.algo, algo),
            });
        }
        learner
            .restore(&tensors)
            .map_err(|message| LearnError::Resume {
                path: run_dir.dir.clone(),
                message,
            })?;
        tracker = state.tracker;
        rng = state.rng.restore();
        best_score = state.best_score;
        resumes = state.resumes + 1;
        rows = run_dir
            .read_metrics()?
            .into_iter()
            .filter(|r| r.decision_steps <= tracker.decision_steps)
            .collect();
        tracing::info!(
            steps = tracker.decision_steps,
            resumes,
            "resumed from the checkpoint"
        );
    }
    progress.store(tracker.decision_steps, Ordering::Relaxed);
    let bar = crate::progress::bar(cfg.decision_steps, "decision steps", steering.show_progress);
    bar.set_position(tracker.decision_steps);

    let started = Instant::now();
    let wall_before = tracker.wall_before_s;
    let mut observations = envs.reset()?;
    let mut interval = Interval::default();
    let mut interval_started = Instant::now();
    let mut last_eval = None;
    let save = |learner: &Learner,
                tracker: &Tracker,
                rng: &ChaCha8Rng,
                best: Option<f64>|
     -> Result<(), LearnError> {
        let mut t = tracker.clone();
        t.wall_before_s = wall_before + started.elapsed().as_secs_f64();
        let state = RunState {
            algo,
            tracker: t,
            rng: RngState::of(rng),
            best_score: best,
            resumes,
        };
        let json = serde_json::to_value(&state).map_err(|e| LearnError::io(&run_dir.dir, e))?;
        run_dir.save_checkpoint(tracker.decision_steps, &learner.tensors(), &json)
    };
    while tracker.decision_steps < cfg.decision_steps {
        let before = tracker.decision_steps;
        let stats = {
            let tracker = &mut tracker;
            let bar = &bar;
            let mut on_step = |i: usize, s: &join_env::VecStep| {
                tracker.record(i, s);
                bar.inc(1);
            };
            let mut rollout = Rollout {
                envs,
                observations: &mut observations,
                on_step: &mut on_step,
                timing: &mut interval,
            };
            learner.iteration(
                cfg,
                before as f64 / cfg.decision_steps.max(1) as f64,
                &mut rollout,
                &mut rng,
            )?
        };
        let now = tracker.decision_steps;
        progress.store(now, Ordering::Relaxed);
        if let Some(rate) = tracker.success_rate() {
            bar.set_message(format!("success {:.0} % (last 100 events)", 100.0 * rate));
        }
        let crossed =
            |every: u64| every > 0 && (before / every != now / every || now >= cfg.decision_steps);
        if crossed(cfg.log_every) {
            interval.wall = interval_started.elapsed();
            let mut row = tracker.row(&stats, started.elapsed().as_secs_f64(), &interval);
            row.wall_s = wall_before + started.elapsed().as_secs_f64();
            rows.push(row);
            run_dir.write_metrics(&rows)?;
            interval = Interval::default();
            interval_started = Instant::now();
        }
        if crossed(cfg.evaluation.every) {
            let out = run_dir.dir.join("eval").join(format!("step-{now}"));
            let summaries = evaluation::evaluate(cfg, learner.policy(), &out)?;
            let score = evaluation::score(&summaries);
            write_policy(run_dir, "last", &learner, algo, now)?;
            if best_score.is_none_or(|b| score > b) {
                best_score = Some(score);
                write_policy(run_dir, "best", &learner, algo, now)?;
            }
            tracing::info!(steps = now, score, "evaluation");
            last_eval = Some(summaries);
        }
        let stopping = steering.stop.load(Ordering::Relaxed) && now < cfg.decision_steps;
        if crossed(cfg.checkpoint_every) || stopping {
            save(&learner, &tracker, &rng, best_score)?;
        }
        if stopping {
            bar.abandon();
            tracing::warn!(steps = now, "stopped; the checkpoint keeps the run");
            return Err(LearnError::Stopped {
                algo,
                path: run_dir.dir.clone(),
                decision_steps: now,
            });
        }
    }
    bar.finish_and_clear();
    write_policy(run_dir, "last", &learner, algo, tracker.decision_steps)?;
    if !run_dir.dir.join("policy-best.blob").exists() {
        write_policy(run_dir, "best", &learner, algo, tracker.decision_steps)?;
    }
    super::plot::plot_run(&run_dir.dir)?;
    Ok(LearnSummary {
        command: "learn",
        algo,
        decision_steps: tracker.decision_steps,
        events: tracker.events,
        episodes: tracker.episodes,
        wall_s: wall_before + started.elapsed().as_secs_f64(),
        last: rows.last().cloned(),
        out: run_dir.dir.clone(),
        evaluation: last_eval.unwrap_or_default(),
    })
}

/// `policy-<which>.blob` and `policy-<which>.safetensors` of the learner's acting network.
fn write_policy(
    run_dir: &RunDir,
    which: &str,
    learner: &Learner,
    algo: Algo,
    steps: u64,
) -> Result<(), LearnError> {
    run_dir.write_policy(which, learner.policy(), algo, steps)?;
    let path = run_dir.dir.join(format!("policy-{which}.safetensors"));
    let tmp = run_dir.dir.join(format!(".policy-{which}.safetensors.tmp"));
    run_dir::write_safetensors(&learner.export_tensors(), &tmp)?;
    std::fs::rename(&tmp, &path).map_err(|e| LearnError::io(&path, e))
}

/// libtorch's thread pools, set once per process (libtorch refuses a second setting of
/// the inter-op pool): `threads` intra-op threads and one inter-op thread, so the learner
/// leaves the other cores to the SUMO processes.
fn configure_threads(threads: usize) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        tch::set_num_interop_threads(1);
        tch::set_num_threads(i32::try_from(threads).unwrap_or(1));
    });
}
