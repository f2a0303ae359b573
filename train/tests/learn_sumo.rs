//! Short learning runs of each algorithm on the real SUMO through the `train` binary: the
//! run folder holds the configuration, checkpoints, curves and policies; a run killed with
//! SIGKILL and resumed continues its curves without a gap or a duplicate.
#![cfg(feature = "training")]

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One learning run at a time (the machine has two cores).
static RUN: Mutex<()> = Mutex::new(());

const CONFIG: &str = r#"
decision_steps = 6144
envs = 2
checkpoint_every = 1024
log_every = 1024
[ppo]
rollout = 1024
[dqn]
warmup = 256
[evaluation]
every = 0
"#;

fn train(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_train"));
    c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

fn run_to_end(args: &[&str]) -> serde_json::Value {
    let out = train(args).arg("--json").output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "train {args:?}: {}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
}

fn metrics_steps(dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["decision_steps"]
                .as_u64()
                .unwrap()
        })
        .collect()
}

fn check_run_folder(dir: &Path, steps: u64) {
    for file in [
        "config.toml",
        "metrics.csv",
        "policy-best.blob",
        "policy-last.blob",
        "policy-last.safetensors",
        "curves-rates.svg",
        "curves-reward.svg",
        "curves-rates.png",
        "curves-reward.png",
        "checkpoints/latest",
    ] {
        assert!(
            dir.join(file).exists(),
            "{file} missing in {}",
            dir.display()
        );
    }
    let blob = std::fs::read(dir.join("policy-last.blob")).unwrap();
    let (_, info) = controller::blob::load(&blob).unwrap();
    assert_eq!(info.training.decision_steps, steps);
}

#[test]
fn dqn_and_ddqn_run_on_sumo() {
    let _g = RUN.lock().unwrap_or_else(|e| e.into_inner());
    for algo in ["dqn", "ddqn"] {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("run.toml");
        std::fs::write(&config, CONFIG.replace("6144", "2048")).unwrap();
        let out = dir.path().join("run");
        let json = run_to_end(&[
            "learn",
            "--algo",
            algo,
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(json["decision_steps"], 2048, "{json}");
        assert!(json["events"].as_u64().unwrap() > 10, "{json}");
        check_run_folder(&out, 2048);
        assert_eq!(metrics_steps(&out), vec![1024, 2048]);
    }
}

#[test]
fn a_killed_ppo_run_resumes_from_its_checkpoint() {
    let _g = RUN.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let out = dir.path().join("run");
    let mut child = train(&[
        "learn",
        "--algo",
        "ppo",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    // Kill it once a checkpoint past the first is written.
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let latest = std::fs::read_to_string(out.join("checkpoints/latest")).unwrap_or_default();
        if latest.trim() == "step-3072" || latest.trim() == "step-4096" {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        assert!(Instant::now() < deadline, "no checkpoint within 300 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let json = run_to_end(&[
        "learn",
        "--algo",
        "ppo",
        "--resume",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(json["decision_steps"], 6144, "{json}");
    check_run_folder(&out, 6144);
    // One row per 1024 steps, none missing, none twice.
    assert_eq!(
        metrics_steps(&out),
        (1..=6).map(|i| i * 1024).collect::<Vec<_>>()
    );
    // Resuming a run with nothing to resume from says so.
    let empty = dir.path().join("empty");
    let out = train(&[
        "learn",
        "--algo",
        "ppo",
        "--resume",
        "--out",
        empty.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot resume"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
