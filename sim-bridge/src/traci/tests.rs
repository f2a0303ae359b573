//! Byte-array tests: requests against the bytes the reference Python client produces,
//! replies against bytes captured from SUMO 1.28.

use super::*;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn message(batch: &Batch) -> Vec<u8> {
    let mut out = Vec::new();
    batch.encode_message(&mut out).unwrap();
    out
}

// ---- requests (expected bytes printed by traci.connection._sendCmd) -----------------

#[test]
fn set_speed_matches_reference_client() {
    let mut b = Batch::new();
    b.set_vehicle_speed("v1", 12.5);
    assert_eq!(
        message(&b),
        hex("00 00 00 16 12 c4 40 00 00 00 02 76 31 0b 40 29 00 00 00 00 00 00")
    );
}

#[test]
fn set_parameter_matches_reference_client() {
    let mut b = Batch::new();
    b.set_vehicle_parameter("c0", "carFollowModel.ccds", "30");
    assert_eq!(
        message(&b),
        hex("00 00 00 31 2d c4 7e 00 00 00 02 63 30 0f 00 00 00 02 0c 00 00 00 13 63 61 72 46 6f 6c 6c 6f 77 4d 6f 64 65 6c 2e 63 63 64 73 0c 00 00 00 02 33 30")
    );
}

#[test]
fn change_lane_matches_reference_client() {
    let mut b = Batch::new();
    b.change_lane("v0", 1, 2.0);
    assert_eq!(
        message(&b),
        hex("00 00 00 1d 19 c4 13 00 00 00 02 76 30 0f 00 00 00 02 08 01 0b 40 00 00 00 00 00 00 00")
    );
}

#[test]
fn get_leader_matches_reference_client() {
    let mut b = Batch::new();
    b.get_vehicle_leader("c0", 100.0);
    assert_eq!(
        message(&b),
        hex("00 00 00 16 12 a4 68 00 00 00 02 63 30 0b 40 59 00 00 00 00 00 00")
    );
}

#[test]
fn subscriptions_match_reference_client() {
    let mut b = Batch::new();
    b.subscribe_vehicle("v0", &[ids::vehicle::SPEED, ids::vehicle::LANE_POSITION]);
    assert_eq!(
        message(&b),
        hex("00 00 00 1f 1b d4 c1 d0 00 00 00 00 00 00 c1 d0 00 00 00 00 00 00 00 00 00 02 76 30 02 40 56")
    );
    b.clear();
    b.subscribe_context(
        ids::cmd::SUBSCRIBE_VEHICLE_CONTEXT,
        "c0",
        ids::cmd::GET_VEHICLE_VARIABLE,
        50.0,
        &[(ids::vehicle::SPEED, None)],
    );
    assert_eq!(
        message(&b),
        hex("00 00 00 27 23 84 c1 d0 00 00 00 00 00 00 c1 d0 00 00 00 00 00 00 00 00 00 02 63 30 a4 40 49 00 00 00 00 00 00 01 40")
    );
}

/// setColor and the GUI commands, each byte counted by hand (message length, command
/// length, command id, variable, object id, typed value) and the same as the reference
/// client's `_sendCmd` gives.
#[test]
fn color_and_gui_commands_match_reference_client() {
    let mut b = Batch::new();
    b.set_vehicle_color("v0", [255, 0, 0, 255]);
    // 18 bytes; command of 14: c4 45, "v0", colour 11 r g b a.
    assert_eq!(
        message(&b),
        hex("00 00 00 12 0e c4 45 00 00 00 02 76 30 11 ff 00 00 ff")
    );
    let view = "56 69 65 77 20 23 30"; // "View #0"
    b.clear();
    b.gui_track_vehicle(ids::gui::DEFAULT_VIEW, "v0");
    assert_eq!(
        message(&b),
        hex(&format!(
            "00 00 00 19 15 cc a6 00 00 00 07 {view} 0c 00 00 00 02 76 30"
        ))
    );
    b.clear();
    b.gui_set_zoom(ids::gui::DEFAULT_VIEW, 2000.0);
    // 2000.0 = 0x409f400000000000.
    assert_eq!(
        message(&b),
        hex(&format!(
            "00 00 00 1b 17 cc a0 00 00 00 07 {view} 0b 40 9f 40 00 00 00 00 00"
        ))
    );
    b.clear();
    b.gui_set_schema(ids::gui::DEFAULT_VIEW, ViewSchema::RealWorld);
    assert_eq!(
        message(&b),
        hex(&format!(
            "00 00 00 21 1d cc a2 00 00 00 07 {view} 0c 00 00 00 0a 72 65 61 6c 20 77 6f 72 6c 64"
        ))
    );
    b.clear();
    b.gui_screenshot(
        ids::gui::DEFAULT_VIEW,
        std::path::Path::new("/tmp/a.png"),
        Some((1200, 500)),
    );
    // Compound of 3: the file name, width 1200 = 0x4b0, height 500 = 0x1f4.
    assert_eq!(
        message(&b),
        hex(&format!(
            "00 00 00 30 2c cc a5 00 00 00 07 {view} 0f 00 00 00 03 \
             0c 00 00 00 0a 2f 74 6d 70 2f 61 2e 70 6e 67 09 00 00 04 b0 09 00 00 01 f4"
        ))
    );
    b.clear();
    b.gui_screenshot(ids::gui::DEFAULT_VIEW, std::path::Path::new("a.png"), None);
    // The view's own size: -1 and -1.
    assert_eq!(
        message(&b),
        hex(&format!(
            "00 00 00 2b 27 cc a5 00 00 00 07 {view} 0f 00 00 00 03 \
             0c 00 00 00 05 61 2e 70 6e 67 09 ff ff ff ff 09 ff ff ff ff"
        ))
    );
}

/// A screenshot file name SUMO could not be given (not UTF-8) or a size past its ints
/// fails the batch when it is sent, naming the problem.
#[test]
fn unsendable_screenshots_fail_the_batch() {
    use std::os::unix::ffi::OsStrExt as _;
    let mut b = Batch::new();
    b.gui_screenshot(
        ids::gui::DEFAULT_VIEW,
        std::path::Path::new(std::ffi::OsStr::from_bytes(b"\xff.png")),
        None,
    );
    let err = b.encode_message(&mut Vec::new()).unwrap_err();
    assert!(err.to_string().contains("not UTF-8"), "{err}");
    b.clear();
    b.gui_screenshot(
        ids::gui::DEFAULT_VIEW,
        std::path::Path::new("a.png"),
        Some((1 << 31, 500)),
    );
    let err = b.encode_message(&mut Vec::new()).unwrap_err();
    assert!(err.to_string().contains("past i32"), "{err}");
}

#[test]
fn simulation_step_matches_reference_client() {
    let mut b = Batch::new();
    b.simulation_step(0.0);
    assert_eq!(
        message(&b),
        hex("00 00 00 0e 0a 02 00 00 00 00 00 00 00 00")
    );
}

#[test]
fn long_command_uses_extended_length_like_reference_client() {
    let key = "k".repeat(150);
    let value = "v".repeat(150);
    let mut b = Batch::new();
    b.set_vehicle_parameter("c0", &key, &value);
    let bytes = message(&b);
    let mut expected =
        hex("00 00 01 4c 00 00 00 01 48 c4 7e 00 00 00 02 63 30 0f 00 00 00 02 0c 00 00 00 96");
    expected.extend(key.as_bytes());
    expected.extend(hex("0c 00 00 00 96"));
    expected.extend(value.as_bytes());
    assert_eq!(bytes, expected);
}

#[test]
fn step_is_sent_last_whatever_the_call_order() {
    let mut b = Batch::new();
    let step = b.simulation_step(0.0);
    let set = b.set_vehicle_speed("v1", 12.5);
    assert_eq!((step, set), (0, 0), "indices are taken at call time");
    assert_eq!(b.len(), 2);
    let bytes = message(&b);
    // set first, then the step
    assert_eq!(bytes.get(4..6), Some(&[0x12, 0xc4][..]));
    assert_eq!(
        bytes.get(bytes.len() - 10..bytes.len() - 8),
        Some(&[0x0a, 0x02][..])
    );
}

// ---- replies (bytes captured from SUMO 1.28 with the Python client) ----------------

#[test]
fn decodes_leader_reply() {
    let mut b = Batch::new();
    b.get_vehicle_leader("c0", 100.0);
    let reply = hex("07 a4 00 00 00 00 00 1e b4 68 00 00 00 02 63 30 0f 00 00 00 02 0c 00 00 00 02 76 31 0b 40 49 c0 d5 98 ce 38 00");
    let mut r = Replies::new();
    r.decode(&b, &reply).unwrap();
    let (id, gap) = r.value(0).unwrap().as_leader().unwrap();
    assert_eq!(id, "v1");
    assert_eq!(gap, 51.506518459980725);
}

#[test]
fn decodes_empty_neighbors_reply() {
    let mut b = Batch::new();
    b.get(
        ids::cmd::GET_VEHICLE_VARIABLE,
        ids::vehicle::NEIGHBORS,
        "c0",
        Some(Arg::UByte(2)),
    );
    let reply = hex("07 a4 00 00 00 00 00 0e b4 bf 00 00 00 02 63 30 0f 00 00 00 00");
    let mut r = Replies::new();
    r.decode(&b, &reply).unwrap();
    assert_eq!(r.value(0).unwrap(), &Value::Neighbors(vec![]));
}

const COLLISION_REPLY: &str = "07 ab 00 00 00 00 00 60 bb 23 00 00 00 00 0f 00 00 00 05 09 00 00 00 01 0c 00 00 00 02 76 31 0c 00 00 00 02 76 30 0c 00 00 00 03 68 64 76 0c 00 00 00 03 68 64 76 0b 40 44 00 00 00 00 00 00 0b 40 36 f2 87 42 29 d3 29 0c 00 00 00 09 63 6f 6c 6c 69 73 69 6f 6e 0c 00 00 00 03 65 5f 30 0b 40 62 c0 00 00 00 00 00";

#[test]
fn decodes_collisions_reply() {
    let mut b = Batch::new();
    b.get_simulation(ids::simulation::COLLISIONS);
    let mut r = Replies::new();
    r.decode(&b, &hex(COLLISION_REPLY)).unwrap();
    let list = r.value(0).unwrap().as_collisions().unwrap();
    assert_eq!(
        list,
        &[Collision {
            collider: "v1".into(),
            victim: "v0".into(),
            collider_type: "hdv".into(),
            victim_type: "hdv".into(),
            collider_speed: 40.0,
            victim_speed: 22.947376380168098,
            kind: "collision".into(),
            lane: "e_0".into(),
            pos: 150.0,
        }]
    );
}

#[test]
fn every_truncation_of_a_reply_is_an_error() {
    let mut b = Batch::new();
    b.get_simulation(ids::simulation::COLLISIONS);
    let full = hex(COLLISION_REPLY);
    let mut r = Replies::new();
    for cut in 0..full.len() {
        let err = r.decode(&b, &full[..cut]).unwrap_err();
        assert!(
            matches!(
                err.problem,
                Problem::Truncated { .. } | Problem::BadLength(_)
            ),
            "cut {cut}: {err}"
        );
    }
}

#[test]
fn error_status_becomes_a_failed_answer_and_later_answers_still_decode() {
    let mut b = Batch::new();
    b.set_vehicle_speed("nope", 1.0);
    b.close();
    let msg = b"Vehicle 'nope' is not known.";
    let mut reply = vec![7 + msg.len() as u8, 0xc4, 0xff, 0, 0, 0, msg.len() as u8];
    reply.extend(msg);
    reply.extend(hex("07 7f 00 00 00 00 00"));
    let mut r = Replies::new();
    r.decode(&b, &reply).unwrap();
    match r.get(0) {
        Some(Answer::Failed(f)) => {
            assert_eq!(f.command, 0xc4);
            assert_eq!(f.kind, FailureKind::Error);
            assert_eq!(f.message, "Vehicle 'nope' is not known.");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(r.get(1), Some(&Answer::Done));
    assert!(r.check().is_err());
}

#[test]
fn answer_for_another_command_is_rejected() {
    let mut b = Batch::new();
    b.close();
    let err = Replies::new()
        .decode(&b, &hex("07 c4 00 00 00 00 00"))
        .unwrap_err();
    assert_eq!(
        err.problem,
        Problem::UnexpectedCommand {
            expected: 0x7f,
            found: 0xc4
        }
    );
    assert_eq!(err.offset, 1);
}

#[test]
fn trailing_bytes_are_rejected() {
    let mut b = Batch::new();
    b.close();
    let err = Replies::new()
        .decode(&b, &hex("07 7f 00 00 00 00 00 99"))
        .unwrap_err();
    assert_eq!(err.problem, Problem::TrailingBytes(1));
}

/// A step reply with one vehicle variable subscription (speed 0x40 = 12.5, lane index
/// 0x52 = 1) and one simulation subscription (departed ids ["a"]), laid out as
/// TraCIServer::processSingleSubscription writes them.
fn step_reply() -> Vec<u8> {
    let mut v = hex("07 02 00 00 00 00 00 00 00 00 02");
    // vehicle: [0][len][e4]["v0"][2 vars] [40 00 0b 12.5] [52 00 09 1]
    let body = hex("e4 00 00 00 02 76 30 02 40 00 0b 40 29 00 00 00 00 00 00 52 00 09 00 00 00 01");
    v.push(0);
    v.extend(((body.len() + 5) as i32).to_be_bytes());
    v.extend(&body);
    let body = hex("eb 00 00 00 00 01 74 00 0e 00 00 00 01 00 00 00 01 61");
    v.push(0);
    v.extend(((body.len() + 5) as i32).to_be_bytes());
    v.extend(&body);
    v
}

#[test]
fn decodes_step_subscription_results() {
    let mut b = Batch::new();
    b.simulation_step(0.0);
    let mut r = Replies::new();
    r.decode(&b, &step_reply()).unwrap();
    assert_eq!(r.answers(), &[Answer::Stepped]);
    let v0 = r.step().vehicle("v0").unwrap();
    assert_eq!(v0.f64(ids::vehicle::SPEED), Some(12.5));
    assert_eq!(v0.i32(ids::vehicle::LANE_INDEX), Some(1));
    assert_eq!((v0.len(), v0.is_empty()), (2, false));
    assert!(VarValues::default().is_empty());
    let sim = r.step().simulation().unwrap();
    assert_eq!(
        sim.string_list(ids::simulation::DEPARTED_IDS),
        Some(&["a".to_string()][..])
    );
    // Decoding again reuses the entries and gives the same result.
    r.decode(&b, &step_reply()).unwrap();
    assert_eq!(r.step().responses().len(), 2);
    for cut in 0..step_reply().len() {
        assert!(r.decode(&b, &step_reply()[..cut]).is_err());
    }
}

#[test]
fn subscription_variable_error_is_kept_per_variable() {
    let mut b = Batch::new();
    b.simulation_step(0.0);
    let mut v = hex("07 02 00 00 00 00 00 00 00 00 01");
    let body = hex("e4 00 00 00 02 76 30 01 40 ff 0c 00 00 00 03 62 61 64");
    v.push(0);
    v.extend(((body.len() + 5) as i32).to_be_bytes());
    v.extend(&body);
    let mut r = Replies::new();
    r.decode(&b, &v).unwrap();
    let vars = r.step().vehicle("v0").unwrap();
    assert_eq!(vars.get(ids::vehicle::SPEED), None);
    assert_eq!(vars.iter().next(), Some((ids::vehicle::SPEED, Err("bad"))));
}

#[test]
fn reader_rejects_huge_counts_without_allocating() {
    let mut r = Reader::new(&[0x7f, 0xff, 0xff, 0xff, 0, 0]);
    let err = r.count(1, "n").unwrap_err();
    assert_eq!(err.problem, Problem::BadLength(i64::from(i32::MAX)));
    let mut r = Reader::new(&[0xff, 0xff, 0xff, 0xff]);
    assert_eq!(r.string("s").unwrap_err().problem, Problem::BadLength(-1));
}

#[test]
fn deeply_nested_compounds_are_refused() {
    let mut bytes = Vec::new();
    for _ in 0..100 {
        bytes.extend(hex("0f 00 00 00 01"));
    }
    bytes.extend(hex("09 00 00 00 01"));
    let err = Value::decode(&mut Reader::new(&bytes)).unwrap_err();
    assert_eq!(err.problem, Problem::TooDeep);
}

#[test]
fn clients_and_batches_can_move_to_worker_threads() {
    fn assert_send<T: Send>() {}
    assert_send::<Client>();
    assert_send::<Batch>();
    assert_send::<Replies>();
}

#[test]
fn refused_subscription_skips_the_partial_response_sumo_appends() {
    // Captured: subscribe("ghost", [speed]) then close.
    let mut b = Batch::new();
    b.subscribe_vehicle("ghost", &[ids::vehicle::SPEED]);
    b.close();
    let mut reply = hex("40 d4 ff 00 00 00 39 43 6f 75 6c 64 20 6e 6f 74 20 61 64 64 20 73 75 62 73 63 72 69 70 74 69 6f 6e 2e 20 56 65 68 69 63 6c 65 20 27 67 68 6f 73 74 27 20 69 73 20 6e 6f 74 20 6b 6e 6f 77 6e 2e 00 00 00 00 34 e4 00 00 00 05 67 68 6f 73 74 01 40 ff 0c 00 00 00 1d 56 65 68 69 63 6c 65 20 27 67 68 6f 73 74 27 20 69 73 20 6e 6f 74 20 6b 6e 6f 77 6e 2e");
    reply.extend(hex("07 7f 00 00 00 00 00"));
    let mut r = Replies::new();
    r.decode(&b, &reply).unwrap();
    match r.get(0) {
        Some(Answer::Failed(f)) => assert_eq!(
            f.message,
            "Could not add subscription. Vehicle 'ghost' is not known."
        ),
        other => panic!("{other:?}"),
    }
    assert_eq!(r.get(1), Some(&Answer::Done));
}

/// A response's length must cover at least its length byte and id, and no more than
/// the bytes there are: anything else is a bad length at the response, not a misread
/// later on.
#[test]
fn a_response_length_outside_its_bounds_is_a_bad_length() {
    let mut b = Batch::new();
    b.get_vehicle_leader("c0", 100.0);
    let reply = |len: u8| {
        let mut v = hex("07 a4 00 00 00 00 00 1e b4 68 00 00 00 02 63 30 0f 00 00 00 02 0c 00 00 00 02 76 31 0b 40 49 c0 d5 98 ce 38 00");
        v[7] = len;
        v
    };
    for len in [1, 31] {
        let err = Replies::new().decode(&b, &reply(len)).unwrap_err();
        assert_eq!(
            (err.what, err.problem, err.offset),
            ("response length", Problem::BadLength(i64::from(len)), 7),
            "length {len}"
        );
    }
    // Two bytes (length and id) pass the bound; what follows cannot fit in them.
    let err = Replies::new().decode(&b, &reply(2)).unwrap_err();
    assert_ne!(err.what, "response length", "{err:?}");
    assert!(Replies::new().decode(&b, &reply(30)).is_ok());
}

/// A step reply announcing more subscription responses than its bytes can hold (each
/// takes at least 7) is refused at the count, before anything is read or allocated.
#[test]
fn a_step_reply_with_too_many_responses_is_refused_at_the_count() {
    let mut b = Batch::new();
    b.simulation_step(0.0);
    let mut v = step_reply();
    let after_count = v.len() - 11;
    // More than fit at 7 bytes each, few enough to fit at 5 or 4.
    let n = after_count / 7 + 1;
    assert!(n * 5 <= after_count);
    v[7..11].copy_from_slice(&(n as i32).to_be_bytes());
    let err = Replies::new().decode(&b, &v).unwrap_err();
    assert_eq!(err.what, "number of subscription responses", "{err:?}");
    assert_eq!(err.offset, 7);
}

/// A response's announced length must be its content's: a byte to spare inside it, or a
/// length too short for what it holds, is an error at the response's end.
#[test]
fn a_response_must_end_where_its_length_says() {
    let mut b = Batch::new();
    b.get_vehicle_leader("c0", 100.0);
    let leader = hex("07 a4 00 00 00 00 00 1e b4 68 00 00 00 02 63 30 0f 00 00 00 02 0c 00 00 00 02 76 31 0b 40 49 c0 d5 98 ce 38 00");
    let mut roomy = leader.clone();
    roomy[7] = 32;
    roomy.extend([0x99, 0x99]);
    let err = Replies::new().decode(&b, &roomy).unwrap_err();
    assert_eq!(
        (err.what, err.problem, err.offset),
        ("end of response", Problem::TrailingBytes(2), 37)
    );
    let mut short = leader;
    short[7] = 29;
    let err = Replies::new().decode(&b, &short).unwrap_err();
    assert_eq!(
        (err.what, err.problem, err.offset),
        ("end of response", Problem::BadLength(36), 37)
    );
}

/// Without the partial response SUMO sometimes appends, a refused subscription is
/// followed directly by the next answer, which is not skipped.
#[test]
fn a_refused_subscription_without_a_partial_response_skips_nothing() {
    let mut b = Batch::new();
    b.subscribe_vehicle("ghost", &[ids::vehicle::SPEED]);
    b.close();
    let mut reply = hex("40 d4 ff 00 00 00 39 43 6f 75 6c 64 20 6e 6f 74 20 61 64 64 20 73 75 62 73 63 72 69 70 74 69 6f 6e 2e 20 56 65 68 69 63 6c 65 20 27 67 68 6f 73 74 27 20 69 73 20 6e 6f 74 20 6b 6e 6f 77 6e 2e");
    reply.extend(hex("07 7f 00 00 00 00 00"));
    let mut r = Replies::new();
    r.decode(&b, &reply).unwrap();
    assert!(matches!(r.get(0), Some(Answer::Failed(_))));
    assert_eq!(r.get(1), Some(&Answer::Done));
}
