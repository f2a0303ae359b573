//! The `train` binary end to end on the real SUMO: a short scripted evaluation and a short
//! benchmark, checked through their `--json` line and the files they write.

use std::process::Command;

fn run(args: &[&str]) -> (serde_json::Value, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "train {args:?} failed: {}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    let last = stdout.lines().last().unwrap_or_default();
    (serde_json::from_str(last).unwrap(), stdout)
}

#[test]
fn scripted_eval_writes_consistent_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let (json, stdout) = run(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "2000,2000;1000,500",
        "--events",
        "4",
        "--ssm",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(json["command"], "eval");
    assert_eq!(json["ssm"], true);
    let loads = json["loads"].as_array().unwrap();
    assert_eq!(loads.len(), 2);
    for load in loads {
        let counts = &load["counts"];
        let finished: u64 = ["success", "failure", "collision", "abandoned", "fault"]
            .iter()
            .map(|k| counts[*k].as_u64().unwrap())
            .sum();
        // Exactly the events asked for finished, each with one outcome.
        assert_eq!(finished, 4, "{load}");
        assert_eq!(load["decision_steps"]["count"], 4);
        let successes = counts["success"].as_u64().unwrap();
        assert_eq!(
            load["join_distance_m"]["count"].as_u64().unwrap(),
            successes
        );
        // The world behaved: no background collision, no refused command, no SUMO error.
        let world = &load["world"];
        for key in ["other_collisions", "refused_commands", "sumo_error_lines"] {
            assert_eq!(world[key], 0, "{key}: {load}");
        }
        assert!(world["joiner_overspeed_max_mps"].as_f64().unwrap() < 1e-3);
        // SUMO's SSM device ran: its counts are there.
        assert!(world["ssm"]["joiner"].is_u64(), "{load}");
    }
    assert_eq!(json["shield"]["mode"], "off");
    assert_eq!(json["shield"]["rules"], "ttc");
    assert_eq!(json["shield"]["ttc_lane_change_s"], 2.0);
    // The world an evaluation runs unless told: the release guard over the whole release
    // cooldown, no floor.
    assert_eq!(json["release_guard_s"], 10.0);
    assert_eq!(json["mixed_cav_floor"], false);
    // The markdown table went to stdout and into the folder, with the CSV and the plot.
    let table = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(stdout.contains(&table));
    assert!(table.contains("| (1000, 500) | 4 |") && table.contains("| (2000, 2000) | 4 |"));
    assert!(
        table.contains("joiners' conflicts in SUMO's SSM"),
        "{table}"
    );
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    for value in csv_column(&csv, "ssm_joiner_conflicts") {
        assert!(value.parse::<u64>().is_ok(), "{csv}");
    }
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    assert!(events.lines().count() >= 9);
    let svg = std::fs::read_to_string(out.join("rates.svg")).unwrap();
    assert!(svg.contains("(2000, 2000)"));
    let png = std::fs::read(out.join("rates.png")).unwrap();
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["loads"], json["loads"]);

    // `train compare` reads the folder back: its counts, in a table and a figure.
    let compared = dir.path().join("compare");
    let (_, stdout) = run(&[
        "compare",
        out.to_str().unwrap(),
        "--out",
        compared.to_str().unwrap(),
    ]);
    let heavy = loads
        .iter()
        .find(|l| l["load"]["mixed_veh_per_h"] == 2000)
        .unwrap();
    let successes = heavy["counts"]["success"].as_u64().unwrap();
    let row = format!(
        "| (2000, 2000) | 4 | {:.1} %",
        100.0 * successes as f64 / 4.0
    );
    assert!(stdout.contains(&row), "{row} not in\n{stdout}");
    assert!(std::fs::read(compared.join("compare.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
}

/// `--mixed-cav-floor`: the summary says the floor was on and counts its takeovers per
/// load pair, in the JSON, the markdown and the CSV.
#[test]
fn an_eval_with_the_floor_records_it_and_its_takeovers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let (json, _) = run(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "2000,2000",
        "--events",
        "2",
        "--mixed-cav-floor",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(json["mixed_cav_floor"], true);
    assert!(
        json["loads"][0]["world"]["floor_takeovers"].is_u64(),
        "{json}"
    );
    assert!(json["world"]["floor_takeovers"].is_u64(), "{json}");
    let table = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(table.contains("the floor took over"), "{table}");
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    for value in csv_column(&csv, "floor_takeovers") {
        assert!(value.parse::<u64>().is_ok(), "{csv}");
    }
}

/// `collisions.csv` is SUMO's record row by row: as many rows as the summary counts
/// collisions, placed as the summary counts them, each joiner's own in an event that
/// ended in a collision. A random policy in heavy traffic, shield off, collides.
#[test]
fn sumo_collisions_are_listed_one_per_row_as_the_summary_counts_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let (json, _) = run(&[
        "eval",
        "--policy",
        "random",
        "--loads",
        "2000,2000",
        "--events",
        "10",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let world = &json["world"];
    let csv = std::fs::read_to_string(out.join("collisions.csv")).unwrap();
    let places = csv_column(&csv, "place");
    assert_eq!(
        places.len() as u64,
        world["sumo_collisions"].as_u64().unwrap(),
        "{csv}"
    );
    assert!(
        !places.is_empty(),
        "a random policy in heavy traffic collided: {json}"
    );
    let count = |word: &str| places.iter().filter(|p| p.as_str() == word).count() as u64;
    assert_eq!(
        count("joiner"),
        world["sumo_joiner_collisions"].as_u64().unwrap()
    );
    assert_eq!(
        count("after") + count("near+after"),
        world["sumo_after_collisions"].as_u64().unwrap()
    );
    assert_eq!(
        count("near") + count("near+after"),
        world["sumo_near_collisions"].as_u64().unwrap()
    );
    let outcomes = csv_column(&csv, "event_outcome");
    for (place, outcome) in places.iter().zip(&outcomes) {
        if place == "joiner" {
            assert_eq!(outcome, "collision", "{csv}");
        }
    }
    for load in csv_column(&csv, "load_mixed_veh_per_h") {
        assert_eq!(load, "2000");
    }
    // Every event names its environment, its joiner and its end, and a joiner's own
    // collision is found again among the events by its joiner, as one that collided.
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    let (joiners, ends) = (
        csv_column(&events, "joiner"),
        csv_column(&events, "ended_at_s"),
    );
    let event_outcomes = csv_column(&events, "outcome");
    assert!(
        csv_column(&events, "env").iter().all(|e| e == "0"),
        "{events}"
    );
    assert!(joiners.iter().all(|j| j.starts_with("cav.")), "{events}");
    assert!(
        ends.iter().all(|t| t.parse::<f64>().unwrap() > 0.0),
        "{events}"
    );
    let collided = csv_column(&csv, "event_joiner");
    for (place, joiner) in places.iter().zip(&collided) {
        if place == "joiner" {
            let mut theirs = joiners.iter().zip(&event_outcomes);
            assert!(
                theirs.any(|(j, outcome)| j == joiner && outcome == "collision"),
                "{joiner} collided in none of\n{events}"
            );
        }
    }
}

/// The values of the column named `name` of a CSV without quoted commas, row by row.
fn csv_column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let column = header
        .split(',')
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header}"));
    lines
        .map(|row| row.split(',').nth(column).unwrap().to_string())
        .collect()
}

/// The rows of a CSV as maps from its header's names.
fn csv_rows(csv: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .zip(r.iter())
                .map(|(h, v)| (h.to_owned(), v.to_owned()))
                .collect()
        })
        .collect()
}

/// The shield's substitutions are counted per event, as the decisions' own log lines show
/// them, in the environment runtime, and the car's controller counts its own; with
/// `--decisions` every decision is a row of `decisions.csv` that adds up to its event's.
#[test]
fn the_shields_substitutions_and_every_decision_are_recorded_per_event() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("env");
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .env("RUST_LOG", "join_env=trace")
        .args([
            "eval",
            "--policy",
            "random",
            "--shield",
            "substitute",
            "--decisions",
        ])
        .args(["--loads", "2000,2000", "--events", "4", "--envs", "1"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{log}");
    let decisions: Vec<&str> = log.lines().filter(|l| l.contains(" decision ")).collect();
    let substituted = decisions
        .iter()
        .filter(|l| l.contains("outcome=Substituted("))
        .count();
    let refused = decisions
        .iter()
        .filter(|l| l.contains("requested=ChangeLane outcome=Substituted("))
        .count();
    assert!(refused > 0, "a random policy meets the shield: {log}");
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    let sum = |name| -> usize {
        csv_column(&events, name)
            .iter()
            .map(|v| v.parse::<usize>().unwrap())
            .sum()
    };
    assert_eq!(sum("shield_substitutions"), substituted, "{events}");
    assert_eq!(sum("lane_changes_refused"), refused, "{events}");
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    // The summary's count is over the finished events (not one cut off by its episode).
    let total: usize = csv_column(&summary, "shield_substitutions")[0]
        .parse()
        .unwrap();
    assert!(total > 0 && total <= substituted, "{summary}");
    // Each event's decisions: as many as its decision steps, in order, the last with its
    // outcome, the substituted ones its count.
    let decisions = csv_rows(&std::fs::read_to_string(out.join("decisions.csv")).unwrap());
    let events = csv_rows(&events);
    for e in &events {
        let mine: Vec<_> = decisions
            .iter()
            .filter(|d| d["env"] == e["env"] && d["event"] == e["event"])
            .collect();
        assert_eq!(mine.len().to_string(), e["decision_steps"], "{e:?}");
        for (i, d) in mine.iter().enumerate() {
            assert_eq!(d["decision"], (i + 1).to_string(), "{d:?}");
        }
        let last = mine.last().unwrap();
        let outcome = if e["outcome"] == "interrupted" {
            ""
        } else {
            &e["outcome"]
        };
        assert_eq!(last["outcome"], outcome, "{e:?} {last:?}");
        let swapped = mine
            .iter()
            .filter(|d| !d["applied"].is_empty() && d["applied"] != d["requested"])
            .count();
        assert_eq!(swapped.to_string(), e["shield_substitutions"], "{e:?}");
    }
    assert_eq!(
        decisions.len(),
        events
            .iter()
            .map(|e| e["decision_steps"].parse::<usize>().unwrap())
            .sum::<usize>()
    );
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "random",
        "--loads",
        "2000,2000",
        "--events",
        "1",
        "--runtime",
        "controller",
        "--decisions",
        "--out",
        dir.path().join("refused").to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("--decisions") && stderr.contains("--runtime env"),
        "{stderr}"
    );

    let car = dir.path().join("car");
    run(&[
        "eval",
        "--policy",
        "random",
        "--shield",
        "substitute",
        "--loads",
        "2000,2000",
        "--events",
        "4",
        "--runtime",
        "controller",
        "--out",
        car.to_str().unwrap(),
    ]);
    let events = std::fs::read_to_string(car.join("events.csv")).unwrap();
    let column = |name| -> Vec<u32> {
        csv_column(&events, name)
            .iter()
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let (all, lane) = (
        column("shield_substitutions"),
        column("lane_changes_refused"),
    );
    assert!(all.iter().zip(&lane).all(|(a, l)| l <= a), "{events}");
    assert!(lane.iter().sum::<u32>() > 0, "{events}");
}

/// The same command through the car's controller: the events asked for, each judged once,
/// and the report says which runtime ran them.
#[test]
fn an_eval_through_the_cars_controller_reports_its_runtime() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("car");
    let traces = dir.path().join("traces");
    let (json, _) = run(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "3",
        "--runtime",
        "controller",
        "--gap-closing-s",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--trace",
        traces.to_str().unwrap(),
    ]);
    assert_eq!(json["runtime"], "controller");
    assert_eq!(json["gap_closing_s"], 5.0);
    let counts = &json["loads"][0]["counts"];
    let finished: u64 = ["success", "failure", "collision", "abandoned", "fault"]
        .iter()
        .map(|k| counts[*k].as_u64().unwrap())
        .sum();
    assert_eq!(finished, 3, "{counts}");
    assert!(json["decision_steps"].as_u64().unwrap() >= 3);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runtime"], "controller");
    // Its events name their joiners and ends as the environment's do.
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    let joiners = csv_column(&events, "joiner");
    assert!(
        !joiners.is_empty() && joiners.iter().all(|j| j.starts_with("cav.")),
        "{events}"
    );
    for end in csv_column(&events, "ended_at_s") {
        assert!(end.parse::<f64>().unwrap() > 0.0, "{events}");
    }

    // The trace replays to the same commands, with the policy it names...
    let trace = traces.join("trace-1500-1500-env0.pjt");
    let (replayed, _) = run(&["replay", trace.to_str().unwrap()]);
    assert_eq!(replayed["policy"], "scripted");
    assert!(replayed["controllers"].as_u64().unwrap() >= 3, "{replayed}");
    assert!(replayed["ticks"].as_u64().unwrap() > 50, "{replayed}");
    // ...not with another one, and a cut trace is named as such.
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/ppo-ttc-veto.blob");
    let other = format!("model:{model}");
    let (code, _, stderr) = run_failing(&["replay", trace.to_str().unwrap(), "--policy", &other]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("the trace holds"), "{stderr}");
    let bytes = std::fs::read(&trace).unwrap();
    let cut = dir.path().join("cut.pjt");
    std::fs::write(&cut, &bytes[..bytes.len() - 1]).unwrap();
    let (code, _, stderr) = run_failing(&["replay", cut.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("ends inside the frame"), "{stderr}");
    // One of its events drawn: the figure, its PNG and the series, one CSV row a tick;
    // an event the trace does not hold is named.
    let shown = dir.path().join("show");
    let (show, _) = run(&[
        "show",
        trace.to_str().unwrap(),
        "--event",
        "1",
        "--out",
        shown.to_str().unwrap(),
    ]);
    let ticks = show["ticks"].as_u64().unwrap();
    assert!(ticks > 20, "{show}");
    assert!(
        show["landing_s"].as_f64().is_some_and(|t| t > 0.0),
        "{show}"
    );
    let csv = std::fs::read_to_string(shown.join("event-1.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, ticks + 1);
    assert!(std::fs::read_to_string(shown.join("event-1.svg"))
        .unwrap()
        .contains("event 1"));
    assert!(std::fs::metadata(shown.join("event-1.png")).unwrap().len() > 1000);
    let (code, _, stderr) = run_failing(&["show", trace.to_str().unwrap(), "--event", "99"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("event 99 is not among them"), "{stderr}");
    // A trace records the car's controller only.
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--trace",
        traces.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("needs --runtime controller"), "{stderr}");
}

#[test]
fn message_faults_are_injected_and_the_fallbacks_counted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faults");
    let (json, stdout) = run(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "2",
        "--runtime",
        "controller",
        "--gap-closing-s",
        "5",
        "--faults",
        "drop.ego=0.5,corrupt=0.05",
        "--out",
        out.to_str().unwrap(),
    ]);
    let car = &json["car"];
    assert_eq!(car["faults"], "drop.ego=0.5,corrupt=0.05");
    let injected = &car["injected"];
    let messages = injected["messages"].as_u64().unwrap();
    assert!(injected["dropped"].as_u64().unwrap() > 0, "{car}");
    assert!(injected["corrupted"].as_u64().unwrap() > 0, "{car}");
    assert!(injected["dropped"].as_u64().unwrap() < messages);
    let fallbacks = car["fallback_ticks"].as_object().unwrap();
    assert!(
        fallbacks.keys().any(|k| k.starts_with("message rejected")),
        "{fallbacks:?}"
    );
    assert!(stdout.contains("fallback ticks:"), "{stdout}");
    // A spec that does not parse is a usage error naming it; faults need the car.
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "1",
        "--runtime",
        "controller",
        "--faults",
        "lose=0.1",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("lose=0.1") && stderr.contains("unknown fault"),
        "{stderr}"
    );
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "1",
        "--faults",
        "drop=0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("needs --runtime controller"), "{stderr}");
}

#[test]
fn bench_env_reports_rates_and_bare_sumo() {
    let (json, stdout) = run(&[
        "bench-env",
        "--loads",
        "1000,1000",
        "--decision-steps",
        "50",
    ]);
    assert_eq!(json["decision_steps"], 50);
    // The world's options the run had: the paper's world unless asked.
    assert_eq!(json["release_guard_s"], 0.0);
    assert_eq!(json["mixed_cav_floor"], false);
    let sim_steps = json["sim_steps"].as_u64().unwrap();
    // The warm-up alone is 1200 steps; decision steps add up to 5 each.
    assert!(
        (1200..=1200 + 50 * 5 + 10_000).contains(&sim_steps),
        "{sim_steps}"
    );
    assert_eq!(
        json["bare_sumo"]["traci"]["sim_steps"].as_u64(),
        Some(sim_steps)
    );
    assert!(json["decision_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(json["comparison"]["env_over_bare_time"].as_f64().unwrap() > 0.0);
    assert!(stdout.contains("decision steps/s"));
    // The car's controller on the same scenarios, next to the environment alone.
    let car = &json["controller_loop"];
    assert!(car["decision_steps"].as_u64().unwrap() >= 50, "{car}");
    assert!(car["events"].as_u64().unwrap() >= 1, "{car}");
    let (rate, env) = (
        car["decision_steps_per_s"].as_f64().unwrap(),
        car["env_decision_steps_per_s"].as_f64().unwrap(),
    );
    assert_eq!(
        env,
        json["per_env"][0]["decision_steps_per_s"].as_f64().unwrap()
    );
    assert!((car["ratio"].as_f64().unwrap() - rate / env).abs() < 1e-9);
    assert!(stdout.contains("the car's controller on env 0's scenarios"));
}

#[test]
fn usage_errors_exit_with_2_and_say_why() {
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args([
            "eval", "--policy", "scripted", "--loads", "500,0", "--events", "3",
        ])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("both loads must be positive"));
}

/// `--coarse-steps 1` (exact single stepping) runs one round trip per simulation step,
/// the default far fewer, the floor one again; 0 is refused with the allowed range.
#[test]
fn coarse_steps_select_round_trips_per_step() {
    let round_trips = |extra: &[&str]| {
        let mut args = vec![
            "bench-env",
            "--loads",
            "1000,1000",
            "--decision-steps",
            "40",
            "--no-bare-sumo",
        ];
        args.extend_from_slice(extra);
        let (json, _) = run(&args);
        let b = &json["breakdown"][0];
        (
            json["coarse_steps"].clone(),
            b["step_round_trips_per_decision"].as_f64().unwrap(),
            b["sim_steps_per_decision"].as_f64().unwrap(),
        )
    };
    let (flag, trips, steps) = round_trips(&["--coarse-steps", "1"]);
    assert_eq!(flag, 1);
    assert!((trips - steps).abs() < 1e-9, "{trips} vs {steps}");
    let (flag, trips, steps) = round_trips(&[]);
    // The default is recorded as the value it is.
    assert_eq!(flag, 5);
    assert!(trips * 2.0 < steps, "{trips} round trips for {steps} steps");
    // The floor watches every mixed-lane CAV each step: the world steps singly under it
    // whatever `--coarse-steps` says, so bench-env times the floor with its single steps.
    let (flag, trips, steps) = round_trips(&["--mixed-cav-floor"]);
    assert_eq!(flag, 5);
    assert!((trips - steps).abs() < 1e-9, "{trips} vs {steps}");

    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["bench-env", "--loads", "1000,1000", "--decision-steps", "5"])
        .args(["--coarse-steps", "0"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--coarse-steps") && stderr.contains("1..=50"),
        "{stderr}"
    );
}

/// `--policy model:PATH` evaluates a flash blob like the scripted policy; a file that is
/// no blob is an error naming it.
#[test]
fn a_model_blob_is_evaluated_and_a_bad_one_named() {
    use controller::blob::{ModelInfo, ModelKind, ModelName, TrainingMetadata};
    let dir = tempfile::tempdir().unwrap();
    let blob = dir.path().join("seeded.blob");
    let info = ModelInfo {
        kind: ModelKind::PpoActor,
        name: ModelName::try_from("seeded-test").unwrap(),
        training: TrainingMetadata {
            decision_steps: 123,
            ..TrainingMetadata::default()
        },
    };
    let bytes = controller::blob::to_vec(&controller::Mlp::seeded(5), &info).unwrap();
    std::fs::write(&blob, bytes).unwrap();
    let policy = format!("model:{}", blob.display());
    let out = dir.path().join("eval");
    let (json, _) = run(&[
        "eval",
        "--policy",
        &policy,
        "--loads",
        "2000,2000",
        "--events",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(json["policy"], policy);
    assert_eq!(json["model"]["name"], "seeded-test");
    assert_eq!(json["model"]["decision_steps"], 123);
    let counts = &json["loads"][0]["counts"];
    let finished: u64 = ["success", "failure", "collision", "abandoned", "fault"]
        .iter()
        .map(|k| counts[*k].as_u64().unwrap())
        .sum();
    assert_eq!(finished, 3);
    let junk = dir.path().join("junk.blob");
    std::fs::write(&junk, b"not a blob").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args([
            "eval",
            "--policy",
            &format!("model:{}", junk.display()),
            "--loads",
            "2000,2000",
            "--events",
            "1",
        ])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("junk.blob") && stderr.contains("not a valid model blob"),
        "{stderr}"
    );
}

/// Behind the CAN bus (in process): the same events as the controller fed directly (the
/// bus's resolution changes no decision here), every tick's frames carried both ways and
/// none dropped; message faults and traces are for the direct controller only.
#[test]
fn an_eval_behind_the_can_bus_decides_as_the_direct_controller() {
    let dir = tempfile::tempdir().unwrap();
    let eval = |runtime: &str| {
        let out = dir.path().join(runtime);
        let (json, _) = run(&[
            "eval",
            "--policy",
            "scripted",
            "--loads",
            "1500,1500",
            "--events",
            "3",
            "--runtime",
            runtime,
            "--gap-closing-s",
            "5",
            "--out",
            out.to_str().unwrap(),
        ]);
        let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
        (json, events)
    };
    let (direct, direct_events) = eval("controller");
    let (bus, bus_events) = eval("can");
    assert_eq!(bus["runtime"], "can");
    assert_eq!(bus["decision_steps"], direct["decision_steps"]);
    let outcomes = |csv: &str| -> Vec<String> {
        csv.lines()
            .map(|l| l.split(',').take(4).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(outcomes(&bus_events), outcomes(&direct_events));
    let counts = &bus["car"]["bus"];
    let to_ecu = counts["frames_to_ecu"].as_u64().unwrap();
    let from_ecu = counts["frames_from_ecu"].as_u64().unwrap();
    // At least ego, four objects, the assignment and the clock each tick; two back.
    assert!(to_ecu >= 7 * from_ecu / 2 && from_ecu > 100, "{counts}");
    assert_eq!(counts["dropped_by_ecu"], 0, "{counts}");
    assert_eq!(counts["missing_commands"], 0, "{counts}");
    assert!(direct["car"].get("bus").is_none(), "no bus, no bus counts");

    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "1",
        "--runtime",
        "can",
        "--faults",
        "drop=0.1",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("needs --runtime controller"), "{stderr}");

    // Frame faults on the bus: injected, dropped by the ECU's checks, reported by reason.
    let out = dir.path().join("crc");
    let (json, _) = run(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "2",
        "--runtime",
        "can",
        "--frame-faults",
        "crc=0.05",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(json["car"]["frame_faults"], "crc=0.05");
    let bus = &json["car"]["bus"];
    let injected = bus["injected"]["crc"].as_u64().unwrap();
    assert!(injected > 10, "{bus}");
    assert_eq!(
        bus["dropped_by_reason"]["wrong_crc"].as_u64(),
        Some(injected),
        "{bus}"
    );
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "1500,1500",
        "--events",
        "1",
        "--frame-faults",
        "crc=0.05",
        "--out",
        dir.path().join("y").to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("needs --runtime can"), "{stderr}");
}

/// `--only`: the pairs named run on the seeds of their places in `--loads`, so their rows
/// are the whole run's, event for event; a pair not among `--loads` is refused before any
/// output exists.
#[test]
fn only_reruns_some_rows_of_a_larger_evaluation_event_for_event() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, part) = (dir.path().join("whole"), dir.path().join("part"));
    let eval = |out: &std::path::Path, only: &[&str]| {
        let mut args = vec![
            "eval",
            "--policy",
            "random",
            "--loads",
            "500,500;2000,2000",
            "--events",
            "3",
            "--seed",
            "5",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(only);
        run(&args).0
    };
    eval(&whole, &[]);
    let json = eval(&part, &["--only", "2000,2000"]);
    let loads = json["loads"].as_array().unwrap();
    assert_eq!(loads.len(), 1, "{json}");
    assert_eq!(loads[0]["load"]["mixed_veh_per_h"], 2000);
    assert!(json.get("unfinished_loads").is_none(), "{json}");
    assert_eq!(json["seeds_from_loads"].as_array().unwrap().len(), 2);
    let rows = |out: &std::path::Path| -> Vec<String> {
        let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
        events
            .lines()
            .skip(1)
            .filter(|l| l.starts_with("2000,2000,"))
            .map(str::to_owned)
            .collect()
    };
    let expected = rows(&whole);
    assert_eq!(expected.len(), 3);
    assert_eq!(rows(&part), expected);
    // Without `--only` the same pair alone, first in `--loads`, runs on another seed.
    let alone = dir.path().join("alone");
    run(&[
        "eval",
        "--policy",
        "random",
        "--loads",
        "2000,2000",
        "--events",
        "3",
        "--seed",
        "5",
        "--out",
        alone.to_str().unwrap(),
    ]);
    assert_ne!(rows(&alone), expected);

    let refused = dir.path().join("refused");
    let (code, _, stderr) = run_failing(&[
        "eval",
        "--policy",
        "random",
        "--loads",
        "500,500",
        "--events",
        "1",
        "--only",
        "1000,1000",
        "--out",
        refused.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("not among --loads"), "{stderr}");
    assert!(!refused.exists());
}

fn run_failing(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn bad_arguments_are_a_usage_error_with_a_json_line_when_asked() {
    let (code, stdout, stderr) = run_failing(&["eval", "--policy", "nonsense", "--json"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("nonsense"), "{stderr}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(
        last["error"].as_str().unwrap().contains("nonsense"),
        "{last}"
    );

    // Without --json: clap's message only, nothing on stdout.
    let (code, stdout, _) = run_failing(&["eval", "--policy", "nonsense"]);
    assert_eq!((code, stdout.as_str()), (2, ""));
}

#[test]
fn a_log_filter_that_does_not_parse_is_named_not_replaced() {
    let (code, stdout, stderr) = run_failing(&[
        "--log",
        "train=loudest",
        "eval",
        "--policy",
        "scripted",
        "--loads",
        "500,500",
        "--events",
        "1",
        "--json",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--log \"train=loudest\" is not a log filter"),
        "{stderr}"
    );
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(
        last["error"].as_str().unwrap().contains("train=loudest"),
        "{last}"
    );
}

/// `train eval` logs only warnings by default, so its table is not broken up by log lines
/// (scripts/run.sh prints two of them); RUST_LOG still brings the progress lines back.
#[test]
fn eval_logs_warnings_only_unless_asked() {
    let dir = tempfile::tempdir().unwrap();
    let eval = |out: &str, rust_log: Option<&str>| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_train"));
        command.args([
            "eval",
            "--policy",
            "scripted",
            "--loads",
            "1500,1500",
            "--events",
            "1",
            "--out",
        ]);
        command.arg(dir.path().join(out));
        match rust_log {
            Some(filter) => command.env("RUST_LOG", filter),
            None => command.env_remove("RUST_LOG"),
        };
        let output = command.output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "{stderr}");
        (String::from_utf8_lossy(&output.stdout).into_owned(), stderr)
    };
    let (stdout, stderr) = eval("quiet", None);
    assert!(stdout.contains("| (1500, 1500) | 1 |"), "{stdout}");
    assert!(!stderr.contains("INFO"), "{stderr}");
    let (_, stderr) = eval("loud", Some("info"));
    assert!(
        stderr.contains("INFO") && stderr.contains("load pair done"),
        "{stderr}"
    );
}

/// A bad `--out` is refused before any simulation runs, naming the path.
#[test]
fn a_bad_output_folder_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = file.to_string_lossy().into_owned();
    // `--log info`: a load pair that ran would log "load pair done".
    let (code, _, stderr) = run_failing(&[
        "--log", "info", "eval", "--policy", "scripted", "--loads", "500,500", "--events", "5",
        "--out", &out,
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("a-file") && stderr.contains("not a folder"),
        "{stderr}"
    );
    assert!(!stderr.contains("load pair done"), "{stderr}");
    // A runtime failure under --json ends with the JSON error line, exit status 1.
    let (code, stdout, _) = run_failing(&[
        "eval", "--policy", "scripted", "--loads", "500,500", "--events", "5", "--out", &out,
        "--json",
    ]);
    assert_eq!(code, 1);
    let line: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let error = line["error"].as_str().unwrap();
    assert!(
        error.contains("a-file") && error.contains("not a folder"),
        "{error}"
    );
}

/// SIGINT stops an evaluation cleanly: the load pairs finished before it are in the
/// output folder (written as each finished), the report lists the rest as unfinished,
/// the exit code is 130, and no SUMO or staging folder is left behind.
#[cfg(target_os = "linux")]
#[test]
fn an_interrupted_evaluation_keeps_the_finished_load_pairs() {
    use rustix::process::{kill_process, Pid, Signal};
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let child = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["eval", "--policy", "scripted", "--events", "40"])
        .args(["--loads", "2000,2000;1500,1500;1000,1000;500,500"])
        .arg("--out")
        .arg(&out)
        .env_remove("RUST_LOG")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let summary = out.join("summary.json");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !summary.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        summary.exists(),
        "the first load pair was not saved in time"
    );
    // The next pair's SUMO starts a moment after the first pair is saved.
    let mut sumos = children_of(child.id());
    while sumos.is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
        sumos = children_of(child.id());
    }
    assert!(!sumos.is_empty(), "no SUMO running at the signal");
    let pid = Pid::from_raw(child.id() as i32).unwrap();
    kill_process(pid, Signal::INT).unwrap();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let done = json["loads"].as_array().unwrap().len();
    let unfinished = json["unfinished_loads"].as_array().map_or(0, Vec::len);
    assert!((1..4).contains(&done), "{json}");
    assert_eq!(done + unfinished, 4, "{json}");
    assert_eq!(json["loads"][0]["load"]["mixed_veh_per_h"], 2000);
    assert!(
        stderr.contains(&format!("interrupted: {done} of 4 load pairs")),
        "{stderr}"
    );
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    assert_eq!(events.lines().count(), 1 + 40 * done, "{events}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        [std::ffi::OsString::from("eval")],
        "a staging folder was left"
    );
    // The SUMOs running at the signal died with the run.
    for sumo in sumos {
        assert!(
            !std::path::Path::new(&format!("/proc/{sumo}")).exists(),
            "SUMO {sumo} outlived the interrupted run"
        );
    }
}

/// The processes whose parent is `parent`.
#[cfg(target_os = "linux")]
fn children_of(parent: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let pid: u32 = e.file_name().to_str()?.parse().ok()?;
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            let ppid: u32 = stat
                .rsplit_once(')')?
                .1
                .split_whitespace()
                .nth(1)?
                .parse()
                .ok()?;
            (ppid == parent).then_some(pid)
        })
        .collect()
}

/// `--gui` without a display is refused before anything runs, naming DISPLAY; on a
/// virtual display (xvfb-run, where installed) the first of two environments runs in
/// sumo-gui, takes its screenshot, and the events are those of the same run headless.
#[test]
fn an_eval_with_gui_is_the_headless_eval_and_needs_a_display() {
    let dir = tempfile::tempdir().unwrap();
    let eval = |name: &str| dir.path().join(name).to_str().unwrap().to_owned();
    let args = |out: &str| -> Vec<String> {
        [
            "eval",
            "--policy",
            "scripted",
            "--loads",
            "1000,1000",
            "--events",
            "3",
            "--envs",
            "2",
            "--out",
            out,
        ]
        .map(str::to_owned)
        .to_vec()
    };
    let gui_args = |out: &str, shot: &str| -> Vec<String> {
        let mut a = args(out);
        a.extend(
            [
                "--gui",
                "--gui-delay-ms",
                "0",
                "--gui-screenshot",
                shot,
                "--gui-screenshot-after",
                "3",
            ]
            .map(str::to_owned),
        );
        a
    };
    let shot = eval("join.png");
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(gui_args(&eval("no-display"), &shot))
        .env_remove("DISPLAY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("DISPLAY is not set"), "{stderr}");
    assert!(
        !dir.path().join("no-display").exists(),
        "refused before anything ran"
    );

    let windowed = Command::new("xvfb-run")
        .args([
            "-a",
            "-s",
            "-screen 0 1280x1024x24",
            env!("CARGO_BIN_EXE_train"),
        ])
        .args(gui_args(&eval("gui"), &shot))
        .output();
    let Ok(windowed) = windowed else {
        eprintln!("skipping the sumo-gui run: xvfb-run is not installed (Debian packages xvfb, xauth, libgl1-mesa-dri)");
        return;
    };
    assert!(
        windowed.status.success(),
        "{}",
        String::from_utf8_lossy(&windowed.stderr)
    );
    let png = std::fs::read(&shot).expect("the screenshot");
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 1000,
        "{} bytes",
        png.len()
    );
    run(&args(&eval("headless"))
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    let events =
        |name: &str| std::fs::read_to_string(dir.path().join(name).join("events.csv")).unwrap();
    assert_eq!(events("gui"), events("headless"));
}

/// Every shipped scenario runs through `train eval --scenario` (what `scripts/run.sh
/// --scenario` passes on), and its summary records the scenario it ran; a wrong file is
/// refused before anything runs, naming the key.
#[test]
fn every_shipped_scenario_runs_and_is_recorded() {
    let scenarios = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut ran = 0;
    for entry in std::fs::read_dir(&scenarios).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("eval");
        let (json, _) = run(&[
            "eval",
            "--policy",
            "scripted",
            "--loads",
            "1000,1000",
            "--events",
            "1",
            "--scenario",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(json["scenario"]["name"], stem);
        let expected = sim_bridge::scenario::ScenarioFile::read(&path).unwrap();
        let recorded: sim_bridge::scenario::ScenarioConfig =
            serde_json::from_value(json["scenario"]["config"].clone()).unwrap();
        assert_eq!(recorded, expected.config, "{stem}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["scenario"]["name"], stem);
        assert_eq!(json["loads"][0]["counts"]["collision"], 0, "{stem}");
        ran += 1;
    }
    assert!(ran >= 5);

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[hdv]\ncar_folowing = \"krauss\"\n").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["eval", "--policy", "scripted", "--loads", "1000,1000"])
        .args(["--events", "1", "--scenario", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("unknown field `car_folowing`"), "{stderr}");
    // A scenario whose road cannot carry a pair asked for: refused, naming the pair.
    std::fs::write(&bad, "mixed_lane_speed_mps = 5.0\n").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["eval", "--policy", "scripted", "--loads", "2000,2000"])
        .args(["--events", "1", "--scenario", bad.to_str().unwrap()])
        .args(["--out", dir.path().join("e").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("load pair (2000, 2000) in scenario bad"),
        "{stderr}"
    );
}

/// `train generalise`: every policy in every cell of the grid, a report row each; a second
/// run finds the cells done and runs nothing again; a bad axis is refused by name.
#[test]
fn generalise_runs_a_grid_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid");
    let args = [
        "generalise",
        "--policy",
        "scripted",
        "--axis",
        "mixed_cav_share=0.25,0.75",
        "--axis",
        "hdv.car_following=idm,krauss",
        "--loads",
        "1000,1000",
        "--events",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let (json, stdout) = run(&args);
    assert!(json["png"]
        .as_str()
        .unwrap()
        .ends_with("generalisation.png"));
    let csv = std::fs::read_to_string(out.join("report/generalisation.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(
        stdout.contains("| scripted | 0.75 | krauss | 1 |"),
        "{stdout}"
    );
    let cell = out.join("cells/mixed_cav_share=0.75_hdv.car_following=krauss");
    let scenario = sim_bridge::scenario::ScenarioFile::read(&cell.join("scenario.toml")).unwrap();
    assert_eq!(scenario.config.mixed_cav_share, 0.75);
    let summary = cell.join("scripted/summary.json");
    let recorded: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(
        recorded["shield"]["braking"], "lagged",
        "the default: {recorded}"
    );
    assert_eq!(recorded["release_guard_s"], 10.0, "the default: {recorded}");
    let written = std::fs::metadata(&summary).unwrap().modified().unwrap();
    run(&args);
    assert_eq!(
        std::fs::metadata(&summary).unwrap().modified().unwrap(),
        written,
        "a finished cell ran again"
    );
    // Another braking model is another evaluation: the cell runs again, and says so.
    let mut immediate: Vec<&str> = args.to_vec();
    immediate[4] = "mixed_cav_share=0.25";
    immediate[6] = "hdv.car_following=idm";
    immediate.extend(["--shield-braking", "immediate"]);
    run(&immediate);
    let cell = out.join("cells/mixed_cav_share=0.25_hdv.car_following=idm/scripted/summary.json");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cell).unwrap()).unwrap();
    assert_eq!(summary["shield"]["braking"], "immediate", "{summary}");
    // So is another world: the paper's, without the release guard.
    let mut unguarded: Vec<&str> = args.to_vec();
    unguarded[4] = "mixed_cav_share=0.75";
    unguarded[6] = "hdv.car_following=krauss";
    unguarded.extend(["--release-guard", "0"]);
    let summary =
        out.join("cells/mixed_cav_share=0.75_hdv.car_following=krauss/scripted/summary.json");
    run(&unguarded);
    let recorded: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(recorded["release_guard_s"], 0.0, "{recorded}");
    let figure = std::fs::read_to_string(out.join("report/generalisation.svg")).unwrap();
    assert!(figure.contains("release guard 0 s"), "the figure's title");

    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["generalise", "--policy", "scripted", "--events", "1"])
        .args(["--axis", "hdv.car_folowing=idm"])
        .args(["--out", dir.path().join("bad").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("no scenario field `hdv.car_folowing`"),
        "{stderr}"
    );
}
