//! The generated scenario against the real netconvert and sumo (run as child processes).

mod traci_common;

use std::collections::HashMap;
use std::path::Path;

use sim_bridge::scenario::{
    hdv_kind_type, CarFollowing, HdvParams, LoadPair, PlatoonMemberId, Scenario, ScenarioConfig,
    EDGE_ID, HDV_FLOW_ID, HDV_TYPE, MIXED_CAV_INSERTION_TYPE, MIXED_CAV_TYPE, PLATOON_CAV_TYPE,
};
use sim_bridge::sumo;
use traci_common::elements;

const END_S: f64 = 300.0;

fn number(element: &HashMap<String, String>, name: &str) -> f64 {
    element[name].parse().unwrap()
}

struct Run {
    tripinfos: Vec<HashMap<String, String>>,
    fcd: Vec<HashMap<String, String>>,
    waiting: f64,
}

fn run_sumo(scenario: &Scenario) -> Run {
    let files = scenario.files();
    let out = |name: &str| files.dir.join(name);
    let sumo = sumo::find_sumo().unwrap();
    let output = sumo::command(&sumo)
        .arg("-c")
        .arg(&files.sumocfg)
        .args(["--end", &END_S.to_string()])
        .arg("--tripinfo-output")
        .arg(out("tripinfo.xml"))
        .args(["--tripinfo-output.write-unfinished", "true"])
        .arg("--fcd-output")
        .arg(out("fcd.xml"))
        .args(["--device.fcd.period", "1"])
        .arg("--statistic-output")
        .arg(out("statistics.xml"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "sumo failed: {stderr}");
    // Warnings (emergency braking, collisions of uncontrolled CC vehicles) are expected;
    // errors are not.
    assert!(
        !stderr.lines().any(|line| line.contains("Error")),
        "sumo reported errors: {stderr}"
    );
    let read = |name: &str| std::fs::read_to_string(out(name)).unwrap();
    let statistics = read("statistics.xml");
    let vehicles = elements(&statistics, "vehicles");
    Run {
        tripinfos: elements(&read("tripinfo.xml"), "tripinfo"),
        fcd: elements(&read("fcd.xml"), "vehicle"),
        waiting: number(&vehicles[0], "waiting"),
    }
}

fn check_load(load: LoadPair) {
    let config = ScenarioConfig {
        load,
        seed: 11,
        ..ScenarioConfig::default()
    };
    let scenario = Scenario::generate(&config).unwrap();
    let run = run_sumo(&scenario);

    // Platoon lane: every planned vehicle that was due well before the end departed, on
    // lane 1, at its planned position; nothing else departed there.
    let planned: Vec<_> = scenario
        .files()
        .platoons
        .iter()
        .filter(|p| p.depart_s <= END_S - 10.0)
        .flat_map(|p| {
            (0..p.size).map(move |position| {
                PlatoonMemberId {
                    platoon: p.index,
                    position,
                }
                .vehicle_id()
            })
        })
        .collect();
    let by_id: HashMap<&str, &HashMap<String, String>> = run
        .tripinfos
        .iter()
        .map(|t| (t["id"].as_str(), t))
        .collect();
    for id in &planned {
        let trip = by_id
            .get(id.as_str())
            .unwrap_or_else(|| panic!("{id} never departed"));
        assert_eq!(trip["departLane"], format!("{EDGE_ID}_1"), "{id}");
        assert_eq!(trip["vType"], PLATOON_CAV_TYPE);
        let slot = PlatoonMemberId::from_vehicle_id(id).unwrap();
        let expected_pos = 31.0 - 9.0 * f64::from(slot.position);
        assert!(
            (number(trip, "departPos") - expected_pos).abs() < 0.01,
            "{id}"
        );
    }
    let platoon_vehicles = run
        .tripinfos
        .iter()
        .filter(|t| t["departLane"] == format!("{EDGE_ID}_1"))
        .count();
    assert!(platoon_vehicles >= planned.len());
    assert!(run
        .tripinfos
        .iter()
        .filter(|t| t["departLane"] == format!("{EDGE_ID}_1"))
        .all(|t| PlatoonMemberId::from_vehicle_id(&t["id"]).is_some()));
    // The platoon lane really carries about its load: planned vehicles per hour.
    let planned_rate = planned.len() as f64 / ((END_S - 10.0) / 3600.0);
    let platoon_load = f64::from(load.platoon_veh_per_h);
    assert!(
        (planned_rate - platoon_load).abs() < 0.35 * platoon_load,
        "platoon lane {planned_rate:.0} veh/h for load {platoon_load}"
    );

    // Mixed lane: Poisson departures, so the count is within 4 standard deviations of the
    // load (plus whatever still waits for insertion), and half of them are CAVs.
    let count = |vtype: &str| {
        run.tripinfos
            .iter()
            .filter(|t| t["vType"] == vtype)
            .inspect(|t| assert_eq!(t["departLane"], format!("{EDGE_ID}_0")))
            .count() as f64
    };
    // Bare SUMO: no world gives the CAVs their CC type, they drive as the stand-in.
    assert_eq!(count(MIXED_CAV_TYPE), 0.0);
    let (hdvs, cavs) = (count(HDV_TYPE), count(MIXED_CAV_INSERTION_TYPE));
    let expected = f64::from(load.mixed_veh_per_h) * END_S / 3600.0;
    let mixed = hdvs + cavs;
    assert!(
        (mixed + run.waiting - expected).abs() <= 4.0 * expected.sqrt(),
        "mixed departures {mixed} (+{} waiting), expected {expected:.0}",
        run.waiting
    );
    let share = cavs / mixed;
    assert!(
        (share - 0.5).abs() <= 4.0 * (0.25 / mixed).sqrt(),
        "CAV share {share:.2} of {mixed}"
    );

    // Lane 1 carries only CAVs, and it does carry them; HDVs exist and stay on lane 0.
    let on_lane = |lane: u8| {
        let name = format!("{EDGE_ID}_{lane}");
        run.fcd
            .iter()
            .filter(move |record| record.get("lane") == Some(&name))
    };
    assert!(on_lane(1).all(|record| record["type"] != HDV_TYPE));
    assert!(on_lane(1).any(|record| record["type"] == PLATOON_CAV_TYPE));
    assert!(on_lane(0).any(|record| record["type"] == HDV_TYPE));
    assert!(run.fcd.iter().any(|record| record["type"] == HDV_TYPE));
}

#[test]
fn heaviest_load_pair_runs_in_sumo() {
    check_load(LoadPair::new(2000, 2000));
}

#[test]
fn light_mixed_heavy_platoon_load_runs_in_sumo() {
    check_load(LoadPair::new(500, 1500));
}

#[test]
fn network_is_the_spec_road() {
    let config = ScenarioConfig::default();
    let dir = tempfile::tempdir().unwrap();
    let files = sim_bridge::scenario::ScenarioFiles::write(&config, dir.path()).unwrap();
    let net = std::fs::read_to_string(&files.net).unwrap();
    let lanes = elements(&net, "lane");
    let lane = |id: &str| {
        lanes
            .iter()
            .find(|l| l["id"] == id)
            .unwrap_or_else(|| panic!("no lane {id}"))
    };
    let mixed = lane("road_0");
    let platoon = lane("road_1");
    assert_eq!(lanes.len(), 2);
    assert_eq!(number(mixed, "length"), 5000.0);
    assert_eq!(number(platoon, "length"), 5000.0);
    assert_eq!(number(mixed, "speed"), 27.78);
    assert_eq!(number(platoon, "speed"), 33.33);
    assert_eq!(mixed["allow"], "passenger custom1");
    assert_eq!(platoon["allow"], "custom1");
}

#[test]
fn invalid_config_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("scenario");
    let config = ScenarioConfig {
        mixed_cav_share: 2.0,
        ..ScenarioConfig::default()
    };
    let err = sim_bridge::scenario::ScenarioFiles::write(&config, &target).unwrap_err();
    assert!(err.to_string().contains("mixed_cav_share"), "{err}");
    assert!(!Path::new(&target).exists());
}

#[test]
fn sumocfg_alone_sets_step_collision_and_seed() {
    // Two runs of the same files are identical (seeded flows), and the step length is 0.1 s.
    let config = ScenarioConfig {
        load: LoadPair::new(1000, 1000),
        ..ScenarioConfig::default()
    };
    let scenario = Scenario::generate(&config).unwrap();
    let sumo = sumo::find_sumo().unwrap();
    let run = |name: &str| {
        let path = scenario.files().dir.join(name);
        let status = sumo::command(&sumo)
            .arg("-c")
            .arg(&scenario.files().sumocfg)
            .args(["--end", "60", "--fcd-output"])
            .arg(&path)
            .output()
            .unwrap();
        assert!(status.status.success());
        std::fs::read_to_string(path).unwrap()
    };
    let first = run("a.xml");
    let second = run("b.xml");
    let times = |xml: &str| {
        elements(xml, "timestep")
            .iter()
            .map(|t| number(t, "time"))
            .collect::<Vec<_>>()
    };
    let first_times = times(&first);
    assert!((first_times[1] - first_times[0] - 0.1).abs() < 1e-9);
    assert_eq!(
        elements(&first, "vehicle"),
        elements(&second, "vehicle"),
        "same seed, same trajectories"
    );
}

#[test]
fn the_network_is_converted_once_per_road() {
    let first = Scenario::generate(&ScenarioConfig::default()).unwrap();
    let other_flows = Scenario::generate(&ScenarioConfig {
        load: LoadPair::new(500, 500),
        seed: 9,
        ..ScenarioConfig::default()
    })
    .unwrap();
    let longer = Scenario::generate(&ScenarioConfig {
        road_length_m: 6000.0,
        ..ScenarioConfig::default()
    })
    .unwrap();
    let net = |s: &Scenario| std::fs::read_to_string(&s.files().net).unwrap();
    // netconvert stamps each output with its time: equal bytes mean a copy.
    assert_eq!(net(&first), net(&other_flows));
    assert_ne!(net(&first), net(&longer));
    let lengths: Vec<f64> = elements(&net(&longer), "lane")
        .iter()
        .map(|l| number(l, "length"))
        .collect();
    assert_eq!(lengths, [6000.0, 6000.0]);
}

/// A SUMO fact the scenario docs rely on: SUMO's IDM has no driver imperfection, so the
/// the paper's HDV sigma 0.5 changes nothing (HDV randomness comes from the Poisson arrivals
/// and the speed-factor spread). Same seed, sigma 0.5 or 0: identical HDV trajectories.
/// If a SUMO update starts honouring sigma under IDM, this fails and the docs must change.
#[test]
fn sumo_idm_ignores_hdv_sigma() {
    let with_sigma = |sigma: f64| HdvParams {
        sigma,
        ..HdvParams::default()
    };
    // The value is written into the vType, and SUMO's IDM does nothing with it.
    let config = ScenarioConfig {
        hdv: with_sigma(0.5),
        ..ScenarioConfig::default()
    };
    let scenario = Scenario::generate(&config).unwrap();
    let vtypes = std::fs::read_to_string(scenario.files().dir.join("vtypes.add.xml")).unwrap();
    assert!(vtypes.contains("sigma=\"0.5\""), "{vtypes}");
    let imperfect = hdv_trajectories(&with_sigma(0.5));
    assert!(imperfect.len() > 1000, "{} HDV records", imperfect.len());
    assert_eq!(imperfect, hdv_trajectories(&with_sigma(0.0)));
}

/// The HDV trajectories of a scenario at (2000, 500), seed 4, with `hdv` for the drivers.
fn hdv_trajectories(hdv: &HdvParams) -> Vec<(String, String, String)> {
    let config = ScenarioConfig {
        load: LoadPair::new(2000, 500),
        seed: 4,
        hdv: hdv.clone(),
        ..ScenarioConfig::default()
    };
    let scenario = Scenario::generate(&config).unwrap();
    run_sumo(&scenario)
        .fcd
        .into_iter()
        .filter(|record| record["type"] == HDV_TYPE)
        .map(|record| {
            (
                record["id"].clone(),
                record["x"].clone(),
                record["speed"].clone(),
            )
        })
        .collect()
}

/// Which human-driver parameters each car-following model reads, measured: a parameter
/// is read when changing it alone (same seeds) changes the HDV trajectories. The table is
/// docs/SCENARIOS.md's, "Human drivers".
#[test]
fn hdv_parameters_each_model_reads() {
    type Change = fn(&mut HdvParams);
    let changes: [(&str, Change); 8] = [
        ("sigma", |h| h.sigma = 0.0),
        ("tau_s", |h| h.tau_s = 1.6),
        ("min_gap_m", |h| h.min_gap_m = 4.0),
        ("accel_mps2", |h| h.accel_mps2 = 2.5),
        ("decel_mps2", |h| h.decel_mps2 = 3.0),
        ("length_m", |h| h.length_m = 4.5),
        ("speed_factor_mean", |h| h.speed_factor_mean = 0.9),
        ("speed_factor_dev", |h| h.speed_factor_dev = 0.0),
    ];
    let mut read = Vec::new();
    for model in CarFollowing::ALL {
        let base = HdvParams {
            car_following: model,
            sigma: 0.5,
            ..HdvParams::default()
        };
        let reference = hdv_trajectories(&base);
        assert!(
            reference.len() > 1000,
            "{model:?}: {} HDV records",
            reference.len()
        );
        for (name, change) in changes {
            let mut changed = base.clone();
            change(&mut changed);
            if hdv_trajectories(&changed) != reference {
                read.push((model.name(), name));
            }
        }
    }
    let ignored: Vec<_> = CarFollowing::ALL
        .iter()
        .flat_map(|m| changes.iter().map(move |(n, _)| (m.name(), *n)))
        .filter(|pair| !read.contains(pair))
        .collect();
    eprintln!("ignored: {ignored:?}");
    // IDM and EIDM have no `sigma`: EIDM models driver error with its own terms
    // (sigmaleader, sigmagap, sigmaerror, ...), left at SUMO's defaults.
    assert_eq!(ignored, vec![("idm", "sigma"), ("eidm", "sigma")]);
}

/// A scenario file's fields take effect in SUMO, measured in what SUMO produced (its
/// network, trip and trajectory outputs), not in the files we wrote. The human drivers'
/// car-following parameters are `hdv_parameters_each_model_reads`'s; the step length and
/// collision action `sumocfg_alone_sets_step_collision_and_seed`'s; the CAV's CC keys
/// world_platoons' `cc_keys_took_effect`.
#[test]
fn scenario_fields_take_effect_in_sumo() {
    let text = r#"
        road_length_m = 3000.0
        mixed_lane_speed_mps = 22.0
        platoon_lane_speed_mps = 30.0
        mixed_cav_share = 0.25
        demand_duration_s = 200.0
        [hdv]
        speed_factor_mean = 0.9
        speed_factor_dev = 0.05
        [cav]
        length_m = 4.5
        [platoons]
        size_range = [3, 3]
        spacing_m = 7.0
        min_headway_s = 4.0
    "#;
    let mut config = ScenarioConfig::from_toml(text, "test").unwrap();
    config.load = LoadPair::new(2000, 1500);
    config.seed = 5;
    let scenario = Scenario::generate(&config).unwrap();
    let run = run_sumo(&scenario);

    // The road: netconvert's lanes.
    let net = std::fs::read_to_string(&scenario.files().net).unwrap();
    let lanes = elements(&net, "lane");
    for (lane, speed) in [("road_0", 22.0), ("road_1", 30.0)] {
        let l = lanes.iter().find(|l| l["id"] == lane).unwrap();
        assert_eq!(number(l, "length"), 3000.0, "{lane}");
        assert_eq!(number(l, "speed"), speed, "{lane}");
    }
    assert!(run.fcd.iter().all(|r| number(r, "x") <= 3000.0 + 1e-6));

    // Demand: nothing is due on the mixed lane after 200 s (SUMO's depart minus the delay
    // it waited for room).
    let mixed: Vec<_> = run
        .tripinfos
        .iter()
        .filter(|t| t["departLane"] == format!("{EDGE_ID}_0"))
        .collect();
    assert!(mixed
        .iter()
        .all(|t| number(t, "depart") - number(t, "departDelay") <= 200.0 + 1e-6));
    // The CAV share, within 4 standard deviations.
    let cavs = mixed
        .iter()
        .filter(|t| t["vType"] == MIXED_CAV_INSERTION_TYPE)
        .count() as f64;
    let n = mixed.len() as f64;
    assert!(n > 50.0, "{n} mixed-lane trips");
    let share = cavs / n;
    assert!(
        (share - 0.25).abs() <= 4.0 * (0.25 * 0.75 / n).sqrt(),
        "CAV share {share:.3} of {n}"
    );
    // The human drivers' speed factors SUMO drew.
    let factors: Vec<f64> = mixed
        .iter()
        .filter(|t| t["vType"] == HDV_TYPE)
        .map(|t| number(t, "speedFactor"))
        .collect();
    let mean = factors.iter().sum::<f64>() / factors.len() as f64;
    let sd =
        (factors.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / factors.len() as f64).sqrt();
    assert!((mean - 0.9).abs() < 0.02, "speed factor mean {mean:.3}");
    assert!((sd - 0.05).abs() < 0.015, "speed factor sd {sd:.3}");
    // No human driver faster than its lane's limit times its factor allows.
    assert!(run
        .fcd
        .iter()
        .filter(|r| r["type"] == HDV_TYPE)
        .all(|r| number(r, "speed") <= 22.0 * 0.9 * 1.5));

    // Platoons: three members each, 4.5 m long and 7 m apart, at least 4 s between a tail
    // and the next leader.
    let trips: HashMap<&str, &HashMap<String, String>> = run
        .tripinfos
        .iter()
        .map(|t| (t["id"].as_str(), t))
        .collect();
    let platoons = &scenario.files().platoons;
    assert!(platoons.len() >= 5, "{} platoons", platoons.len());
    for p in platoons.iter().filter(|p| p.depart_s <= END_S - 10.0) {
        assert_eq!(p.size, 3);
        let pos = |position| {
            let id = PlatoonMemberId {
                platoon: p.index,
                position,
            }
            .vehicle_id();
            number(trips[id.as_str()], "departPos")
        };
        for position in 1..3 {
            assert!((pos(position - 1) - pos(position) - 11.5).abs() < 0.01);
        }
    }
    let departs: Vec<f64> = platoons.iter().map(|p| p.depart_s).collect();
    // A 3-member platoon is 4.5 * 3 + 7 * 2 = 27.5 m long: 0.92 s at 30 m/s, plus 4 s.
    assert!(departs
        .windows(2)
        .all(|w| w[1] - w[0] >= 27.5 / 30.0 + 4.0 - 1e-6));
}

/// A mix of human drivers: SUMO draws each HDV's kind with its share, each kind drives with
/// its own parameters (here its speed factor, exact with no deviation), and every kind's
/// vehicles keep the HDV flow's ids (which is how the world knows them as human-driven).
#[test]
fn a_mix_of_drivers_is_drawn_by_sumo() {
    let text = r#"
        mixed_cav_share = 0.0
        [[hdv.mix]]
        share = 0.7
        speed_factor_mean = 0.8
        speed_factor_dev = 0.0
        [[hdv.mix]]
        share = 0.3
        car_following = "krauss"
        speed_factor_mean = 1.1
        speed_factor_dev = 0.0
    "#;
    let mut config = ScenarioConfig::from_toml(text, "test").unwrap();
    config.load = LoadPair::new(2000, 500);
    config.seed = 11;
    let run = run_sumo(&Scenario::generate(&config).unwrap());
    let mixed: Vec<_> = run
        .tripinfos
        .iter()
        .filter(|t| t["departLane"] == format!("{EDGE_ID}_0"))
        .collect();
    let n = mixed.len() as f64;
    assert!(n > 50.0, "{n} mixed-lane trips");
    let prefix = format!("{HDV_FLOW_ID}.");
    assert!(mixed.iter().all(|t| t["id"].starts_with(&prefix)));
    for (i, share, factor) in [(0, 0.7, 0.8), (1, 0.3, 1.1)] {
        let kind: Vec<_> = mixed
            .iter()
            .filter(|t| t["vType"] == hdv_kind_type(i))
            .collect();
        let drawn = kind.len() as f64 / n;
        assert!(
            (drawn - share).abs() <= 4.0 * (share * (1.0 - share) / n).sqrt(),
            "kind {i}: share {drawn:.3} of {n}"
        );
        assert!(
            kind.iter()
                .all(|t| (number(t, "speedFactor") - factor).abs() < 1e-9),
            "kind {i}: speed factors other than {factor}"
        );
    }
}
