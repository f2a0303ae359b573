//! The controller behind the bus: the same decisions as the controller fed directly, and
//! the receive checks' drops and fallbacks.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can::demo::{Scene, PLATOON, STEP_MS};
use can::e2e::Protected;
use can::frames;
use can::rx::{DropReason, ECU_RX, MAX_ERRORS};
use can::signals::decode_input;
use can::{Ecu, Frame, JoinAssignment, JoinRequest, Transmitter};
use controller::state_machine::{Fault, JoinState, Reason};
use controller::{Baseline, Command, Controller, ControllerConfig, Message};

fn join() -> JoinAssignment {
    JoinAssignment {
        request: JoinRequest::Join(PLATOON),
        number: 1,
    }
}

fn ecu() -> Ecu<Baseline> {
    Ecu::new(Controller::new(
        ControllerConfig::DEFAULT,
        Baseline::default(),
    ))
}

/// Runs `steps` steps through the bus, `tamper` changing each step's frames on the way.
fn run_on_bus(
    steps: usize,
    mut tamper: impl FnMut(usize, &mut Vec<Frame>),
) -> (Vec<Command>, Ecu<Baseline>) {
    let mut scene = Scene::new();
    let mut ecu = ecu();
    let mut tx = Transmitter::new(&ECU_RX);
    let mut commands = Vec::new();
    for step in 0..steps {
        let time_ms = step as u64 * STEP_MS;
        let frames = tx
            .cycle(&scene.messages(time_ms), &join(), time_ms as u32)
            .unwrap();
        let mut frames = frames.to_vec();
        tamper(step, &mut frames);
        let mut ticked = None;
        for f in &frames {
            if let Some(out) = ecu.receive(f) {
                ticked = Some(out);
            }
        }
        let out = ticked.expect("the clock frame ticks the controller");
        assert_eq!(out.time_ms, time_ms);
        assert!(out.frames.is_some());
        scene.advance(&(&out.command).into());
        commands.push(out.command);
    }
    (commands, ecu)
}

#[test]
fn the_bus_gives_the_decisions_of_the_controller_fed_the_decoded_values() {
    let steps = 300;
    let (on_bus, ecu) = run_on_bus(steps, |_, _| {});

    // The same scene, the controller fed directly with what the frames decode to.
    let mut scene = Scene::new();
    let mut car = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let mut tx = Transmitter::new(&ECU_RX);
    for (step, bus_command) in on_bus.iter().enumerate() {
        let time_ms = step as u64 * STEP_MS;
        let frames = tx
            .cycle(&scene.messages(time_ms), &join(), time_ms as u32)
            .unwrap();
        for f in &frames {
            if let Some(m) = decode_input(f).unwrap().into_message(time_ms) {
                car.receive(m).unwrap();
            }
        }
        if step == 0 {
            car.receive(Message::JoinRequest {
                time_ms,
                platoon_id: PLATOON,
            })
            .unwrap();
        }
        let command = car.tick(time_ms);
        assert_eq!(&command, bus_command, "step {step}");
        scene.advance(&(&command).into());
    }
    assert_eq!(ecu.rx().dropped().total(), 0);
    assert_eq!(ecu.counts(), Default::default());
    assert!(
        on_bus.iter().any(|c| c.state == JoinState::Joining),
        "the planner's assignment started a join"
    );
    assert!(
        on_bus.iter().any(|c| c.lane_change.is_some()),
        "the join got as far as a lane change"
    );
}

fn is_id<M: Protected>(f: &Frame) -> bool {
    f.id() == M::ID
}

#[test]
fn lost_ego_frames_make_the_ego_state_stale() {
    let (commands, ecu) = run_on_bus(40, |step, frames| {
        if step >= 20 {
            frames.retain(|f| !is_id::<frames::EgoState>(f));
        }
    });
    assert_eq!(
        ecu.rx().dropped().total(),
        0,
        "lost frames are not dropped ones"
    );
    assert!(commands[..20]
        .iter()
        .all(|c| c.reason != Reason::Fallback(Fault::EgoStale)));
    let stale = commands[20..]
        .iter()
        .filter(|c| c.reason == Reason::Fallback(Fault::EgoStale));
    assert!(stale.count() > 0, "{:?}", commands.last());
    assert!(commands[20..].iter().all(|c| c.lane_change.is_none()));
}

#[test]
fn corrupted_crcs_are_dropped_and_a_message_that_keeps_failing_goes_stale() {
    // From step 10 every ego frame has a flipped bit; from step 30 they are good again.
    let (commands, ecu) = run_on_bus(60, |step, frames| {
        if (10..30).contains(&step) {
            for f in frames.iter_mut().filter(|f| is_id::<frames::EgoState>(f)) {
                let mut data = f.data().to_vec();
                data[4] ^= 0x01;
                *f = Frame::new(u32::from(f.raw_id()), &data).unwrap();
            }
        }
    });
    assert_eq!(ecu.dropped(DropReason::WrongCrc), 20);
    let ego_id = <frames::EgoState as Protected>::ID;
    assert!(
        !ecu.rx().is_invalid(ego_id),
        "valid again after good frames"
    );
    // Invalid after MAX_ERRORS errors: the next MAX_ERRORS good frames are dropped too.
    assert_eq!(
        ecu.dropped(DropReason::MessageInvalid),
        u32::from(MAX_ERRORS)
    );
    assert!(commands[10..35]
        .iter()
        .any(|c| c.reason == Reason::Fallback(Fault::EgoStale)));
    assert!(commands[50..]
        .iter()
        .all(|c| c.reason != Reason::Fallback(Fault::EgoStale)));
}

#[test]
fn duplicated_and_reordered_frames_are_dropped_by_their_counters() {
    let (_, ecu) = run_on_bus(30, |step, frames| {
        if step == 5 {
            // Every input frame twice.
            let dup: Vec<Frame> = frames[..frames.len() - 1].to_vec();
            frames.splice(0..0, dup);
        }
    });
    // Ego, the four objects and the assignment repeat their counters; of the four
    // beacons, which share an id, the first three copies are behind the last one sent
    // (out of sequence) and the last repeats it.
    assert_eq!(ecu.dropped(DropReason::Repeated), 1 + 4 + 1 + 1);
    assert_eq!(ecu.dropped(DropReason::WrongSequence), 3);

    // A frame replayed from 300 ms earlier: behind the sequence, dropped, and the
    // sequence stays.
    let mut old = None;
    let (_, ecu) = run_on_bus(30, |step, frames| {
        if step == 9 {
            old = frames.iter().copied().find(is_id::<frames::EgoState>);
        }
        if step == 12 {
            frames.insert(0, old.unwrap());
        }
    });
    assert_eq!(ecu.dropped(DropReason::WrongSequence), 1);
    assert_eq!(ecu.rx().dropped().total(), 1);
}

#[test]
fn after_two_lost_frames_in_a_row_the_sequence_is_taken_up_again() {
    // Steps 10 and 11 lose their ego frame: step 12's is 3 ahead, dropped; step 13's
    // follows it and is taken.
    let (commands, ecu) = run_on_bus(30, |step, frames| {
        if step == 10 || step == 11 {
            frames.retain(|f| !is_id::<frames::EgoState>(f));
        }
    });
    assert_eq!(ecu.dropped(DropReason::WrongSequence), 1);
    assert_eq!(ecu.rx().dropped().total(), 1);
    let ego = <frames::EgoState as Protected>::ID;
    assert!(!ecu.rx().is_invalid(ego));
    assert!(
        commands[14..]
            .iter()
            .all(|c| c.reason != Reason::Fallback(Fault::EgoStale)),
        "fresh ego data again from step 13"
    );
}

#[test]
fn frames_of_unknown_ids_and_wrong_lengths_are_dropped_and_counted() {
    let mut ecu = ecu();
    assert!(ecu.receive(&Frame::new(0x555, &[0; 8]).unwrap()).is_none());
    assert!(ecu.receive(&Frame::new(0x100, &[0; 7]).unwrap()).is_none());
    // The ECU's own command is not an input.
    assert!(ecu.receive(&Frame::new(0x300, &[0; 8]).unwrap()).is_none());
    assert_eq!(ecu.dropped(DropReason::UnknownId), 2);
    assert_eq!(ecu.dropped(DropReason::WrongLength), 1);
}

#[test]
fn a_silent_periodic_message_times_out_after_three_periods() {
    let (_, ecu) = run_on_bus(10, |step, frames| {
        if step >= 5 {
            frames.retain(|f| !is_id::<frames::ObjectPm>(f));
        }
    });
    let pm = <frames::ObjectPm as Protected>::ID;
    let fm = <frames::ObjectFm as Protected>::ID;
    // A step's inputs are received before its clock, at the previous clock's time: the
    // last pm frame (step 4's) at 300 ms.
    assert!(ecu.rx().timed_out(pm, 601));
    assert!(!ecu.rx().timed_out(fm, 900));
    assert!(
        !ecu.rx().timed_out(pm, 600),
        "300 ms after the last one is not yet a timeout"
    );
}

#[test]
fn counter_15_a_lost_frame_and_invalid_messages_are_told_apart() {
    use can::e2e;
    let ego = <frames::EgoState as Protected>::ID;
    let mut rx = can::RxChecks::new(&ECU_RX);
    let mut tx = Transmitter::new(&ECU_RX);
    let frame = |tx: &mut Transmitter<8>| {
        let m = Message::EgoState {
            time_ms: 0,
            state: controller::VehicleState::car(100.0, 20.0, 0),
        };
        can::signals::encode_message(&m, tx.counter(ego).unwrap())
            .unwrap()
            .unwrap()
    };
    assert_eq!(rx.check(0, &frame(&mut tx)), Ok(()));
    // One frame lost: taken, and counted as lost.
    let _lost = frame(&mut tx);
    assert_eq!(rx.check(100, &frame(&mut tx)), Ok(()));
    assert_eq!(rx.lost(ego), 1);
    // Counter 15 with a right CRC.
    let good = frame(&mut tx);
    let mut data = good.data().to_vec();
    data[1] |= 0x0f;
    data[0] = e2e::crc(ego, &data);
    let fifteen = Frame::new(0x100, &data).unwrap();
    assert_eq!(rx.check(200, &fifteen), Err(DropReason::InvalidCounter));
    // Five errors make the message invalid.
    for _ in 0..4 {
        assert_eq!(rx.check(200, &fifteen), Err(DropReason::InvalidCounter));
    }
    assert!(rx.is_invalid(ego));
    assert!(!rx.is_invalid(<frames::ObjectPm as Protected>::ID));
    assert_eq!(rx.check(300, &good), Err(DropReason::MessageInvalid));
}

#[test]
fn a_command_beyond_the_signal_range_goes_out_saturated_and_is_counted() {
    // 30 m/s with a standing car 3 m ahead: the ACC law brakes far harder than -20 m/s².
    let mut ecu = ecu();
    let mut tx = Transmitter::new(&ECU_RX);
    let ego = controller::VehicleState::car(1000.0, 30.0, 0);
    let ahead = controller::VehicleState::car(1007.0, 0.0, 0);
    let mut messages = vec![Message::EgoState {
        time_ms: 0,
        state: ego,
    }];
    for role in controller::SensorRole::ALL {
        let state = (role == controller::SensorRole::PredecessorMixed).then_some(ahead);
        messages.push(Message::Sensor {
            time_ms: 0,
            role,
            state,
        });
    }
    let none = JoinAssignment {
        request: JoinRequest::None,
        number: 0,
    };
    let mut out = None;
    for f in tx.cycle(&messages, &none, 0).unwrap() {
        out = ecu.receive(&f).or(out);
    }
    let out = out.unwrap();
    assert!(out.command.acceleration < -20.48, "{:?}", out.command);
    let (command, _) = out.frames.unwrap();
    assert_eq!(
        can::signals::decode_command(&command).unwrap().acceleration,
        -20.48
    );
    assert_eq!(ecu.counts().saturated, 1);
}
