//! An independent tool reads our DBC and our log the same way: frames of every message
//! (the bridge's inputs and the ECU's command and status), written as a candump log and
//! decoded by `cantools` (PyPI, in the project venv: `bash scripts/setup-sumo.sh`), give
//! the physical values the generated codec decodes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use can::signals::{decode_command, decode_input, decode_status};
use can::{CandumpLine, Ecu, Frame, Input, JoinAssignment, JoinRequest, Transmitter, ECU_RX};
use controller::{
    Baseline, Controller, ControllerConfig, Message, PlatoonInfo, SensorRole, VehicleState,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn random_state(rng: &mut ChaCha8Rng) -> VehicleState {
    VehicleState {
        position: rng.gen_range(0.0..5000.0),
        speed: rng.gen_range(0.0..40.0),
        acceleration: rng.gen_range(-4.0..3.0),
        length: if rng.gen_bool(0.8) { 4.0 } else { 12.5 },
        lane: rng.gen_range(0..2),
    }
}

/// 200 steps of random inputs through the bus and the ECU: every message of the DBC.
fn frames() -> Vec<Frame> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut tx = Transmitter::new(&ECU_RX);
    let mut ecu = Ecu::new(Controller::new(
        ControllerConfig::DEFAULT,
        Baseline::default(),
    ));
    let mut out = Vec::new();
    for step in 0..200u32 {
        let time_ms = u64::from(step) * 100;
        let mut messages = vec![Message::EgoState {
            time_ms,
            state: random_state(&mut rng),
        }];
        for role in SensorRole::ALL {
            let state = rng.gen_bool(0.7).then(|| random_state(&mut rng));
            messages.push(Message::Sensor {
                time_ms,
                role,
                state,
            });
        }
        let size = rng.gen_range(1..=6);
        for index in 0..size {
            messages.push(Message::V2v {
                time_ms,
                vehicle_id: rng.gen_range(0..=65_535),
                state: random_state(&mut rng),
                platoon: PlatoonInfo {
                    platoon_id: rng.gen_range(0..=65_535),
                    index,
                    size,
                },
            });
        }
        let request = match step % 3 {
            0 => JoinRequest::None,
            1 => JoinRequest::Join(rng.gen_range(0..=65_535)),
            _ => JoinRequest::Cancel,
        };
        let assignment = JoinAssignment {
            request,
            number: (step / 3) as u8,
        };
        for frame in tx.cycle(&messages, &assignment, time_ms as u32).unwrap() {
            out.push(frame);
            if let Some(tick) = ecu.receive(&frame) {
                let (command, status) = tick.frames.unwrap_or_else(|| panic!("{:?}", tick.command));
                out.extend([command, status]);
            }
        }
    }
    out
}

fn close(ours: f64, theirs: &Value, what: &str) {
    let theirs = theirs
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: {theirs} is not a number"));
    // Ours is f32 (the controller's type), cantools' f64.
    let tolerance = 1e-6 * ours.abs().max(1.0) * 8.0;
    assert!(
        (ours - theirs).abs() <= tolerance,
        "{what}: ours {ours}, cantools {theirs}"
    );
}

fn same_state(state: &VehicleState, signals: &Value, what: &str) {
    close(
        f64::from(state.position),
        &signals["Position"],
        &format!("{what} Position"),
    );
    close(
        f64::from(state.speed),
        &signals["Speed"],
        &format!("{what} Speed"),
    );
    close(
        f64::from(state.acceleration),
        &signals["Acceleration"],
        &format!("{what} Acceleration"),
    );
    close(
        f64::from(state.length),
        &signals["Length"],
        &format!("{what} Length"),
    );
    close(
        f64::from(state.lane),
        &signals["Lane"],
        &format!("{what} Lane"),
    );
}

#[test]
fn cantools_decodes_our_candump_log_to_the_same_values() {
    let frames = frames();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("bus.log");
    let mut text = String::new();
    for (i, frame) in frames.iter().enumerate() {
        let line = CandumpLine {
            time_s: i as f64 * 0.001,
            interface: "vcan0",
            frame,
        };
        writeln!(text, "{line}").unwrap();
    }
    std::fs::write(&log, &text).unwrap();

    let python = repo().join(".venv/bin/python3");
    assert!(
        python.exists(),
        "{} missing: run `bash scripts/setup-sumo.sh`",
        python.display()
    );
    let run = Command::new(&python)
        .arg(repo().join("scripts/can_decode.py"))
        .arg(repo().join("can/dbc/platoon.dbc"))
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "can_decode.py failed (is cantools in the venv? `bash scripts/setup-sumo.sh`): {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let decoded: Vec<Value> = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(decoded.len(), frames.len(), "cantools read every line");

    let mut names = std::collections::BTreeSet::new();
    for (frame, theirs) in frames.iter().zip(&decoded) {
        let what = theirs["name"].as_str().unwrap().to_owned();
        assert_eq!(theirs["id"].as_u64(), Some(u64::from(frame.raw_id())));
        let s = &theirs["signals"];
        // E2E signals: where the codec and profile 1 put them.
        close(
            f64::from(frame.data()[0]),
            &s["Crc"],
            &format!("{what} Crc"),
        );
        close(
            f64::from(frame.data()[1] & 0x0f),
            &s["Counter"],
            &format!("{what} Counter"),
        );
        match decode_input(frame) {
            Ok(Input::Clock { time_ms }) => close(f64::from(time_ms), &s["TimeMs"], "TimeMs"),
            Ok(Input::Ego(state)) => same_state(&state, s, &what),
            Ok(Input::Sensor(_, Some(state))) => same_state(&state, s, &what),
            Ok(Input::Sensor(_, None)) => close(0.0, &s["Length"], &format!("{what} Length")),
            Ok(Input::V2v {
                vehicle_id,
                state,
                platoon,
            }) => {
                same_state(&state, s, &what);
                close(f64::from(vehicle_id), &s["VehicleId"], "VehicleId");
                close(f64::from(platoon.platoon_id), &s["PlatoonId"], "PlatoonId");
                close(f64::from(platoon.index), &s["MemberIndex"], "MemberIndex");
                close(f64::from(platoon.size), &s["PlatoonSize"], "PlatoonSize");
            }
            Ok(Input::Join(a)) => {
                let (request, platoon) = match a.request {
                    JoinRequest::None => (0.0, 0.0),
                    JoinRequest::Join(p) => (1.0, f64::from(p)),
                    JoinRequest::Cancel => (2.0, 0.0),
                };
                close(request, &s["Request"], "Request");
                close(platoon, &s["PlatoonId"], "Join PlatoonId");
                close(f64::from(a.number), &s["Assignment"], "Assignment");
            }
            Err(_) => {
                if let Ok(c) = decode_command(frame) {
                    let lane = c.lane_change.map_or(0.0, |l| f64::from(l) + 1.0);
                    close(lane, &s["LaneChange"], "LaneChange");
                    close(
                        f64::from(c.acceleration),
                        &s["AccelerationRequest"],
                        "AccelerationRequest",
                    );
                } else {
                    let status = decode_status(frame).unwrap();
                    close(f64::from(status.state), &s["State"], "State");
                    close(f64::from(status.reason), &s["Reason"], "Reason");
                    close(
                        f64::from(status.dropped_frames),
                        &s["DroppedFrames"],
                        "DroppedFrames",
                    );
                }
            }
        }
        names.insert(what);
    }
    assert_eq!(
        names.len(),
        10,
        "every message of the DBC was compared: {names:?}"
    );
}
