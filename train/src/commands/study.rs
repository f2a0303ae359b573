//! `train study`: a study's trials, each a learning run of this binary as a child process.
//! `--plan` (the plan and the trials' states) works in every build; running trials needs
//! the `training` feature and fails with [`super::NO_TRAINING`] without it. This module owns the
//! command and its lines, one trial each; a signal stops it (exit status 130) between
//! trials' checkpoints.

use std::sync::atomic::Ordering;

use train::cli::StudyArgs;

use super::{stop_flag_on_signals, CommandResult, Context, Failure, NO_TRAINING};

/// Runs `train study`; stopped by a signal, its failure is [`Failure::Stopped`].
pub fn run(args: &StudyArgs, _: &Context) -> CommandResult {
    let stop = stop_flag_on_signals()?;
    if args.with_parent {
        stop_with_parent(&stop);
    }
    study(args, &stop).map_err(|message| {
        if stop.load(Ordering::Relaxed) {
            Failure::Stopped(message)
        } else {
            Failure::Failed(message)
        }
    })
}

/// Runs `train study`: the plan and the trials' states with `--plan`, else what is
/// missing of the study, trial by trial, as child processes of this binary.
fn study(
    args: &StudyArgs,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<serde_json::Value, String> {
    let study = train::study::Study::load(&args.file).map_err(|e| e.to_string())?;
    let report_dir = study
        .results
        .clone()
        .unwrap_or_else(|| args.out.clone())
        .join("report");
    let write_report = || {
        let outputs = train::study::report::write(&study, &args.out, &report_dir)
            .map_err(|e| e.to_string())?;
        println!(
            "report of {} trained trials ({} not yet) in {}",
            outputs.trials,
            outputs.missing,
            outputs.dir.display()
        );
        Ok::<_, String>(outputs)
    };
    if args.report {
        return serde_json::to_value(write_report()?).map_err(|e| e.to_string());
    }
    let progress = if args.plan {
        train::study::progress(&study, &args.out).map_err(|e| e.to_string())?
    } else {
        if !cfg!(feature = "training") {
            return Err(NO_TRAINING.into());
        }
        let exe = std::env::current_exe().map_err(|e| format!("this binary's path: {e}"))?;
        let opts = train::study::RunOptions {
            out: args.out.clone(),
            exe,
            only: args.trial.clone(),
            jobs: usize::from(args.jobs),
        };
        train::study::run(&study, &opts, stop).map_err(|e| e.to_string())?
    };
    for (trial, state) in &progress.trials {
        println!("{trial:<28} {state:?}");
    }
    if !args.plan && !progress.stopped && args.trial.is_none() {
        write_report()?;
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

/// Asks the kernel for SIGTERM when the parent ends (which sets `stop` through the
/// signal handler); a parent already gone by then sets `stop` at once.
#[cfg(target_os = "linux")]
fn stop_with_parent(stop: &std::sync::atomic::AtomicBool) {
    let parent = std::os::unix::process::parent_id();
    if let Err(e) =
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM))
    {
        tracing::warn!(error = %e, "cannot follow the parent process; --with-parent has no effect");
    }
    if std::os::unix::process::parent_id() != parent {
        stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(not(target_os = "linux"))]
fn stop_with_parent(_: &std::sync::atomic::AtomicBool) {
    tracing::warn!("--with-parent needs Linux; it has no effect here");
}
