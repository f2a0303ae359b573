//! The generated codec, E2E protection and the controller's messages as frames.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can::e2e::{self, Counter, E2eStatus, Protected};
use can::frames::{self, ControllerStatusReason, ControllerStatusState};
use can::signals::{
    decode_command, decode_input, decode_status, encode_clock, encode_command, encode_join,
    encode_message,
};
use can::{EncodeError, Frame, Input, JoinAssignment, JoinRequest};
use controller::shield::{Rule, Verdict};
use controller::state_machine::{AbandonCause, Fault};
use controller::{
    Action, Command, JoinState, Message, PlatoonInfo, Reason, Role, SensorRole, VehicleState,
};

fn counter(n: u8) -> Counter {
    Counter::new(n).unwrap()
}

/// CRC-8/SAE-J1850 bit by bit (polynomial 0x1D, init 0xFF, final XOR 0xFF), written from
/// the definition, independent of the `crc` crate.
fn crc8_by_hand(bytes: &[u8]) -> u8 {
    let mut crc = 0xffu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1d
            } else {
                crc << 1
            };
        }
    }
    crc ^ 0xff
}

fn ids() -> Vec<(&'static str, u16, usize)> {
    fn row<M: Protected>() -> (&'static str, u16, usize) {
        (M::NAME, M::ID.as_raw(), M::SIZE)
    }
    vec![
        row::<frames::SimClock>(),
        row::<frames::EgoState>(),
        row::<frames::ObjectPm>(),
        row::<frames::ObjectFm>(),
        row::<frames::ObjectPp>(),
        row::<frames::ObjectFp>(),
        row::<frames::V2vBeacon>(),
        row::<frames::JoinCommand>(),
        row::<frames::ControlCommand>(),
        row::<frames::ControllerStatus>(),
    ]
}

#[test]
fn the_crc_is_sae_j1850_over_the_data_id_and_the_payload() {
    // The catalogue's check value of CRC-8/SAE-J1850.
    assert_eq!(crc8_by_hand(b"123456789"), 0x4b);
    let payload = [0u8, 0x13, 0x20, 0x40, 0x66, 0x01, 0xff, 0x7e];
    for (_, id, _) in ids() {
        let id = embedded_can::StandardId::new(id).unwrap();
        let mut data_id_and_payload = id.as_raw().to_le_bytes().to_vec();
        data_id_and_payload.extend_from_slice(&payload[1..]);
        assert_eq!(e2e::crc(id, &payload), crc8_by_hand(&data_id_and_payload));
    }
    let a = embedded_can::StandardId::new(0x100).unwrap();
    let b = embedded_can::StandardId::new(0x110).unwrap();
    assert_ne!(
        e2e::crc(a, &payload),
        e2e::crc(b, &payload),
        "the data id is in the CRC"
    );
}

#[test]
fn every_message_has_its_crc_in_byte_0_and_its_counter_in_the_low_nibble_of_byte_1() {
    fn layout<M: Protected + for<'a> TryFrom<&'a [u8]>>() {
        let zeros = [0u8; 16];
        let Ok(mut m) = M::try_from(&zeros[..M::SIZE]) else {
            panic!("{}: blank refused", M::NAME)
        };
        m.set_crc_byte(0xa5);
        m.set_counter(counter(9));
        let p = m.payload();
        assert_eq!(p.len(), M::SIZE);
        assert_eq!(p[0], 0xa5, "{}", M::NAME);
        assert_eq!(p[1] & 0x0f, 9, "{}", M::NAME);
        assert!(p[2..].iter().all(|&b| b == 0), "{}", M::NAME);
        assert!(M::SIZE <= can::frame::MAX_LEN);
    }
    layout::<frames::SimClock>();
    layout::<frames::EgoState>();
    layout::<frames::ObjectPm>();
    layout::<frames::ObjectFm>();
    layout::<frames::ObjectPp>();
    layout::<frames::ObjectFp>();
    layout::<frames::V2vBeacon>();
    layout::<frames::JoinCommand>();
    layout::<frames::ControlCommand>();
    layout::<frames::ControllerStatus>();
}

#[test]
fn the_alive_counter_runs_0_to_14_and_wraps() {
    assert_eq!(Counter::new(15), None);
    assert_eq!(counter(14).next(), counter(0));
    assert_eq!(counter(3).next(), counter(4));
    assert_eq!(counter(14).delta_to(counter(0)), 1);
    assert_eq!(counter(0).delta_to(counter(14)), 14);
    assert_eq!(counter(5).delta_to(counter(5)), 0);
}

fn ego_frame(c: u8) -> Frame {
    let m = Message::EgoState {
        time_ms: 0,
        state: VehicleState::car(1000.0, 25.0, 0),
    };
    encode_message(&m, counter(c)).unwrap().unwrap()
}

#[test]
fn profile_1_check_statuses() {
    let f = ego_frame(4);
    let id = f.id();
    let check = |data: &[u8], last| e2e::check(id, data, last).0;
    assert_eq!(check(f.data(), None), E2eStatus::Ok);
    assert_eq!(check(f.data(), Some(counter(3))), E2eStatus::Ok);
    assert_eq!(check(f.data(), Some(counter(2))), E2eStatus::OkSomeLost);
    assert_eq!(check(f.data(), Some(counter(1))), E2eStatus::WrongSequence);
    assert_eq!(
        check(f.data(), Some(counter(5))),
        E2eStatus::WrongSequence,
        "older"
    );
    assert_eq!(check(f.data(), Some(counter(4))), E2eStatus::Repeated);
    let mut flipped = f.data().to_vec();
    flipped[5] ^= 0x10;
    assert_eq!(check(&flipped, None), E2eStatus::WrongCrc);
    // Counter 15 with a right CRC.
    let mut fifteen = f.data().to_vec();
    fifteen[1] |= 0x0f;
    fifteen[0] = e2e::crc(id, &fifteen);
    assert_eq!(check(&fifteen, None), E2eStatus::InvalidCounter);
    // The same bytes on another id fail.
    let other = embedded_can::StandardId::new(0x110).unwrap();
    assert_eq!(e2e::check(other, f.data(), None).0, E2eStatus::WrongCrc);
}

/// The resolution of every state signal: decoded values are at most one step below.
fn assert_close(sent: &VehicleState, got: &VehicleState) {
    let steps = [
        (sent.position, got.position, 0.02),
        (sent.speed, got.speed, 0.01),
        (sent.acceleration, got.acceleration, 0.01),
        (sent.length, got.length, 0.5),
    ];
    for (s, g, step) in steps {
        assert!(
            g <= s + 1e-3 && s - g < step + 1e-3,
            "sent {s}, got {g} (step {step})"
        );
    }
    assert_eq!(sent.lane, got.lane);
}

#[test]
fn vehicle_states_round_trip_within_one_step_of_resolution() {
    let states = [
        VehicleState::car(0.0, 0.0, 0),
        VehicleState::car(4999.99, 33.33, 1),
        VehicleState {
            position: 1234.567,
            speed: 27.777,
            acceleration: -3.456,
            length: 12.3,
            lane: 1,
        },
        VehicleState {
            position: 10485.0,
            speed: 70.0,
            acceleration: 15.0,
            length: 30.0,
            lane: 0,
        },
    ];
    for (i, state) in states.iter().enumerate() {
        let ego = Message::EgoState {
            time_ms: 5,
            state: *state,
        };
        let f = encode_message(&ego, counter(1)).unwrap().unwrap();
        assert_eq!(f.raw_id(), 0x100);
        let Input::Ego(got) = decode_input(&f).unwrap() else {
            panic!("not ego")
        };
        assert_close(state, &got);

        for role in SensorRole::ALL {
            let m = Message::Sensor {
                time_ms: 5,
                role,
                state: Some(*state),
            };
            let f = encode_message(&m, counter(2)).unwrap().unwrap();
            let Input::Sensor(r, Some(got)) = decode_input(&f).unwrap() else {
                panic!("no object")
            };
            assert_eq!(r, role);
            assert_close(state, &got);
        }

        let platoon = PlatoonInfo {
            platoon_id: 7,
            index: i as u8,
            size: 4,
        };
        let v2v = Message::V2v {
            time_ms: 5,
            vehicle_id: 40_000,
            state: *state,
            platoon,
        };
        let f = encode_message(&v2v, counter(3)).unwrap().unwrap();
        assert!(f.is_fd());
        let Input::V2v {
            vehicle_id,
            state: got,
            platoon: p,
        } = decode_input(&f).unwrap()
        else {
            panic!("not v2v")
        };
        assert_eq!((vehicle_id, p), (40_000, platoon));
        assert_close(state, &got);
    }
}

#[test]
fn no_object_is_length_0_and_decodes_to_none() {
    for role in SensorRole::ALL {
        let m = Message::Sensor {
            time_ms: 0,
            role,
            state: None,
        };
        let f = encode_message(&m, counter(0)).unwrap().unwrap();
        assert_eq!(decode_input(&f).unwrap(), Input::Sensor(role, None));
    }
}

#[test]
fn values_outside_the_dbc_are_refused_by_name() {
    let with = |f: fn(&mut VehicleState)| {
        let mut state = VehicleState::car(100.0, 20.0, 0);
        f(&mut state);
        encode_message(&Message::EgoState { time_ms: 0, state }, counter(0)).unwrap()
    };
    assert_eq!(
        with(|s| s.position = -1.0),
        Err(EncodeError::OutOfRange("position"))
    );
    assert_eq!(
        with(|s| s.speed = 90.0),
        Err(EncodeError::OutOfRange("speed"))
    );
    assert_eq!(
        with(|s| s.acceleration = -25.0),
        Err(EncodeError::OutOfRange("acceleration"))
    );
    assert_eq!(
        with(|s| s.length = 40.0),
        Err(EncodeError::OutOfRange("length"))
    );
    assert_eq!(with(|s| s.lane = 4), Err(EncodeError::OutOfRange("lane")));
    assert_eq!(
        with(|s| s.speed = f32::NAN),
        Err(EncodeError::NotFinite("speed"))
    );
    assert_eq!(
        with(|s| s.position = f32::INFINITY),
        Err(EncodeError::NotFinite("position"))
    );
    let v2v = Message::V2v {
        time_ms: 0,
        vehicle_id: 70_000,
        state: VehicleState::car(100.0, 20.0, 1),
        platoon: PlatoonInfo {
            platoon_id: 1,
            index: 0,
            size: 1,
        },
    };
    assert_eq!(
        encode_message(&v2v, counter(0)).unwrap(),
        Err(EncodeError::OutOfRange("vehicle id"))
    );
    assert_eq!(
        encode_message(&Message::CancelJoin { time_ms: 0 }, counter(0)),
        None,
        "the planner's messages go out as encode_join"
    );
    assert_eq!(
        EncodeError::OutOfRange("speed").to_string(),
        "speed is outside its DBC range"
    );
}

#[test]
fn clock_and_join_assignments_round_trip() {
    let f = encode_clock(123_400, counter(7)).unwrap();
    assert_eq!(f.raw_id(), 0x080);
    assert_eq!(decode_input(&f).unwrap(), Input::Clock { time_ms: 123_400 });
    for request in [
        JoinRequest::None,
        JoinRequest::Join(65_535),
        JoinRequest::Cancel,
    ] {
        let a = JoinAssignment {
            request,
            number: 200,
        };
        let f = encode_join(&a, counter(1)).unwrap();
        assert_eq!(decode_input(&f).unwrap(), Input::Join(a));
    }
    let too_big = JoinAssignment {
        request: JoinRequest::Join(65_536),
        number: 0,
    };
    assert_eq!(
        encode_join(&too_big, counter(1)),
        Err(EncodeError::OutOfRange("platoon id"))
    );
}

#[test]
fn commands_round_trip_and_status_codes_are_the_dbc_value_tables() {
    let command = Command {
        acceleration: -2.345,
        lane_change: Some(1),
        state: JoinState::ChangingLane,
        reason: Reason::ChangingLane,
    };
    let (c, s) = encode_command(&command, 70_000, counter(2), counter(3)).unwrap();
    let got = decode_command(&c).unwrap();
    assert!(
        (got.acceleration - -2.345).abs() <= 0.011,
        "{}",
        got.acceleration
    );
    assert_eq!(got.lane_change, Some(1));
    let status = decode_status(&s).unwrap();
    assert_eq!(status.state, 2);
    assert_eq!(status.reason, Reason::ChangingLane.code());
    assert_eq!(status.dropped_frames, u16::MAX, "saturates");
    assert!(decode_command(&s).is_err() && decode_status(&c).is_err());

    let keep = Command {
        lane_change: None,
        ..command
    };
    let (c, _) = encode_command(&keep, 0, counter(0), counter(0)).unwrap();
    assert_eq!(decode_command(&c).unwrap().lane_change, None);
    let bad = Command {
        acceleration: f32::NAN,
        ..command
    };
    assert_eq!(
        encode_command(&bad, 0, counter(0), counter(0)),
        Err(EncodeError::NotFinite("acceleration request"))
    );

    // The DBC's value table names every state as the controller does.
    for state in JoinState::ALL {
        let mut m = frames::ControllerStatus::try_from(&[0u8; 8][..]).unwrap();
        m.set_state_raw_val(state.code());
        assert_eq!(format!("{:?}", m.state()), state.name());
    }
    // And every reason code is defined in the DBC, under the reason's name.
    let verdict = Verdict {
        rule: Rule::LaneChangeTtc,
        vehicle: Some(Role::FollowerPlatoon),
        measured: 1.0,
        required: 2.0,
    };
    let reasons = [
        (Reason::Cruise, "Cruise"),
        (Reason::Decision(Action::Hold), "Decision"),
        (
            Reason::Substituted {
                requested: Action::ChangeLane,
                applied: Action::Hold,
                verdict,
            },
            "Substituted",
        ),
        (Reason::Holding(Action::Hold), "Holding"),
        (Reason::ChangingLane, "ChangingLane"),
        (Reason::GapClosing, "GapClosing"),
        (Reason::Platooning, "Platooning"),
        (
            Reason::Abandoned(AbandonCause::ShieldVeto(verdict)),
            "AbandonedShieldVeto",
        ),
        (
            Reason::Abandoned(AbandonCause::DecisionLimit),
            "AbandonedDecisionLimit",
        ),
        (
            Reason::Abandoned(AbandonCause::LaneChangeTimeout),
            "AbandonedLaneChangeTimeout",
        ),
        (
            Reason::Abandoned(AbandonCause::TargetLost),
            "AbandonedTargetLost",
        ),
        (
            Reason::Abandoned(AbandonCause::Cancelled),
            "AbandonedCancelled",
        ),
        (
            Reason::Abandoned(AbandonCause::PersistentFault(Fault::EgoStale)),
            "AbandonedPersistentFault",
        ),
        (Reason::Fallback(Fault::EgoStale), "FallbackEgoStale"),
        (
            Reason::Fallback(Fault::SensorStale(Role::FollowerMixed)),
            "FallbackSensorStale",
        ),
        (
            Reason::Fallback(Fault::V2vStale(Role::TargetLeader)),
            "FallbackV2vStale",
        ),
        (
            Reason::Fallback(Fault::Rejected(controller::MessageError::Outdated)),
            "FallbackRejected",
        ),
        (
            Reason::Fallback(Fault::Observation(
                controller::ObservationError::InvalidRoad,
            )),
            "FallbackObservation",
        ),
        (
            Reason::Fallback(Fault::PolicyOutput),
            "FallbackPolicyOutput",
        ),
    ];
    for (reason, name) in reasons {
        let mut m = frames::ControllerStatus::try_from(&[0u8; 8][..]).unwrap();
        m.set_reason_raw_val(reason.code());
        let decoded = m.reason();
        assert!(
            !matches!(decoded, ControllerStatusReason::_Other(_)),
            "{name} undefined"
        );
        assert_eq!(format!("{decoded:?}"), name);
    }
    let _ = ControllerStatusState::Cruising;
}

#[test]
fn frames_refuse_extended_ids_and_long_payloads() {
    assert!(Frame::new(0x800, &[]).is_err());
    assert!(Frame::new(0x7ff, &[0; 16]).is_ok());
    assert!(Frame::new(0x100, &[0; 17]).is_err());
    assert_eq!(
        format!("{:?}", Frame::new(0x80, &[1, 0xab]).unwrap()),
        "080#01AB"
    );
    assert_eq!(
        format!("{:?}", Frame::new(0x120, &[0; 9]).unwrap()),
        "120##0000000000000000000"
    );
    let names: Vec<_> = ids().iter().map(|r| r.0).collect();
    assert_eq!(names.len(), 10);
}

#[test]
fn error_and_log_texts_name_the_problem() {
    use can::rx::DropReason;
    use can::signals::DecodeError;
    use can::{CandumpLine, CycleError, FrameError};
    assert_eq!(
        FrameError::ExtendedId(0x800).to_string(),
        "id 0x800 is not a standard 11-bit id"
    );
    assert_eq!(
        FrameError::TooLong(17).to_string(),
        "17 bytes, more than the 16 of any frame"
    );
    assert_eq!(
        DecodeError::NotAnInput(0x300).to_string(),
        "frame 0x300 is not received here"
    );
    assert_eq!(
        DecodeError::WrongLength(0x100).to_string(),
        "frame 0x100 has the wrong length"
    );
    assert_eq!(
        DecodeError::Undefined("request").to_string(),
        "request holds a value the DBC does not define"
    );
    assert_eq!(
        CycleError::TooManyFrames.to_string(),
        "more than 40 frames in one transmit cycle"
    );
    assert_eq!(
        CycleError::NotSent(0x300).to_string(),
        "id 0x300 is not sent by this node"
    );
    let names: Vec<String> = DropReason::ALL.iter().map(|r| r.to_string()).collect();
    assert_eq!(
        names,
        [
            "unknown_id",
            "wrong_length",
            "wrong_crc",
            "invalid_counter",
            "repeated",
            "wrong_sequence",
            "message_invalid"
        ]
    );
    let frame = Frame::new(0x100, &[0xab, 0x01]).unwrap();
    let line = CandumpLine {
        time_s: 1.5,
        interface: "vcan0",
        frame: &frame,
    };
    assert_eq!(line.to_string(), "(1.500000) vcan0 100#AB01");
    assert!(
        !Frame::new(0x100, &[0; 8]).unwrap().is_fd(),
        "8 bytes is classic CAN"
    );
    assert!(Frame::new(0x120, &[0; 9]).unwrap().is_fd());
}

#[test]
fn a_frame_of_an_id_outside_the_dbc_is_not_an_input() {
    let f = Frame::new(0x555, &[0; 8]).unwrap();
    assert_eq!(decode_input(&f), Err(can::DecodeError::NotAnInput(0x555)));
    let short = Frame::new(0x100, &[0; 7]).unwrap();
    assert_eq!(
        decode_input(&short),
        Err(can::DecodeError::WrongLength(0x100))
    );
}
