//! Running a study: each trial is a `train learn` process and then one `train eval`
//! process per shield mode, all of the same `train` binary (built with the `training`
//! feature), so a trial runs the same way here and on a cluster.
//!
//! The study folder:
//! - `trials/VARIANT/seed-S/learn.toml`: the trial's learn configuration (written once;
//!   a study file that changes it later is refused for that trial, so one folder never
//!   mixes two configurations);
//! - `trials/VARIANT/seed-S/run/`: the learn run folder (checkpoints, curves, policies);
//!   `learn.log` its log, `trained.json` its summary, written when the run finished;
//! - `trials/VARIANT/seed-S/eval/CONDITION/`: `train eval` of the chosen policy under
//!   each evaluation condition that applies to the variant.
//!
//! With the study file's `results` folder, what the report needs of a trial is copied
//! there as each part finishes: `learn.toml`, `trained.json`, the curves
//! (`metrics.csv`), the chosen policy and `machine.txt` when the run is trained, and
//! `eval/CONDITION/{summary.json,events.csv,collisions.csv}` when an evaluation is. A trial part found
//! there counts as finished even when the study folder is gone, and its kept policy is
//! the one evaluated. A learning run that stops before its end (a stop request, a failure)
//! leaves its latest checkpoint there too, in `resume/` (the run folder's
//! `checkpoints/latest`, the checkpoint it names, `metrics.jsonl`, `machine.txt`): a
//! study folder without a checkpoint, or with an older one, takes it back before the run
//! resumes, so a cut-off trial goes on from where it stopped on another machine. `resume/`
//! is removed once the trial is trained.
//!
//! What is finished is skipped, a run with a checkpoint is resumed, an evaluation cut
//! short runs again. A stop request ends the running children with SIGTERM (the learner
//! then checkpoints, an evaluation keeps its finished load pairs) and returns.
//!
//! `jobs` trials run at once, taken in plan order. A trial runs only while its process
//! holds the trial folder's lock (`trials/VARIANT/seed-S/lock`, an exclusive `flock`,
//! released by the kernel when the process ends however it ends), so two study processes
//! on one folder, or a scheduler's retry beside a worker that is still running, never
//! run one trial twice: running the whole study, a trial locked elsewhere is skipped;
//! running one trial (`only`), the process waits for the lock, then goes on from what
//! the other left. A trial that fails stops the others (at their next checkpoint) and the
//! run returns its error.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use serde::Serialize;

use super::{Selection, Study, StudyError, Trial};
use crate::learn::LearnConfig;
use crate::report::{RecordedShield, RecordedWorld};

/// Where and with what a study runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The study folder.
    pub out: PathBuf,
    /// The `train` binary with the learners.
    pub exe: PathBuf,
    /// Only this trial (`VARIANT/seed-S`); `None`: every trial. A scheduler that places
    /// trials itself (Ray) runs one per process.
    pub only: Option<String>,
    /// Trials run at once (at least one).
    pub jobs: usize,
}

/// How far a trial is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrialState {
    /// Nothing ran.
    New,
    /// Its learning run has a checkpoint at this many decision steps.
    Learning(u64),
    /// Trained; some evaluations are missing.
    Trained,
    /// Trained and evaluated under every condition.
    Done,
}

/// Every trial's state.
#[derive(Debug, Clone, Serialize)]
pub struct StudyProgress {
    /// `(trial folder, state)`, in plan order.
    pub trials: Vec<(String, TrialState)>,
    /// The run stopped on a request before the plan's end.
    pub stopped: bool,
}

/// The folder of `trial` in the study folder `out`.
pub fn trial_dir(out: &Path, trial: &Trial) -> PathBuf {
    out.join("trials").join(trial.folder())
}

/// The evaluation folder of `trial` under the condition named `condition`.
pub fn eval_dir(out: &Path, trial: &Trial, condition: &str) -> PathBuf {
    trial_dir(out, trial).join("eval").join(condition)
}

/// The folder in the study's `results` that keeps `trial`, when the study has one.
pub fn results_dir(study: &Study, trial: &Trial) -> Option<PathBuf> {
    study
        .results
        .as_ref()
        .map(|r| r.join("trials").join(trial.folder()))
}

/// Where the report reads a trained trial: its results folder when that keeps it, else
/// its folder in the study folder `out`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialFiles {
    /// `trained.json` (what the learning run reported).
    pub trained: PathBuf,
    /// The training curves, `metrics.csv`.
    pub metrics: PathBuf,
    /// The folder of the evaluations, one subfolder per condition.
    pub eval: PathBuf,
}

/// The files of `trial` when it is trained; `None` before.
pub fn trial_files(study: &Study, out: &Path, trial: &Trial) -> Option<TrialFiles> {
    if let Some(kept) = results_dir(study, trial) {
        if KEPT_TRAINED.iter().all(|f| kept.join(f).exists()) {
            return Some(TrialFiles {
                trained: kept.join("trained.json"),
                metrics: kept.join("metrics.csv"),
                eval: kept.join("eval"),
            });
        }
    }
    let dir = trial_dir(out, trial);
    dir.join("trained.json").exists().then(|| TrialFiles {
        trained: dir.join("trained.json"),
        metrics: dir.join("run").join("metrics.csv"),
        eval: dir.join("eval"),
    })
}

/// The files of a trained trial that its results keep: the trial folder's `trained.json`
/// and `learn.toml`, the run folder's curves and chosen policy (and its `machine.txt`,
/// not required).
const KEPT_TRAINED: [&str; 4] = [
    "trained.json",
    "metrics.csv",
    "policy-last.blob",
    "learn.toml",
];
/// The files of a finished evaluation that its results keep (`collisions.csv` where the
/// evaluation wrote one; evaluations before it did count as finished without it).
const KEPT_EVAL: [&str; 3] = ["summary.json", "events.csv", "collisions.csv"];

/// The folder in a trial's results that keeps the latest checkpoint of its cut-off
/// learning run (a run folder's part: the checkpoint and what a resume reads beside it).
const KEPT_RESUME: &str = "resume";
/// The run folder's files that a resume reads besides its checkpoint (`machine.txt` is
/// not required).
const RESUME_FILES: [&str; 2] = ["metrics.jsonl", "machine.txt"];

/// The latest checkpoint of the run folder `run`: its folder's name and its decision steps.
fn latest_checkpoint(run: &Path) -> Option<(String, u64)> {
    let name = std::fs::read_to_string(run.join("checkpoints/latest")).ok()?;
    let name = name.trim().to_string();
    let steps = name.strip_prefix("step-")?.parse().ok()?;
    Some((name, steps))
}

/// Copies the run folder `from`'s checkpoint `name`, and the files a resume reads beside
/// it, into the run folder `to`; `checkpoints/latest` last, so `to` never names a
/// checkpoint it does not hold.
fn copy_resume_point(from: &Path, to: &Path, name: &str) -> Result<(), StudyError> {
    let checkpoint = Path::new("checkpoints").join(name);
    let entries = std::fs::read_dir(from.join(&checkpoint)).map_err(|source| StudyError::Read {
        path: from.join(&checkpoint),
        source,
    })?;
    for entry in entries {
        let entry = entry.map_err(|source| StudyError::Read {
            path: from.join(&checkpoint),
            source,
        })?;
        let part = checkpoint.join(entry.file_name());
        copy_file(&from.join(&part), &to.join(&part))?;
    }
    for file in RESUME_FILES {
        if from.join(file).exists() {
            copy_file(&from.join(file), &to.join(file))?;
        }
    }
    write_file(&to.join("checkpoints/latest"), name.as_bytes())
}

/// Keeps the latest checkpoint of `trial`'s run folder in its results (`resume/`), unless
/// the results keep one at least as far; built beside and then put in place of the old.
fn keep_checkpoint(out: &Path, trial: &Trial, kept: &Path) -> Result<(), StudyError> {
    let run = trial_dir(out, trial).join("run");
    let Some((name, steps)) = latest_checkpoint(&run) else {
        return Ok(());
    };
    let target = kept.join(KEPT_RESUME);
    if latest_checkpoint(&target).is_some_and(|(_, s)| s >= steps) {
        return Ok(());
    }
    let building = kept.join(format!("{KEPT_RESUME}.tmp"));
    remove_dir(&building)?;
    copy_resume_point(&run, &building, &name)?;
    remove_dir(&target)?;
    std::fs::rename(&building, &target).map_err(|source| StudyError::Read {
        path: target.clone(),
        source,
    })?;
    tracing::info!(trial = %trial.folder().display(), steps, "checkpoint kept in the results");
    Ok(())
}

/// Puts the checkpoint the results keep of `trial` into its run folder when the run folder
/// has none or an older one (a new checkout, another machine), so the run resumes from it.
fn restore_checkpoint(study: &Study, out: &Path, trial: &Trial) -> Result<(), StudyError> {
    let Some(kept) = results_dir(study, trial).map(|r| r.join(KEPT_RESUME)) else {
        return Ok(());
    };
    let Some((name, steps)) = latest_checkpoint(&kept) else {
        return Ok(());
    };
    let run = trial_dir(out, trial).join("run");
    if latest_checkpoint(&run).is_some_and(|(_, s)| s >= steps) {
        return Ok(());
    }
    copy_resume_point(&kept, &run, &name)?;
    tracing::info!(trial = %trial.folder().display(), steps, "checkpoint taken from the results");
    Ok(())
}

/// Removes the folder `dir` and what it holds; a folder that is not there is no error.
fn remove_dir(dir: &Path) -> Result<(), StudyError> {
    match std::fs::remove_dir_all(dir) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(StudyError::Read {
            path: dir.to_path_buf(),
            source: e,
        }),
        _ => Ok(()),
    }
}

/// Whether `trial` is trained, in its folder or in the results.
fn trained(study: &Study, out: &Path, trial: &Trial) -> bool {
    trial_dir(out, trial).join("trained.json").exists()
        || results_dir(study, trial)
            .is_some_and(|r| KEPT_TRAINED.iter().all(|f| r.join(f).exists()))
}

/// Where the results keep `trial`'s evaluation under `condition`, if the study keeps
/// results.
fn kept_eval_dir(study: &Study, trial: &Trial, condition: &str) -> Option<PathBuf> {
    results_dir(study, trial).map(|r| r.join("eval").join(condition))
}

/// Whether `trial`'s evaluation under `condition` is finished, in its folder or in the
/// results.
fn evaluated(study: &Study, out: &Path, trial: &Trial, condition: &str) -> bool {
    evaluation_finished(&eval_dir(out, trial, condition))
        || kept_eval_dir(study, trial, condition)
            .is_some_and(|kept| evaluation_finished(&kept) && kept.join("events.csv").exists())
}

/// The policy `trial` contributes under the study's selection rule: its run's, or the
/// one its results keep when the run folder is gone.
fn chosen_policy(study: &Study, out: &Path, trial: &Trial) -> PathBuf {
    let name = match study.file.selection {
        Selection::Last => "policy-last.blob",
    };
    let in_run = trial_dir(out, trial).join("run").join(name);
    match results_dir(study, trial) {
        Some(r) if !in_run.exists() && r.join(name).exists() => r.join(name),
        _ => in_run,
    }
}

/// Copies what the results keep of `trial` and is finished but not kept yet; of a trial
/// not trained, its learn configuration and latest checkpoint ([`keep_checkpoint`]).
fn keep_results(study: &Study, out: &Path, trial: &Trial) -> Result<(), StudyError> {
    let Some(kept) = results_dir(study, trial) else {
        return Ok(());
    };
    let dir = trial_dir(out, trial);
    if dir.join("trained.json").exists() {
        for name in KEPT_TRAINED.iter().chain(&["machine.txt"]) {
            let from = match *name {
                "trained.json" | "learn.toml" => dir.join(name),
                _ => dir.join("run").join(name),
            };
            copy_missing(&from, &kept.join(name))?;
        }
        remove_dir(&kept.join(KEPT_RESUME))?;
    } else {
        copy_missing(&dir.join("learn.toml"), &kept.join("learn.toml"))?;
        keep_checkpoint(out, trial, &kept)?;
    }
    for c in study
        .file
        .evaluation
        .conditions
        .iter()
        .filter(|c| c.applies_to(&trial.variant))
    {
        let from = eval_dir(out, trial, &c.name);
        if evaluation_finished(&from) {
            for name in KEPT_EVAL {
                copy_missing(
                    &from.join(name),
                    &kept.join("eval").join(&c.name).join(name),
                )?;
            }
        }
    }
    Ok(())
}

/// Creates the folder `dir` and its parents, an error naming it.
fn create_dir(dir: &Path) -> Result<(), StudyError> {
    std::fs::create_dir_all(dir).map_err(|source| StudyError::Read {
        path: dir.to_path_buf(),
        source,
    })
}

/// Copies `from` to `to` (atomically) when `from` exists and `to` does not.
fn copy_missing(from: &Path, to: &Path) -> Result<(), StudyError> {
    if to.exists() || !from.exists() {
        return Ok(());
    }
    copy_file(from, to)
}

/// Copies `from` to `to` atomically, creating `to`'s folder.
fn copy_file(from: &Path, to: &Path) -> Result<(), StudyError> {
    let bytes = std::fs::read(from).map_err(|source| StudyError::Read {
        path: from.to_path_buf(),
        source,
    })?;
    write_file(to, &bytes)
}

/// Writes `bytes` to `path` atomically, creating its folder.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), StudyError> {
    if let Some(parent) = path.parent() {
        create_dir(parent)?;
    }
    join_env::write_atomic(path, bytes).map_err(|e| StudyError::Run(e.to_string()))
}

/// The state of `trial` as its folder (and the study's results) show it.
pub fn state(study: &Study, out: &Path, trial: &Trial) -> TrialState {
    let dir = trial_dir(out, trial);
    if !trained(study, out, trial) {
        let kept = results_dir(study, trial).and_then(|r| latest_checkpoint(&r.join(KEPT_RESUME)));
        let steps = latest_checkpoint(&dir.join("run"))
            .into_iter()
            .chain(kept)
            .map(|(_, steps)| steps)
            .max();
        return steps.map_or(TrialState::New, TrialState::Learning);
    }
    let evaluated = study
        .file
        .evaluation
        .conditions
        .iter()
        .filter(|c| c.applies_to(&trial.variant))
        .all(|c| evaluated(study, out, trial, &c.name));
    if evaluated {
        TrialState::Done
    } else {
        TrialState::Trained
    }
}

/// An evaluation folder whose `summary.json` has every load pair.
pub fn evaluation_finished(dir: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return false;
    };
    let Ok(json) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    json.get("unfinished_loads")
        .and_then(serde_json::Value::as_array)
        .is_none_or(Vec::is_empty)
}

/// Every trial's state, nothing run; a trial folder of another configuration is refused
/// ([`check_trials`]).
pub fn progress(study: &Study, out: &Path) -> Result<StudyProgress, StudyError> {
    check_trials(study, out)?;
    Ok(states(study, out))
}

/// Every trial's state, the folders already checked.
fn states(study: &Study, out: &Path) -> StudyProgress {
    StudyProgress {
        trials: study
            .trials
            .iter()
            .map(|t| (t.folder().display().to_string(), state(study, out, t)))
            .collect(),
        stopped: false,
    }
}

/// Runs what is missing of `study`, `opts.jobs` trials at a time taken in plan order,
/// until done or `stop` is set; a trial's error stops the others and is returned.
pub fn run(
    study: &Study,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<StudyProgress, StudyError> {
    write_file(
        &opts.out.join("study.toml"),
        toml::to_string_pretty(&study.file)
            .map_err(|e| StudyError::Run(e.to_string()))?
            .as_bytes(),
    )?;
    if let Some(only) = &opts.only {
        if !study
            .trials
            .iter()
            .any(|t| &t.folder().display().to_string() == only)
        {
            let names: Vec<String> = study
                .trials
                .iter()
                .map(|t| t.folder().display().to_string())
                .collect();
            return Err(StudyError::Run(format!(
                "no trial `{only}` in the study; its trials: {}",
                names.join(", ")
            )));
        }
    }
    check_trials(study, &opts.out)?;
    let chosen: Vec<&Trial> = study
        .trials
        .iter()
        .filter(|t| {
            opts.only
                .as_ref()
                .is_none_or(|only| &t.folder().display().to_string() == only)
        })
        .collect();
    let halt = Halt {
        stop,
        failed: AtomicBool::new(false),
    };
    let next = AtomicUsize::new(0);
    let first_error: Mutex<Option<StudyError>> = Mutex::new(None);
    let worker = || {
        while !halt.requested() {
            let Some(trial) = chosen.get(next.fetch_add(1, Ordering::Relaxed)) else {
                break;
            };
            if let Err(e) = run_trial(study, opts, trial, &halt) {
                tracing::error!(trial = %trial.folder().display(), error = %e, "the trial failed; stopping the others");
                halt.failed.store(true, Ordering::Relaxed);
                let mut slot = first_error.lock().unwrap_or_else(|p| p.into_inner());
                slot.get_or_insert(e);
            }
        }
    };
    // Named, so that log lines say which of the parallel trials they come from.
    std::thread::scope(|scope| {
        for slot in 0..opts.jobs.clamp(1, chosen.len().max(1)) {
            let started = std::thread::Builder::new()
                .name(format!("trial-{slot}"))
                .spawn_scoped(scope, worker);
            if let Err(e) = started {
                halt.failed.store(true, Ordering::Relaxed);
                let mut first = first_error.lock().unwrap_or_else(|p| p.into_inner());
                first.get_or_insert(StudyError::Run(format!("cannot start a trial thread: {e}")));
            }
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let mut progress = states(study, &opts.out);
    progress.stopped = stop.load(Ordering::Relaxed);
    Ok(progress)
}

/// Why the running trials should stop: a stop request, or another trial's failure.
struct Halt<'a> {
    stop: &'a AtomicBool,
    failed: AtomicBool,
}

impl Halt<'_> {
    fn requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed) || self.failed.load(Ordering::Relaxed)
    }
}

/// The name of a trial folder's lock file.
const LOCK_FILE: &str = "lock";

/// Takes the lock of the trial folder `dir` (exclusive, not waiting): `None` when another
/// process (or another open of it) holds it. The lock lasts as long as the file.
fn lock_trial(dir: &Path) -> Result<Option<File>, StudyError> {
    let path = dir.join(LOCK_FILE);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|source| StudyError::Read {
            path: path.clone(),
            source,
        })?;
    match rustix::fs::flock(&file, rustix::fs::FlockOperation::NonBlockingLockExclusive) {
        Ok(()) => Ok(Some(file)),
        Err(rustix::io::Errno::WOULDBLOCK) => Ok(None),
        Err(e) => Err(StudyError::Run(format!("locking {}: {e}", path.display()))),
    }
}

/// How often a run of one trial looks again at a lock another process holds.
const LOCK_POLL: Duration = Duration::from_secs(1);

/// The trial folder's lock, or `None` when the trial is to be left alone: locked
/// elsewhere while running the whole study (that process runs it), or `halt` requested
/// while waiting. Run as the only trial (`wait`), the trial is what this process is for:
/// it waits for the other process (a scheduler's retry beside a worker still
/// checkpointing) rather than end as if the trial were done.
fn hold_trial(
    dir: &Path,
    trial: &Trial,
    wait: bool,
    halt: &Halt,
) -> Result<Option<File>, StudyError> {
    let mut warned = false;
    loop {
        if let Some(lock) = lock_trial(dir)? {
            return Ok(Some(lock));
        }
        if !wait {
            tracing::warn!(trial = %trial.folder().display(), "another process runs this trial; skipped");
            return Ok(None);
        }
        if !warned {
            tracing::warn!(trial = %trial.folder().display(), "another process runs this trial; waiting for it to end");
            warned = true;
        }
        if halt.requested() {
            return Ok(None);
        }
        std::thread::sleep(LOCK_POLL);
    }
}

/// Runs what is missing of one trial: its learning run, then its evaluations. Returns
/// early (`Ok`) when `halt` is requested, or when another process holds the trial and
/// the whole study is running.
fn run_trial(
    study: &Study,
    opts: &RunOptions,
    trial: &Trial,
    halt: &Halt,
) -> Result<(), StudyError> {
    let dir = trial_dir(&opts.out, trial);
    create_dir(&dir)?;
    let Some(_lock) = hold_trial(&dir, trial, opts.only.is_some(), halt)? else {
        return Ok(());
    };
    pin_config(&dir, trial)?;
    restore_checkpoint(study, &opts.out, trial)?;
    keep_results(study, &opts.out, trial)?;
    let learned = state(study, &opts.out, trial);
    if let TrialState::New | TrialState::Learning(_) = learned {
        let resume = matches!(learned, TrialState::Learning(_));
        tracing::info!(trial = %trial.folder().display(), resume, "learning");
        let mut cmd = Command::new(&opts.exe);
        cmd.arg("learn")
            .arg("--algo")
            .arg(trial.algo.name())
            .arg("--config")
            .arg(dir.join("learn.toml"))
            .arg("--out")
            .arg(dir.join("run"))
            .arg("--json");
        if resume {
            cmd.arg("--resume");
        }
        let stdout = match run_child(cmd, &dir.join("learn.log"), halt) {
            Ok(Some(stdout)) => stdout,
            stopped_or_failed => {
                // Whatever ended it, the run's last checkpoint goes to the results; the
                // learner's error comes first.
                let kept = keep_results(study, &opts.out, trial);
                stopped_or_failed?;
                kept?;
                return Ok(());
            }
        };
        let summary = last_json_line(&stdout).ok_or_else(|| {
            StudyError::Run(format!(
                "{}: `train learn` printed no summary (see learn.log)",
                dir.display()
            ))
        })?;
        write_file(&dir.join("trained.json"), summary.as_bytes())?;
        keep_results(study, &opts.out, trial)?;
    }
    let policy = chosen_policy(study, &opts.out, trial);
    let p = &study.file.evaluation;
    for c in p.conditions.iter().filter(|c| c.applies_to(&trial.variant)) {
        let out = eval_dir(&opts.out, trial, &c.name);
        if evaluated(study, &opts.out, trial, &c.name) {
            continue;
        }
        if halt.requested() {
            return Ok(());
        }
        tracing::info!(trial = %trial.folder().display(), condition = %c.name, "evaluating");
        let mut cmd = Command::new(&opts.exe);
        cmd.arg("eval")
            .arg("--policy")
            .arg(format!("model:{}", policy.display()))
            .arg("--loads")
            .arg(c.loads.as_deref().unwrap_or(&p.loads))
            .arg("--events")
            .arg(p.events_per_load.to_string())
            .arg("--seed")
            .arg(p.seed.to_string())
            .arg("--envs")
            .arg(p.envs.to_string())
            .arg("--shield")
            .arg(&c.shield)
            .arg("--shield-rules")
            .arg(c.rules_name())
            .arg("--shield-braking")
            .arg(&c.braking)
            .arg("--release-guard")
            .arg(c.release_guard_s.to_string())
            .arg("--out")
            .arg(&out);
        if c.mixed_cav_floor {
            cmd.arg("--mixed-cav-floor");
        }
        create_dir(out.parent().unwrap_or(&dir))?;
        if run_child(cmd, &out.with_extension("log"), halt)?.is_none() {
            return Ok(());
        }
        keep_results(study, &opts.out, trial)?;
    }
    Ok(())
}

/// Checks every trial's pinned configuration and its evaluations' protocol, in the study
/// folder `out` and in the results folder: a folder that ran under another configuration
/// (another budget, say) or was evaluated otherwise (another shield, world or seed) is
/// refused naming it, so it is never counted, planned or reported as this study's.
pub fn check_trials(study: &Study, out: &Path) -> Result<(), StudyError> {
    let protocol = &study.file.evaluation;
    for trial in &study.trials {
        let run = trial_dir(out, trial);
        let kept = results_dir(study, trial);
        for path in std::iter::once(run.join("learn.toml"))
            .chain(kept.as_ref().map(|r| r.join("learn.toml")))
        {
            if path.exists() {
                check_pinned(&path, trial)?;
            }
        }
        for c in protocol
            .conditions
            .iter()
            .filter(|c| c.applies_to(&trial.variant))
        {
            let kept_eval = kept_eval_dir(study, trial, &c.name);
            for dir in std::iter::once(eval_dir(out, trial, &c.name)).chain(kept_eval) {
                let summary = dir.join("summary.json");
                if summary.exists() {
                    check_evaluated(&summary, protocol, c)?;
                }
            }
        }
    }
    Ok(())
}

/// What an evaluation's `summary.json` records of its protocol: its world
/// ([`RecordedWorld`], where a field a summary lacks reads as the paper's world) and the
/// protocol's seed, events and environments.
#[derive(Debug, PartialEq, serde::Deserialize)]
struct RecordedProtocol {
    #[serde(flatten)]
    world: RecordedWorld,
    seed: u64,
    events_per_load: u64,
    envs: u64,
}

impl RecordedProtocol {
    /// What `condition` of `protocol` records.
    fn of(protocol: &super::EvaluationProtocol, condition: &super::Condition) -> Self {
        Self {
            world: RecordedWorld {
                shield: RecordedShield::new(
                    &condition.shield,
                    condition.rules_name(),
                    &condition.braking,
                ),
                release_guard_s: condition.release_guard_s,
                mixed_cav_floor: condition.mixed_cav_floor,
                // The study's evaluations step the world at its default coarseness; it is
                // not one of the fields compared.
                coarse_steps: Some(sim_bridge::world::WorldConfig::DEFAULT_MAX_COARSE_STEPS),
            },
            seed: protocol.seed,
            events_per_load: u64::from(protocol.events_per_load),
            envs: u64::from(protocol.envs),
        }
    }

    /// Each field by its summary key, as text.
    fn fields(&self) -> [(&'static str, String); 8] {
        [
            ("shield.mode", self.world.shield.mode.clone()),
            (
                "shield.rules",
                self.world
                    .shield
                    .rules
                    .clone()
                    .unwrap_or_else(|| "(not recorded)".into()),
            ),
            ("shield.braking", self.world.shield.braking().to_owned()),
            ("release_guard_s", self.world.release_guard_s.to_string()),
            ("mixed_cav_floor", self.world.mixed_cav_floor.to_string()),
            ("seed", self.seed.to_string()),
            ("events_per_load", self.events_per_load.to_string()),
            ("envs", self.envs.to_string()),
        ]
    }
}

/// Checks that the evaluation whose `summary.json` is at `path` ran under `condition` of
/// `protocol`: its shield, world, seed, events and environments.
fn check_evaluated(
    path: &Path,
    protocol: &super::EvaluationProtocol,
    condition: &super::Condition,
) -> Result<(), StudyError> {
    let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let found: RecordedProtocol = serde_json::from_str(&text).map_err(|e| {
        StudyError::Run(format!(
            "{}: not an evaluation summary: {e}",
            path.display()
        ))
    })?;
    let wanted = RecordedProtocol::of(protocol, condition);
    let differing = found
        .fields()
        .into_iter()
        .zip(wanted.fields())
        .find(|(f, w)| f != w);
    match differing {
        Some(((field, found), (_, wanted))) => Err(StudyError::Run(format!(
            "{}: evaluated with {field} = {found}, where the study's condition `{}` gives \
             {wanted}; restore the study file or remove the evaluation's folder",
            path.display(),
            condition.name
        ))),
        None => Ok(()),
    }
}

/// Writes the trial's `learn.toml`, or checks that the one there is the same.
fn pin_config(dir: &Path, trial: &Trial) -> Result<(), StudyError> {
    let path = dir.join("learn.toml");
    if path.exists() {
        return check_pinned(&path, trial);
    }
    write_file(&path, trial.config.to_toml().as_bytes())
}

/// Checks that the learn configuration pinned at `path`, if any, is the trial's. The
/// configurations are compared, not their text: a later build that writes new keys with
/// their defaults pins the same configuration.
fn check_pinned(path: &Path, trial: &Trial) -> Result<(), StudyError> {
    let same = |text: &str| {
        text == trial.config.to_toml()
            || LearnConfig::from_toml(text, &path.display().to_string())
                .is_ok_and(|pinned| pinned == trial.config)
    };
    match std::fs::read_to_string(path) {
        Ok(existing) if !same(&existing) => Err(StudyError::Run(format!(
            "{}: the study file now gives this trial another learn configuration than the \
             one it ran with; restore the study file or remove the trial's folder",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Runs `cmd` with stderr appended to `log` and stdout into `log` with `.out`; returns its
/// stdout when it succeeded. A stop request sends the child SIGTERM and waits for it
/// (`None` unless it finished anyway); a child that fails otherwise is an error naming
/// the log.
fn run_child(mut cmd: Command, log: &Path, halt: &Halt) -> Result<Option<String>, StudyError> {
    let err_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(|source| StudyError::Read {
            path: log.to_path_buf(),
            source,
        })?;
    let out_path = log.with_extension("out");
    let out_file = std::fs::File::create(&out_path).map_err(|source| StudyError::Read {
        path: out_path.clone(),
        source,
    })?;
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(out_file)
        .stderr(err_file)
        .spawn()
        .map_err(|e| StudyError::Run(format!("cannot start {:?}: {e}", cmd.get_program())))?;
    let status = wait(&mut child, halt)?;
    if status.success() {
        return Ok(Some(std::fs::read_to_string(&out_path).unwrap_or_default()));
    }
    if halt.requested() {
        return Ok(None);
    }
    Err(StudyError::Run(format!(
        "{:?} {} failed ({status}); see {}",
        cmd.get_program(),
        cmd.get_args()
            .next()
            .map(|a| a.to_string_lossy().into_owned())
            .unwrap_or_default(),
        log.display()
    )))
}

fn wait(child: &mut Child, halt: &Halt) -> Result<std::process::ExitStatus, StudyError> {
    let mut signalled = false;
    loop {
        if let Some(status) = child
            .try_wait()
            .map_err(|e| StudyError::Run(format!("waiting for a trial: {e}")))?
        {
            return Ok(status);
        }
        if halt.requested() && !signalled {
            terminate(child);
            signalled = true;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[cfg(target_os = "linux")]
fn terminate(child: &mut Child) {
    use rustix::process::{kill_process, Pid, Signal};
    let pid = i32::try_from(child.id()).ok().and_then(Pid::from_raw);
    if let Some(pid) = pid {
        let _ = kill_process(pid, Signal::TERM);
    }
}

#[cfg(not(target_os = "linux"))]
fn terminate(child: &mut Child) {
    let _ = child.kill();
}

/// The last line of `text` that is a JSON object.
fn last_json_line(text: &str) -> Option<String> {
    text.lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .map(|l| l.trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-seed study whose trials, if started, fail at once: its binary does not exist.
    fn locked_study() -> (tempfile::TempDir, Study, RunOptions) {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("study.toml");
        std::fs::write(
            &file,
            "seeds = [1, 2]\ndecision_steps = 1024\n\
             [evaluation]\nloads = \"2000,2000\"\nevents_per_load = 1\nseed = 1\nenvs = 1\n\
             [[evaluation.condition]]\nname = \"unshielded\"\nshield = \"off\"\n\
             [[variant]]\nname = \"ppo\"\nalgo = \"ppo\"\n",
        )
        .unwrap();
        let study = Study::load(&file).unwrap();
        let opts = RunOptions {
            out: dir.path().join("out"),
            exe: dir.path().join("no-such-train"),
            only: None,
            jobs: 1,
        };
        (dir, study, opts)
    }

    /// A run folder with a checkpoint at `steps` (tensors, state, curves), of `trial`.
    fn checkpointed(out: &Path, trial: &Trial, steps: u64) {
        let run = trial_dir(out, trial).join("run");
        let point = run.join(format!("checkpoints/step-{steps}"));
        std::fs::create_dir_all(&point).unwrap();
        std::fs::write(point.join("tensors.ot"), format!("tensors {steps}")).unwrap();
        std::fs::write(point.join("state.json"), format!("{{\"steps\": {steps}}}")).unwrap();
        std::fs::write(run.join("metrics.jsonl"), format!("rows to {steps}\n")).unwrap();
        std::fs::write(run.join("machine.txt"), "here\n").unwrap();
        std::fs::write(run.join("checkpoints/latest"), format!("step-{steps}")).unwrap();
    }

    /// A cut-off learning run's checkpoint goes to the results when its learner ends
    /// without finishing (here it cannot start), comes back into a new study folder, is
    /// replaced by a later one only, and is removed once the trial is trained.
    #[test]
    fn a_cut_off_runs_checkpoint_is_kept_in_the_results() {
        let (dir, _, opts) = locked_study();
        let file = dir.path().join("study.toml");
        let text = std::fs::read_to_string(&file).unwrap();
        std::fs::write(
            &file,
            text.replace("seeds = [1, 2]", "seeds = [1]\nresults = \"kept\""),
        )
        .unwrap();
        let study = Study::load(&file).unwrap();
        let trial = &study.trials[0];
        let kept = dir.path().join("kept/trials/ppo/seed-1");
        checkpointed(&opts.out, trial, 100);

        let err = run(&study, &opts, &AtomicBool::new(false)).unwrap_err();
        assert!(err.to_string().contains("no-such-train"), "{err}");
        let resume = kept.join("resume");
        assert_eq!(
            std::fs::read_to_string(resume.join("checkpoints/latest")).unwrap(),
            "step-100"
        );
        for part in [
            "checkpoints/step-100/tensors.ot",
            "checkpoints/step-100/state.json",
            "metrics.jsonl",
            "machine.txt",
        ] {
            assert_eq!(
                std::fs::read(resume.join(part)).unwrap(),
                std::fs::read(trial_dir(&opts.out, trial).join("run").join(part)).unwrap(),
                "{part}"
            );
        }
        assert!(
            kept.join("learn.toml").exists(),
            "the configuration it ran with"
        );
        assert!(!kept.join("resume.tmp").exists());

        // A new study folder: the kept checkpoint is where the trial stands and resumes.
        let elsewhere = dir.path().join("elsewhere");
        assert_eq!(state(&study, &elsewhere, trial), TrialState::Learning(100));
        restore_checkpoint(&study, &elsewhere, trial).unwrap();
        let run_there = trial_dir(&elsewhere, trial).join("run");
        assert_eq!(
            latest_checkpoint(&run_there),
            Some(("step-100".into(), 100))
        );
        assert_eq!(
            std::fs::read_to_string(run_there.join("checkpoints/step-100/tensors.ot")).unwrap(),
            "tensors 100"
        );
        assert_eq!(
            std::fs::read_to_string(run_there.join("metrics.jsonl")).unwrap(),
            "rows to 100\n"
        );

        // Only a later checkpoint replaces the kept one, in either direction.
        checkpointed(&elsewhere, trial, 200);
        keep_results(&study, &elsewhere, trial).unwrap();
        assert_eq!(latest_checkpoint(&resume), Some(("step-200".into(), 200)));
        assert!(
            !resume.join("checkpoints/step-100").exists(),
            "only the latest is kept"
        );
        keep_results(&study, &opts.out, trial).unwrap();
        assert_eq!(
            latest_checkpoint(&resume),
            Some(("step-200".into(), 200)),
            "an older run folder"
        );
        restore_checkpoint(&study, &opts.out, trial).unwrap();
        let run_here = trial_dir(&opts.out, trial).join("run");
        assert_eq!(latest_checkpoint(&run_here), Some(("step-200".into(), 200)));
        assert_eq!(
            std::fs::read_to_string(run_here.join("metrics.jsonl")).unwrap(),
            "rows to 200\n"
        );

        // Trained: what the results keep of a trained trial replaces the checkpoint.
        std::fs::write(trial_dir(&opts.out, trial).join("trained.json"), "{}").unwrap();
        keep_results(&study, &opts.out, trial).unwrap();
        assert!(!resume.exists());
        assert!(kept.join("trained.json").exists());
    }

    /// Running the whole study, a trial whose folder another process holds is skipped:
    /// nothing of it runs, and the next trial is taken.
    #[test]
    fn a_trial_locked_elsewhere_is_skipped_by_the_whole_study() {
        let (_dir, study, opts) = locked_study();
        let first = opts.out.join("trials/ppo/seed-1");
        std::fs::create_dir_all(&first).unwrap();
        let _held = lock_trial(&first).unwrap().expect("the first lock");
        assert!(
            lock_trial(&first).unwrap().is_none(),
            "a second lock while held"
        );
        let err = run(&study, &opts, &AtomicBool::new(false)).unwrap_err();
        assert!(err.to_string().contains("no-such-train"), "{err}");
        assert!(!first.join("learn.toml").exists(), "the locked trial ran");
        assert!(opts.out.join("trials/ppo/seed-2/learn.toml").exists());
    }

    /// A trial folder pinned to another configuration (here another budget) is refused
    /// by the run, the plan and the report alike, naming its file.
    #[test]
    fn a_folder_of_another_configuration_is_refused() {
        let (_dir, study, opts) = locked_study();
        assert!(
            check_trials(&study, &opts.out).is_ok(),
            "nothing pinned yet"
        );
        let trial = &study.trials[1];
        let mut other = trial.config.clone();
        other.decision_steps *= 2;
        let dir = trial_dir(&opts.out, trial);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("learn.toml"), other.to_toml()).unwrap();
        let err = check_trials(&study, &opts.out).unwrap_err().to_string();
        assert!(err.contains("seed-2/learn.toml"), "{err}");
        let err = run(&study, &opts, &AtomicBool::new(false))
            .unwrap_err()
            .to_string();
        assert!(err.contains("seed-2/learn.toml"), "the run: {err}");
        assert!(!trial_dir(&opts.out, &study.trials[0])
            .join("learn.toml")
            .exists());
        let Err(err) = super::super::report::StudyData::collect(&study, &opts.out) else {
            panic!("the report counted it");
        };
        let err = err.to_string();
        assert!(err.contains("seed-2/learn.toml"), "the report: {err}");
    }

    /// An evaluation recorded under another protocol than its condition's (another
    /// braking model, release guard, floor or seed) is refused, naming the field; one
    /// written before the world's fields were recorded reads as the paper's world.
    #[test]
    fn an_evaluation_of_another_world_is_refused() {
        let (_dir, study, opts) = locked_study();
        let trial = &study.trials[0];
        let summary = eval_dir(&opts.out, trial, "unshielded").join("summary.json");
        std::fs::create_dir_all(summary.parent().unwrap()).unwrap();
        let write = |json: serde_json::Value| std::fs::write(&summary, json.to_string()).unwrap();
        let old = serde_json::json!({
            "shield": {"mode": "off", "rules": "ttc"},
            "seed": 1, "events_per_load": 1, "envs": 1,
        });
        write(old.clone());
        check_trials(&study, &opts.out).unwrap();
        let mut recorded = old.clone();
        recorded["shield"]["braking"] = "immediate".into();
        recorded["release_guard_s"] = 0.0.into();
        recorded["mixed_cav_floor"] = false.into();
        write(recorded.clone());
        check_trials(&study, &opts.out).unwrap();
        for (field, value) in [
            ("braking", serde_json::json!("lagged")),
            ("release_guard_s", 10.0.into()),
            ("mixed_cav_floor", true.into()),
            ("seed", 2.into()),
            ("mode", "substitute".into()),
        ] {
            let mut other = recorded.clone();
            match field {
                "braking" | "mode" => other["shield"][field] = value,
                _ => other[field] = value,
            }
            write(other);
            let err = check_trials(&study, &opts.out).unwrap_err().to_string();
            assert!(
                err.contains("unshielded/summary.json") && err.contains(field),
                "{field}: {err}"
            );
        }
    }

    /// Running one trial, its process waits for the lock (a stop request ends the wait)
    /// and runs the trial once the other process lets go.
    #[test]
    fn a_single_trial_waits_for_its_lock() {
        let (_dir, study, mut opts) = locked_study();
        opts.only = Some("ppo/seed-1".into());
        let first = opts.out.join("trials/ppo/seed-1");
        std::fs::create_dir_all(&first).unwrap();
        let held = lock_trial(&first).unwrap().expect("the first lock");

        let stop = AtomicBool::new(false);
        let stopped = std::thread::scope(|s| {
            let waiting = s.spawn(|| run(&study, &opts, &stop));
            std::thread::sleep(LOCK_POLL * 2);
            assert!(!waiting.is_finished(), "it did not wait");
            stop.store(true, Ordering::Relaxed);
            waiting.join().unwrap()
        })
        .unwrap();
        assert!(stopped.stopped);
        assert!(!first.join("learn.toml").exists());

        let stop = AtomicBool::new(false);
        let ran = std::thread::scope(|s| {
            let waiting = s.spawn(|| run(&study, &opts, &stop));
            std::thread::sleep(LOCK_POLL * 2);
            assert!(!waiting.is_finished(), "it did not wait");
            drop(held);
            waiting.join().unwrap()
        });
        let err = ran.unwrap_err().to_string();
        assert!(err.contains("no-such-train"), "{err}");
        assert!(first.join("learn.toml").exists());
    }

    /// A configuration pinned by an earlier build, without the keys added since (their
    /// defaults), is the same configuration; a changed value is not.
    #[test]
    fn a_pinned_configuration_is_compared_by_value() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/paper.toml");
        let study = Study::load(&path).unwrap();
        let trial = &study.trials[0];
        let text = trial.config.to_toml();
        let start = text.find("\n[scenario]").unwrap();
        let end = text[start + 1..]
            .find("\n[scenario.platoons]")
            .map(|i| start + 1 + i)
            .unwrap();
        let after = text[end + 1..]
            .find("\n[")
            .map_or(text.len(), |i| end + 1 + i);
        let older = format!("{}{}", &text[..start], &text[after..]);
        assert!(!older.contains("[scenario"), "{older}");
        let dir = tempfile::tempdir().unwrap();
        let pinned = dir.path().join("learn.toml");
        std::fs::write(&pinned, &older).unwrap();
        check_pinned(&pinned, trial).unwrap();
        std::fs::write(
            &pinned,
            older.replace("decision_steps = 1000000", "decision_steps = 400000"),
        )
        .unwrap();
        let err = check_pinned(&pinned, trial).unwrap_err().to_string();
        assert!(err.contains("another learn configuration"), "{err}");
    }
}
