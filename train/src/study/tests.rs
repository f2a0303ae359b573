use std::path::Path;

use super::*;

fn study(text: &str) -> Result<Study, StudyError> {
    // Config paths resolve against the workspace's studies/ folder.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/test.toml");
    Study::parse(text, &path)
}

const MINIMAL: &str = r#"
seeds = [1, 2]
decision_steps = 1000
[evaluation]
loads = "500,500"
events_per_load = 5
seed = 9
[[evaluation.condition]]
name = "unshielded"
shield = "off"
[[variant]]
name = "ppo"
algo = "ppo"
[[variant]]
name = "dqn-no-ttc"
algo = "dqn"
config = "../configs/dqn.toml"
set.env.ttc_penalty = false
"#;

#[test]
fn the_plan_is_seed_major_with_each_trials_config() {
    let s = study(MINIMAL).unwrap();
    let plan: Vec<(String, u64)> = s
        .trials
        .iter()
        .map(|t| (t.variant.clone(), t.seed))
        .collect();
    assert_eq!(
        plan,
        [("ppo", 1), ("dqn-no-ttc", 1), ("ppo", 2), ("dqn-no-ttc", 2)]
            .map(|(v, s)| (v.to_string(), s))
    );
    for t in &s.trials {
        assert_eq!(t.config.decision_steps, 1000);
        assert_eq!(t.config.seed, t.seed);
    }
    let dqn = &s.trials[1];
    assert!(!dqn.config.env.ttc_penalty, "the variant's set applies");
    // The rest comes from configs/dqn.toml, not the defaults.
    assert_eq!(dqn.config.checkpoint_every, 50_000);
    assert!(s.trials[0].config.env.ttc_penalty);
    assert_eq!(dqn.folder(), Path::new("dqn-no-ttc/seed-1"));
}

#[test]
fn the_studys_set_comes_before_the_variants() {
    let text = MINIMAL.replace(
        "decision_steps = 1000",
        "decision_steps = 1000\nset.log_every = 100\nset.env.ttc_penalty = true",
    );
    let s = study(&text).unwrap();
    assert_eq!(s.trials[0].config.log_every, 100);
    assert!(s.trials[0].config.env.ttc_penalty);
    assert!(
        !s.trials[1].config.env.ttc_penalty,
        "the variant's own set wins"
    );
}

/// The paper's study at its budget, and its pilot at half of it: the same trials but for
/// the budget and DQN's exploration, which takes the same share of it.
#[test]
fn the_paper_study_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies");
    let half = Study::load(&dir.join("paper-half.toml")).unwrap();
    let s = Study::load(&dir.join("paper.toml")).unwrap();
    for (study, budget, exploration) in [(&s, 1_000_000, 600_000), (&half, 500_000, 300_000)] {
        assert!(study
            .trials
            .iter()
            .all(|t| t.config.decision_steps == budget));
        assert!(study
            .trials
            .iter()
            .filter(|t| t.variant.starts_with("dqn") || t.variant.starts_with("ddqn"))
            .all(|t| t.config.dqn.epsilon_decay_steps == exploration));
    }
    let names = |study: &Study| -> Vec<String> {
        study
            .trials
            .iter()
            .map(|t| t.folder().display().to_string())
            .collect()
    };
    assert_eq!(names(&s), names(&half));
    assert_ne!(s.results, half.results, "each keeps its own trials");
    assert_eq!(s.file.seeds.len(), 3);
    assert_eq!(s.trials.len(), 7 * 3);
    assert!(s.trials.iter().all(|t| t.config.evaluation.every == 0));
    let no_ttc = s
        .trials
        .iter()
        .filter(|t| !t.config.env.ttc_penalty)
        .count();
    assert_eq!(no_ttc, 3 * 3);
    let veto = s.trials.iter().find(|t| t.variant == "ppo-veto").unwrap();
    assert_eq!(veto.config.env.shield, "veto");
    let paper_shield = s
        .file
        .evaluation
        .conditions
        .iter()
        .find(|c| c.name == "paper-shield");
    let paper_shield = paper_shield.unwrap();
    assert!(paper_shield.applies_to("ppo-no-ttc") && !paper_shield.applies_to("ppo"));
    // Every condition evaluates in the paper's world, whatever `train eval`'s defaults.
    assert!(s
        .file
        .evaluation
        .conditions
        .iter()
        .all(|c| c.braking == "immediate" && c.release_guard_s == 0.0 && !c.mixed_cav_floor));
}

/// Every bad value is refused with its key named.
#[test]
fn bad_studies_are_refused_naming_the_key() {
    let cases: [(&str, &str, &str); 13] = [
        (
            "shield = \"off\"",
            "shield = \"off\"\nbraking = \"late\"",
            "evaluation.condition[0].braking",
        ),
        (
            "shield = \"off\"",
            "shield = \"veto\"\nrules = \"paper-ttc\"\nbraking = \"lagged\"",
            "evaluation.condition[0].braking",
        ),
        (
            "shield = \"off\"",
            "shield = \"off\"\nrelease_guard_s = -1.0",
            "evaluation.condition[0].release_guard_s",
        ),
        ("seeds = [1, 2]", "seeds = []", "seeds"),
        ("seeds = [1, 2]", "seeds = [1, 1]", "seeds"),
        (
            "decision_steps = 1000",
            "decision_steps = 0",
            "decision_steps",
        ),
        ("name = \"ppo\"", "name = \"PPO\"", "variant[0].name"),
        ("name = \"dqn-no-ttc\"", "name = \"ppo\"", "variant[1].name"),
        (
            "shield = \"off\"",
            "shield = \"on\"",
            "evaluation.condition[0].shield",
        ),
        ("loads = \"500,500\"", "loads = \"500\"", "evaluation.loads"),
        (
            "events_per_load = 5",
            "events_per_load = 0",
            "evaluation.events_per_load",
        ),
        (
            "set.env.ttc_penalty = false",
            "set.env.ttc_penaltie = false",
            "ttc_penaltie",
        ),
        ("seed = 9", "seed = 9\ncolour = 1", "colour"),
    ];
    for (from, to, key) in cases {
        assert!(MINIMAL.contains(from), "{from}");
        let err = study(&MINIMAL.replacen(from, to, 1))
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{to}: {err}");
    }
    let missing = MINIMAL.replace("config = \"../configs/dqn.toml\"", "config = \"nope.toml\"");
    let err = study(&missing).unwrap_err().to_string();
    assert!(err.contains("nope.toml"), "{err}");
    let unknown_variant = MINIMAL.replace(
        "shield = \"off\"",
        "shield = \"off\"\nvariants = [\"ddqn\"]",
    );
    let err = study(&unknown_variant).unwrap_err().to_string();
    assert!(err.contains("ddqn") && err.contains("variants"), "{err}");
}

#[test]
fn a_trials_state_follows_its_folder() {
    let s = study(MINIMAL).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let t = &s.trials[0];
    assert_eq!(state(&s, dir.path(), t), TrialState::New);
    let run = trial_dir(dir.path(), t).join("run/checkpoints");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("latest"), "step-500\n").unwrap();
    assert_eq!(state(&s, dir.path(), t), TrialState::Learning(500));
    std::fs::write(trial_dir(dir.path(), t).join("trained.json"), "{}").unwrap();
    assert_eq!(state(&s, dir.path(), t), TrialState::Trained);
    let eval = eval_dir(dir.path(), t, "unshielded");
    std::fs::create_dir_all(&eval).unwrap();
    std::fs::write(
        eval.join("summary.json"),
        r#"{"unfinished_loads": ["500,500"]}"#,
    )
    .unwrap();
    assert_eq!(state(&s, dir.path(), t), TrialState::Trained, "cut short");
    std::fs::write(eval.join("summary.json"), r#"{"unfinished_loads": []}"#).unwrap();
    assert_eq!(state(&s, dir.path(), t), TrialState::Done);
}

#[test]
fn the_results_folder_is_relative_to_the_study_file() {
    let s = study(&MINIMAL.replace(
        "decision_steps = 1000",
        "decision_steps = 1000\nresults = \"kept\"",
    ))
    .unwrap();
    let expected = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/kept");
    assert_eq!(s.results.as_deref(), Some(expected.as_path()));
    assert!(study(MINIMAL).unwrap().results.is_none());
    let empty = MINIMAL.replace(
        "decision_steps = 1000",
        "decision_steps = 1000\nresults = \"\"",
    );
    let e = study(&empty).unwrap_err().to_string();
    assert!(e.contains("`results`"), "{e}");
}

/// The report on a results folder written by hand: three learners with the penalty, two
/// seeds, two load pairs, PPO clearly ahead.
mod report_on_results {
    use super::*;
    use crate::learn::metrics::MetricsRow;

    const THREE: &str = r#"
seeds = [1, 2]
decision_steps = 1000
[evaluation]
loads = "500,500;500,2000"
events_per_load = 100
seed = 9
[[evaluation.condition]]
name = "unshielded"
shield = "off"
[[variant]]
name = "dqn"
algo = "dqn"
[[variant]]
name = "ddqn"
algo = "ddqn"
[[variant]]
name = "ppo"
algo = "ppo"
"#;

    fn row(step: u64, success: f64) -> MetricsRow {
        MetricsRow {
            decision_steps: step,
            events: step / 10,
            episodes: step / 100,
            success_rate: Some(success),
            failure_rate: Some(1.0 - success),
            collision_rate: Some(0.0),
            abandonment_rate: Some(0.0),
            episode_reward: None,
            decision_steps_per_event: Some(12.0),
            events_per_episode: Some(60.0),
            policy_loss: None,
            value_loss: None,
            entropy: None,
            epsilon: None,
            wall_s: step as f64,
            env_share: 0.9,
            learn_share: 0.1,
            copy_share: 0.0,
            steps_per_s: 100.0,
        }
    }

    /// Writes one finished trial of `study` into its results folder: `successes` of 100
    /// per load pair, the rest failures.
    fn trial(study: &Study, variant: &str, seed: u64, successes: u64) {
        let folder = Path::new(variant).join(format!("seed-{seed}"));
        let config = &study
            .trials
            .iter()
            .find(|t| t.folder() == folder)
            .expect("a trial of the study")
            .config;
        let dir = study.results.as_ref().unwrap().join("trials").join(folder);
        let eval = dir.join("eval/unshielded");
        std::fs::create_dir_all(&eval).unwrap();
        std::fs::write(
            dir.join("trained.json"),
            r#"{"wall_s": 3600.0, "decision_steps": 1000}"#,
        )
        .unwrap();
        std::fs::write(dir.join("learn.toml"), config.to_toml()).unwrap();
        std::fs::write(dir.join("policy-last.blob"), "").unwrap();
        let mut metrics = csv::Writer::from_writer(Vec::new());
        for (i, s) in [0.2, 0.6, 0.9].into_iter().enumerate() {
            metrics.serialize(row(100 * (i as u64 + 1), s)).unwrap();
        }
        std::fs::write(dir.join("metrics.csv"), metrics.into_inner().unwrap()).unwrap();
        let loads: Vec<serde_json::Value> = [(500, 500), (500, 2000)]
            .iter()
            .map(|&(m, p)| {
                serde_json::json!({
                    "load": {"mixed_veh_per_h": m, "platoon_veh_per_h": p},
                    "counts": {"success": successes, "failure": 100 - successes, "collision": 0,
                               "abandoned": 0, "fault": 0, "interrupted": 0},
                    "world": {"sumo_joiner_collisions": 0}
                })
            })
            .collect();
        // Seed 1 evaluated by a build that records its revision and wall time, seed 2 by
        // an older one.
        let mut summary = serde_json::json!({
            "loads": loads,
            "shield": {"mode": "off", "rules": "ttc"},
            "seed": 9, "events_per_load": 100, "envs": 2,
        });
        if seed == 1 {
            summary["source_revision"] = "0123abcd4567".into();
            summary["wall_s"] = 720.0.into();
        }
        std::fs::write(eval.join("summary.json"), summary.to_string()).unwrap();
        // DDQN's files are as written before the follower's DRAC was recorded. Of the
        // others' landings, the first `100 - successes` made the follower brake at 4 m/s².
        let drac = variant != "ddqn";
        let mut events = String::from(
            "load_mixed_veh_per_h,load_platoon_veh_per_h,outcome,decision_steps,join_distance_m,landing_speed_mps",
        );
        events.push_str(if drac {
            ",follower_drac_max_mps2\n"
        } else {
            "\n"
        });
        for (m, p) in [(500, 500), (500, 2000)] {
            for i in 0..100 {
                let outcome = if i < successes { "success" } else { "failure" };
                let distance = if i < successes { "15.0" } else { "" };
                events.push_str(&format!("{m},{p},{outcome},{},{distance},25.0", 10 + i % 7));
                if drac {
                    let landed = match i {
                        i if i < 100 - successes => ",4.0",
                        i if i < successes => ",1.0",
                        _ => ",",
                    };
                    events.push_str(landed);
                }
                events.push('\n');
            }
        }
        std::fs::write(eval.join("events.csv"), events).unwrap();
    }

    #[test]
    fn aggregates_claims_and_figures_come_from_the_finished_trials() {
        let tmp = tempfile::tempdir().unwrap();
        let results = tmp.path().join("results");
        let mut s = study(THREE).unwrap();
        s.results = Some(results.clone());
        for (variant, seed, successes) in [
            ("dqn", 1, 80),
            ("dqn", 2, 82),
            ("ddqn", 1, 85),
            ("ddqn", 2, 86),
            ("ppo", 1, 98),
        ] {
            trial(&s, variant, seed, successes);
        }
        let out = tmp.path().join("study");
        let data = report::StudyData::collect(&s, &out).unwrap();
        assert_eq!(data.trials.len(), 5);
        assert_eq!(data.missing, ["ppo/seed-2"]);
        let ppo = report::aggregate(
            &data,
            "ppo",
            "unshielded",
            crate::report::OutcomeKind::Success,
        );
        assert_eq!((ppo.seeds, ppo.iqm), (1, Some(0.98)));
        let dqn = report::aggregate(
            &data,
            "dqn",
            "unshielded",
            crate::report::OutcomeKind::Success,
        );
        assert!((dqn.mean.unwrap() - 0.81).abs() < 1e-12);
        assert!(dqn.mean_low.unwrap() >= 0.80 && dqn.mean_high.unwrap() <= 0.82);

        let dir = tmp.path().join("report");
        let written = report::write(&s, &out, &dir).unwrap();
        assert_eq!((written.trials, written.missing), (5, 1));
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains("5 of 6 trials trained"), "{md}");
        assert!(md.contains("**pending (1 of 2 seeds)**"), "{md}");
        assert!(
            md.contains(
                "Evaluated by source revision (evaluations): 0123abcd4567 (3), not recorded (2)."
            ),
            "{md}"
        );
        // Wall time: 5 learning runs of 1 h, 3 evaluations of 0.2 h that recorded theirs.
        assert!(
            md.contains("| dqn | dqn | yes | off | 2 of 2 | 1.00, 1.00 | 2.00 | 0.20 |"),
            "{md}"
        );
        assert!(
            md.contains("learning 5.0 h, their evaluations 0.6 h, together 5.6 h."),
            "{md}"
        );
        // DQN: 20 of 80 and 18 of 82 landings per pair with a hard brake (25 % and 22 %);
        // DDQN's files record no DRAC, so it has no row.
        let section = md
            .split("## The vehicle behind the landing")
            .nth(1)
            .and_then(|rest| rest.split("\n## ").next())
            .unwrap();
        let dqn_row = section.lines().find(|l| l.starts_with("| dqn |")).unwrap();
        assert!(
            dqn_row.starts_with("| dqn | 2 | 324 | 23.5 [22.0, 25.0] | 4.0 | 25.0"),
            "{dqn_row}"
        );
        assert!(
            section.contains("| ppo | 1 | 196 | 2.0 [2.0, 2.0] | 4.0 |"),
            "{section}"
        );
        assert!(!section.contains("| ddqn |"), "{section}");
        for name in [
            "learning-curves",
            "robustness",
            "decision-steps",
            "join-distance",
        ] {
            assert!(dir.join(format!("{name}.svg")).exists(), "{name}");
            assert!(dir.join(format!("{name}.png")).exists(), "{name}");
        }
        let curves = std::fs::read_to_string(dir.join("curves.csv")).unwrap();
        assert!(
            curves
                .lines()
                .any(|l| l.starts_with("ppo,success_rate,300,1,0.9")),
            "{curves}"
        );

        // Every seed in: PPO's interval lies above both others', the claim is reproduced.
        trial(&s, "ppo", 2, 99);
        report::write(&s, &out, &dir).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        let claim = md
            .lines()
            .find(|l| l.contains("PPO completes more joins than DQN and DDQN"))
            .unwrap();
        assert!(claim.ends_with("**reproduced**."), "{claim}");
        // Decision steps 10 + i % 7 for the i-th join: PPO's 98-99 joins per pair average
        // a little more than DQN's 80-82 and DDQN's 85-86, and no seed spreads it: the
        // intervals lie apart, however small the difference.
        let claim = md
            .lines()
            .find(|l| l.contains("PPO takes more decision steps"))
            .unwrap();
        assert!(
            claim.contains("PPO 13.0 [13.0, 13.0], dqn 12.9 [12.9, 12.9]")
                && claim.ends_with("**reproduced**."),
            "{claim}"
        );
        // Every join distance is 15 m: the intervals coincide.
        let claim = md
            .lines()
            .find(|l| l.contains("PPO joins farther behind"))
            .unwrap();
        assert!(
            claim.contains("PPO 15.0 [15.0, 15.0] m")
                && claim.ends_with("**not reproduced (the intervals overlap)**."),
            "{claim}"
        );
        assert!(
            md.contains("| ppo | dqn | 2 x 2 | 1.00 [1.00, 1.00] |"),
            "{md}"
        );
        // The paper's reversal rule: DQN ahead of PPO would read reversed.
        trial(&s, "ppo", 1, 50);
        std::fs::remove_dir_all(results.join("trials/ppo/seed-2")).unwrap();
        trial(&s, "ppo", 2, 52);
        report::write(&s, &out, &dir).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains("and DDQN** (paper: PPO about 98 %, the others lower). Ours, IQM over seeds x pairs without a shield: PPO 51.0 %, dqn 81.0 %, ddqn 85.5 %. **reversed**."), "{md}");
    }
}
