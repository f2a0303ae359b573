//! `train learn` and `train bench-learn`: thin wrappers over `train::learn`, which needs
//! the `training` feature (libtorch); without it they fail with [`super::NO_TRAINING`]. This
//! module owns their configuration from the command line and their summary lines; a
//! signal stops `learn` (exit status 130) with its checkpoints kept.

use std::sync::atomic::Ordering;

use train::cli::{BenchLearnArgs, LearnArgs};

#[cfg(not(feature = "training"))]
use super::NO_TRAINING;
use super::{stop_flag_on_signals, CommandResult, Context, Failure};

/// Runs `train learn`; stopped by a signal, its failure is [`Failure::Stopped`].
pub fn run(args: &LearnArgs, ctx: &Context) -> CommandResult {
    let stop = stop_flag_on_signals()?;
    learn(args, ctx.show_progress, &stop).map_err(|message| {
        if stop.load(Ordering::Relaxed) {
            Failure::Stopped(message)
        } else {
            Failure::Failed(message)
        }
    })
}

/// Runs `train bench-learn`.
pub fn run_bench(args: &BenchLearnArgs, _: &Context) -> CommandResult {
    bench_learn(args).map_err(Failure::Failed)
}

#[cfg(not(feature = "training"))]
fn learn(
    _: &LearnArgs,
    _: bool,
    _: &std::sync::atomic::AtomicBool,
) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

#[cfg(not(feature = "training"))]
fn bench_learn(_: &BenchLearnArgs) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train learn`: the configuration (the run's own `config.toml` on `--resume`
/// unless `--config` is given), the command line's overrides, then the run.
#[cfg(feature = "training")]
fn learn(
    args: &LearnArgs,
    show_progress: bool,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<serde_json::Value, String> {
    use train::learn::trainer::Steering;
    use train::learn::LearnConfig;
    let saved = args.out.join("config.toml");
    let mut cfg = match (&args.config, args.resume && saved.exists()) {
        (Some(path), _) => LearnConfig::load(path).map_err(|e| e.to_string())?,
        (None, true) => LearnConfig::load(&saved).map_err(|e| e.to_string())?,
        (None, false) => LearnConfig::default(),
    };
    if let Some(k) = args.envs {
        cfg.envs = usize::from(k);
    }
    if let Some(n) = args.decision_steps {
        cfg.decision_steps = n;
    }
    cfg.validate().map_err(|e| e.to_string())?;
    let steering = Steering {
        stop,
        show_progress,
    };
    let summary = train::learn::trainer::train(args.algo, &cfg, &args.out, args.resume, steering)
        .map_err(|e| e.to_string())?;
    println!(
        "{} trained for {} decision steps ({} events) in {:.0} s; run folder {}",
        summary.algo,
        summary.decision_steps,
        summary.events,
        summary.wall_s,
        summary.out.display()
    );
    if !summary.evaluation.is_empty() {
        print!("{}", train::report::summary_markdown(&summary.evaluation));
    }
    serde_json::to_value(&summary).map_err(|e| e.to_string())
}

/// Runs `train bench-learn`: a learning run of the paper's configuration in a temporary
/// folder (no evaluation, one checkpoint at the end), timed.
#[cfg(feature = "training")]
fn bench_learn(args: &BenchLearnArgs) -> Result<serde_json::Value, String> {
    let mut cfg = train::learn::LearnConfig {
        decision_steps: args.decision_steps,
        envs: usize::from(args.envs),
        log_every: args.decision_steps,
        checkpoint_every: args.decision_steps,
        ..Default::default()
    };
    cfg.evaluation.every = 0;
    if !cfg.ppo.rollout.is_multiple_of(cfg.envs) {
        cfg.ppo.rollout -= cfg.ppo.rollout % cfg.envs;
    }
    cfg.validate().map_err(|e| e.to_string())?;
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let steering = train::learn::trainer::Steering {
        stop: &std::sync::atomic::AtomicBool::new(false),
        show_progress: false,
    };
    let summary = train::learn::trainer::train(args.algo, &cfg, dir.path(), false, steering)
        .map_err(|e| e.to_string())?;
    let row = summary.last.ok_or("the run wrote no metrics row")?;
    let per_1e5 = summary.wall_s / summary.decision_steps as f64 * 1e5;
    println!(
        "{}: {} decision steps in {:.1} s = {:.0} steps/s, {:.0} s per 1e5 steps; environments {:.1} %, updates {:.1} % (weight copies {:.2} %)",
        args.algo,
        summary.decision_steps,
        summary.wall_s,
        row.steps_per_s,
        per_1e5,
        100.0 * row.env_share,
        100.0 * row.learn_share,
        100.0 * row.copy_share,
    );
    Ok(serde_json::json!({
        "command": "bench-learn",
        "algo": args.algo,
        "envs": args.envs,
        "decision_steps": summary.decision_steps,
        "wall_s": summary.wall_s,
        "wall_per_1e5_steps_s": per_1e5,
        "steps_per_s": row.steps_per_s,
        "env_share": row.env_share,
        "learn_share": row.learn_share,
        "copy_share": row.copy_share,
    }))
}
