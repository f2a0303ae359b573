//! `train learn`, `train plot` and `train export`: thin wrappers over `train::learn`, which
//! needs the `training` feature (libtorch). Without it they fail with a message that says
//! how to build them.

use train::cli::{BenchLearnArgs, ExportArgs, LearnArgs, PlotArgs, StudyArgs};

#[cfg_attr(feature = "training", allow(dead_code))]
const NO_TRAINING: &str = "this train binary was built without the `training` feature (libtorch); build it with `bash scripts/cargo-training.sh build --release -p train --features training` and run target/training/release/train";

/// Runs `train learn`.
#[cfg(not(feature = "training"))]
pub fn learn(
    _: &LearnArgs,
    _: bool,
    _: &std::sync::atomic::AtomicBool,
) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train plot`.
#[cfg(not(feature = "training"))]
pub fn plot(_: &PlotArgs) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train bench-learn`.
#[cfg(not(feature = "training"))]
pub fn bench_learn(_: &BenchLearnArgs) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train export`.
#[cfg(not(feature = "training"))]
pub fn export(_: &ExportArgs) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train learn`: the configuration (the run's own `config.toml` on `--resume`
/// unless `--config` is given), the command line's overrides, then the run.
#[cfg(feature = "training")]
pub fn learn(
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
pub fn bench_learn(args: &BenchLearnArgs) -> Result<serde_json::Value, String> {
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

/// Runs `train plot`.
#[cfg(feature = "training")]
pub fn plot(args: &PlotArgs) -> Result<serde_json::Value, String> {
    let files = train::learn::plot::plot_run(&args.run).map_err(|e| e.to_string())?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(serde_json::json!({ "command": "plot", "files": files }))
}

/// Evaluates the exported policy over the 16 load pairs and writes `NAME.md` next to the
/// blob: how it was trained and what it achieves.
#[cfg(feature = "training")]
fn write_card(
    args: &ExportArgs,
    name: &str,
    mlp: &controller::Mlp,
    info: &controller::blob::ModelInfo,
) -> Result<(), String> {
    use controller::blob::ModelKind;
    use train::learn::LearnConfig;
    let config_path = args.run.join("config.toml");
    let config_text = std::fs::read_to_string(&config_path)
        .map_err(|e| format!("{}: {e}", config_path.display()))?;
    let cfg = LearnConfig::from_toml(&config_text, &config_path.display().to_string())
        .map_err(|e| e.to_string())?;
    let rows = train::learn::run::RunDir {
        dir: args.run.clone(),
    }
    .read_metrics()
    .map_err(|e| e.to_string())?;
    // The wall time when the exported policy was taken (its decision steps).
    let wall = rows
        .iter()
        .find(|r| r.decision_steps >= info.training.decision_steps)
        .or(rows.last())
        .map_or(0.0, |r| r.wall_s);
    let eval_dir = args.run.join(format!("card-{name}"));
    let grid = sim_bridge::scenario::LoadPair::grid();
    let started = std::time::Instant::now();
    let summaries = train::learn::run::evaluate_policy(
        &cfg,
        mlp,
        name,
        &grid,
        args.card_events,
        args.card_seed,
        &eval_dir,
    )
    .map_err(|e| e.to_string())?;
    let (kind, algo) = match info.kind {
        ModelKind::Dqn => ("DQN", "dqn"),
        ModelKind::Ddqn => ("Double DQN", "ddqn"),
        ModelKind::PpoActor => ("PPO (the actor)", "ppo"),
    };
    let bytes = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    let mut card = format!("# {name}\n\n| | |\n|---|---|\n");
    card.push_str(&format!("| algorithm | {kind} |\n"));
    card.push_str(&format!(
        "| decision steps trained | {} |\n",
        info.training.decision_steps
    ));
    card.push_str(&format!(
        "| training wall time | {wall:.0} s ({:.2} h) |\n",
        wall / 3600.0
    ));
    card.push_str(&format!(
        "| training machine | {} |\n",
        training_machine(&args.run)?
    ));
    card.push_str(&format!(
        "| source revision | {} |\n",
        info.training.source_revision
    ));
    card.push_str(&format!(
        "| blob | `{}` ({bytes} bytes) |\n\n",
        args.out.display()
    ));
    if let Some(note) = &args.note {
        card.push_str(&format!("{note}\n\n"));
    }
    card.push_str(&format!(
        "Evaluation: greedy actions, shield off, {} finished events per load pair on held-out \
         seeds (`--card-seed {}`), {:.0} s. Rates are over finished events, with Wilson 95 % \
         intervals.\n\n",
        args.card_events,
        args.card_seed,
        started.elapsed().as_secs_f64()
    ));
    card.push_str(&train::report::card_table(&summaries));
    card.push_str(&format!(
        "\nReproduce: `train learn --algo {algo} --config CONFIG --out RUN` with the configuration \
         below, then `train export RUN --out models/{name}.blob --card`.\n\n\
         ## Training configuration\n\n```toml\n{config_text}```\n"
    ));
    let card_out = args.out.with_extension("md");
    train::report::write_atomic(&card_out, card.as_bytes()).map_err(|e| e.to_string())?;
    println!("{}", card_out.display());
    Ok(())
}

/// The machines the run trained on, as it recorded them; a run from before that record
/// is named by the machine that exports it, and the card says so.
#[cfg(feature = "training")]
fn training_machine(run: &std::path::Path) -> Result<String, String> {
    let machines = train::machine::recorded(run).map_err(|e| e.to_string())?;
    Ok(if machines.is_empty() {
        format!(
            "{} (the exporting machine: the run recorded none)",
            train::machine::Machine::this()
        )
    } else {
        machines.join("; then ")
    })
}

/// Runs `train export`: the run's best (or last) policy blob, renamed, to `--out`, with the
/// `.safetensors` copy next to it.
#[cfg(feature = "training")]
pub fn export(args: &ExportArgs) -> Result<serde_json::Value, String> {
    use controller::blob;
    let source = args.run.join(format!("{}.blob", args.which.file_stem()));
    let bytes = std::fs::read(&source).map_err(|e| format!("{}: {e}", source.display()))?;
    let (mlp, mut info) = blob::load(&bytes).map_err(|e| format!("{}: {e}", source.display()))?;
    let name = args.name.clone().unwrap_or_else(|| {
        args.out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into())
    });
    info.name = blob::ModelName::try_from(name.as_str())
        .map_err(|_| format!("--name {name:?}: at most {} bytes", blob::NAME_CAPACITY))?;
    let out_bytes = blob::to_vec(&mlp, &info).map_err(|e| format!("{e:?}"))?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    train::report::write_atomic(&args.out, &out_bytes).map_err(|e| e.to_string())?;
    let tensors = args
        .run
        .join(format!("{}.safetensors", args.which.file_stem()));
    let tensors_out = args.out.with_extension("safetensors");
    std::fs::read(&tensors)
        .map_err(|e| format!("{}: {e}", tensors.display()))
        .and_then(|b| train::report::write_atomic(&tensors_out, &b).map_err(|e| e.to_string()))?;
    // The greedy decisions on the probe observations, which the models crate's tests check.
    let mut decisions = String::new();
    models::write_probe_decisions(&mlp, &mut decisions).map_err(|e| e.to_string())?;
    let decisions_out = args.out.with_extension("decisions");
    train::report::write_atomic(&decisions_out, decisions.as_bytes()).map_err(|e| e.to_string())?;
    if args.card {
        write_card(args, &name, &mlp, &info)?;
    }
    println!(
        "{} ({} bytes), {} and {}",
        args.out.display(),
        out_bytes.len(),
        tensors_out.display(),
        decisions_out.display()
    );
    Ok(serde_json::json!({
        "command": "export",
        "blob": args.out,
        "safetensors": tensors_out,
        "bytes": out_bytes.len(),
        "decision_steps": info.training.decision_steps,
    }))
}

/// Runs `train study`: the plan and the trials' states with `--plan`, else what is
/// missing of the study, trial by trial, as child processes of this binary.
pub fn study(
    args: &StudyArgs,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<serde_json::Value, String> {
    let study = train::study::Study::load(&args.file).map_err(|e| e.to_string())?;
    let progress = if args.plan {
        train::study::progress(&study, &args.out)
    } else {
        if !cfg!(feature = "training") {
            return Err(NO_TRAINING.into());
        }
        let exe = std::env::current_exe().map_err(|e| format!("this binary's path: {e}"))?;
        let opts = train::study::RunOptions {
            out: args.out.clone(),
            exe,
        };
        train::study::run(&study, &opts, stop).map_err(|e| e.to_string())?
    };
    for (trial, state) in &progress.trials {
        println!("{trial:<28} {state:?}");
    }
    if progress.stopped {
        return Err(format!(
            "stopped; `train study {} --out {}` continues it",
            args.file.display(),
            args.out.display()
        ));
    }
    serde_json::to_value(&progress).map_err(|e| e.to_string())
}
