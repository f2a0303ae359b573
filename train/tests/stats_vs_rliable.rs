//! The study's aggregates against `rliable` itself (PyPI, in the project venv:
//! `bash scripts/setup-python.sh`) on random scores: the interquartile mean, the mean and
//! the probability of improvement exactly, the stratified bootstrap intervals (of the IQM
//! and of the probability of improvement) within the resampling noise.

use std::path::PathBuf;
use std::process::Command;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use train::study::stats::{
    iqm, mean, probability_of_improvement, probability_of_improvement_ci, stratified_bootstrap_ci,
};

const SCRIPT: &str = r#"
import json, sys
import numpy as np
from rliable import library as rly, metrics
d = json.load(sys.stdin)
x, y = np.array(d["x"]), np.array(d["y"])
_, ci = rly.get_interval_estimates(
    {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=20000,
    random_state=np.random.RandomState(0))
_, poi_ci = rly.get_interval_estimates(
    {"xy": (x, y)}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
    reps=2000, random_state=np.random.RandomState(0))
print(json.dumps({
    "iqm": float(metrics.aggregate_iqm(x)),
    "mean": float(metrics.aggregate_mean(x)),
    "poi": float(metrics.probability_of_improvement(x, y)),
    "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
    "poi_ci": [float(poi_ci["xy"][0][0]), float(poi_ci["xy"][1][0])],
}))
"#;

fn python() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python3");
    assert!(
        p.exists(),
        "{} missing: run `bash scripts/setup-python.sh`",
        p.display()
    );
    p
}

fn scores(rng: &mut ChaCha8Rng, runs: usize) -> Vec<Vec<f64>> {
    // Success rates of 100 events: multiples of 0.01, so ties happen as they do in studies.
    (0..runs)
        .map(|_| {
            (0..16)
                .map(|_| f64::from(rng.gen_range(60..=100)) / 100.0)
                .collect()
        })
        .collect()
}

#[test]
fn our_aggregates_are_rliables() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (x, y) = (scores(&mut rng, 5), scores(&mut rng, 3));
    let input = serde_json::json!({ "x": x, "y": y }).to_string();
    let mut child = Command::new(python())
        .arg("-c")
        .arg(SCRIPT)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "rliable failed (is it in the venv? `bash scripts/setup-python.sh`): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let close = |ours: f64, key: &str, tol: f64| {
        let t = theirs[key].as_f64().unwrap();
        assert!((ours - t).abs() <= tol, "{key}: ours {ours}, rliable {t}");
    };
    close(iqm(&x).unwrap(), "iqm", 1e-12);
    close(mean(&x).unwrap(), "mean", 1e-12);
    close(probability_of_improvement(&x, &y).unwrap(), "poi", 1e-12);
    let (lo, hi) = stratified_bootstrap_ci(&x, iqm, 20_000, 0.95, 0).unwrap();
    let ci = theirs["ci"].as_array().unwrap();
    let (tlo, thi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    assert!(
        (lo - tlo).abs() < 0.005 && (hi - thi).abs() < 0.005,
        "ours [{lo}, {hi}], rliable [{tlo}, {thi}]"
    );
    assert!(hi - lo > 0.01, "a real interval: [{lo}, {hi}]");
    // The probability of improvement's interval, X's and Y's runs resampled independently.
    let (lo, hi) = probability_of_improvement_ci(&x, &y, 20_000, 0.95, 0).unwrap();
    let ci = theirs["poi_ci"].as_array().unwrap();
    let (tlo, thi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    assert!(
        (lo - tlo).abs() < 0.01 && (hi - thi).abs() < 0.01,
        "P(X > Y): ours [{lo}, {hi}], rliable [{tlo}, {thi}]"
    );
    assert!(hi - lo > 0.02, "a real interval: [{lo}, {hi}]");
}
