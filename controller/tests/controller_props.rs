//! Property tests: no message sequence, tick sequence or input value makes the
//! controller, the shield, the longitudinal laws or the baseline panic, and every
//! command stays within its contract.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use controller::longitudinal::{
    acc, cacc, cc, decel_to_keep_behind, engine_lag, guarded_acc, limit_command, LongitudinalParams,
};
use controller::policy::Policy;
use controller::shield::{
    BrakingModel, Rule, RuleSet, Shield, ShieldConfig, ShieldMode, ShieldOutcome,
};
use controller::ttc::{decel_to_stay_behind, drac_after, gap_between};
use controller::{
    Action, Baseline, Controller, ControllerConfig, JoinState, Message, Mlp, Observation,
    Perception, PlatoonInfo, Reason, Role, SensorRole, VehicleState,
};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

/// Any f32, NaN and infinities included, with plausible values over-represented.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -50.0f32..2000.0,
        1 => any::<f32>(),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
    ]
}

fn vehicle() -> impl Strategy<Value = VehicleState> {
    (any_f32(), any_f32(), any_f32(), any_f32(), 0u8..4).prop_map(
        |(position, speed, acceleration, length, lane)| VehicleState {
            position,
            speed,
            acceleration,
            length,
            lane,
        },
    )
}

/// Vehicles near the joiner with plausible values, so that joins really happen.
fn plausible_vehicle() -> impl Strategy<Value = VehicleState> {
    (900.0f32..1100.0, 0.0f32..40.0, -3.0f32..3.0, 0u8..2).prop_map(
        |(position, speed, acceleration, lane)| VehicleState {
            position,
            speed,
            acceleration,
            length: 4.0,
            lane,
        },
    )
}

fn sensor_role() -> impl Strategy<Value = SensorRole> {
    prop::sample::select(SensorRole::ALL.to_vec())
}

fn message() -> impl Strategy<Value = Message> {
    let state = prop_oneof![3 => plausible_vehicle(), 1 => vehicle()];
    let time = 0u64..5_000;
    prop_oneof![
        (time.clone(), state.clone())
            .prop_map(|(time_ms, state)| Message::EgoState { time_ms, state }),
        (time.clone(), sensor_role(), prop::option::of(state.clone())).prop_map(
            |(time_ms, role, state)| Message::Sensor {
                time_ms,
                role,
                state
            }
        ),
        (
            time.clone(),
            0u32..40,
            state,
            0u32..4,
            any::<u8>(),
            any::<u8>()
        )
            .prop_map(|(time_ms, vehicle_id, state, platoon_id, index, size)| {
                Message::V2v {
                    time_ms,
                    vehicle_id,
                    state,
                    platoon: PlatoonInfo {
                        platoon_id,
                        index: index % 10,
                        size: size % 10,
                    },
                }
            }),
        (time.clone(), 0u32..4).prop_map(|(time_ms, platoon_id)| Message::JoinRequest {
            time_ms,
            platoon_id
        }),
        time.prop_map(|time_ms| Message::CancelJoin { time_ms }),
    ]
}

/// A step of the run: a message, or a tick that advances the clock.
#[derive(Debug, Clone)]
enum Step {
    Receive(Message),
    Tick(u64),
}

fn steps() -> impl Strategy<Value = Vec<Step>> {
    prop::collection::vec(
        prop_oneof![
            2 => message().prop_map(Step::Receive),
            1 => (0u64..300).prop_map(Step::Tick),
        ],
        0..200,
    )
}

fn shield_config() -> impl Strategy<Value = ShieldConfig> {
    (
        prop::sample::select(ShieldMode::ALL.to_vec()),
        prop::sample::select(RuleSet::ALL.to_vec()),
    )
        .prop_map(|(mode, rules)| ShieldConfig {
            mode,
            rules,
            ..ShieldConfig::DEFAULT
        })
}

fn run<P: Policy>(controller: &mut Controller<P>, steps: &[Step]) -> Result<(), TestCaseError> {
    let config = *controller.config();
    let limits = config.longitudinal;
    let mut now = 0u64;
    for step in steps {
        match step {
            Step::Receive(message) => {
                let _ = controller.receive(*message);
            }
            Step::Tick(dt) => {
                now += dt;
                let command = controller.tick(now);
                prop_assert!(command.acceleration.is_finite());
                // No braking limit before the engine lag (SUMO's), but the next speed of
                // any plausible ego stays at or above 0.
                let tick_s = config.tick_ms as f32 / 1000.0;
                prop_assert!(command.acceleration >= -config.limits.max_speed / tick_s - 1e-3);
                prop_assert!(command.acceleration <= limits.max_accel);
                prop_assert_eq!(command.state, controller.state());
                if let Some(lane) = command.lane_change {
                    prop_assert_eq!(lane, config.road.platoon_lane);
                    prop_assert_eq!(command.state, JoinState::ChangingLane);
                    prop_assert!(!matches!(
                        command.reason,
                        Reason::Fallback(_) | Reason::Abandoned(_)
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Where a role sits relative to the joiner: ahead (+1) or behind (-1), and its lane.
fn side_and_lane(role: Role) -> (f32, u8) {
    match role {
        Role::PredecessorMixed => (1.0, 0),
        Role::FollowerMixed => (-1.0, 0),
        Role::PredecessorPlatoon | Role::TargetLeader => (1.0, 1),
        Role::FollowerPlatoon | Role::FollowingLeader => (-1.0, 1),
        // The target may be on either side; its offset carries the sign.
        Role::Target => (1.0, 1),
    }
}

/// A finite, consistent scene: the joiner at 1000 m on the mixed lane, each role present
/// or not, on its own side and lane, at a bumper gap of 0.5..120 m (the target anywhere
/// from 120 m behind to 60 m ahead).
fn finite_scene() -> impl Strategy<Value = Perception> {
    let role = || prop::option::of((0.5f32..120.0, 10.0f32..40.0, -3.0f32..3.0));
    (
        (10.0f32..36.0, -3.0f32..3.0),
        prop::collection::vec(role(), 7),
        -120.0f32..60.0,
    )
        .prop_map(|((speed, accel), roles, target_offset)| {
            let mut ego = VehicleState::car(1000.0, speed, 0);
            ego.acceleration = accel;
            let mut p = Perception::alone(ego);
            for (role, v) in Role::ALL.into_iter().zip(roles) {
                let Some((gap, speed, acceleration)) = v else {
                    continue;
                };
                let (side, lane) = side_and_lane(role);
                let position = if role == Role::Target {
                    1000.0 + target_offset
                } else if side > 0.0 {
                    1000.0 + 4.0 + gap
                } else {
                    1000.0 - 4.0 - gap
                };
                let mut state = VehicleState::car(position, speed, lane);
                state.acceleration = acceleration;
                p.set(role, Some(state));
            }
            p
        })
}

/// The scene with `role` moved `by` metres further away from the joiner.
fn moved_away(p: &Perception, role: Role, by: f32) -> Perception {
    let mut q = *p;
    if let Some(mut v) = p.get(role).copied() {
        let away = if v.position >= p.ego.position {
            by
        } else {
            -by
        };
        v.position += away;
        q.set(role, Some(v));
    }
    q
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// On finite scenes the shield's outcomes are what its mode and rules say: off allows
    /// everything; otherwise an action is allowed exactly when it passes the rules, and a
    /// substitute comes only in substitute mode and keeps the lane.
    #[test]
    fn shield_outcomes_follow_mode_and_rules(
        p in finite_scene(),
        shield in shield_config(),
        action in 0usize..6,
    ) {
        let action = Action::from_index(action).unwrap();
        let s = Shield::new(shield, ControllerConfig::DEFAULT.decision_interval_s());
        let passes = s.check(&p, action).is_ok();
        match s.filter(&p, action) {
            ShieldOutcome::Allowed => prop_assert!(shield.mode == ShieldMode::Off || passes),
            // Substitute mode vetoes too when no lane-keeping action would pass.
            ShieldOutcome::Vetoed(_) => {
                prop_assert_ne!(shield.mode, ShieldMode::Off);
                prop_assert!(!passes);
            }
            ShieldOutcome::Substituted(applied, _) => {
                prop_assert_eq!(shield.mode, ShieldMode::Substitute);
                prop_assert!(!passes);
                // The request itself may come back: refused on the current state, it can
                // still be the safest over the decision interval.
                prop_assert!(applied.keeps_lane());
            }
        }
        if shield.mode != ShieldMode::Off && !passes {
            prop_assert_ne!(s.filter(&p, action), ShieldOutcome::Allowed);
        }
    }

    /// Every observation of a finite scene lies in the features' documented ranges (the
    /// bounds a Gymnasium `Box` is built from), wherever the vehicles are.
    #[test]
    fn observations_stay_in_their_ranges(
        p in finite_scene(),
        far in prop::collection::vec(-5000.0f32..5000.0, 7),
        platoon_lane in any::<bool>(),
    ) {
        let road = controller::RoadConfig::DEFAULT;
        let mut p = p;
        p.ego.lane = if platoon_lane { road.platoon_lane } else { road.mixed_lane };
        // Some vehicles moved anywhere along the road, far beyond R too.
        for (role, shift) in Role::ALL.into_iter().zip(far) {
            if let Some(mut v) = p.get(role).copied() {
                if shift.abs() > 2500.0 {
                    v.position = p.ego.position + shift / 10.0;
                    p.set(role, Some(v));
                }
            }
        }
        let o = controller::observe(&p, &road).unwrap();
        for feature in controller::Feature::ALL {
            let (low, high) = feature.range(&road);
            let v = o.get(feature);
            prop_assert!(low <= v && v <= high, "{}: {} not in [{}, {}]", feature.name(), v, low, high);
        }
    }

    /// Moving any vehicle further away from the joiner never makes an allowed action
    /// refused, under every rule set.
    #[test]
    fn more_room_never_causes_a_refusal(
        p in finite_scene(),
        rules in prop::sample::select(RuleSet::ALL.to_vec()),
        action in 0usize..6,
        role in prop::sample::select(Role::ALL.to_vec()),
        by in 0.1f32..50.0,
    ) {
        let action = Action::from_index(action).unwrap();
        let config = ShieldConfig { rules, mode: ShieldMode::Veto, ..ShieldConfig::DEFAULT };
        let s = Shield::new(config, ControllerConfig::DEFAULT.decision_interval_s());
        if s.check(&p, action).is_ok() {
            let q = moved_away(&p, role, by);
            prop_assert!(s.check(&q, action).is_ok(), "{:?} moved {} m away: {:?}", role, by, s.check(&q, action));
        }
    }

    #[test]
    fn controller_with_baseline_never_panics(steps in steps(), shield in shield_config()) {
        let config = ControllerConfig { shield, ..ControllerConfig::DEFAULT };
        let mut c = Controller::new(config, Baseline::default());
        run(&mut c, &steps)?;
    }

    #[test]
    fn controller_with_mlp_never_panics(steps in steps(), shield in shield_config(), seed in any::<u64>()) {
        let config = ControllerConfig { shield, decision_every: 1, ..ControllerConfig::DEFAULT };
        let mut c = Controller::new(config, Mlp::seeded(seed));
        run(&mut c, &steps)?;
    }

    #[test]
    fn shield_never_panics_and_substitutes_keep_the_lane(
        ego in vehicle(),
        others in prop::collection::vec(prop::option::of(vehicle()), 7),
        shield in shield_config(),
        action in 0usize..6,
    ) {
        let mut p = Perception::alone(ego);
        for (role, v) in controller::Role::ALL.into_iter().zip(others) {
            p.set(role, v);
        }
        let action = Action::from_index(action).unwrap();
        match Shield::new(shield, ControllerConfig::DEFAULT.decision_interval_s()).filter(&p, action) {
            ShieldOutcome::Substituted(a, _) => prop_assert!(a.keeps_lane()),
            ShieldOutcome::Vetoed(_) => prop_assert_ne!(shield.mode, ShieldMode::Off),
            ShieldOutcome::Allowed => {}
        }
    }

    #[test]
    fn both_rule_sets_pass_exactly_when_ttc_and_rss_pass(
        ego in vehicle(),
        others in prop::collection::vec(prop::option::of(vehicle()), 7),
        action in 0usize..6,
    ) {
        let mut p = Perception::alone(ego);
        for (role, v) in controller::Role::ALL.into_iter().zip(others) {
            p.set(role, v);
        }
        let action = Action::from_index(action).unwrap();
        let passes_with = |rules, drac_max: f32| {
            let mut config = ShieldConfig { rules, ..ShieldConfig::DEFAULT };
            config.drac.max_decel = drac_max;
            Shield::new(config, ControllerConfig::DEFAULT.decision_interval_s()).check(&p, action).is_ok()
        };
        let passes = |rules| passes_with(rules, ShieldConfig::DEFAULT.drac.max_decel);
        prop_assert_eq!(
            passes(RuleSet::Both),
            passes(RuleSet::Ttc) && passes(RuleSet::Rss)
        );
        // Lane keeping: both TTC sets apply the same TTC rule; the default adds the DRAC
        // rule of the vehicle behind and the joiner's braking rule behind pm, so it passes
        // only what the paper's passes, and without the first exactly what the paper's and
        // the second (computed here from its definition) pass.
        if action.keeps_lane() {
            prop_assert!(!passes(RuleSet::Ttc) || passes(RuleSet::PaperTtc));
            let interval = ControllerConfig::DEFAULT.decision_interval_s();
            let braking_ok = p.get(Role::PredecessorMixed).is_none_or(|pm| {
                let mut joiner = p.ego;
                let accel = action.acceleration().unwrap_or(0.0);
                joiner.speed = (p.ego.speed + accel * interval).max(0.0);
                let response = ShieldConfig::DEFAULT.drac.response_time;
                drac_after(&joiner, pm.speed, gap_between(&p.ego, pm), response)
                    <= Action::strongest_braking()
            });
            prop_assert_eq!(
                passes_with(RuleSet::Ttc, f32::INFINITY),
                passes(RuleSet::PaperTtc) && braking_ok
            );
        }
    }

    #[test]
    fn longitudinal_and_baseline_never_panic(
        ego in vehicle(), front in vehicle(), leader in vehicle(),
        a in any_f32(), b in any_f32(), obs in prop::collection::vec(any_f32(), 15),
    ) {
        let p = LongitudinalParams { max_jerk: 4.0, ..LongitudinalParams::DEFAULT };
        let _ = acc(&ego, Some(&front), a, &p);
        let _ = cacc(&ego, a, &front, &leader, &p);
        let lagged = engine_lag(a, b, &p);
        prop_assert!(lagged.is_nan() || (lagged >= -p.max_decel && lagged <= p.max_accel));
        let _ = limit_command(a, b, Some(ego.speed), front.speed, &p);
        let _ = limit_command(a, b, None, front.speed, &p);
        let mut o = [0.0f32; 15];
        o.copy_from_slice(&obs);
        let _ = Baseline::default().decide(&Observation(o));
    }
}

/// A consistent moving scene (joiner, a 3-car target platoon, the next platoon's leader),
/// fed every 100 ms with random drops and corruptions: the controller gets deep into
/// the state machine, and the command contract still holds on every tick.
#[derive(Debug, Clone)]
struct Scene {
    ego_speed: f32,
    target_offset: f32,
    platoon_speed: f32,
    lf_gap: f32,
    lf_speed: f32,
}

fn scene() -> impl Strategy<Value = Scene> {
    (
        20.0f32..34.0,
        -80.0f32..60.0,
        25.0f32..34.0,
        3.0f32..80.0,
        25.0f32..40.0,
    )
        .prop_map(
            |(ego_speed, target_offset, platoon_speed, lf_gap, lf_speed)| Scene {
                ego_speed,
                target_offset,
                platoon_speed,
                lf_gap,
                lf_speed,
            },
        )
}

/// The states a run went through, one bit per [`JoinState`].
fn state_bit(state: JoinState) -> u8 {
    1 << state.code()
}

/// The jerk limit of the driven scenes, m/s³ (the default has none).
const SCENE_JERK: f32 = 4.0;

/// Feeds `s` every 100 ms for `drops.len()` ticks and checks every command: finite,
/// within SUMO's limits (at most the acceleration limit, the next speed between 0 and the
/// state's speed cap), within the jerk limit unless a speed limit cut it, a lane change
/// only in ChangingLane,
/// and while cruising never above what cruise control alone asks (once the jerk limit
/// lets it get there). Returns the states visited.
fn drive_scene(s: &Scene, drops: &[u8], shield: ShieldConfig) -> Result<u8, TestCaseError> {
    let mut config = ControllerConfig {
        shield,
        ..ControllerConfig::DEFAULT
    };
    config.longitudinal.max_jerk = SCENE_JERK;
    let limits = config.longitudinal;
    let max_change = SCENE_JERK * config.tick_ms as f32 / 1000.0;
    let mut c = Controller::new(config, Baseline::default());
    let (mut ego_x, mut ego_v, mut ego_lane) = (1000.0f32, s.ego_speed, 0u8);
    let mut tail_x = 1000.0 + s.target_offset;
    let mut lf_x = tail_x - 4.0 - s.lf_gap;
    let mut previous = 0.0f32;
    let mut visited = 0u8;
    // The ego state the controller last accepted (the one its laws use), if any.
    let (mut seen_v, mut seen_lane, mut seen_at) = (ego_v, ego_lane, None);
    for (tick, drop) in drops.iter().enumerate() {
        let now = tick as u64 * 100;
        if tick == 1 {
            let _ = c.receive(Message::JoinRequest {
                time_ms: now,
                platoon_id: 1,
            });
        }
        let mut ego = VehicleState::car(ego_x, ego_v, ego_lane);
        if *drop == 0 {
            ego.speed = f32::NAN;
        }
        let accepted = *drop != 1
            && c.receive(Message::EgoState {
                time_ms: now,
                state: ego,
            })
            .is_ok();
        if accepted {
            (seen_v, seen_lane, seen_at) = (ego.speed, ego.lane, Some(now));
        }
        let pm = (ego_lane == 0).then(|| VehicleState::car(ego_x + 60.0, 27.0, 0));
        let (pp, fp) = if tail_x > ego_x {
            (
                Some(VehicleState::car(tail_x, s.platoon_speed, 1)),
                Some(VehicleState::car(lf_x, s.lf_speed, 1)),
            )
        } else {
            (None, Some(VehicleState::car(tail_x, s.platoon_speed, 1)))
        };
        for (role, state) in SensorRole::ALL.into_iter().zip([pm, None, pp, fp]) {
            if *drop != 2 {
                let _ = c.receive(Message::Sensor {
                    time_ms: now,
                    role,
                    state,
                });
            }
        }
        if *drop != 3 {
            for (id, x, speed, platoon_id, index, size) in [
                (10, tail_x + 20.0, s.platoon_speed, 1, 0, 3),
                (11, tail_x + 10.0, s.platoon_speed, 1, 1, 3),
                (12, tail_x, s.platoon_speed, 1, 2, 3),
                (20, lf_x, s.lf_speed, 2, 0, 1),
            ] {
                let platoon = PlatoonInfo {
                    platoon_id,
                    index,
                    size,
                };
                let state = VehicleState::car(x, speed, 1);
                let _ = c.receive(Message::V2v {
                    time_ms: now,
                    vehicle_id: id,
                    state,
                    platoon,
                });
            }
        }
        let command = c.tick(now);
        visited |= state_bit(command.state);
        let a = command.acceleration;
        prop_assert!(a.is_finite());
        prop_assert!(a <= limits.max_accel);
        // The speed caps (SUMO's CC desired speed): a platoon member's after the lane
        // change, the lane's before.
        let cap = match command.state {
            JoinState::GapClosing | JoinState::Platooning => config.member_desired_speed(),
            _ if seen_lane == config.road.platoon_lane => config.road.platoon_speed_limit,
            _ => config.cruise_speed,
        };
        let upper = limits.max_accel.min((cap - seen_v) / 0.1);
        let lower = -seen_v / 0.1;
        // The controller applies the speed limits with a fresh ego state only.
        let seen = seen_at.is_some_and(|t| now - t <= u64::from(config.sensor_timeout_ms));
        if seen {
            prop_assert!(a >= -seen_v / 0.1 - 1e-3, "{a} stops below 0 m/s");
            prop_assert!(a <= upper + 1e-3, "{a} over the cap {cap} at {seen_v}");
        }
        let cut = seen
            && ((a < previous - max_change && (a - upper).abs() < 1e-3)
                || (a > previous + max_change && (a - lower).abs() < 1e-3));
        prop_assert!(
            (a - previous).abs() <= max_change + 1e-5 || cut,
            "{previous} -> {a}"
        );
        if command.reason == Reason::Cruise {
            let desired = if seen_lane == config.road.platoon_lane {
                config.road.platoon_speed_limit
            } else {
                config.cruise_speed
            };
            // ACC never asks for more than CC; the jerk limit may still be on its way down.
            let cc_alone = cc(seen_v, desired, &limits);
            prop_assert!(
                a <= cc_alone.max(previous - max_change) + 1e-5,
                "ACC above CC: {a}"
            );
        }
        if command.lane_change.is_some() {
            prop_assert_eq!(command.state, JoinState::ChangingLane);
            ego_lane = 1; // the lane change completes at once, as in SUMO
        }
        previous = a;
        ego_v = (ego_v + a * 0.1).max(0.0);
        ego_x += ego_v * 0.1;
        tail_x += s.platoon_speed * 0.1;
        lf_x += s.lf_speed * 0.1;
    }
    Ok(visited)
}

fn drops() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(0u8..20, 120)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn moving_scene_with_drops_and_corruption(
        s in scene(),
        drops in drops(),
        shield in shield_config(),
    ) {
        drive_scene(&s, &drops, shield)?;
    }
}

/// Over 512 driven scenes the controller goes through every one of its states, so the
/// assertions of [`drive_scene`] hold in each (a generator that stopped short of, say,
/// Platooning would fail here). The sample is fixed (a deterministic runner): about 1.4 %
/// of scenes reach Platooning, so a random sample of this size would miss it now and then.
#[test]
fn driven_scenes_reach_every_state() {
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let mut visited = 0u8;
    for _ in 0..512 {
        let case = (scene(), drops(), shield_config())
            .new_tree(&mut runner)
            .unwrap()
            .current();
        visited |= drive_scene(&case.0, &case.1, case.2).unwrap();
    }
    assert_eq!(visited, 0b11_1111, "states visited: {visited:06b}");
}

/// The smallest bumper-to-bumper gap, by sampling, of a follower at `v` that holds its
/// speed for `response_s` and then brakes at `b` to a stop, behind a leader `gap` m ahead
/// at `u` braking at `d` to a stop: the kinematics written out, independent of the
/// closed form under test.
fn smallest_gap(v: f64, u: f64, d: f64, gap: f64, response_s: f64, b: f64) -> f64 {
    let follower = |t: f64| {
        let braking = (t - response_s).max(0.0);
        let braking = if b > 0.0 { braking.min(v / b) } else { braking };
        v * t.min(response_s) + v * braking - 0.5 * b * braking * braking
    };
    let leader = |t: f64| {
        let moving = if d > 0.0 { t.min(u / d) } else { t };
        gap + u * moving - 0.5 * d.max(0.0) * moving * moving
    };
    let end = response_s + if b > 0.0 { v / b } else { 60.0 } + 1.0;
    let samples = 40_000;
    (0..=samples)
        .map(|i| end * f64::from(i) / f64::from(samples))
        .map(|t| leader(t) - follower(t))
        .fold(f64::INFINITY, f64::min)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// The deceleration to stay behind a braking leader is the least that keeps the gap
    /// open: 2 % more keeps it, 2 % less closes it, and where it is infinite no braking
    /// keeps it. A leader not braking (d <= 0) holds its speed.
    #[test]
    fn decel_to_stay_behind_is_the_least_that_keeps_the_gap(
        v in 0.0f32..40.0,
        u in 0.0f32..40.0,
        d in -2.0f32..8.0,
        gap in 0.5f32..120.0,
        response_s in 0.0f32..1.0,
    ) {
        let needed = decel_to_stay_behind(&VehicleState::car(0.0, v, 0), u, d, gap, response_s);
        let (v, u, d, gap, rho) = (f64::from(v), f64::from(u), f64::from(d), f64::from(gap), f64::from(response_s));
        if needed == f32::INFINITY {
            let best = smallest_gap(v, u, d, gap, rho, 1e6);
            prop_assert!(best <= 1e-3, "infinite, yet {best} m left braking at 1e6 m/s²");
            return Ok(());
        }
        prop_assume!(needed < 100.0);
        let needed = f64::from(needed);
        let kept = smallest_gap(v, u, d, gap, rho, needed * 1.02 + 1e-3);
        prop_assert!(kept > -1e-3, "needed {needed}: {kept} m at 2 % more");
        if needed > 0.05 {
            let closed = smallest_gap(v, u, d, gap, rho, needed * 0.98);
            prop_assert!(closed < 1e-3, "needed {needed}: {closed} m at 2 % less");
        }
    }
}

/// A cruise law: `acc` or `guarded_acc`.
type Law = fn(&VehicleState, Option<&VehicleState>, f32, &LongitudinalParams) -> f32;

/// One 0.1 s step of SUMO's engine as the CC model runs it (first-order lag, speed floored
/// at 0 with the lagged acceleration kept, Euler positions): `ego`
/// under `command`, `leader` braking at `d` m/s² until it stops.
fn sumo_step(ego: &mut VehicleState, command: f32, leader: &mut VehicleState, d: f32) {
    let p = LongitudinalParams::DEFAULT;
    let a = engine_lag(ego.acceleration, command, &p);
    ego.speed = (ego.speed + p.step * a).max(0.0);
    ego.acceleration = a;
    ego.position += ego.speed * p.step;
    leader.speed = (leader.speed - d * p.step).max(0.0);
    leader.position += leader.speed * p.step;
}

/// The smallest gap, m, of a follower driven by `law` through SUMO's engine (command,
/// first-order lag, speed >= 0) behind a leader braking at `d` m/s² until it stops,
/// stepped at the controller's 0.1 s for 40 s.
fn smallest_gap_driven(law: Law, ego: VehicleState, mut leader: VehicleState, d: f32) -> f32 {
    let p = LongitudinalParams::DEFAULT;
    let mut ego = ego;
    leader.acceleration = -d;
    let mut smallest = controller::ttc::gap(&ego, &leader);
    for _ in 0..400 {
        let u = law(&ego, Some(&leader), 30.0, &p);
        sumo_step(
            &mut ego,
            u.max(-p.max_decel).min(p.max_accel),
            &mut leader,
            d,
        );
        if leader.speed == 0.0 {
            leader.acceleration = 0.0;
        }
        smallest = smallest.min(controller::ttc::gap(&ego, &leader));
    }
    smallest
}

proptest! {
    // About a third of the sampled states are past the floor's onset and skipped.
    #![proptest_config(ProptestConfig {
        cases: 1024,
        max_global_rejects: 1 << 20,
        ..ProptestConfig::default()
    })]

    /// Under the ACC's collision-avoidance floor, a car that starts where the floor has not
    /// set in (staying behind takes at most `ccDecel`) never reaches the car ahead, however
    /// hard that car brakes within the car's own limit; SUMO's bare ACC does, in a share of
    /// these cases (the test below).
    #[test]
    fn the_guarded_acc_never_runs_into_a_braking_car(
        v in 0.0f32..36.0,
        a in -2.0f32..2.5,
        u in 0.0f32..36.0,
        d in 0.0f32..4.0,
        gap in 0.5f32..150.0,
    ) {
        let p = LongitudinalParams::DEFAULT;
        let ego = VehicleState { acceleration: a, ..VehicleState::car(0.0, v, 0) };
        let leader = VehicleState { acceleration: -d, ..VehicleState::car(gap + 4.0, u, 0) };
        prop_assume!(decel_to_keep_behind(&ego, &leader, &p) <= p.cc_decel);
        let smallest = smallest_gap_driven(guarded_acc, ego, leader, d);
        prop_assert!(smallest > 0.0, "{smallest} m: v {v} a {a} behind u {u} braking {d}, {gap} m");
    }
}

/// The cases above are not trivial: SUMO's ACC alone runs into the car ahead in some.
#[test]
fn the_bare_acc_runs_into_a_braking_car_in_the_guarded_cases() {
    let p = LongitudinalParams::DEFAULT;
    // 12 m/s, 10 m behind a car at 12 m/s that brakes at 1 m/s² to a stop.
    let ego = VehicleState::car(0.0, 12.0, 0);
    let leader = VehicleState {
        acceleration: -1.0,
        ..VehicleState::car(14.0, 12.0, 0)
    };
    assert!(decel_to_keep_behind(&ego, &leader, &p) <= p.cc_decel);
    let smallest = smallest_gap_driven(acc, ego, leader, 1.0);
    assert!(smallest < 0.0, "{smallest}");
    assert!(smallest_gap_driven(guarded_acc, ego, leader, 1.0) > 0.0);
}

/// The smallest gap, m, of a joiner that drives `accel` for one decision interval through
/// SUMO's engine (first-order lag, Euler positions, speed >= 0) and then its strongest
/// braking action, behind a `pm` braking at `d` m/s² until it stops; 0.1 s steps for 40 s.
fn smallest_gap_after_action(ego: VehicleState, mut pm: VehicleState, d: f32, accel: f32) -> f32 {
    let p = LongitudinalParams::DEFAULT;
    let interval = ControllerConfig::DEFAULT.decision_interval_s();
    let action_steps = (interval / p.step).round() as usize;
    let mut ego = ego;
    let mut smallest = controller::ttc::gap(&ego, &pm);
    for step in 0..400 {
        let command = match step < action_steps {
            true => accel,
            false => -Action::strongest_braking(),
        };
        sumo_step(&mut ego, command, &mut pm, d);
        smallest = smallest.min(controller::ttc::gap(&ego, &pm));
    }
    smallest
}

/// The lagged braking model's shield ([`BrakingModel::Lagged`]) behind `pm` alone.
fn lagged_shield(mode: ShieldMode) -> Shield {
    let config = ShieldConfig {
        mode,
        braking: BrakingModel::Lagged,
        ..ShieldConfig::DEFAULT
    };
    Shield::new(config, ControllerConfig::DEFAULT.decision_interval_s())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2048))]

    /// With the lagged braking model, whatever lane-keeping action the shield lets the
    /// joiner drive (allowed or substituted), the joiner can still stay behind `pm` with
    /// its strongest braking action from the next decision on, through SUMO's engine,
    /// however it was accelerating before and however hard `pm` brakes (as it does now).
    #[test]
    fn after_a_lagged_check_the_strongest_braking_stays_behind_pm(
        v in 0.0f32..36.0,
        a0 in -4.0f32..2.5,
        u in 0.0f32..36.0,
        d in 0.0f32..4.0,
        gap in 0.05f32..80.0,
        requested in 1usize..6,
        substitute in any::<bool>(),
    ) {
        let ego = VehicleState { acceleration: a0, ..VehicleState::car(0.0, v, 0) };
        let pm = VehicleState { acceleration: -d, ..VehicleState::car(gap + 4.0, u, 0) };
        let mut perception = Perception::alone(ego);
        perception.predecessor_mixed = Some(pm);
        let mode = if substitute { ShieldMode::Substitute } else { ShieldMode::Veto };
        let requested = Action::from_index(requested).unwrap();
        let Some(applied) = lagged_shield(mode).filter(&perception, requested).applied(requested) else {
            return Ok(());
        };
        let accel = applied.acceleration().unwrap();
        let smallest = smallest_gap_after_action(ego, pm, d, accel);
        prop_assert!(
            smallest > 0.0,
            "{smallest} m: v {v} a0 {a0} drives {accel} behind u {u} braking {d}, {gap} m"
        );
    }
}

/// The cases above are not trivial: the immediate model lets a joiner tailgating `pm` at
/// its speed (the traced pilot DQN: 0.8 m behind at 17.8 m/s, still accelerating) take
/// +2 m/s², after which its strongest braking cannot keep it behind `pm`; the lagged
/// model refuses that, and the substitute it picks stays behind.
#[test]
fn the_immediate_model_lets_a_tailgating_joiner_accelerate_into_pm() {
    let ego = VehicleState {
        acceleration: 1.0,
        ..VehicleState::car(0.0, 17.8, 0)
    };
    let pm = VehicleState::car(0.8 + 4.0, 17.8, 0);
    let mut perception = Perception::alone(ego);
    perception.predecessor_mixed = Some(pm);
    let immediate = Shield::new(
        ShieldConfig {
            braking: BrakingModel::Immediate,
            ..ShieldConfig::DEFAULT
        },
        ControllerConfig::DEFAULT.decision_interval_s(),
    );
    assert_eq!(immediate.check(&perception, Action::Accelerate2), Ok(()));
    assert!(smallest_gap_after_action(ego, pm, 0.0, 2.0) < 0.0);
    // 0.8 m is inside the lagged model's 1 m margin and the engine still accelerates:
    // no lane-keeping action keeps its bound behind `pm`, the attempt is given up and the
    // car's ACC takes over.
    let lagged = lagged_shield(ShieldMode::Substitute);
    match lagged.filter(&perception, Action::Accelerate2) {
        ShieldOutcome::Vetoed(verdict) => {
            assert_eq!(verdict.rule, Rule::KeepLaneBraking);
        }
        other => panic!("expected a veto, got {other:?}"),
    }
    // 2 m behind, the same joiner may hold its speed, not accelerate.
    let mut roomier = perception;
    roomier.predecessor_mixed = Some(VehicleState::car(2.0 + 4.0, 17.8, 0));
    assert!(lagged.check(&roomier, Action::Accelerate2).is_err());
    assert_eq!(lagged.check(&roomier, Action::Hold), Ok(()));
    assert!(smallest_gap_after_action(ego, roomier.predecessor_mixed.unwrap(), 0.0, 0.0) > 0.0);
}

/// `ego` and `pm` one decision interval on: the joiner driving `accel` through SUMO's
/// engine, `pm` braking at `d` until it stops.
fn one_interval_on(
    ego: VehicleState,
    pm: VehicleState,
    d: f32,
    accel: f32,
) -> (VehicleState, VehicleState) {
    let p = LongitudinalParams::DEFAULT;
    let steps = (ControllerConfig::DEFAULT.decision_interval_s() / p.step).round() as usize;
    let (mut ego, mut pm) = (ego, pm);
    for _ in 0..steps {
        sumo_step(&mut ego, accel, &mut pm, d);
    }
    if pm.speed == 0.0 {
        pm.acceleration = 0.0;
    }
    (ego, pm)
}

proptest! {
    // About half of the sampled actions are refused and skipped.
    #![proptest_config(ProptestConfig {
        cases: 2048,
        max_global_rejects: 1 << 20,
        ..ProptestConfig::default()
    })]

    /// No trap: when the lagged braking model lets an action pass, the strongest braking
    /// action passes it at the next decision (SUMO's engine in between, `pm` braking as it
    /// did), so the joiner is not left where only the ACC's harder braking could help.
    #[test]
    fn after_a_lagged_pass_the_strongest_braking_passes_next(
        v in 0.0f32..36.0,
        a0 in -4.0f32..2.5,
        u in 0.0f32..36.0,
        d in 0.0f32..4.0,
        gap in 0.05f32..80.0,
        action in 1usize..6,
    ) {
        let ego = VehicleState { acceleration: a0, ..VehicleState::car(0.0, v, 0) };
        let pm = VehicleState { acceleration: -d, ..VehicleState::car(gap + 4.0, u, 0) };
        let mut now = Perception::alone(ego);
        now.predecessor_mixed = Some(pm);
        let shield = lagged_shield(ShieldMode::Veto);
        let action = Action::from_index(action).unwrap();
        prop_assume!(shield.check(&now, action).is_ok());
        let (ego, pm) = one_interval_on(ego, pm, d, action.acceleration().unwrap());
        let mut next = Perception::alone(ego);
        next.predecessor_mixed = Some(pm);
        // Up to SUMO's Euler steps, which the model's continuous bounds do not follow to
        // the centimetre: right at the limit the next check can need a little more (2 of
        // 1.77 M passes in a deterministic sampling, at most 2.001 m/s² for the 2 m/s²
        // action), so within an eighth of the action.
        match shield.check(&next, Action::Brake2) {
            Ok(()) => {}
            Err(v) => prop_assert!(
                v.rule == Rule::KeepLaneBraking && v.measured <= v.required * 1.125,
                "{v:?}: {ego:?} then {pm:?}"
            ),
        }
    }
}
