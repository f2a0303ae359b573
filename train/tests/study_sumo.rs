//! A small study on the real SUMO through the `train` binary: two variants, one seed,
//! stopped by SIGTERM during its first run, resumed (from the checkpoint its results keep,
//! the study folder removed) and finished two trials at a time with
//! every evaluation, then skipped when run again, also from its results folder alone; a
//! study file that changes a trial's configuration or an evaluation's world is refused.
#![cfg(feature = "training")]

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const STUDY: &str = r#"
seeds = [1]
decision_steps = 6144
results = "kept"
set.envs = 1
set.checkpoint_every = 1024
set.log_every = 1024
set.ppo.rollout = 1024
set.evaluation.every = 0

[evaluation]
loads = "2000,2000"
events_per_load = 2
seed = 11
envs = 1

# Another world than the paper's, which the runner passes to `train eval` as it is.
[[evaluation.condition]]
name = "unshielded"
shield = "off"
braking = "lagged"
release_guard_s = 10.0

[[evaluation.condition]]
name = "paper-shield"
shield = "veto"
rules = "paper-ttc"
variants = ["ppo-no-ttc"]

[[variant]]
name = "ppo"
algo = "ppo"

[[variant]]
name = "ppo-no-ttc"
algo = "ppo"
set.env.ttc_penalty = false
"#;

fn study(file: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_train"));
    c.arg("study")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn a_study_stops_resumes_finishes_and_skips_what_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("study.toml");
    std::fs::write(&file, STUDY).unwrap();
    let out = dir.path().join("study");
    let first = out.join("trials/ppo/seed-1");

    // Stopped once the first run has its first checkpoint.
    let mut child = study(&file, &out, &[]).spawn().unwrap();
    let started = Instant::now();
    while !first.join("run/checkpoints/latest").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "no checkpoint"
        );
        assert!(child.try_wait().unwrap().is_none(), "the study ended early");
        std::thread::sleep(Duration::from_millis(200));
    }
    let pid = rustix::process::Pid::from_raw(child.id() as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::TERM).unwrap();
    let stopped = child.wait_with_output().unwrap();
    assert_eq!(stopped.status.code(), Some(130), "{}", text(&stopped));
    assert!(!first.join("trained.json").exists());
    let plan = study(&file, &out, &["--plan"]).output().unwrap();
    assert!(plan.status.success(), "{}", text(&plan));
    assert!(
        String::from_utf8_lossy(&plan.stdout).contains("Learning("),
        "{}",
        text(&plan)
    );

    // The stopped run's checkpoint is also in the results: with the study folder gone (a
    // new checkout), the run below resumes from it.
    let kept_resume = dir.path().join("kept/trials/ppo/seed-1/resume");
    let latest = std::fs::read_to_string(first.join("run/checkpoints/latest")).unwrap();
    assert_eq!(
        std::fs::read_to_string(kept_resume.join("checkpoints/latest")).unwrap(),
        latest
    );
    std::fs::remove_dir_all(&out).unwrap();

    // Resumed and finished, both trials at once: the second has started before the first,
    // resumed, has finished.
    let second = out.join("trials/ppo-no-ttc/seed-1");
    let child = study(&file, &out, &["--json", "--jobs", "2"])
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !second.join("learn.log").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the second trial did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        !first.join("trained.json").exists(),
        "the second trial waited for the first"
    );
    let done = child.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", text(&done));
    let log = std::fs::read_to_string(first.join("learn.log")).unwrap();
    assert!(log.contains("resumed from the checkpoint"), "{log}");
    assert!(
        !kept_resume.exists(),
        "the checkpoint stayed beside the trained trial"
    );
    for (variant, conditions) in [
        ("ppo", &["unshielded"][..]),
        ("ppo-no-ttc", &["unshielded", "paper-shield"][..]),
    ] {
        let trial = out.join("trials").join(variant).join("seed-1");
        let trained: serde_json::Value =
            serde_json::from_slice(&std::fs::read(trial.join("trained.json")).unwrap()).unwrap();
        assert_eq!(trained["decision_steps"], 6144, "{variant}: {trained}");
        for c in conditions {
            let summary: serde_json::Value = serde_json::from_slice(
                &std::fs::read(trial.join("eval").join(c).join("summary.json")).unwrap(),
            )
            .unwrap();
            let counts = summary["loads"][0]["counts"].as_object().unwrap();
            let events: u64 = counts.values().filter_map(serde_json::Value::as_u64).sum();
            assert_eq!(events, 2, "{variant}/{c}: {summary}");
            assert_eq!(
                summary["model"]["decision_steps"], 6144,
                "the trial's last policy"
            );
            let (mode, rules, braking, guard) = match *c {
                "paper-shield" => ("veto", "paper-ttc", "immediate", 0.0),
                _ => ("off", "ttc", "lagged", 10.0),
            };
            assert_eq!(summary["shield"]["mode"], mode, "{variant}/{c}");
            assert_eq!(summary["shield"]["rules"], rules, "{variant}/{c}");
            assert_eq!(summary["shield"]["braking"], braking, "{variant}/{c}");
            assert_eq!(summary["release_guard_s"], guard, "{variant}/{c}");
            assert_eq!(summary["mixed_cav_floor"], false, "{variant}/{c}");
        }
        let not_applied = trial.join("eval/paper-shield");
        assert_eq!(not_applied.exists(), variant == "ppo-no-ttc");
    }
    let learn = std::fs::read_to_string(out.join("trials/ppo-no-ttc/seed-1/learn.toml")).unwrap();
    assert!(learn.contains("ttc_penalty = false"), "{learn}");

    // Nothing left to do: nothing runs.
    let before = std::fs::metadata(first.join("learn.log")).unwrap().len();
    let again = study(&file, &out, &["--json"]).output().unwrap();
    assert!(again.status.success(), "{}", text(&again));
    assert_eq!(
        std::fs::metadata(first.join("learn.log")).unwrap().len(),
        before
    );
    let progress: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&again.stdout)
            .lines()
            .last()
            .unwrap(),
    )
    .unwrap();
    let states: Vec<&str> = progress["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t[1].as_str().unwrap())
        .collect();
    assert_eq!(states, ["done", "done"], "{progress}");

    // The results keep what the report needs. With the study folder gone nothing learns
    // again, and a kept evaluation that was removed runs again on the kept policy.
    let kept = dir.path().join("kept/trials/ppo-no-ttc/seed-1");
    for f in [
        "trained.json",
        "learn.toml",
        "metrics.csv",
        "policy-last.blob",
        "machine.txt",
        "eval/unshielded/summary.json",
        "eval/unshielded/events.csv",
        "eval/paper-shield/events.csv",
    ] {
        assert!(kept.join(f).exists(), "{f} was not kept");
    }
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_dir_all(kept.join("eval/paper-shield")).unwrap();
    let from_kept = study(&file, &out, &["--json"]).output().unwrap();
    assert!(from_kept.status.success(), "{}", text(&from_kept));
    for variant in ["ppo", "ppo-no-ttc"] {
        let trial = out.join("trials").join(variant).join("seed-1");
        assert!(!trial.join("learn.log").exists(), "{variant} learned again");
    }
    let rerun: serde_json::Value = serde_json::from_slice(
        &std::fs::read(kept.join("eval/paper-shield/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rerun["model"]["decision_steps"], 6144, "the kept policy");
    assert_eq!(rerun["shield"]["rules"], "paper-ttc");
    assert!(!out.join("trials/ppo/seed-1/eval/unshielded").exists());

    // A study file that now gives a trial another configuration is refused.
    std::fs::write(
        &file,
        STUDY.replace("set.log_every = 1024", "set.log_every = 512"),
    )
    .unwrap();
    let changed = study(&file, &out, &[]).output().unwrap();
    assert!(!changed.status.success());
    assert!(text(&changed).contains("learn.toml"), "{}", text(&changed));

    // So is one that evaluates in another world than the evaluations kept.
    std::fs::write(
        &file,
        STUDY.replace("release_guard_s = 10.0", "release_guard_s = 5.0"),
    )
    .unwrap();
    let changed = study(&file, &out, &["--plan"]).output().unwrap();
    assert!(!changed.status.success());
    let said = text(&changed);
    assert!(
        said.contains("unshielded/summary.json") && said.contains("release_guard_s"),
        "{said}"
    );
}
