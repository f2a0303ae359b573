//! Each frame fault against the ECU node: the bad frames are dropped and counted by the
//! receive checks, and the controller falls back as docs/CAN.md says.

use super::*;
use can::demo::{Scene, PLATOON, STEP_MS};
use can::rx::DropReason;
use can::{Ecu, JoinAssignment, JoinRequest, Transmitter};
use controller::state_machine::{AbandonCause, Fault, Reason};
use controller::{Baseline, Command, Controller, ControllerConfig};

/// `steps` steps of the demo scene through `spec`'s faults into an ECU node.
fn run(spec: &str, steps: u64) -> (Vec<Command>, Ecu<Baseline>, FrameFaultCounts) {
    let spec: FrameFaultSpec = spec.parse().unwrap();
    let mut injector = FrameFaultInjector::new(spec, 7);
    let mut ecu = Ecu::new(Controller::new(
        ControllerConfig::DEFAULT,
        Baseline::default(),
    ));
    let mut tx = Transmitter::new(&ECU_RX);
    let mut scene = Scene::new();
    let assignment = JoinAssignment {
        request: JoinRequest::Join(PLATOON),
        number: 1,
    };
    let mut commands = Vec::new();
    for step in 0..steps {
        let t = step * STEP_MS;
        let frames = tx.cycle(&scene.messages(t), &assignment, t as u32).unwrap();
        let mut tick = None;
        for f in injector.pass(step, t, &frames) {
            if let Some(out) = ecu.receive(&f) {
                tick = Some(out);
            }
        }
        let out = tick.expect("the clock frame passes every fault");
        scene.advance(&(&out.command).into());
        commands.push(out.command);
    }
    (commands, ecu, injector.counts())
}

fn fallbacks(commands: &[Command], fault: Fault) -> usize {
    commands
        .iter()
        .filter(|c| c.reason == Reason::Fallback(fault))
        .count()
}

#[test]
fn specs_parse_print_and_name_their_errors() {
    let spec: FrameFaultSpec = "drop=0.1,delay=200,crc=0.01,stop=EgoState@5000"
        .parse()
        .unwrap();
    assert_eq!(
        spec.to_string(),
        "drop=0.1,crc=0.01,delay=200,stop=EgoState@5000"
    );
    assert_eq!(spec.to_string().parse::<FrameFaultSpec>().unwrap(), spec);
    assert!("none".parse::<FrameFaultSpec>().unwrap().is_none());
    for (bad, problem) in [
        ("drop=2", "a share must be in [0, 1]"),
        ("delay=150", "a delay must be a multiple of the 100 ms step"),
        (
            "stop=Radar@10",
            "not a message the ECU receives (see can/dbc/platoon.dbc)",
        ),
        (
            "jam=1",
            "unknown fault (drop, delay, dup, reorder, crc, repeat, skip, flip, stop)",
        ),
        ("drop", "not key=value"),
    ] {
        assert_eq!(
            bad.parse::<FrameFaultSpec>().unwrap_err().problem,
            problem,
            "{bad}"
        );
    }
}

#[test]
fn without_faults_nothing_is_dropped_or_falls_back() {
    let (commands, ecu, counts) = run("none", 100);
    assert_eq!(ecu.rx().dropped().total(), 0);
    assert_eq!(
        counts.frames,
        100 * 9,
        "ego, four objects, four beacons a step"
    );
    assert!(commands
        .iter()
        .all(|c| !matches!(c.reason, Reason::Fallback(_))));
}

#[test]
fn corrupted_crcs_and_flipped_bits_are_dropped_as_wrong_crcs() {
    for spec in ["crc=1", "flip=1"] {
        let (commands, ecu, counts) = run(spec, 20);
        assert_eq!(
            u64::from(ecu.dropped(DropReason::WrongCrc)),
            20 * 9,
            "{spec}"
        );
        assert_eq!(counts.crc + counts.flipped, 20 * 9, "{spec}");
        assert!(
            fallbacks(&commands, Fault::EgoStale) > 0,
            "{spec}: no ego data at all"
        );
        assert!(commands.iter().all(|c| c.lane_change.is_none()), "{spec}");
    }
}

#[test]
fn repeated_and_skipped_counters_are_dropped_by_reason() {
    let (_, ecu, counts) = run("repeat=1", 20);
    assert!(counts.repeated > 0);
    // Every frame but each id's first repeats its predecessor's counter.
    assert_eq!(
        u64::from(ecu.dropped(DropReason::Repeated)),
        counts.repeated
    );
    let (_, ecu, counts) = run("skip=1", 20);
    // Every frame but each id's first jumps 3 ahead of the one sent before it.
    assert_eq!(counts.skipped, 20 * 9 - 6);
    assert_eq!(
        u64::from(ecu.dropped(DropReason::WrongSequence)),
        counts.skipped
    );
}

#[test]
fn a_stopped_sender_goes_stale_and_the_rest_flows() {
    let (commands, ecu, counts) = run("stop=EgoState@2000", 60);
    assert_eq!(counts.stopped, 40);
    assert_eq!(
        ecu.rx().dropped().total(),
        0,
        "missing frames are not bad frames"
    );
    let ego = <frames::EgoState as Protected>::ID;
    assert!(ecu.rx().timed_out(ego, 5900));
    assert_eq!(fallbacks(&commands[..20], Fault::EgoStale), 0);
    // Stale from 300 ms after the last frame on: fallback, and the join given up.
    for c in &commands[25..] {
        assert!(
            matches!(
                c.reason,
                Reason::Fallback(Fault::EgoStale)
                    | Reason::Abandoned(AbandonCause::PersistentFault(Fault::EgoStale))
            ),
            "{:?}",
            c.reason
        );
        assert!(c.lane_change.is_none());
    }
}

#[test]
fn duplicates_are_dropped_and_change_no_decision() {
    let (clean, _, _) = run("none", 100);
    let (commands, ecu, counts) = run("dup=1", 100);
    assert_eq!(counts.duplicated, 100 * 9);
    assert!(ecu.dropped(DropReason::Repeated) > 0);
    assert_eq!(commands, clean);
}

#[test]
fn delayed_frames_arrive_whole_steps_later() {
    let (commands, ecu, _) = run("delay=200", 60);
    assert_eq!(ecu.rx().dropped().total(), 0);
    // Nothing in the first two steps: no ego state yet.
    assert_eq!(fallbacks(&commands[..2], Fault::EgoStale), 2);
    assert_eq!(fallbacks(&commands[2..], Fault::EgoStale), 0);
}

#[test]
fn losses_and_reordering_are_survived() {
    let (commands, ecu, counts) = run("drop=0.1,reorder=0.05", 300);
    assert!(counts.dropped > 100 && counts.reordered > 10, "{counts:?}");
    assert!(ecu.rx().dropped().total() > 0);
    let fallback = commands
        .iter()
        .filter(|c| matches!(c.reason, Reason::Fallback(_)))
        .count();
    assert!(fallback < 150, "{fallback} of 300 ticks fell back");
}
