//! Scenario unit tests.

use super::*;

fn invalid(edit: impl FnOnce(&mut ScenarioConfig)) -> ConfigError {
    let mut config = ScenarioConfig::default();
    edit(&mut config);
    config.validate().unwrap_err()
}

#[test]
fn defaults_are_spec_section_1() {
    let c = ScenarioConfig::default();
    assert_eq!(c.road_length_m, 5000.0);
    assert!((c.mixed_lane_speed_mps - 27.78).abs() < 0.01);
    assert!((c.platoon_lane_speed_mps - 33.33).abs() < 0.01);
    assert_eq!(c.mixed_cav_share, 0.5);
    assert_eq!(
        (
            c.hdv.sigma,
            c.hdv.length_m,
            c.hdv.accel_mps2,
            c.hdv.decel_mps2
        ),
        (0.5, 4.0, 1.5, 4.0)
    );
    assert_eq!(
        (
            c.cav.length_m,
            c.cav.min_gap_m,
            c.cav.accel_mps2,
            c.cav.decel_mps2
        ),
        (4.0, 0.0, 2.5, 4.0)
    );
    assert_eq!(c.platoons.size_range, (2, 4));
    assert_eq!(c.platoons.max_size, 8);
    assert_eq!(c.step_length_s, 0.1);
    c.validate().unwrap();
    let road = c.road_config(200.0);
    let spec = controller::RoadConfig::DEFAULT;
    assert_eq!(
        (road.mixed_lane, road.platoon_lane),
        (spec.mixed_lane, spec.platoon_lane)
    );
    assert!((road.mixed_speed_limit - spec.mixed_speed_limit).abs() < 1e-5);
    assert!((road.platoon_speed_limit - spec.platoon_speed_limit).abs() < 1e-5);
    assert_eq!(road.comm_radius, 200.0);
}

#[test]
fn every_spec_load_pair_is_valid() {
    let grid = LoadPair::grid();
    assert_eq!(grid.len(), 16);
    assert_eq!(grid[1], LoadPair::new(500, 1000));
    for load in grid {
        ScenarioConfig {
            load,
            ..ScenarioConfig::default()
        }
        .validate()
        .unwrap();
    }
}

#[test]
fn validation_names_the_bad_field() {
    assert_eq!(
        invalid(|c| c.road_length_m = 0.0),
        ConfigError::NotPositive {
            field: "road_length_m",
            value: 0.0
        }
    );
    assert!(matches!(
        invalid(|c| c.platoon_lane_speed_mps = f64::NAN),
        ConfigError::NotPositive {
            field: "platoon_lane_speed_mps",
            ..
        }
    ));
    assert_eq!(
        invalid(|c| c.hdv.sigma = -0.1),
        ConfigError::Negative {
            field: "hdv.sigma",
            value: -0.1
        }
    );
    assert_eq!(
        invalid(|c| c.load.mixed_veh_per_h = 0),
        ConfigError::ZeroLoad { lane: "mixed" }
    );
    assert_eq!(
        invalid(|c| c.load.platoon_veh_per_h = 0),
        ConfigError::ZeroLoad { lane: "platoon" }
    );
    assert_eq!(
        invalid(|c| c.mixed_cav_share = 1.5),
        ConfigError::ShareOutOfRange(1.5)
    );
    assert_eq!(
        invalid(|c| c.mixed_cav_share = -0.01),
        ConfigError::ShareOutOfRange(-0.01)
    );
    assert!(matches!(
        invalid(|c| c.platoons.size_range = (0, 3)),
        ConfigError::PlatoonSizes { .. }
    ));
    assert!(matches!(
        invalid(|c| c.platoons.size_range = (4, 3)),
        ConfigError::PlatoonSizes { .. }
    ));
    assert!(matches!(
        invalid(|c| c.platoons.size_range = (2, 9)),
        ConfigError::PlatoonSizes { .. }
    ));
    // 4 vehicles of 4 m with 5 m spacing: 31 m.
    assert_eq!(
        invalid(|c| c.road_length_m = 31.0),
        ConfigError::RoadTooShort {
            length: 31.0,
            needed: 31.0
        }
    );
    assert!(matches!(
        invalid(|c| c.demand_duration_s = 0.05),
        ConfigError::DemandTooShort { .. }
    ));
}

#[test]
fn platoon_lane_capacity_is_enforced() {
    // Mean size 3, mean platoon length 3*9-5 = 22 m, at 33.33 m/s: 0.66 s + 1.5 s headway
    // = 2.16 s per platoon, so 3600 * 3 / 2.16 = 5000 veh/h.
    let config = ScenarioConfig::default();
    assert!((config.platoon_lane_capacity_veh_per_h() - 5000.0).abs() < 1e-6);
    // Mixed lane by hand: half CAVs at 4 + 2 m + 1.5 s x v (the insertion stand-in's
    // gap), half HDVs at length + 2.5 m + 1 s x v.
    let v = config.mixed_lane_speed_mps;
    let spacing =
        0.5 * (config.cav.length_m + 2.0 + 1.5 * v) + 0.5 * (config.hdv.length_m + 2.5 + v);
    assert!((config.mixed_lane_capacity_veh_per_h() - 3600.0 * v / spacing).abs() < 1e-6);
    // Inserted as the CC type: the insertion gap instead.
    let mut cc = config.clone();
    cc.cav.safe_insertion = false;
    let spacing =
        0.5 * (cc.cav.length_m + cc.cav.insertion_gap_m) + 0.5 * (cc.hdv.length_m + 2.5 + v);
    assert!((cc.mixed_lane_capacity_veh_per_h() - 3600.0 * v / spacing).abs() < 1e-6);
    assert!(
        config.mixed_lane_capacity_veh_per_h() > 2000.0,
        "the grid's top load fits"
    );
    assert!(matches!(
        invalid(|c| c.load.mixed_veh_per_h = 99_999_999),
        ConfigError::MixedLaneOverCapacity {
            load: 99_999_999,
            ..
        }
    ));
    assert!(matches!(
        invalid(|c| c.load.platoon_veh_per_h = 5000),
        ConfigError::PlatoonLaneOverCapacity { load: 5000, .. }
    ));
    ScenarioConfig {
        load: LoadPair::new(500, 4999),
        ..config
    }
    .validate()
    .unwrap();
}

#[test]
fn load_pairs_parse_and_print() {
    assert_eq!("500,2000".parse::<LoadPair>(), Ok(LoadPair::new(500, 2000)));
    assert_eq!(
        " (1000, 1500) ".parse::<LoadPair>(),
        Ok(LoadPair::new(1000, 1500))
    );
    assert_eq!(LoadPair::new(500, 2000).to_string(), "(500, 2000)");
    assert_eq!(
        "500".parse::<LoadPair>(),
        Err(LoadParseError::Shape("500".into()))
    );
    assert_eq!(
        "1,2,3".parse::<LoadPair>(),
        Err(LoadParseError::Shape("1,2,3".into()))
    );
    assert_eq!(
        "500,x".parse::<LoadPair>(),
        Err(LoadParseError::NotANumber("x".into()))
    );
    assert_eq!(
        "-5,10".parse::<LoadPair>(),
        Err(LoadParseError::NotANumber("-5".into()))
    );
}

#[test]
fn platoon_member_ids_round_trip_and_reject_other_ids() {
    let slot = PlatoonMemberId {
        platoon: 12,
        position: 3,
    };
    assert_eq!(slot.vehicle_id(), "platoon12.3");
    assert_eq!(PlatoonMemberId::from_vehicle_id("platoon12.3"), Some(slot));
    for other in [
        "cav.3",
        "hdv.0",
        "platoon",
        "platoon1",
        "platoon.1",
        "platoon1.",
        "platoon1.x",
        "platoon1.999",
        "platoon+1.2",
    ] {
        assert_eq!(PlatoonMemberId::from_vehicle_id(other), None, "{other}");
    }
}

#[test]
fn platoon_plan_matches_the_load_and_keeps_headways() {
    let config = ScenarioConfig {
        load: LoadPair::new(1000, 1500),
        demand_duration_s: 36_000.0,
        seed: 7,
        ..ScenarioConfig::default()
    };
    let plan = plan_platoons(&config);
    let vehicles: u32 = plan.iter().map(|p| u32::from(p.size)).sum();
    // 10 h at 1500 veh/h = 15000 expected; the Poisson-type spread over ~5000 platoons
    // is well under 3 %.
    let rate = f64::from(vehicles) / 10.0;
    assert!((rate - 1500.0).abs() < 45.0, "rate {rate}");
    for pair in plan.windows(2) {
        let gap_s = pair[1].depart_s - pair[0].depart_s;
        let tail_s = config.platoon_length_m(pair[0].size) / config.platoon_lane_speed_mps;
        // Rounding to the 0.1 s step can take away at most one step.
        assert!(
            gap_s >= tail_s + config.platoons.min_headway_s - 0.1 - 1e-9,
            "{pair:?}"
        );
    }
    assert!(plan.iter().all(|p| (2..=4).contains(&p.size)));
    assert!(plan.iter().any(|p| p.size == 2) && plan.iter().any(|p| p.size == 4));
    // Same seed, same plan; other seed, other plan.
    assert_eq!(plan, plan_platoons(&config));
    assert_ne!(plan, plan_platoons(&ScenarioConfig { seed: 8, ..config }));
}

#[test]
fn config_round_trips_through_json_and_fills_defaults() {
    let mut config = ScenarioConfig {
        road_length_m: 3000.0,
        ..ScenarioConfig::default()
    };
    config.hdv.car_following = CarFollowing::Krauss;
    let json = serde_json::to_string(&config).unwrap();
    assert_eq!(
        serde_json::from_str::<ScenarioConfig>(&json).unwrap(),
        config
    );
    let partial: ScenarioConfig =
        serde_json::from_str(r#"{"road_length_m":3000,"hdv":{"car_following":"krauss"}}"#).unwrap();
    assert_eq!(partial, config);
    assert!(serde_json::from_str::<ScenarioConfig>(r#"{"road_lenght_m":1}"#).is_err());
    // The load pair and the seed belong to a run, not to the scenario.
    assert!(!json.contains("load") && !json.contains("seed"), "{json}");
}

/// The type colours written into the files are the colour constants (which the world
/// gives a vehicle back in sumo-gui): 153/255 is 0.6, 204/255 is 0.8.
#[test]
fn type_colours_in_the_files_are_the_colour_constants() {
    for safe_insertion in [false, true] {
        let mut config = ScenarioConfig::default();
        config.cav.safe_insertion = safe_insertion;
        let xml = xml::vtypes_xml(&config);
        let colour_of = |type_id: &str| {
            let start = xml.find(&format!("<vType id=\"{type_id}\"")).unwrap();
            let tag = &xml[start..start + xml[start..].find("/>").unwrap()];
            let at = tag.find("color=\"").unwrap() + 7;
            tag[at..at + tag[at..].find('"').unwrap()].to_owned()
        };
        assert_eq!(colour_of(HDV_TYPE), "0.6,0.6,0.6");
        assert_eq!(colour_of(MIXED_CAV_TYPE), "0,0.6,1");
        assert_eq!(colour_of(PLATOON_CAV_TYPE), "0,0.8,0");
        if safe_insertion {
            assert_eq!(colour_of(MIXED_CAV_INSERTION_TYPE), "0,0.6,1");
        }
    }
}

#[test]
fn a_scenario_file_round_trips_and_its_mistakes_are_named() {
    let mut config = ScenarioConfig {
        mixed_cav_share: 0.25,
        road_length_m: 3000.0,
        ..ScenarioConfig::default()
    };
    config.hdv.car_following = CarFollowing::Eidm;
    let text = config.to_toml().unwrap();
    assert_eq!(ScenarioConfig::from_toml(&text, "t").unwrap(), config);
    assert_eq!(
        config.changes_from(&ScenarioConfig::default()),
        vec![
            "hdv.car_following = \"eidm\"".to_string(),
            "mixed_cav_share = 0.25".to_string(),
            "road_length_m = 3000.0".to_string(),
        ]
    );
    assert_eq!(
        ScenarioConfig::default().describe(),
        "the paper's (scenarios/paper.toml)"
    );
    assert_eq!(
        ScenarioConfig::from_toml("", "t").unwrap(),
        ScenarioConfig::default()
    );
    let error = |text: &str| {
        ScenarioConfig::from_toml(text, "f.toml")
            .unwrap_err()
            .to_string()
    };
    let cases = [
        ("road_lenght_m = 3000", "unknown field `road_lenght_m`"),
        ("[hdv]\nsigmaa = 0.1", "unknown field `sigmaa`"),
        ("mixed_cav_share = \"half\"", "mixed_cav_share"),
        (
            "mixed_cav_share = 1.5",
            "mixed_cav_share must be in [0, 1], got 1.5",
        ),
        ("[hdv]\nsigma = 2.0", "hdv.sigma must be in [0, 1], got 2"),
        ("[hdv]\ntau_s = 0", "hdv.tau_s must be positive"),
        (
            "[hdv]\ncar_following = \"wiedemann\"",
            "unknown variant `wiedemann`",
        ),
        ("road_length_m = 20", "road_length_m 20 is too short"),
        ("seed = 3", "`seed` is set by the run"),
        ("[load]\nmixed_veh_per_h = 500", "`load` is set by the run"),
        (
            "[platoons]\nsize_range = [3, 2]",
            "platoon size range 3..=2",
        ),
    ];
    for (text, expected) in cases {
        let message = error(text);
        assert!(message.contains(expected), "{text:?}: {message}");
        assert!(message.contains("f.toml"), "{message}");
    }
}

/// A mix of human drivers: each kind is the `[hdv]` table with its own fields, written as
/// a `vTypeDistribution` named like the single type; its mistakes are named.
#[test]
fn a_mix_of_drivers_reads_resolves_and_is_written_as_a_distribution() {
    let text = r#"
        [hdv]
        tau_s = 1.2
        [[hdv.mix]]
        share = 0.75
        [[hdv.mix]]
        share = 0.25
        car_following = "krauss"
        sigma = 0.8
        tau_s = 0.6
    "#;
    let config = ScenarioConfig::from_toml(text, "t").unwrap();
    let kinds = config.hdv.driver_types();
    assert_eq!(kinds.len(), 2);
    assert_eq!(kinds[0].0, 0.75);
    assert_eq!(kinds[0].1.tau_s, 1.2);
    assert_eq!(kinds[0].1.car_following, CarFollowing::Idm);
    assert_eq!(kinds[1].1.car_following, CarFollowing::Krauss);
    assert_eq!((kinds[1].1.sigma, kinds[1].1.tau_s), (0.8, 0.6));
    assert_eq!(kinds[1].1.length_m, config.hdv.length_m);
    assert!(kinds.iter().all(|(_, k)| k.mix.is_empty()));
    // The file's own text again.
    let again = ScenarioConfig::from_toml(&config.to_toml().unwrap(), "again").unwrap();
    assert_eq!(again, config);
    // Capacity: the kinds' mean spacing.
    let v = config.mixed_lane_speed_mps;
    let one = |tau: f64| {
        ScenarioConfig {
            hdv: HdvParams {
                tau_s: tau,
                ..HdvParams::default()
            },
            mixed_cav_share: 0.0,
            ..ScenarioConfig::default()
        }
        .mixed_lane_capacity_veh_per_h()
    };
    let mixed = ScenarioConfig {
        mixed_cav_share: 0.0,
        ..config.clone()
    }
    .mixed_lane_capacity_veh_per_h();
    let spacing = |capacity: f64| 3600.0 * v / capacity;
    assert!((spacing(mixed) - (0.75 * spacing(one(1.2)) + 0.25 * spacing(one(0.6)))).abs() < 1e-9);

    let xml = vtypes_xml(&config);
    assert!(
        xml.contains(&format!("<vTypeDistribution id=\"{HDV_TYPE}\">")),
        "{xml}"
    );
    assert!(xml.contains(&format!(
        "<vType id=\"{}\" vClass=\"{HDV_CLASS}\" carFollowModel=\"Krauss\" sigma=\"0.8\" tau=\"0.6\"",
        hdv_kind_type(1)
    )), "{xml}");
    assert!(xml.contains("probability=\"0.25\""), "{xml}");
    // Without a mix: one vType, no distribution.
    let plain = vtypes_xml(&ScenarioConfig::default());
    assert!(plain.contains(&format!("<vType id=\"{HDV_TYPE}\" ")));
    assert!(!plain.contains("vTypeDistribution"));

    let error = |text: &str| {
        ScenarioConfig::from_toml(text, "f.toml")
            .unwrap_err()
            .to_string()
    };
    let cases = [
        (
            "[[hdv.mix]]\nshare = 0.5\n[[hdv.mix]]\nshare = 0.4",
            "the shares of hdv.mix must sum to 1, got 0.9",
        ),
        (
            "[[hdv.mix]]\nshare = 1.0\n[[hdv.mix]]\nshare = 0.0",
            "hdv.mix[1]: share must be positive",
        ),
        (
            "[[hdv.mix]]\nshare = 1.0\nsigma = 1.5",
            "hdv.mix[0]: hdv.sigma must be in [0, 1], got 1.5",
        ),
        (
            "[[hdv.mix]]\nshare = 1.0\nlength_m = 12.0",
            "unknown field `length_m`",
        ),
        ("[[hdv.mix]]\nsigma = 0.1", "missing field `share`"),
    ];
    for (text, expected) in cases {
        let message = error(text);
        assert!(message.contains(expected), "{text:?}: {message}");
    }
}

/// The shipped scenario files: each reads and passes its checks at every grid load pair,
/// and `paper.toml` is the default, spelled out.
#[test]
fn the_shipped_scenarios_read_and_paper_is_the_default() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let file = ScenarioFile::read(&path).unwrap();
            for load in LoadPair::grid() {
                let at = ScenarioConfig {
                    load,
                    ..file.config.clone()
                };
                at.validate()
                    .unwrap_or_else(|e| panic!("{} at {load}: {e}", file.name));
            }
            names.push(file.name);
        }
    }
    names.sort();
    assert!(names.len() >= 5, "{names:?}");
    let paper = ScenarioFile::read(&dir.join("paper.toml")).unwrap();
    assert_eq!(paper.config, ScenarioConfig::default());
    assert_eq!(paper.name, ScenarioFile::paper().name);
}

#[test]
fn one_field_is_set_by_its_dotted_key_and_checked() {
    let base = ScenarioConfig::default();
    let krauss = base
        .with_value("hdv.car_following", toml::Value::from("krauss"), "axis")
        .unwrap();
    assert_eq!(krauss.hdv.car_following, CarFollowing::Krauss);
    assert_eq!(
        krauss.changes_from(&base),
        vec!["hdv.car_following = \"krauss\"".to_string()]
    );
    let share = base
        .with_value("mixed_cav_share", toml::Value::from(0.25), "axis")
        .unwrap();
    assert_eq!(share.mixed_cav_share, 0.25);
    let error = |key: &str, value: toml::Value| {
        base.with_value(key, value, "axis").unwrap_err().to_string()
    };
    assert!(error("hdv.sigmaa", 0.1.into()).contains("no scenario field `hdv.sigmaa`"));
    assert!(error("mixed_cav_share", 2.0.into()).contains("mixed_cav_share must be in [0, 1]"));
    assert!(error("hdv.car_following", "wiedemann".into()).contains("unknown variant"));
}

#[test]
fn fields_are_drawn_within_their_ranges_and_choices_and_checked_at_their_extremes() {
    use rand::SeedableRng;
    let draws: Vec<FieldDraw> = toml::from_str::<toml::Table>(
        r#"
        [[d]]
        key = "mixed_cav_share"
        uniform = [0.25, 0.75]
        [[d]]
        key = "hdv.car_following"
        choose = ["idm", "krauss", "eidm"]
        "#,
    )
    .unwrap()["d"]
        .clone()
        .try_into()
        .unwrap();
    let base = ScenarioConfig {
        load: LoadPair::new(500, 1500),
        seed: 9,
        ..ScenarioConfig::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut models = std::collections::HashSet::new();
    for _ in 0..60 {
        let s = draw_scenario(&base, &draws, &mut rng).unwrap();
        assert!((0.25..=0.75).contains(&s.mixed_cav_share));
        assert_eq!((s.load, s.seed), (base.load, base.seed));
        models.insert(s.hdv.car_following.name());
    }
    assert_eq!(models.len(), 3);
    assert_eq!(draws[0].extremes(&base).unwrap().len(), 2);
    assert_eq!(draws[1].extremes(&base).unwrap().len(), 3);
    let bad = FieldDraw {
        key: "mixed_cav_share".into(),
        uniform: Some([0.5, 1.5]),
        choose: Vec::new(),
    };
    assert!(bad
        .extremes(&base)
        .unwrap_err()
        .to_string()
        .contains("mixed_cav_share must be in [0, 1]"));
    let neither = FieldDraw {
        key: "mixed_cav_share".into(),
        uniform: None,
        choose: Vec::new(),
    };
    assert!(neither
        .extremes(&base)
        .unwrap_err()
        .to_string()
        .contains("either uniform"));
}
