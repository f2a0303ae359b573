//! The state machine's unit tests.

use super::*;
use crate::baseline::Baseline;
use crate::longitudinal::acc;
use crate::messages::PlatoonInfo;
use crate::policy::Decision;
use crate::shield::{Rule, ShieldMode};
use crate::{Feature, Observation};

/// A policy that always asks for the same action.
#[derive(Debug, Clone, Copy)]
struct Always(Action);

impl Policy for Always {
    fn decide(&self, _: &Observation) -> Decision {
        Decision {
            action: self.0,
            outputs: [0.0; 6],
        }
    }
}

const PLATOON: u32 = 7;

/// Joiner at 1000 m, 30 m/s on the mixed lane; a 3-car platoon whose tail (id 12)
/// is 15 m ahead, leader (id 10) 35 m ahead; the next platoon's leader (id 20) at
/// 960 m (gap 36 m to the joiner's rear), all at 30 m/s.
struct Scene {
    ego: VehicleState,
    sensors: [Option<VehicleState>; 4],
    beacons: [(u32, VehicleState, PlatoonInfo); 4],
}

impl Scene {
    fn new() -> Self {
        let info = |platoon_id, index, size| PlatoonInfo {
            platoon_id,
            index,
            size,
        };
        Scene {
            ego: VehicleState::car(1000.0, 30.0, 0),
            sensors: [
                None,
                None,
                Some(VehicleState::car(1015.0, 30.0, 1)),
                Some(VehicleState::car(960.0, 30.0, 1)),
            ],
            beacons: [
                (10, VehicleState::car(1035.0, 30.0, 1), info(PLATOON, 0, 3)),
                (11, VehicleState::car(1025.0, 30.0, 1), info(PLATOON, 1, 3)),
                (12, VehicleState::car(1015.0, 30.0, 1), info(PLATOON, 2, 3)),
                (20, VehicleState::car(960.0, 30.0, 1), info(8, 0, 2)),
            ],
        }
    }

    /// Moves the next platoon's leader (id 20), which is also the sensed `fp`.
    fn set_following_leader(&mut self, state: VehicleState) {
        self.beacons[3].1 = state;
        self.sensors[3] = Some(state);
    }

    /// Feeds everything: ego, sensors and every beacon.
    fn feed<P: Policy>(&self, c: &mut Controller<P>, t: Millis) {
        feed_beacons(c, self, t, &self.beacons.map(|(id, _, _)| id));
    }
}

fn request_join<P: Policy>(c: &mut Controller<P>, t: Millis) {
    c.receive(Message::JoinRequest {
        time_ms: t,
        platoon_id: PLATOON,
    })
    .unwrap();
}

fn close(a: f32, b: f32) {
    assert!((a - b).abs() < 1e-4, "{a} != {b}");
}

#[test]
fn cruising_is_acc_behind_the_mixed_lane_predecessor() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let mut scene = Scene::new();
    scene.ego.speed = 25.0;
    scene.sensors[0] = Some(VehicleState::car(1044.0, 25.0, 0)); // gap 40 m
    scene.feed(&mut c, 0);
    let cmd = c.tick(0);
    // CC: min(1.5, 27.78 - 25) = 1.5; ACC: -(1/1.5)(0.1 (-40 + 37.5 + 2)) = 0.0333.
    close(cmd.acceleration, 0.05 / 1.5);
    assert_eq!(
        (cmd.state, cmd.reason, cmd.lane_change),
        (JoinState::Cruising, Reason::Cruise, None)
    );
}

#[test]
fn well_placed_target_goes_all_the_way_to_platooning() {
    // Everybody drives 30 m/s: the mixed lane's desired speed too, so that the lane
    // change at constant speed is not capped by it.
    let config = ControllerConfig {
        cruise_speed: 30.0,
        ..ControllerConfig::DEFAULT
    };
    let mut c = Controller::new(config, Baseline::default());
    let mut scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    let cmd = c.tick(0);
    assert_eq!(cmd.state, JoinState::ChangingLane);
    assert_eq!(cmd.lane_change, Some(1));
    assert_eq!(cmd.reason, Reason::Decision(Action::ChangeLane));
    assert_eq!(cmd.acceleration, 0.0);
    // Still on lane 0: the lane change is commanded again.
    scene.feed(&mut c, 100);
    let cmd = c.tick(100);
    assert_eq!(
        (cmd.state, cmd.lane_change),
        (JoinState::ChangingLane, Some(1))
    );
    // On the platoon lane: CACC behind the tail (gap 11 m, spacing 5 m):
    // a5 (5 - 11) = -0.04 * -6 = 0.24, all speeds equal.
    scene.ego.lane = 1;
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    assert_eq!(
        (cmd.state, cmd.reason, cmd.lane_change),
        (JoinState::GapClosing, Reason::GapClosing, None)
    );
    close(cmd.acceleration, 0.24);
    // The gap closes to 5.3 m: Platooning, and it stays there.
    scene.ego.position = 1005.7;
    scene.feed(&mut c, 300);
    assert_eq!(c.tick(300).state, JoinState::Platooning);
    scene.ego.position = 1003.0;
    scene.feed(&mut c, 400);
    assert_eq!(c.tick(400).state, JoinState::Platooning);
}

#[test]
fn decisions_come_every_fifth_tick_and_actions_are_held() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Brake1));
    let mut scene = Scene::new();
    // Under the mixed lane's speed, so that only the action sets the command.
    scene.ego.speed = 27.0;
    request_join(&mut c, 0);
    let mut reasons = [Reason::Cruise; 11];
    for (i, reason) in reasons.iter_mut().enumerate() {
        let t = i as Millis * 100;
        scene.feed(&mut c, t);
        let cmd = c.tick(t);
        assert_eq!(cmd.state, JoinState::Joining);
        close(cmd.acceleration, -1.0);
        *reason = cmd.reason;
    }
    let decided: [bool; 11] = reasons.map(|r| r == Reason::Decision(Action::Brake1));
    assert_eq!(
        decided,
        [true, false, false, false, false, true, false, false, false, false, true]
    );
    assert_eq!(reasons[1], Reason::Holding(Action::Brake1));
}

#[test]
fn veto_abandons_and_substitute_replaces() {
    let mut scene = Scene::new();
    // Following leader 16 m behind the joiner's rear closing at 9 m/s: TTC 1.78 s.
    // It is also the joiner's landing follower fp, which the default rules check.
    scene.set_following_leader(VehicleState::car(980.0, 39.0, 1));
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    let cmd = c.tick(0);
    assert_eq!(cmd.state, JoinState::Abandoned);
    assert_eq!(cmd.lane_change, None);
    let Reason::Abandoned(AbandonCause::ShieldVeto(v)) = cmd.reason else {
        panic!("{:?}", cmd.reason)
    };
    assert_eq!(
        (v.rule, v.vehicle),
        (Rule::LaneChangeTtc, Some(Role::FollowerPlatoon))
    );
    scene.feed(&mut c, 100);
    assert_eq!(c.tick(100).state, JoinState::Cruising);

    let mut config = ControllerConfig::DEFAULT;
    config.shield.mode = ShieldMode::Substitute;
    let mut c = Controller::new(config, Always(Action::ChangeLane));
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    let cmd = c.tick(0);
    assert_eq!(cmd.state, JoinState::Joining);
    assert_eq!(cmd.lane_change, None);
    assert!(matches!(
        cmd.reason,
        Reason::Substituted {
            requested: Action::ChangeLane,
            applied: Action::Hold,
            ..
        }
    ));
}

/// A policy whose outputs overflowed: its argmax (ChangeLane) must not be obeyed.
struct Overflowed;

impl Policy for Overflowed {
    fn decide(&self, _: &Observation) -> Decision {
        Decision {
            action: Action::ChangeLane,
            outputs: [f32::NAN, f32::INFINITY, 0.0, 0.0, 0.0, 0.0],
        }
    }
}

#[test]
fn non_finite_policy_output_falls_back_without_lane_change() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Overflowed);
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    let cmd = c.tick(0);
    assert_eq!(cmd.lane_change, None);
    assert_eq!(cmd.reason, Reason::Fallback(Fault::PolicyOutput));
    assert_eq!(cmd.reason.code(), 25);
    assert!(cmd.acceleration.is_finite());
}

#[test]
fn stale_sensor_falls_back_then_abandons() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    // Only ego and V2V keep coming; the sensors last reported at t = 0.
    let mut last = None;
    for i in 4..=10 {
        let t = i * 100;
        c.receive(Message::EgoState {
            time_ms: t,
            state: scene.ego,
        })
        .unwrap();
        for (vehicle_id, state, platoon) in scene.beacons {
            c.receive(Message::V2v {
                time_ms: t,
                vehicle_id,
                state,
                platoon,
            })
            .unwrap();
        }
        let cmd = c.tick(t);
        assert_eq!(cmd.lane_change, None);
        last = Some(cmd);
        if i < 9 {
            assert_eq!(
                cmd.reason,
                Reason::Fallback(Fault::SensorStale(Role::PredecessorMixed))
            );
            assert_eq!(cmd.state, JoinState::Joining);
        }
    }
    // 5 fallbacks (t = 400..800) are tolerated; the 6th abandons.
    let cmd = last.unwrap();
    assert_eq!(
        cmd.state,
        JoinState::Cruising,
        "abandoned at t = 900, cruising at 1000"
    );
}

#[test]
fn nan_message_is_rejected_and_the_next_tick_falls_back() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    let mut bad = scene.ego;
    bad.speed = f32::NAN;
    let err = c
        .receive(Message::EgoState {
            time_ms: 0,
            state: bad,
        })
        .unwrap_err();
    assert_eq!(err, MessageError::NonFinite(crate::messages::Field::Speed));
    let cmd = c.tick(0);
    assert_eq!(cmd.reason, Reason::Fallback(Fault::Rejected(err)));
    assert_eq!(cmd.lane_change, None);
    // Out of range is caught too, and the data held is the last good one.
    bad.speed = 120.0;
    assert_eq!(
        c.receive(Message::EgoState {
            time_ms: 50,
            state: bad
        }),
        Err(MessageError::OutOfRange(crate::messages::Field::Speed))
    );
    let cmd = c.tick(100);
    assert!(matches!(cmd.reason, Reason::Fallback(Fault::Rejected(_))));
    // Then the decision goes through (the ego state of t = 0 is still fresh).
    let cmd = c.tick(200);
    assert_eq!(cmd.state, JoinState::ChangingLane);
}

/// A request made before the car has heard its platoon: the join waits (lane kept, ACC,
/// not counted as fallback ticks in a row) and decides on the first tick the tail is heard;
/// once it has decided, a lost tail abandons at once.
#[test]
fn a_join_waits_for_its_platoons_first_beacon_within_the_grace_period() {
    let config = ControllerConfig {
        decision_every: 1,
        ..ControllerConfig::DEFAULT
    };
    assert!(config.target_grace_ms > 100 * (u32::from(config.max_fallback_ticks) + 1));
    let mut c = Controller::new(config, Always(Action::Accelerate1));
    let scene = Scene::new();
    request_join(&mut c, 0);
    // Only the ego and its sensors until 800 ms: more ticks than max_fallback_ticks.
    for t in (0..=800).step_by(100) {
        feed_own_sensors(&mut c, &scene, t);
        let cmd = c.tick(t);
        assert_eq!(cmd.reason, Reason::Fallback(Fault::V2vStale(Role::Target)));
        assert_eq!((cmd.state, cmd.lane_change), (JoinState::Joining, None));
    }
    // A rejected message now is one fallback tick, not the last of too many.
    scene.feed(&mut c, 900);
    let mut bad = scene.ego;
    bad.speed = f32::NAN;
    let err = c
        .receive(Message::EgoState {
            time_ms: 900,
            state: bad,
        })
        .unwrap_err();
    assert_eq!(c.tick(900).reason, Reason::Fallback(Fault::Rejected(err)));
    scene.feed(&mut c, 950);
    assert_eq!(c.tick(950).reason, Reason::Decision(Action::Accelerate1));
    // Now the tail goes silent for good: decided joins do not wait.
    let mut late = Scene::new();
    late.beacons[2].2.platoon_id = 99;
    late.feed(&mut c, 1000);
    assert_eq!(
        c.tick(1000).reason,
        Reason::Abandoned(AbandonCause::TargetLost)
    );
}

#[test]
fn stale_ego_holds_zero_acceleration_through_the_jerk_limit() {
    let mut config = ControllerConfig::DEFAULT;
    config.longitudinal.max_jerk = 10.0; // 1 m/s² per 100 ms tick
    let mut c = Controller::new(config, Always(Action::Accelerate2));
    let mut scene = Scene::new();
    scene.ego.speed = 20.0; // far under the lane's speed: no speed cap
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    close(c.tick(0).acceleration, 1.0);
    scene.feed(&mut c, 100);
    close(c.tick(100).acceleration, 2.0);
    let cmd = c.tick(500); // ego last seen at 100: 400 ms > 300 ms
    assert_eq!(cmd.reason, Reason::Fallback(Fault::EgoStale));
    close(cmd.acceleration, 1.0);
}

#[test]
fn lost_target_decision_limit_timeout_and_cancel_abandon() {
    // Target lost: no beacon from the requested platoon's tail, past the grace period.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Hold));
    let mut scene = Scene::new();
    scene.beacons[2].2.platoon_id = 99;
    request_join(&mut c, 0);
    let grace = Millis::from(ControllerConfig::DEFAULT.target_grace_ms);
    for t in (0..=grace).step_by(100) {
        scene.feed(&mut c, t);
        let cmd = c.tick(t);
        assert_eq!(cmd.reason, Reason::Fallback(Fault::V2vStale(Role::Target)));
        assert_eq!(cmd.state, JoinState::Joining);
    }
    scene.feed(&mut c, grace + 100);
    assert_eq!(
        c.tick(grace + 100).reason,
        Reason::Abandoned(AbandonCause::TargetLost)
    );

    // Decision limit.
    let config = ControllerConfig {
        max_decisions: 2,
        decision_every: 1,
        ..ControllerConfig::DEFAULT
    };
    let mut c = Controller::new(config, Always(Action::Hold));
    let scene = Scene::new();
    request_join(&mut c, 0);
    for t in [0, 100] {
        scene.feed(&mut c, t);
        assert_eq!(c.tick(t).reason, Reason::Decision(Action::Hold));
    }
    scene.feed(&mut c, 200);
    assert_eq!(
        c.tick(200).reason,
        Reason::Abandoned(AbandonCause::DecisionLimit)
    );

    // Lane change never completes.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
    request_join(&mut c, 0);
    let mut t = 0;
    let mut cmd = None;
    while t <= 3100 {
        scene.feed(&mut c, t);
        let this = c.tick(t);
        if t <= 3000 {
            assert_eq!(this.state, JoinState::ChangingLane, "t = {t}");
        }
        cmd = Some(this);
        t += 100;
    }
    assert_eq!(
        cmd.unwrap().reason,
        Reason::Abandoned(AbandonCause::LaneChangeTimeout)
    );

    // Cancel while joining.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Hold));
    request_join(&mut c, 0);
    scene.feed(&mut c, 0);
    assert_eq!(c.tick(0).state, JoinState::Joining);
    assert_eq!(
        c.receive(Message::JoinRequest {
            time_ms: 0,
            platoon_id: 1
        }),
        Err(MessageError::JoinInProgress)
    );
    c.receive(Message::CancelJoin { time_ms: 50 }).unwrap();
    scene.feed(&mut c, 100);
    assert_eq!(
        c.tick(100).reason,
        Reason::Abandoned(AbandonCause::Cancelled)
    );
}

#[test]
fn future_timestamps_cannot_keep_data_fresh() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let scene = Scene::new();
    // Before the first tick nothing can be checked on arrival...
    c.receive(Message::EgoState {
        time_ms: 1_000_000,
        state: scene.ego,
    })
    .unwrap();
    // ... but the first tick drops it, and data from now on is accepted again.
    assert_eq!(c.tick(0).reason, Reason::Fallback(Fault::EgoStale));
    scene.feed(&mut c, 100);
    assert_eq!(c.tick(100).reason, Reason::Cruise);
    // After a tick, a message beyond tick + period + skew (100 + 100 + 100) is refused.
    assert_eq!(
        c.receive(Message::EgoState {
            time_ms: 301,
            state: scene.ego
        }),
        Err(MessageError::FromTheFuture)
    );
    assert_eq!(
        c.tick(200).reason,
        Reason::Fallback(Fault::Rejected(MessageError::FromTheFuture))
    );
}

#[test]
fn a_slow_lane_change_is_rechecked_and_aborted_when_it_turns_unsafe() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
    let mut scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    assert_eq!(c.tick(0).state, JoinState::ChangingLane);
    scene.feed(&mut c, 100);
    assert_eq!(c.tick(100).lane_change, Some(1));
    // The ego is still on lane 0 when the next platoon's leader (fp) speeds up.
    scene.set_following_leader(VehicleState::car(980.0, 39.0, 1));
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    assert_eq!((cmd.state, cmd.lane_change), (JoinState::Abandoned, None));
    assert!(matches!(
        cmd.reason,
        Reason::Abandoned(AbandonCause::ShieldVeto(v)) if v.vehicle == Some(Role::FollowerPlatoon)
    ));
}

#[test]
fn v2v_table_is_bounded_and_outdated_messages_are_ignored() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let info = PlatoonInfo {
        platoon_id: 1,
        index: 0,
        size: 1,
    };
    for id in 0..V2V_CAPACITY as u32 {
        c.receive(Message::V2v {
            time_ms: 0,
            vehicle_id: id,
            state: VehicleState::car(0.0, 1.0, 1),
            platoon: info,
        })
        .unwrap();
    }
    let extra = Message::V2v {
        time_ms: 100,
        vehicle_id: 999,
        state: VehicleState::car(0.0, 1.0, 1),
        platoon: info,
    };
    assert_eq!(c.receive(extra), Err(MessageError::V2vTableFull));
    // Once the oldest beacon is past the forget horizon it makes room.
    let later = Message::V2v {
        time_ms: 2500,
        vehicle_id: 999,
        state: VehicleState::car(0.0, 1.0, 1),
        platoon: info,
    };
    assert_eq!(c.receive(later), Ok(()));
    let older = Message::V2v {
        time_ms: 2000,
        vehicle_id: 999,
        state: VehicleState::car(0.0, 1.0, 1),
        platoon: info,
    };
    assert_eq!(c.receive(older), Err(MessageError::Outdated));
    let bad = PlatoonInfo { index: 3, ..info };
    assert_eq!(
        c.receive(Message::V2v {
            time_ms: 0,
            vehicle_id: 5,
            state: VehicleState::car(0.0, 1.0, 1),
            platoon: bad
        }),
        Err(MessageError::InvalidPlatoonInfo)
    );
}

/// A message stamped the same as the data held replaces it (only older ones are
/// refused).
#[test]
fn a_message_as_new_as_the_held_one_replaces_it() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let ego = |speed| Message::EgoState {
        time_ms: 100,
        state: VehicleState::car(1000.0, speed, 0),
    };
    assert_eq!(c.receive(ego(20.0)), Ok(()));
    assert_eq!(c.receive(ego(30.0)), Ok(()));
    let sensor = Message::Sensor {
        time_ms: 100,
        role: SensorRole::PredecessorMixed,
        state: None,
    };
    assert_eq!(c.receive(sensor), Ok(()));
    assert_eq!(c.receive(sensor), Ok(()));
    assert_eq!(
        c.receive(Message::EgoState {
            time_ms: 99,
            state: VehicleState::car(1000.0, 30.0, 0),
        }),
        Err(MessageError::Outdated)
    );
}

#[test]
fn the_decision_interval_is_the_ticks_between_decisions() {
    assert_eq!(ControllerConfig::DEFAULT.decision_interval_s(), 0.5);
    let fast = ControllerConfig {
        tick_ms: 50,
        decision_every: 4,
        ..ControllerConfig::DEFAULT
    };
    assert_eq!(fast.decision_interval_s(), 0.2);
}

/// A policy that holds and keeps the last observation it was shown.
#[derive(Debug, Default)]
struct Watching(core::cell::Cell<Option<Observation>>);

impl Policy for Watching {
    fn decide(&self, observation: &Observation) -> Decision {
        self.0.set(Some(*observation));
        Decision {
            action: Action::Hold,
            outputs: [0.0; 6],
        }
    }
}

/// `lf` is the nearest platoon leader behind the target on the platoon lane: not a
/// leader farther back, not one ahead of the target, not one on the mixed lane, not a
/// member, and not the target platoon's own leader.
#[test]
fn the_following_leader_is_the_nearest_platoon_leader_behind_the_target() {
    let info = |platoon_id, index, size| PlatoonInfo {
        platoon_id,
        index,
        size,
    };
    let lf_seen = |extra: &[(u32, VehicleState, PlatoonInfo)]| {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Watching::default());
        let scene = Scene::new();
        scene.feed(&mut c, 0);
        for &(vehicle_id, state, platoon) in extra {
            c.receive(Message::V2v {
                time_ms: 0,
                vehicle_id,
                state,
                platoon,
            })
            .unwrap();
        }
        request_join(&mut c, 0);
        c.tick(0);
        let o = c.policy().0.get().expect("a decision");
        (
            o.get(crate::Feature::SpeedLf),
            o.get(crate::Feature::DistanceInterval),
        )
    };
    // The scene's own lf: id 20 at 960 m, 30 m/s; d_int from the target's rear (1011) to
    // lf's front: 51 m.
    assert_eq!(lf_seen(&[]), (30.0, 51.0));
    let decoys = [
        // Farther back.
        (30, VehicleState::car(900.0, 25.0, 1), info(9, 0, 2)),
        // Ahead of the target.
        (31, VehicleState::car(1100.0, 26.0, 1), info(10, 0, 2)),
        // On the mixed lane, just behind the target.
        (32, VehicleState::car(1005.0, 27.0, 0), info(11, 0, 2)),
        // A member, not a leader, just behind the target.
        (33, VehicleState::car(1000.0, 28.0, 1), info(12, 1, 2)),
        // Level with the target: not behind it.
        (35, VehicleState::car(1015.0, 24.0, 1), info(14, 0, 2)),
    ];
    assert_eq!(lf_seen(&decoys), (30.0, 51.0));
    // A leader nearer behind the target than id 20 is the new lf.
    let nearer = [(34, VehicleState::car(990.0, 29.0, 1), info(13, 0, 2))];
    assert_eq!(lf_seen(&nearer), (29.0, 21.0));
}

/// The jerk limit works per tick: with 50 ms ticks a 4 m/s³ limit allows 0.2 m/s² of
/// change per tick, not the 0.4 of the default 100 ms.
#[test]
fn the_jerk_limit_uses_the_tick_period() {
    let mut config = ControllerConfig {
        tick_ms: 50,
        ..ControllerConfig::DEFAULT
    };
    config.longitudinal.max_jerk = 4.0;
    let mut c = Controller::new(config, Baseline::default());
    // Alone at 20 m/s on the mixed lane: CC wants +1.5 towards 27.8 m/s.
    c.receive(Message::EgoState {
        time_ms: 0,
        state: VehicleState::car(1000.0, 20.0, 0),
    })
    .unwrap();
    for role in SensorRole::ALL {
        c.receive(Message::Sensor {
            time_ms: 0,
            role,
            state: None,
        })
        .unwrap();
    }
    let command = c.tick(0);
    assert_eq!(command.reason, Reason::Cruise);
    close(command.acceleration, 0.2);
}

/// The defaults with the jerk limit off, so a command is the law's acceleration itself.
fn without_jerk_limit() -> ControllerConfig {
    let mut config = ControllerConfig::DEFAULT;
    config.longitudinal.max_jerk = f32::INFINITY;
    config
}

#[test]
fn cruising_brakes_at_least_what_staying_behind_a_braking_predecessor_takes() {
    let config = without_jerk_limit();
    let params = config.longitudinal;
    let mut c = Controller::new(config, Baseline::default());
    // 12 m/s, 6 m behind a car at 12 m/s braking at 2 m/s²: SUMO's ACC asks only
    // -(0.1 (-6 + 18 + 2)) / 1.5 = -0.933; the floor asks for more.
    let ego = VehicleState::car(1000.0, 12.0, 0);
    let pm = VehicleState {
        acceleration: -2.0,
        ..VehicleState::car(1010.0, 12.0, 0)
    };
    c.receive(Message::EgoState {
        time_ms: 0,
        state: ego,
    })
    .unwrap();
    for role in SensorRole::ALL {
        let state = (role == SensorRole::PredecessorMixed).then_some(pm);
        c.receive(Message::Sensor {
            time_ms: 0,
            role,
            state,
        })
        .unwrap();
    }
    let command = c.tick(0);
    assert_eq!(command.reason, Reason::Cruise);
    let needed = crate::longitudinal::decel_to_keep_behind(&ego, &pm, &params);
    assert!(
        needed > params.cc_decel && needed < params.max_decel,
        "{needed}"
    );
    close(
        acc(&ego, Some(&pm), config.cruise_speed, &params),
        -0.1 * 14.0 / 1.5,
    );
    close(command.acceleration, -needed);
}

#[test]
fn the_controller_keeps_the_configuration_it_was_given() {
    let mut config = without_jerk_limit();
    config.max_decisions = 7;
    config.cruise_speed = 20.0;
    let c = Controller::new(config, Baseline::default());
    assert_eq!(c.config(), &config);
    assert_ne!(c.config(), &ControllerConfig::DEFAULT);
}

#[test]
fn a_stale_predecessor_is_dead_reckoned_and_only_ever_brakes() {
    let config = without_jerk_limit();
    let params = config.longitudinal;
    let mut c = Controller::new(config, Baseline::default());
    let ego = VehicleState::car(1000.0, 25.0, 0);
    let front = VehicleState::car(1030.0, 20.0, 0);
    c.receive(Message::Sensor {
        time_ms: 0,
        role: SensorRole::PredecessorMixed,
        state: Some(front),
    })
    .unwrap();
    // Only the ego state keeps coming: the predecessor is 500 ms old at t = 500.
    c.receive(Message::EgoState {
        time_ms: 500,
        state: ego,
    })
    .unwrap();
    let cmd = c.tick(500);
    assert_eq!(
        cmd.reason,
        Reason::Fallback(Fault::SensorStale(Role::PredecessorMixed))
    );
    // Where it would be now at its last speed: 1030 + 20 m/s x 0.5 s.
    let mut reckoned = front;
    reckoned.position = 1040.0;
    let expected = guarded_acc(&ego, Some(&reckoned), config.cruise_speed, &params).min(0.0);
    let unreckoned = guarded_acc(&ego, Some(&front), config.cruise_speed, &params).min(0.0);
    assert!(
        expected < -1.0 && expected > -params.max_decel,
        "{expected}"
    );
    assert!(
        (expected - unreckoned).abs() > 0.3,
        "{expected} vs {unreckoned}"
    );
    close(cmd.acceleration, expected);
}

#[test]
fn without_a_predecessor_the_fallback_is_cc_towards_the_lanes_speed_braking_only() {
    let config = without_jerk_limit();
    let params = config.longitudinal;
    let cases = [
        // (lane, speed): the mixed lane cruises at 27.8 m/s, the platoon lane at 33.3;
        // above them, SUMO's speed cap brings the next speed back to the lane's:
        // (27.78 - 28.5) / 0.1 and (33.33 - 34) / 0.1.
        (0, 28.5, -7.222_221),
        (1, 34.0, -6.666_668),
        (1, 30.0, 0.0),
        // Under them, CC alone (braking only: 0), and with the speed cap out of reach.
        (0, 27.7, cc(27.7, config.cruise_speed, &params).min(0.0)),
    ];
    for (lane, speed, expected) in cases {
        let mut c = Controller::new(config, Baseline::default());
        c.receive(Message::EgoState {
            time_ms: 0,
            state: VehicleState::car(1000.0, speed, lane),
        })
        .unwrap();
        let cmd = c.tick(0);
        assert!(matches!(
            cmd.reason,
            Reason::Fallback(Fault::SensorStale(_))
        ));
        close(cmd.acceleration, expected);
    }
    // The two lanes' targets differ, so the lane decides.
    assert!((cc(34.0, config.cruise_speed, &params) - cases[1].2).abs() > 0.3);
    assert!(cases[0].2 < -0.5);
    // The limits come after the law: at 28.5 m/s CC alone asks for -0.72.
    assert!(cc(28.5, config.cruise_speed, &params) > -1.0);
}

/// Drives the well-placed scene of [`well_placed_target_goes_all_the_way_to_platooning`]
/// onto the platoon lane; returns the controller in GapClosing at t = 200.
fn gap_closing() -> (Controller<Baseline>, Scene) {
    let mut c = Controller::new(without_jerk_limit(), Baseline::default());
    let mut scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    assert_eq!(c.tick(0).state, JoinState::ChangingLane);
    scene.ego.lane = 1;
    scene.feed(&mut c, 100);
    assert_eq!(c.tick(100).state, JoinState::GapClosing);
    (c, scene)
}

/// Feeds ego and sensors only (no beacons).
fn feed_own_sensors<P: Policy>(c: &mut Controller<P>, scene: &Scene, t: Millis) {
    c.receive(Message::EgoState {
        time_ms: t,
        state: scene.ego,
    })
    .unwrap();
    for (role, state) in SensorRole::ALL.into_iter().zip(scene.sensors) {
        c.receive(Message::Sensor {
            time_ms: t,
            role,
            state,
        })
        .unwrap();
    }
}

#[test]
fn a_stale_front_beacon_falls_back_and_keeps_the_platoon_state() {
    let (mut c, scene) = gap_closing();
    // The beacons last came at t = 100; at 700 they are 600 ms old (> 500 ms, < 2 s).
    for t in [200, 300, 400, 500, 600] {
        feed_own_sensors(&mut c, &scene, t);
        let cmd = c.tick(t);
        assert_eq!(
            (cmd.state, cmd.reason),
            (JoinState::GapClosing, Reason::GapClosing)
        );
    }
    feed_own_sensors(&mut c, &scene, 700);
    let cmd = c.tick(700);
    assert_eq!(
        (cmd.state, cmd.reason),
        (
            JoinState::GapClosing,
            Reason::Fallback(Fault::V2vStale(Role::Target))
        )
    );
    // Settled in the platoon, a stale front keeps it Platooning.
    let (mut c, mut scene) = gap_closing();
    scene.ego.position = 1006.0; // gap 5 m behind the 4 m tail
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    assert_eq!(cmd.state, JoinState::Platooning, "{cmd:?}");
    for t in [300, 400, 500, 600, 700] {
        feed_own_sensors(&mut c, &scene, t);
        assert_eq!(c.tick(t).reason, Reason::Platooning);
    }
    feed_own_sensors(&mut c, &scene, 800);
    let cmd = c.tick(800);
    assert_eq!(
        (cmd.state, cmd.reason),
        (
            JoinState::Platooning,
            Reason::Fallback(Fault::V2vStale(Role::Target))
        )
    );
}

#[test]
fn cacc_follows_the_platoon_leader_as_well_as_the_front() {
    let (mut c, mut scene) = gap_closing();
    // The leader (id 10) brakes while the tail in front does not yet.
    scene.beacons[0].1.acceleration = -3.0;
    scene.beacons[0].1.speed = 28.0;
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    let params = c.config().longitudinal;
    let (ego, front, leader) = (scene.ego, scene.beacons[2].1, scene.beacons[0].1);
    let g = gap(&ego, &front);
    let expected = cacc(&ego, g, &front, &leader, &params);
    assert!((expected - cacc(&ego, g, &front, &front, &params)).abs() > 0.1);
    close(cmd.acceleration, expected);
}

#[test]
fn a_cancel_after_the_lane_change_no_longer_applies() {
    let (mut c, scene) = gap_closing();
    c.receive(Message::CancelJoin { time_ms: 150 }).unwrap();
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    assert_eq!(
        (cmd.state, cmd.reason),
        (JoinState::GapClosing, Reason::GapClosing)
    );
}

#[test]
fn a_beacon_past_the_forget_horizon_is_gone_not_stale() {
    // Beacons at t = 0, nothing from them since; the first tick is at 2100.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    request_join(&mut c, 0);
    feed_own_sensors(&mut c, &scene, 2100);
    assert_eq!(
        c.tick(2100).reason,
        Reason::Abandoned(AbandonCause::TargetLost)
    );
    // At 1900 they are stale but still known: a fallback, not a lost target.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    scene.feed(&mut c, 0);
    feed_own_sensors(&mut c, &scene, 1900);
    request_join(&mut c, 1900);
    assert_eq!(
        c.tick(1900).reason,
        Reason::Fallback(Fault::V2vStale(Role::Target))
    );
}

#[test]
fn data_up_to_the_clock_skew_ahead_is_kept_and_beyond_it_dropped() {
    // Before any tick everything is stored; the first tick at 0 accepts up to 0 + 100 ms.
    for (stamp, kept) in [(100, true), (101, false)] {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let mut scene = Scene::new();
        scene.sensors[0] = Some(VehicleState::car(1044.0, 30.0, 0));
        scene.feed(&mut c, stamp);
        let reason = c.tick(0).reason;
        if kept {
            assert_eq!(reason, Reason::Cruise, "stamp {stamp}");
        } else {
            assert_eq!(reason, Reason::Fallback(Fault::EgoStale), "stamp {stamp}");
        }
    }
    // Only the sensors ahead of time: the ego is fine, the predecessor is dropped.
    for (stamp, kept) in [(100, true), (101, false)] {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let scene = Scene::new();
        c.receive(Message::EgoState {
            time_ms: 0,
            state: scene.ego,
        })
        .unwrap();
        c.receive(Message::Sensor {
            time_ms: stamp,
            role: SensorRole::PredecessorMixed,
            state: None,
        })
        .unwrap();
        let reason = c.tick(0).reason;
        if kept {
            assert_eq!(reason, Reason::Cruise, "stamp {stamp}");
        } else {
            assert_eq!(
                reason,
                Reason::Fallback(Fault::SensorStale(Role::PredecessorMixed)),
                "stamp {stamp}"
            );
        }
    }
    // After a tick at 0, a message may be up to tick period + skew ahead: 200 ms.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let ego = |time_ms| Message::EgoState {
        time_ms,
        state: VehicleState::car(1000.0, 25.0, 0),
    };
    c.tick(0);
    assert_eq!(c.receive(ego(200)), Ok(()));
    assert_eq!(c.receive(ego(201)), Err(MessageError::FromTheFuture));
}

#[test]
fn beacons_replace_equal_or_older_stamps_and_the_full_table_frees_only_forgotten_ones() {
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let info = PlatoonInfo {
        platoon_id: 1,
        index: 0,
        size: 1,
    };
    let beacon = |time_ms, vehicle_id| Message::V2v {
        time_ms,
        vehicle_id,
        state: VehicleState::car(0.0, 1.0, 1),
        platoon: info,
    };
    for id in 0..V2V_CAPACITY as u32 {
        c.receive(beacon(0, id)).unwrap();
    }
    // The same stamp again is accepted (a repeat), an older one is not.
    assert_eq!(c.receive(beacon(0, 0)), Ok(()));
    // Exactly at the 2 s forget horizon the oldest still counts; 1 ms later it goes.
    assert_eq!(
        c.receive(beacon(2000, 999)),
        Err(MessageError::V2vTableFull)
    );
    assert_eq!(c.receive(beacon(2001, 999)), Ok(()));
}

/// Feeds ego, sensors and the beacons of the listed vehicle ids only.
fn feed_beacons<P: Policy>(c: &mut Controller<P>, scene: &Scene, t: Millis, ids: &[u32]) {
    feed_own_sensors(c, scene, t);
    for (vehicle_id, state, platoon) in scene.beacons {
        if ids.contains(&vehicle_id) {
            c.receive(Message::V2v {
                time_ms: t,
                vehicle_id,
                state,
                platoon,
            })
            .unwrap();
        }
    }
}

#[test]
fn a_silent_target_leader_does_not_hold_up_a_decision() {
    // lt (id 10) last heard at t = 0, stale at 600 ms; it is not part of the observation.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    feed_beacons(&mut c, &scene, 600, &[11, 12, 20]);
    request_join(&mut c, 600);
    let cmd = c.tick(600);
    assert!(
        matches!(cmd.reason, Reason::Decision(_)),
        "{:?}",
        cmd.reason
    );
}

#[test]
fn a_silent_following_leader_is_missing_once_it_would_be_out_of_radio_range() {
    // lf (id 20, 960 m, 30 m/s) last heard at t = 0; at 600 ms it would be at 978 m.
    let mut scene = Scene::new();
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    scene.feed(&mut c, 0);
    feed_beacons(&mut c, &scene, 600, &[10, 11, 12]);
    request_join(&mut c, 600);
    assert_eq!(
        c.tick(600).reason,
        Reason::Fallback(Fault::V2vStale(Role::FollowingLeader)),
        "within 200 m of the joiner its silence is a fault"
    );
    // The same silence with the joiner and the target platoon 250 m farther on: lf would
    // be 272 m behind the joiner, beyond the 200 m radius, so it counts as missing.
    let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
    scene.feed(&mut c, 0);
    scene.ego.position += 250.0;
    for s in scene.sensors.iter_mut().flatten() {
        s.position += 250.0;
    }
    for b in scene.beacons.iter_mut().take(3) {
        b.1.position += 250.0;
    }
    feed_beacons(&mut c, &scene, 600, &[10, 11, 12]);
    request_join(&mut c, 600);
    let cmd = c.tick(600);
    assert!(
        matches!(cmd.reason, Reason::Decision(_)),
        "{:?}",
        cmd.reason
    );
    let observed = c.last_decision().unwrap().observation;
    assert_eq!(observed.0[Feature::DistanceInterval.index()], 200.0);
    assert_eq!(
        observed.0[Feature::SpeedLf.index()],
        c.config().road.platoon_speed_limit
    );
}

/// The silence test dead-reckons the sender at its last speed: `lf` last heard at 960 m
/// doing 30 m/s is where the joiner's radio range ends up deciding.
#[test]
fn a_silent_senders_position_is_dead_reckoned_at_its_last_speed() {
    let case = |ego_at: f32, t: Millis| {
        let mut scene = Scene::new();
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        scene.feed(&mut c, 0);
        let shift = ego_at - scene.ego.position;
        scene.ego.position = ego_at;
        for s in scene.sensors.iter_mut().flatten() {
            s.position += shift;
        }
        // Feed every 100 ms so nothing but lf goes quiet.
        let mut now = 100;
        while now <= t {
            feed_beacons(&mut c, &scene, now, &[10, 11, 12]);
            c.tick(now);
            now += 100;
        }
        request_join(&mut c, t);
        c.tick(t).reason
    };
    let stale = Reason::Fallback(Fault::V2vStale(Role::FollowingLeader));
    // After 1 s it would be at 990: 195 m behind a joiner at 1185 (a fault), where 960
    // (not reckoned) or 930 (reckoned backwards) would be beyond 200 m.
    assert_eq!(case(1185.0, 1000), stale);
    // After 0.6 s at 978: 198 m ahead of a joiner at 780 (a fault), where 990.6 (speed
    // plus age) or 1010 (speed over age) would be beyond 200 m.
    assert_eq!(case(780.0, 600), stale);
    // And past the range it is missing: the decision goes ahead.
    assert!(matches!(case(1195.0, 1000), Reason::Decision(_)));
}

#[test]
fn ties_go_to_the_vehicle_met_first() {
    use crate::roles::{neighbours, platoon_roles, Beacon};
    let ego = VehicleState::car(1000.0, 30.0, 0);
    let first = VehicleState::car(1020.0, 25.0, 0);
    let second = VehicleState::car(1020.0, 26.0, 0);
    let n = neighbours(
        &ego,
        [first, second],
        &crate::RoadConfig::DEFAULT,
        f32::INFINITY,
    );
    assert_eq!(n.predecessor_mixed, Some(first));
    let info = |platoon_id, index| PlatoonInfo {
        platoon_id,
        index,
        size: 2,
    };
    let beacon = |id, x, platoon_id, index| Beacon {
        id,
        state: VehicleState::car(x, 30.0, 1),
        platoon: info(platoon_id, index),
    };
    let beacons = [
        beacon(1, 1010.0, 7, 0),
        beacon(2, 1000.0, 7, 1),
        beacon(3, 960.0, 8, 0),
        beacon(4, 960.0, 9, 0),
    ];
    let r = platoon_roles(7, beacons, 1);
    assert_eq!(r.following_leader.map(|b| b.id), Some(3));
}

#[test]
fn cacc_measures_the_gap_with_the_radar_when_it_sees_the_vehicle_ahead() {
    let (mut c, mut scene) = gap_closing();
    let params = c.config().longitudinal;
    // The radar sees the tail 2 m farther ahead than its beacon says.
    scene.sensors[2] = Some(VehicleState::car(1017.0, 30.0, 1));
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    let (ego, tail, leader) = (scene.ego, scene.beacons[2].1, scene.beacons[0].1);
    let radar = gap(&ego, &scene.sensors[2].unwrap());
    assert!((radar - gap(&ego, &tail) - 2.0).abs() < 1e-4);
    close(cmd.acceleration, cacc(&ego, radar, &tail, &leader, &params));
    // All speeds equal: a5 (5 - 13) = 0.32 (the beacon's 11 m would give 0.24).
    close(cmd.acceleration, 0.32);
    // Nothing ahead on the radar: the beacon's gap.
    scene.sensors[2] = None;
    scene.feed(&mut c, 300);
    close(c.tick(300).acceleration, 0.24);
}

#[test]
fn after_the_lane_change_the_speed_cap_is_a_platoon_members() {
    let (mut c, mut scene) = gap_closing();
    let config = *c.config();
    let member = config.member_desired_speed();
    assert!((member - (config.road.platoon_speed_limit + 20.0 / 3.6)).abs() < 1e-4);
    // 111 m behind the tail, 0.05 m/s under the member's speed: CACC asks for more
    // than the 0.5 m/s² that keeps the next speed at the cap.
    scene.ego.speed = member - 0.05;
    scene.ego.position = 900.0;
    scene.feed(&mut c, 200);
    let cmd = c.tick(200);
    assert_eq!(cmd.state, JoinState::GapClosing);
    let (ego, tail, leader) = (scene.ego, scene.beacons[2].1, scene.beacons[0].1);
    assert!(cacc(&ego, gap(&ego, &tail), &tail, &leader, &config.longitudinal) > 0.6);
    close(cmd.acceleration, 0.5);
}

#[test]
fn the_speed_cap_needs_a_fresh_ego_state() {
    let config = without_jerk_limit();
    let mut c = Controller::new(config, Always(Action::Hold));
    // 30 m/s on the mixed lane, 2.2 m/s over its desired speed: the cap brings the next
    // speed back to it (CC alone would ask for -1.5).
    let scene = Scene::new();
    scene.feed(&mut c, 0);
    let fresh = c.tick(0);
    assert_eq!(fresh.state, JoinState::Cruising);
    close(fresh.acceleration, (config.cruise_speed - 30.0) / 0.1);
    // The ego state goes stale: the fallback holds 0, no cap from the last speed seen.
    let stale = c.tick(400);
    assert_eq!(stale.reason, Reason::Fallback(Fault::EgoStale));
    close(stale.acceleration, 0.0);
}
