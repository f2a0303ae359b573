//! What our TraCI client decodes, and what the controller computes from it, against
//! SUMO's own output files: the FCD output for vehicle states, the SSM device for the
//! time to collision. Comparing our decoder with itself (polled against subscribed)
//! cannot catch a field decoded into the wrong place; these can.

mod traci_common;

use std::collections::HashMap;

use controller::ttc::{drac, ttc};
use controller::VehicleState;
use sim_bridge::traci::Client;
use traci_common::{config, fcd_records, ssm_conflicts, world};

/// SUMO writes 6 decimals with `--precision 6`; our values are f64 from the wire.
const TOLERANCE: f64 = 2e-6;
/// The worlds' step length. SUMO's outputs label a step's states with the time the step
/// began; TraCI's time after `simulationStep` is the time it ended, one step later.
const STEP_S: f64 = 0.1;

fn close(ours: f64, sumo: &str, what: &str) {
    let sumo: f64 = sumo.parse().unwrap();
    assert!(
        (ours - sumo).abs() <= TOLERANCE * sumo.abs().max(1.0),
        "{what}: ours {ours}, SUMO {sumo}"
    );
}

#[test]
fn decoded_vehicle_states_match_sumos_fcd_output() {
    // A diagonal road, so x and y are both large and distinct.
    let w = traci_common::world_on(
        (0.0, 0.0),
        (600.0, 800.0),
        r#"<vehicle id="h2" type="hdv" route="r" depart="0" departLane="1" departSpeed="10" departPos="200"/>"#,
    );
    let fcd = w.dir.path().join("fcd.xml");
    let mut cfg = config(&w);
    cfg.extra_args.extend(
        [
            "--fcd-output",
            fcd.to_str().unwrap(),
            "--fcd-output.acceleration",
            "true",
            "--precision",
            "6",
        ]
        .map(Into::into),
    );
    let mut client = Client::spawn(&cfg).unwrap();
    let mut ours: Vec<(f64, String, HashMap<&str, f64>)> = Vec::new();
    for _ in 0..40 {
        client.step().unwrap();
        let time = client.simulation_time().unwrap();
        for id in client.vehicle_ids().unwrap() {
            let (x, y) = client.vehicle_position(&id).unwrap();
            let values = HashMap::from([
                ("x", x),
                ("y", y),
                ("speed", client.vehicle_speed(&id).unwrap()),
                ("pos", client.vehicle_lane_position(&id).unwrap()),
                ("acceleration", client.vehicle_acceleration(&id).unwrap()),
                ("lane", f64::from(client.vehicle_lane_index(&id).unwrap())),
            ]);
            ours.push((time, id, values));
        }
    }
    client.close().unwrap();
    let records = fcd_records(&std::fs::read_to_string(&fcd).unwrap());
    let by_key: HashMap<(String, String), &HashMap<String, String>> = records
        .iter()
        .map(|(t, r)| ((format!("{:.2}", t + STEP_S), r["id"].clone()), r))
        .collect();
    assert!(ours.len() >= 4 * 39, "{} states read", ours.len());
    for (time, id, values) in &ours {
        let record = by_key
            .get(&(format!("{time:.2}"), id.clone()))
            .unwrap_or_else(|| panic!("no FCD record of {id} at {time}"));
        for name in ["x", "y", "speed", "pos", "acceleration"] {
            close(
                values[name],
                &record[name],
                &format!("{id} {name} at {time}"),
            );
        }
        assert_eq!(
            record["lane"],
            format!("e_{}", values["lane"]),
            "{id} lane at {time}"
        );
    }
    // On the diagonal road x and y differ by far more than the tolerance, so a swap shows.
    assert!(ours.iter().all(|(_, _, v)| (v["x"] - v["y"]).abs() > 1.0));
}

/// TTC and DRAC (`controller::ttc`, the shield's and the judge's) from the decoded
/// states against SUMO's SSM device on the same closing pair, step by step.
#[test]
fn ttc_from_decoded_states_matches_sumos_ssm_device() {
    // `chase` closes on `lead` at 6 m/s from a 40 m gap, both held at constant speed
    // (inserted at equal speeds: SUMO would delay an insertion closing in).
    let w = world(
        1000.0,
        r#"<vType id="probe" length="5" minGap="0" accel="2.6" decel="4.5" sigma="0" speedFactor="1"/>
<vehicle id="lead" type="probe" route="r" depart="0" departLane="0" departSpeed="20" departPos="300"/>
<vehicle id="chase" type="probe" route="r" depart="0" departLane="0" departSpeed="20" departPos="255"/>"#,
    );
    let ssm = w.dir.path().join("ssm.xml");
    let mut cfg = config(&w);
    cfg.log_file = Some(w.dir.path().join("sumo.log"));
    cfg.extra_args.extend(
        [
            "--device.ssm.probability",
            "1",
            "--device.ssm.measures",
            "TTC DRAC",
            "--device.ssm.trajectories",
            "true",
            "--device.ssm.range",
            "100",
            "--device.ssm.file",
            ssm.to_str().unwrap(),
            "--precision",
            "6",
        ]
        .map(Into::into),
    );
    let mut client = Client::spawn(&cfg).unwrap();
    client.step().unwrap();
    for (id, speed) in [("lead", 20.0), ("chase", 26.0)] {
        client.set_speed_mode(id, 0).unwrap();
        client.set_lane_change_mode(id, 0).unwrap();
        client.set_vehicle_speed(id, speed).unwrap();
    }
    let state = |client: &mut Client, id: &str| VehicleState {
        position: client.vehicle_lane_position(id).unwrap() as f32,
        speed: client.vehicle_speed(id).unwrap() as f32,
        acceleration: 0.0,
        lane: 0,
        length: client.vehicle_length(id).unwrap() as f32,
    };
    let mut ours: HashMap<String, f32> = HashMap::new();
    let mut ours_drac: HashMap<String, f32> = HashMap::new();
    // 6 s: the gap shrinks from 40 m to 4 m, the TTC from 6.6 s to 0.7 s.
    for _ in 0..60 {
        client.step().unwrap();
        let time = client.simulation_time().unwrap();
        let (chase, lead) = (state(&mut client, "chase"), state(&mut client, "lead"));
        ours.insert(format!("{time:.2}"), ttc(&chase, &lead));
        ours_drac.insert(format!("{time:.2}"), drac(&chase, &lead));
    }
    client.set_vehicle_speed("chase", 20.0).unwrap();
    for _ in 0..20 {
        client.step().unwrap();
    }
    client.close().unwrap();

    let xml = std::fs::read_to_string(&ssm).unwrap();
    let conflicts = ssm_conflicts(&xml);
    let conflict = conflicts
        .iter()
        .find(|c| c.ego == "chase" && c.foe == "lead")
        .unwrap_or_else(|| {
            let log = std::fs::read_to_string(w.dir.path().join("sumo.log")).unwrap_or_default();
            panic!("SSM saw no conflict of chase with lead: {xml}\nlog: {log}")
        });
    let mut compared = 0;
    for (time, sumo) in &conflict.ttc {
        let (Some(sumo), Some(&ours)) = (sumo, ours.get(&format!("{:.2}", time + STEP_S))) else {
            continue;
        };
        assert!(
            (f64::from(ours) - sumo).abs() <= 1e-3 * sumo.max(1.0),
            "TTC at {time}: ours {ours}, SUMO {sumo}"
        );
        compared += 1;
    }
    assert!(compared >= 40, "only {compared} TTC values compared");
    // DRAC: 36 / (2 gap), from 0.45 m/s² at 40 m to 4.5 m/s² at 4 m.
    let mut compared = 0;
    for (time, sumo) in &conflict.drac {
        let (Some(sumo), Some(&ours)) = (sumo, ours_drac.get(&format!("{:.2}", time + STEP_S)))
        else {
            continue;
        };
        assert!(
            (f64::from(ours) - sumo).abs() <= 1e-3 * sumo.max(1.0),
            "DRAC at {time}: ours {ours}, SUMO {sumo}"
        );
        compared += 1;
    }
    assert!(compared >= 40, "only {compared} DRAC values compared");
}
