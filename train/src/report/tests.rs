use super::render::*;
use super::summary::*;
use super::*;
use join_env::FailureReason;
use sim_bridge::scenario::LoadPair;

fn record(
    load: (u32, u32),
    outcome: OutcomeKind,
    steps: u32,
    distance: Option<f64>,
) -> EventRecord {
    EventRecord {
        load: LoadPair::new(load.0, load.1),
        outcome,
        decision_steps: steps,
        join_distance_m: distance,
        failure_reason: (outcome == OutcomeKind::Failure).then_some(FailureReason::Timeout),
        veto: (outcome == OutcomeKind::Abandoned).then(|| "keep-lane TTC to pm".to_string()),
        maneuver: None,
        origin: None,
    }
}

fn sample() -> Vec<EventRecord> {
    vec![
        record((1000, 500), OutcomeKind::Success, 10, Some(12.0)),
        record((500, 2000), OutcomeKind::Success, 4, Some(10.0)),
        record((500, 2000), OutcomeKind::Success, 6, Some(14.0)),
        record((500, 2000), OutcomeKind::Failure, 60, None),
        record((500, 2000), OutcomeKind::Collision, 2, None),
        record((500, 2000), OutcomeKind::Interrupted, 30, None),
    ]
}

#[test]
fn veto_reasons_are_counted_most_frequent_first() {
    let mut records = sample();
    for reason in [
        "lane-change gap to pp",
        "lane-change TTC to fp",
        "lane-change gap to pp",
    ] {
        records.push(EventRecord {
            veto: Some(reason.to_string()),
            ..record((500, 2000), OutcomeKind::Abandoned, 1, None)
        });
    }
    let summaries = summarize(&records);
    assert_eq!(
        summaries[0].veto_reasons.get("lane-change gap to pp"),
        Some(&2)
    );
    let table = summary_markdown(&summaries);
    assert!(
        table.contains("| lane-change gap to pp 2, lane-change TTC to fp 1 |"),
        "{table}"
    );
}

#[test]
fn failure_reasons_and_world_health_are_in_every_output() {
    let mut records = sample();
    records.push(EventRecord {
        failure_reason: Some(FailureReason::BehindOtherVehicle),
        ..record((500, 2000), OutcomeKind::Failure, 3, None)
    });
    let mut summaries = summarize(&records);
    assert_eq!(summaries[0].failure_reasons.timeout, 1);
    assert_eq!(summaries[0].failure_reasons.behind_other, 1);
    assert_eq!(summaries[1].failure_reasons, FailureCounts::default());
    summaries[0].world = WorldHealth {
        other_collisions: 3,
        refused_commands: 4,
        sumo_error_lines: 5,
        joiner_overspeed_max_mps: 0.25,
        ..WorldHealth::default()
    };
    let table = summary_markdown(&summaries);
    let row = table.lines().nth(2).unwrap();
    assert!(
        row.ends_with("| behind-other 1, timeout 1 | - | 3 | 4 | 5 | 0.250 |"),
        "{row}"
    );
    assert!(table
        .lines()
        .nth(3)
        .unwrap()
        .ends_with("| - | - | 0 | 0 | 0 | 0.000 |"));
    let csv = summary_csv(&summaries).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains(
            "failure_behind_other,failure_ahead_of_target,failure_joiner_left,failure_target_lost,\
         failure_timeout,failure_gap_not_closed,other_collisions,refused_commands,sumo_error_lines,\
         joiner_overspeed_max_mps,veto_reasons,"
        ),
        "{header}"
    );
    assert!(csv
        .lines()
        .nth(1)
        .unwrap()
        .contains(",1,0,0,0,1,0,3,4,5,0.25,-,"));
    let events = events_csv(&records).unwrap();
    assert!(events
        .lines()
        .next()
        .unwrap()
        .contains(",failure_reason,veto,landed,"));
    assert_eq!(
        events.lines().last(),
        Some("500,2000,failure,3,,behind-other,,false,,,,,,,,,,,,")
    );
}

#[test]
fn wilson_interval_by_hand() {
    // 98 of 100: centre (0.98 + 1.9208 / 100) / 1.038416 = 0.962241, half-width
    // 1.96 sqrt(0.000196 + 0.00009604) / 1.038416 = 0.032256.
    let (lo, hi) = wilson(98, 100, 1.96).unwrap();
    assert!(
        (lo - 0.929985).abs() < 1e-5 && (hi - 0.994497).abs() < 1e-5,
        "{lo} {hi}"
    );
    // 0 of 50: [0, z^2 / (n + z^2)] = [0, 0.071348].
    let (lo, hi) = wilson(0, 50, 1.96).unwrap();
    assert_eq!(lo, 0.0);
    assert!((hi - 3.8416 / 53.8416).abs() < 1e-9);
    assert_eq!(wilson(0, 0, 1.96), None);
    let table = card_table(&summarize(&sample()));
    assert!(table.contains("| (500, 2000) | 4 | 50.0 % ["), "{table}");
    assert!(
        table
            .lines()
            .last()
            .unwrap()
            .starts_with("| all | 5 | 60.0 % ["),
        "{table}"
    );
}

#[test]
fn stats_are_mean_and_sample_std() {
    let s = Stats::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
    assert_eq!(s.count, 8);
    assert_eq!(s.mean, Some(5.0));
    // Sum of squares 32, over n - 1 = 7.
    assert!((s.std.unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
    assert_eq!(Stats::of(&[3.0]).std, None);
    assert_eq!(Stats::of(&[3.0]).mean, Some(3.0));
    assert_eq!(Stats::of(&[]).mean, None);
}

#[test]
fn summaries_group_by_load_and_rates_add_up() {
    let summaries = summarize(&sample());
    assert_eq!(summaries.len(), 2);
    // Sorted by load pair: (500, 2000) before (1000, 500).
    let heavy = &summaries[0];
    assert_eq!(heavy.load, LoadPair::new(500, 2000));
    assert_eq!(heavy.counts.finished(), 4);
    assert_eq!(heavy.counts.interrupted, 1);
    assert_eq!(heavy.rate(OutcomeKind::Interrupted), None);
    assert_eq!(heavy.rate(OutcomeKind::Success), Some(0.5));
    assert_eq!(heavy.rate(OutcomeKind::Failure), Some(0.25));
    assert_eq!(heavy.rate(OutcomeKind::Collision), Some(0.25));
    assert_eq!(heavy.rate(OutcomeKind::Abandoned), Some(0.0));
    let total: f64 = OutcomeKind::FINISHED
        .iter()
        .map(|&k| heavy.rate(k).unwrap())
        .sum();
    assert!((total - 1.0).abs() < 1e-12);
    // Steps over the finished events: (4 + 6 + 60 + 2) / 4 = 18.
    assert_eq!(heavy.decision_steps.mean, Some(18.0));
    // Distances over successes only: 10 and 14 -> mean 12, std sqrt(8).
    assert_eq!(heavy.join_distance_m.count, 2);
    assert_eq!(heavy.join_distance_m.mean, Some(12.0));
    assert!((heavy.join_distance_m.std.unwrap() - 8f64.sqrt()).abs() < 1e-12);
    let light = &summaries[1];
    assert_eq!(light.counts.success, 1);
    assert_eq!(light.join_distance_m.std, None);
}

#[test]
fn no_events_give_no_rates() {
    assert!(summarize(&[]).is_empty());
    assert_eq!(OutcomeCounts::default().rate(OutcomeKind::Success), None);
}

#[test]
fn csv_has_one_row_per_load_and_empty_missing_values() {
    let csv = summary_csv(&summarize(&sample())).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].starts_with("load_mixed_veh_per_h,load_platoon_veh_per_h,events,success,"));
    assert!(lines[1].starts_with("500,2000,4,2,1,1,0,0,1,0.5,0.25,0.25,0.0,0.0,18.0,"));
    // One success: join distance mean 12, no std.
    assert!(lines[2].contains(",12.0,,0,"), "{}", lines[2]);
    let mut records = sample();
    records[0].origin = Some(EventOrigin {
        env: 1,
        event: 7,
        joiner: "cav.587".into(),
        ended_at_s: 2456.8,
    });
    let events = events_csv(&records).unwrap();
    assert!(
        events
            .lines()
            .next()
            .unwrap()
            .ends_with(",env,event,joiner,ended_at_s"),
        "{events}"
    );
    assert_eq!(
        events.lines().nth(4),
        Some("500,2000,failure,60,,timeout,,false,,,,,,,,,,,,")
    );
    assert!(
        events
            .lines()
            .nth(1)
            .unwrap()
            .ends_with(",1,7,cav.587,2456.8"),
        "{events}"
    );
}

#[test]
fn markdown_table_shows_percentages_and_mean_std() {
    let table = summary_markdown(&summarize(&sample()));
    let rows: Vec<&str> = table.lines().collect();
    // The outcome table, a blank line, the maneuver table.
    assert_eq!(rows.len(), 9);
    assert_eq!(
        rows[2],
        "| (500, 2000) | 4 | 50.0 % | 25.0 % | 25.0 % | 0.0 % | 0.0 % | 18.0 ± 28.0 | 12.00 ± 2.83 | 1 | timeout 1 | - | 0 | 0 | 0 | 0.000 |"
    );
}

#[test]
fn outputs_are_written_atomically_and_replace_old_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let records = sample();
    let summaries = summarize(&records);
    let out = OutputDir::prepare(&out).unwrap();
    let collisions = [collision_record()];
    let decisions = [decision_record()];
    let rows = EvalRows {
        events: &records,
        collisions: &collisions,
        decisions: Some(&decisions),
    };
    let outputs = write_eval_outputs(&out, rows, &summaries, &summaries, "test").unwrap();
    let csv = std::fs::read_to_string(outputs.decisions_csv.as_ref().unwrap()).unwrap();
    assert_eq!(
        csv,
        "load_mixed_veh_per_h,load_platoon_veh_per_h,env,event,decision,sim_time_s,requested,\
         applied,shield_rule,shield_vehicle,shield_measured,shield_required,reward,outcome\n\
         1500,2000,1,3,12,418.5,ChangeLane,Hold,lane-change DRAC,fp,4.25,3.0,-1.5,\n"
    );
    let csv = std::fs::read_to_string(&outputs.collisions_csv).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "load_mixed_veh_per_h,load_platoon_veh_per_h,env,time_s,collider,victim,\
             collider_speed_mps,victim_speed_mps,lane,pos_m,place,event_joiner,event_outcome"
        )
    );
    assert_eq!(
        lines.next(),
        Some("1500,2000,1,412.5,cav.7,hdv.31,9.25,0.5,mixed_0,1830.0,after,cav.7,success")
    );
    assert_eq!(lines.next(), None);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&outputs.summary_json).unwrap()).unwrap();
    assert_eq!(json[0]["counts"]["success"], 2);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(&outputs.summary_json)
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o044, 0o044, "readable by others: {mode:o}");
    }
    let svg = std::fs::read_to_string(&outputs.plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("(500, 2000)") && svg.contains("collision"));
    // Second write replaces, and no temporary files are left behind.
    // Without decisions asked for, the set has no decisions.csv.
    let rows = EvalRows {
        events: &records[..1],
        collisions: &[],
        decisions: None,
    };
    write_eval_outputs(&out, rows, &summarize(&records[..1]), &(), "test").unwrap();
    assert_eq!(
        std::fs::read_to_string(&outputs.summary_json).unwrap(),
        "null\n"
    );
    // No collision: the header alone, so "none" reads apart from "not written".
    let csv = std::fs::read_to_string(&outputs.collisions_csv).unwrap();
    assert_eq!(csv.lines().count(), 1);
    assert!(csv.starts_with("load_mixed_veh_per_h,"), "{csv}");
    let mut names: Vec<String> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "collisions.csv",
            "events.csv",
            "rates.png",
            "rates.svg",
            "summary.csv",
            "summary.json",
            "summary.md"
        ]
    );
}

/// A lane change the substitute shield turned into holding the speed: the platoon-lane
/// follower would have needed 4.25 m/s².
fn decision_record() -> DecisionRecord {
    use controller::shield::{Rule, Verdict};
    DecisionRecord {
        load: LoadPair::new(1500, 2000),
        env: 1,
        event: 3,
        decision: 12,
        sim_time_s: 418.5,
        requested: controller::Action::ChangeLane,
        applied: Some(controller::Action::Hold),
        verdict: Some(Verdict {
            rule: Rule::LaneChangeDrac,
            vehicle: Some(controller::Role::FollowerPlatoon),
            measured: 4.25,
            required: 3.0,
        }),
        reward: -1.5,
        outcome: None,
    }
}

/// A mixed-lane ex-joiner running into a human driver 10 s after its join.
fn collision_record() -> CollisionRecord {
    CollisionRecord {
        load: LoadPair::new(1500, 2000),
        env: 1,
        placed: join_env::PlacedCollision {
            collision: sim_bridge::collision_log::LoggedCollision {
                time_s: 412.5,
                collider: "cav.7".into(),
                victim: "hdv.31".into(),
                collider_speed: 9.25,
                victim_speed: 0.5,
                lane: "mixed_0".into(),
                pos: 1830.0,
            },
            place: join_env::CollisionPlace {
                after: true,
                event_joiner: Some("cav.7".into()),
                event_outcome: Some(join_env::Outcome::Success {
                    join_distance: 20.0,
                }),
                ..join_env::CollisionPlace::default()
            },
        },
    }
}

/// Each place has its word, the joiner's own first.
#[test]
fn collision_places_have_one_word_each() {
    use super::collisions::place_name;
    let place = |joiner, near, after| join_env::CollisionPlace {
        joiner,
        near,
        after,
        ..join_env::CollisionPlace::default()
    };
    let words: Vec<_> = [
        place(true, false, true),
        place(false, true, true),
        place(false, true, false),
        place(false, false, true),
        place(false, false, false),
    ]
    .iter()
    .map(place_name)
    .collect();
    assert_eq!(words, ["joiner", "near+after", "near", "after", "away"]);
}

/// The nearest-rank spread by hand: median, 5th and 95th percentiles, maximum.
#[test]
fn spreads_by_nearest_rank() {
    let values: Vec<f64> = (1..=20).map(f64::from).collect();
    let s = Spread::of(&values);
    assert_eq!(
        (s.count, s.median, s.p5, s.p95, s.max),
        (20, Some(10.0), Some(1.0), Some(19.0), Some(20.0))
    );
    let one = Spread::of(&[3.5, f64::NAN]);
    assert_eq!(
        (one.count, one.median, one.p5, one.max),
        (1, Some(3.5), Some(3.5), Some(3.5))
    );
    assert_eq!(Spread::of(&[]), Spread::default());
}

/// Landings count as the paper's successes whatever came after; landing speeds, their
/// deficit, the follower's DRAC and the time to platooning come from the landed and the
/// completed events; collisions near the maneuver add up; all of it in the tables.
#[test]
fn the_whole_maneuver_is_in_the_summary_and_the_tables() {
    use join_env::{LandingFacts, ManeuverFacts};
    let landed = |speed: f32, drac: f32, near: u32, ended: f64| ManeuverFacts {
        started_s: 100.0,
        ended_s: ended,
        landing: Some(LandingFacts {
            join_distance_m: 12.0,
            speed_mps: speed,
            platoon_lane_speed_mps: Some(30.0),
            time_s: 110.0,
        }),
        follower_drac_max: drac,
        near_collisions: near,
        traffic_time_loss_s: f64::from(near) * 10.0,
        shield_substitutions: near + 1,
        lane_changes_refused: near,
    };
    let mut records = vec![
        record((500, 2000), OutcomeKind::Success, 4, Some(12.0)),
        record((500, 2000), OutcomeKind::Success, 5, Some(12.0)),
        record((500, 2000), OutcomeKind::Collision, 5, None),
        record((500, 2000), OutcomeKind::Failure, 9, None),
    ];
    records[0].maneuver = Some(landed(28.0, 0.5, 0, 130.0));
    records[1].maneuver = Some(landed(24.0, 1.5, 1, 140.0));
    // Rear-ended after the landing: a lane-change success, a collision of the maneuver.
    records[2].maneuver = Some(landed(10.0, 6.0, 0, 115.0));
    records[3].maneuver = Some(ManeuverFacts {
        started_s: 0.0,
        ended_s: 50.0,
        near_collisions: 2,
        shield_substitutions: 4,
        lane_changes_refused: 3,
        ..ManeuverFacts::default()
    });
    let summaries = summarize(&records);
    let m = summaries[0].maneuver;
    assert_eq!((m.landed, m.near_collisions), (3, 3));
    assert_eq!(summaries[0].lane_change_rate(), Some(0.75));
    assert_eq!(m.landing_speed_mps.median, Some(24.0));
    assert_eq!(m.landing_speed_mps.p5, Some(10.0));
    assert_eq!(m.landing_speed_deficit_mps.median, Some(6.0));
    assert_eq!(m.follower_drac_max.max, Some(6.0));
    assert_eq!(m.time_to_platoon_s.median, Some(30.0));
    assert_eq!(m.time_to_platoon_s.count, 2, "completed joins only");
    // The shield's substitutions add up over every finished event: 1 + 2 + 1 + 4.
    assert_eq!((m.shield_substitutions, m.lane_changes_refused), (8, 4));

    let table = summary_markdown(&summaries);
    assert!(
        table.contains("| completed joins | lane change (paper) |"),
        "{table}"
    );
    let row = table.lines().last().unwrap();
    assert!(
        row.starts_with("| (500, 2000) | 50.0 % | 75.0 % | 1 / 0 | 3 / 0 | 0 | 0 | 24.0 (10.0) | 6.0 | 6.00 (6.00) | 30.0 | 0 | 8 (4) |"),
        "{row}"
    );
    let card = card_table(&summaries);
    assert!(card.contains("| 75.0 % |"), "{card}");
    let events = events_csv(&records).unwrap();
    let header = events.lines().next().unwrap();
    assert!(header.ends_with("landed,landing_speed_mps,platoon_lane_speed_mps,follower_drac_max_mps2,near_collisions,duration_s,traffic_time_loss_s,shield_substitutions,lane_changes_refused,env,event,joiner,ended_at_s"), "{header}");
    assert!(
        events
            .lines()
            .nth(3)
            .unwrap()
            .contains(",true,10.0,30.0,6.0,0,15.0,0.0"),
        "{events}"
    );
    assert_eq!(
        csv_columns(&events, &["shield_substitutions", "lane_changes_refused"]),
        [["1", "0"], ["2", "1"], ["1", "0"], ["4", "3"]]
    );
    assert_eq!(m.traffic_time_loss_s.max, Some(10.0));
    assert_eq!(m.traffic_time_loss_s.count, 4, "every finished event");
    let csv = summary_csv(&summaries).unwrap();
    assert!(
        csv.lines().next().unwrap().contains(
            "lane_change_success,lane_change_success_rate,near_collisions,sumo_joiner_collisions"
        ),
        "{csv}"
    );
    assert_eq!(
        csv_columns(&csv, &["shield_substitutions", "lane_changes_refused"]),
        [["8", "4"]]
    );
}

/// The values of the columns `names` of a CSV without quoted commas, row by row.
fn csv_columns(csv: &str, names: &[&str]) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at: Vec<usize> = names
        .iter()
        .map(|name| header.iter().position(|h| h == name).unwrap())
        .collect();
    lines
        .map(|row| {
            let cells: Vec<&str> = row.split(',').collect();
            at.iter().map(|&i| cells[i].to_string()).collect()
        })
        .collect()
}

/// SUMO's SSM figures appear in the markdown and the CSV when the device ran, and are
/// blank (not zeros, which would read as no conflict) when it did not.
#[test]
fn the_ssm_figures_are_reported_only_when_the_device_ran() {
    let mut summaries = summarize(&sample());
    let without = summary_markdown(&summaries);
    assert!(!without.contains("SSM"), "{without}");
    const SSM: [&str; 4] = [
        "ssm_joiner_conflicts",
        "ssm_after_conflicts",
        "ssm_min_ttc_s",
        "ssm_max_drac_mps2",
    ];
    let columns = |summaries: &[LoadSummary]| csv_columns(&summary_csv(summaries).unwrap(), &SSM);
    assert_eq!(columns(&summaries)[0], ["", "", "", ""]);

    summaries[1].world.ssm = Some(join_env::ConflictCounts {
        joiner: 7,
        after: 2,
        min_ttc_s: Some(0.08),
        max_drac_mps2: 9.05,
    });
    summaries[0].world.ssm = Some(join_env::ConflictCounts::default());
    let with = summary_markdown(&summaries);
    let line = with
        .lines()
        .find(|l| l.starts_with(&format!("| {} | 7 |", summaries[1].load)))
        .unwrap_or_else(|| panic!("{with}"));
    assert_eq!(
        line,
        format!("| {} | 7 | 2 | 0.08 | 9.05 |", summaries[1].load)
    );
    assert!(
        with.contains(&format!("| {} | 0 | 0 | - | 0.00 |", summaries[0].load)),
        "{with}"
    );
    assert_eq!(columns(&summaries)[1], ["7", "2", "0.08", "9.05"]);
    // Over the load pairs: counts add up, the extremes are the extremes.
    let mut all = WorldHealth::default();
    for s in &summaries {
        all.add(&s.world);
    }
    let c = all.ssm.unwrap();
    assert_eq!((c.joiner, c.after, c.min_ttc_s), (7, 2, Some(0.08)));
}

/// The floor's takeovers appear when it ran (zero included), and nowhere when it did not.
#[test]
fn the_floor_takeovers_are_reported_only_when_the_floor_ran() {
    let mut summaries = summarize(&sample());
    assert!(!summary_markdown(&summaries).contains("the floor took over"));
    let column = |summaries: &[LoadSummary]| {
        csv_columns(&summary_csv(summaries).unwrap(), &["floor_takeovers"])
    };
    assert_eq!(column(&summaries)[0], [""]);
    summaries[0].world.floor_takeovers = Some(0);
    summaries[1].world.floor_takeovers = Some(12);
    let table = summary_markdown(&summaries);
    assert!(
        table.contains(&format!("| {} | 0 |\n", summaries[0].load)),
        "{table}"
    );
    assert!(
        table.contains(&format!("| {} | 12 |\n", summaries[1].load)),
        "{table}"
    );
    assert_eq!(column(&summaries)[..2], [["0"], ["12"]]);
    let mut all = WorldHealth::default();
    for s in &summaries {
        all.add(&s.world);
    }
    assert_eq!(all.floor_takeovers, Some(12));
}
