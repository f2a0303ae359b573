//! The environment on the real SUMO: collisions, successful joins that CACC then closes to
//! 5 m, determinism, and event accounting. Tests take a lock so at most two SUMOs run at
//! once (the determinism test runs two).

use std::sync::Mutex;

use controller::baseline::Baseline;
use controller::{Action, Feature, Observation};
use join_env::{Env, EnvConfig, EventCounts, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_bridge::scenario::LoadPair;

static SUMO: Mutex<()> = Mutex::new(());

fn env(mixed: u32, platoon: u32, seed: u64) -> Env {
    Env::new(EnvConfig {
        loads: LoadPair::new(mixed, platoon),
        seed,
        episode_decision_steps: None,
        ..EnvConfig::default()
    })
    .unwrap()
}

/// An environment at (1500, 1500), seed 3, no episode limit, with the shield in `mode`.
fn shielded(mode: controller::shield::ShieldMode) -> Env {
    let mut cfg = EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed: 3,
        episode_decision_steps: None,
        ..EnvConfig::default()
    };
    cfg.controller.shield.mode = mode;
    Env::new(cfg).unwrap()
}

fn consistent(c: &EventCounts, running: bool) {
    assert_eq!(
        c.started,
        c.finished() + u64::from(running),
        "every event has exactly one end: {c:?}"
    );
    assert_eq!(c.failure, c.failure_by_reason.iter().sum::<u64>());
}

/// Waiting until the target is alongside and then changing lanes must crash.
#[test]
fn lane_change_into_the_target_is_a_collision() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = env(1000, 1500, 1);
    let mut obs = e.reset().unwrap();
    let mut collisions = 0;
    for _ in 0..600 {
        let d = obs.get(Feature::DistanceTarget);
        let action = if d.abs() <= 2.0 {
            Action::ChangeLane
        } else {
            Action::Hold
        };
        let s = e.step(action).unwrap();
        if action == Action::ChangeLane {
            assert_eq!(s.outcome, Some(Outcome::Collision), "d_target {d}");
            assert_eq!(s.reward, -10_000.0);
            assert!(s.terminated && !s.truncated);
            collisions += 1;
            if collisions == 2 {
                break;
            }
        }
        obs = s.observation;
    }
    assert_eq!(collisions, 2);
    assert_eq!(e.counters().collision, 2);
    consistent(e.counters(), true);
}

/// The rule-based baseline joins without crashing; a success is a joiner in its platoon:
/// the first joined vehicle's gap to its front, read from SUMO, is 5 m +- 0.5 m when the
/// event ends and still 10 s later (CACC with auto-feed holding it).
#[test]
fn baseline_joins_and_cacc_closes_the_gap() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = env(1000, 1000, 2);
    let policy = Baseline::default();
    let mut obs = e.reset().unwrap();
    let mut joined: Option<String> = None;
    let (mut events, mut successes, mut after_join) = (0, 0, 0);
    let mut gap_checked = false;
    for _ in 0..3000 {
        let joiner = e
            .world()
            .and_then(|w| w.join())
            .and_then(|j| e.world()?.fleet().vehicle(j.joiner).map(|v| v.id.clone()));
        let s = e.step(policy.choose(&obs)).unwrap();
        obs = s.observation;
        if let Some(o) = s.outcome {
            events += 1;
            assert_ne!(o, Outcome::Collision, "the baseline must not crash");
            if let Outcome::Success { join_distance } = o {
                successes += 1;
                assert!(
                    join_distance > 4.0 && join_distance < 40.0,
                    "d {join_distance}"
                );
                assert!(s.reward > 0.0, "success reward {}", s.reward);
                if joined.is_none() {
                    joined = joiner;
                }
            }
        }
        if let Some(id) = &joined {
            after_join += 1;
            if after_join == 1 || after_join == 20 {
                let w = e.world_mut().unwrap();
                w.refresh_all().unwrap();
                let fleet = w.fleet();
                let slot = fleet.slot(id).expect("joined vehicle still on the road");
                let p = fleet
                    .platoon(fleet.vehicle(slot).unwrap().platoon.expect("in a platoon"))
                    .unwrap();
                let i = p.members.iter().position(|&m| m == slot).unwrap();
                assert!(i > 0, "a joiner is never the leader right after joining");
                let front = fleet.state(p.members[i - 1]).unwrap();
                let me = fleet.state(slot).unwrap();
                let gap = front.position - front.length - me.position;
                assert!(
                    (gap - 5.0).abs() <= 0.5,
                    "gap {gap} m, {after_join} decision steps after the join"
                );
                gap_checked = after_join == 20;
            }
        }
        if gap_checked && events >= 8 {
            break;
        }
    }
    assert!(
        gap_checked && events >= 8,
        "{events} events, gap checked {gap_checked}"
    );
    let rate = successes as f64 / events as f64;
    assert!(
        rate >= 0.6,
        "baseline success rate {rate} over {events} events"
    );
    let running = e.world().unwrap().join().is_some();
    consistent(e.counters(), running);
}

fn trajectory(seed: u64, steps: usize) -> (Vec<Observation>, Vec<f32>, EventCounts) {
    let mut e = env(2000, 2000, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut obs = vec![e.reset().unwrap()];
    let mut rewards = Vec::new();
    for _ in 0..steps {
        // Mostly lane keeping so events last a few steps.
        let a = if rng.gen_bool(0.1) {
            Action::ChangeLane
        } else {
            Action::from_index(rng.gen_range(1..6)).unwrap()
        };
        let s = e.step(a).unwrap();
        obs.push(s.observation);
        rewards.push(s.reward);
    }
    let counts = *e.counters();
    platoon_lane_is_consistent(&mut e);
    (obs, rewards, counts)
}

/// Same seed, same actions: the same observations, rewards and counts.
#[test]
fn same_seed_same_trajectory() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let a = std::thread::spawn(|| trajectory(7, 150));
    let b = trajectory(7, 150);
    let a = a.join().unwrap();
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    assert!(a.2.started >= 5, "{:?}", a.2);
    let c = trajectory(8, 20);
    assert_ne!(c.0[..5], b.0[..5], "another seed gives another world");
}

/// Random actions with the shield in veto mode, episodes of 100 decision steps: every event
/// ends in exactly one outcome (or is interrupted by the episode end), counts add up, the
/// shield refuses risky actions as abandonments, each costing the failure reward.
#[test]
fn counts_add_up_with_random_policy_and_veto_shield() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed: 3,
        episode_decision_steps: Some(100),
        ..EnvConfig::default()
    };
    cfg.controller.shield.mode = controller::shield::ShieldMode::Veto;
    let mut e = Env::new(cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    e.reset().unwrap();
    let mut outcomes = 0;
    let mut truncations = 0;
    let mut refused = 0;
    let mut event = 0;
    let mut full_intervals = 0;
    let mut previous: Option<join_env::Step> = None;
    for _ in 0..250 {
        let s = e
            .step(Action::from_index(rng.gen_range(0..6)).unwrap())
            .unwrap();
        // A decision lasts one interval (0.5 s), a wrong landing's too (its aftermath); a
        // landing behind the target runs on through the gap closing; only a veto (no
        // time), a collision, a departure or a lost target end a decision sooner.
        if let Some(p) = previous.filter(|p| p.info.event == s.info.event) {
            use join_env::FailureReason as F;
            let dt = s.info.sim_time - p.info.sim_time;
            let full = match s.outcome {
                None => !s.truncated || s.fault,
                Some(Outcome::Failure(F::Timeout)) => true,
                // Watched for 0.5 s from the landing, which takes a step or more.
                Some(Outcome::Failure(F::AheadOfTarget | F::BehindOtherVehicle)) => {
                    assert!((0.6 - 1e-6..=1.0 + 1e-6).contains(&dt), "{dt} s: {s:?}");
                    false
                }
                Some(Outcome::Success { .. } | Outcome::Failure(F::GapNotClosed)) => {
                    let m = s.info.maneuver.expect("an ended event has its facts");
                    assert!(m.landing.is_some() && dt >= 2.0, "{dt} s: {s:?}");
                    false
                }
                _ => false,
            };
            if full && !s.fault {
                assert!((dt - 0.5).abs() < 1e-6, "{dt} s: {s:?}");
                full_intervals += 1;
            }
        }
        previous = Some(s);
        // Events are numbered in the order they start, over the environment's life.
        assert_eq!(s.info.event, event);
        if s.outcome.is_some() || s.truncated {
            event += 1;
        }
        refused += u64::from(s.info.shield_refused);
        if s.outcome.is_some() {
            outcomes += 1;
        }
        if s.outcome == Some(Outcome::Abandoned) {
            assert!(s.info.shield_refused && s.reward == -50.0);
            assert_eq!(s.info.terms.abandonment, -50.0);
        }
        if s.truncated {
            truncations += 1;
            e.reset().unwrap();
        }
    }
    let c = *e.counters();
    assert_eq!(truncations, 2);
    assert_eq!(c.episodes, 3);
    assert_eq!(c.decision_steps, 250);
    assert_eq!(e.timing().decision_steps, 250);
    assert_eq!(c.shield_refusals, refused);
    assert!(refused > 0);
    assert!(full_intervals > 100, "{full_intervals}");
    assert_eq!(
        c.success + c.failure + c.collision + c.abandoned + c.fault,
        outcomes
    );
    consistent(&c, e.world().and_then(|w| w.join()).is_some());
    assert!(c.abandoned > 0, "random lane changes get vetoed: {c:?}");
    assert!(
        c.failure_by_reason[1] > 0,
        "random lane changes land ahead of targets: {c:?}"
    );
    platoon_lane_is_consistent(&mut e);
}

/// After messy joins: every platoon-lane vehicle is in exactly one platoon, platoon members
/// are ordered front to back, and no other vehicle sits between two members.
fn platoon_lane_is_consistent(e: &mut Env) {
    let w = e.world_mut().unwrap();
    w.refresh_all().unwrap();
    let fleet = w.fleet();
    let joiner = w.join().map(|j| j.joiner);
    let mut lane1: Vec<(f32, u32)> = fleet
        .in_snapshot()
        .filter(|(s, v)| v.state.lane == 1 && Some(*s) != joiner)
        .map(|(s, v)| (v.state.position, s))
        .collect();
    lane1.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, s) in &lane1 {
        let v = fleet.vehicle(*s).unwrap();
        let p = fleet.platoon(
            v.platoon
                .unwrap_or_else(|| panic!("{} outside platoons", v.id)),
        );
        assert!(p.unwrap().members.contains(s));
    }
    for p in fleet.platoons() {
        let at: Vec<usize> = p
            .members
            .iter()
            .map(|m| {
                lane1
                    .iter()
                    .position(|(_, s)| s == m)
                    .expect("member on lane 1")
            })
            .collect();
        for w in at.windows(2) {
            assert_eq!(
                w[1],
                w[0] + 1,
                "platoon {:?} is not contiguous front to back",
                p.id
            );
        }
    }
}

/// Truncation is not termination (docs/MDP.md, Pitfalls of the paper's own implementation,
/// avoided), so the learner bootstraps from the observation the step hands back; on a
/// truncated step in the middle of an event that must be the state the action led to, not
/// the one it was taken in.
#[test]
fn truncation_hands_back_the_state_after_the_action() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = Env::new(EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed: 4,
        episode_decision_steps: Some(3),
        ..EnvConfig::default()
    })
    .unwrap();
    let mut checked = 0;
    for _ in 0..3 {
        let mut before = e.reset().unwrap();
        loop {
            let s = e.step(Action::Brake1).unwrap();
            if s.truncated {
                if s.outcome.is_none() {
                    // 0.5 s later at different speeds, the target is somewhere else.
                    let (d0, d1) = (
                        before.get(Feature::DistanceTarget),
                        s.observation.get(Feature::DistanceTarget),
                    );
                    assert!((d1 - d0).abs() > 0.5, "d_target {d0} -> {d1}");
                    assert!(
                        s.observation.get(Feature::SpeedEgo) < before.get(Feature::SpeedEgo),
                        "braking slowed the joiner"
                    );
                    checked += 1;
                }
                break;
            }
            before = s.observation;
        }
    }
    assert!(checked >= 2, "{checked} truncations mid-event");
}

/// A veto ends the event without any simulation step; the next decision must still come
/// at least one decision interval later, or a deterministic policy is vetoed again and
/// again at the same instant with the same joiner.
#[test]
fn simulated_time_moves_on_after_a_veto() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = shielded(controller::shield::ShieldMode::Veto);
    e.reset().unwrap();
    let mut last_time = None::<f64>;
    for _ in 0..60 {
        let s = e.step(Action::ChangeLane).unwrap();
        // A vetoed step takes no simulated time: its time is that of its decision.
        if let Some(veto_time) = last_time {
            assert!(
                s.info.sim_time >= veto_time + 0.5 - 1e-6,
                "decision at {} s right after a veto at {veto_time} s",
                s.info.sim_time
            );
        }
        let vetoed = s.outcome == Some(Outcome::Abandoned);
        last_time = vetoed.then_some(s.info.sim_time);
    }
    assert!(e.counters().abandoned > 0, "{:?}", e.counters());
    consistent(e.counters(), true);
}

/// The jerk term differences the commanded acceleration by default and the measured one
/// when asked: +2 then -2 m/s² is a commanded jerk of 8 m/s³ (penalised), but through the
/// engine lag the measured acceleration moves by less than 2 m/s² in the interval, under
/// the 4 m/s³ threshold.
#[test]
fn the_jerk_term_uses_the_chosen_acceleration() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut jerks = Vec::new();
    for source in join_env::reward::JerkSource::ALL {
        let mut cfg = EnvConfig {
            loads: LoadPair::new(1500, 1500),
            seed: 4,
            episode_decision_steps: None,
            ..EnvConfig::default()
        };
        cfg.reward.jerk_source = source;
        let mut e = Env::new(cfg).unwrap();
        e.reset().unwrap();
        let first = e.step(Action::Accelerate2).unwrap();
        assert!(first.outcome.is_none(), "{source:?}: {:?}", first.outcome);
        assert_eq!(
            first.info.terms.jerk, 0.0,
            "{source:?}: from 0 to +2 is 4 m/s³"
        );
        let second = e.step(Action::Brake2).unwrap();
        assert!(second.outcome.is_none(), "{source:?}: {:?}", second.outcome);
        let measured = e.perception().unwrap().ego.acceleration;
        jerks.push((source, second.info.terms.jerk, measured));
    }
    let [(_, commanded, _), (_, realised, measured)] = jerks[..] else {
        panic!("{jerks:?}");
    };
    assert_eq!(commanded, -8.0, "(-2 - 2) / 0.5 s");
    assert_eq!(realised, 0.0, "{jerks:?}");
    assert!(
        measured < 0.0 && measured > -2.0,
        "the lag: measured {measured}"
    );
}

/// A vehicle whose attempt was vetoed is not picked again within the 10 s cool-down, so a
/// policy that keeps asking for a refused lane change cannot make one vehicle abandon
/// again and again.
#[test]
fn a_released_joiner_waits_out_the_cool_down() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = shielded(controller::shield::ShieldMode::Veto);
    e.reset().unwrap();
    let joiner = |e: &Env| {
        let w = e.world().unwrap();
        let slot = w.join().unwrap().joiner;
        (w.fleet().vehicle(slot).unwrap().id.clone(), w.time())
    };
    let mut released: Vec<(String, f64)> = Vec::new();
    let mut current = joiner(&e);
    let mut vetoes = 0;
    for _ in 0..80 {
        let s = e.step(Action::ChangeLane).unwrap();
        if s.outcome.is_none() {
            continue;
        }
        if s.outcome == Some(Outcome::Abandoned) {
            vetoes += 1;
            released.push((current.0.clone(), s.info.sim_time));
        }
        current = joiner(&e);
        for (id, at) in &released {
            if *id == current.0 {
                assert!(
                    current.1 >= at + 10.0 - 1e-6,
                    "{id} released at {at} s and picked again at {} s",
                    current.1
                );
            }
        }
    }
    assert!(vetoes >= 3, "{vetoes} vetoes: {:?}", e.counters());
}

/// The event's decision limit is the vehicle controller's (`ControllerConfig::max_decisions`):
/// with 3, holding the lane times out on the third decision, never later.
#[test]
fn the_decision_limit_is_the_controllers() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed: 6,
        episode_decision_steps: None,
        ..EnvConfig::default()
    };
    cfg.controller.max_decisions = 3;
    let mut e = Env::new(cfg).unwrap();
    e.reset().unwrap();
    let mut timeouts = 0;
    for _ in 0..20 {
        let s = e.step(Action::Hold).unwrap();
        assert!(s.info.event_decision_step <= 3, "{:?}", s.info);
        if s.outcome == Some(Outcome::Failure(join_env::FailureReason::Timeout)) {
            assert_eq!(s.info.event_decision_step, 3);
            timeouts += 1;
        }
    }
    assert!(timeouts >= 4, "{timeouts} timeouts: {:?}", e.counters());
}

/// A scenario that cannot be built fails at once: retrying cannot help. A configuration's
/// own load pair is refused when the environment is built; a schedule's pair is only met
/// when its episode starts.
#[test]
fn an_invalid_scenario_is_not_retried() {
    let refused = Env::new(EnvConfig {
        loads: LoadPair::new(500, 0),
        ..EnvConfig::default()
    })
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(
        refused.contains("platoon lane load must be positive"),
        "{refused}"
    );
    let mut e = Env::new(EnvConfig {
        loads: LoadPair::new(500, 500),
        ..EnvConfig::default()
    })
    .unwrap();
    e.set_load_schedule(Box::new(|_| LoadPair::new(500, 0)));
    let err = e.reset().unwrap_err();
    let text = err.to_string();
    assert!(text.contains("after 1 attempts"), "{text}");
    assert!(text.contains("invalid scenario config"), "{text}");
    assert_eq!(e.counters().sumo_failures, 1);
    assert!(e.world().is_none());
}

/// A reset in the middle of an event counts it as interrupted; `close` ends SUMO and the
/// next step needs a reset; the world's own counters (here other vehicles' collisions,
/// provoked by inserting CAVs without a gap) reach the environment's while it runs and
/// stay there after it closed.
#[test]
fn resets_closes_and_the_worlds_counters() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = EnvConfig {
        loads: LoadPair::new(2000, 2000),
        seed: 3,
        episode_decision_steps: None,
        ..EnvConfig::default()
    };
    cfg.scenario.cav.safe_insertion = false;
    cfg.scenario.cav.insertion_gap_m = 0.0;
    let mut e = Env::new(cfg).unwrap();
    e.reset().unwrap();
    let mut live = 0;
    for _ in 0..40 {
        let s = e.step(Action::Hold).unwrap();
        assert!(!s.truncated);
        live = e.world().unwrap().other_collisions();
        assert_eq!(e.counters().other_collisions, live);
    }
    assert!(live > 0, "no collision among the other vehicles to count");
    e.reset().unwrap();
    let c = *e.counters();
    assert_eq!(c.interrupted, 1, "{c:?}");
    assert!(
        c.other_collisions >= live,
        "the closed world's collisions are kept"
    );
    e.close();
    assert!(e.world().is_none());
    assert_eq!(e.counters().interrupted, 1);
    assert!(matches!(
        e.step(Action::Hold),
        Err(join_env::EnvError::NeedsReset)
    ));
    // The event the second reset began stays counted as running (close keeps it).
    consistent(e.counters(), true);
}

/// Under the substitute shield a refused lane change is replaced by a lane-keeping action
/// and that is what happens: no step whose lane change was refused ends in a landing.
#[test]
fn a_substituted_lane_change_is_not_carried_out() {
    use join_env::FailureReason;
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = shielded(controller::shield::ShieldMode::Substitute);
    e.reset().unwrap();
    let (mut substituted, mut landings) = (0, 0);
    for _ in 0..150 {
        let s = e.step(Action::ChangeLane).unwrap();
        let landed = matches!(
            s.outcome,
            Some(Outcome::Success { .. })
                | Some(Outcome::Failure(
                    FailureReason::AheadOfTarget | FailureReason::BehindOtherVehicle
                ))
        );
        if s.info.shield_refused && s.info.applied.is_some() {
            substituted += 1;
            assert_ne!(s.info.applied, Some(Action::ChangeLane), "{:?}", s.info);
            assert!(s.info.shield_verdict.is_some());
            assert!(!landed, "a refused lane change landed: {:?}", s.info);
        }
        if landed {
            landings += 1;
            assert_eq!(s.info.applied, Some(Action::ChangeLane));
        }
        if s.truncated {
            e.reset().unwrap();
        }
    }
    let c = *e.counters();
    assert!(substituted >= 5, "{substituted} substitutions: {c:?}");
    assert!(landings >= 3, "{landings} landings: {c:?}");
    assert_eq!(c.collision, 0, "{c:?}");
}

/// An event is the whole maneuver: with a gap-closing limit too short for any CACC, the
/// rule-based policy's landings behind the target (the paper's successes, counted as
/// `landed`) all end as gap-not-closed that long after the landing, with their landing
/// facts; none is a success.
#[test]
fn a_landing_is_not_a_join_until_the_gap_is_closed() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut e = Env::new(EnvConfig {
        loads: LoadPair::new(1000, 1000),
        seed: 2,
        episode_decision_steps: None,
        maneuver: join_env::ManeuverSettings {
            gap_closing_limit_s: 1.0,
            ..join_env::ManeuverSettings::DEFAULT
        },
        ..EnvConfig::default()
    })
    .unwrap();
    let policy = Baseline::default();
    let mut obs = e.reset().unwrap();
    let mut not_closed = 0;
    for _ in 0..2000 {
        let s = e.step(policy.choose(&obs)).unwrap();
        obs = s.observation;
        let Some(o) = s.outcome else { continue };
        assert!(!matches!(o, Outcome::Success { .. }), "{s:?}");
        let m = s.info.maneuver.expect("an ended event has its facts");
        if o == Outcome::Failure(join_env::FailureReason::GapNotClosed) {
            let l = m.landing.expect("it landed");
            assert!((m.ended_s - l.time_s - 1.0).abs() < 0.5 + 1e-6, "{m:?}");
            assert!(l.speed_mps > 0.0 && l.join_distance_m > 4.0, "{l:?}");
            not_closed += 1;
            if not_closed == 3 {
                break;
            }
        }
    }
    assert_eq!(not_closed, 3);
    let c = e.counters();
    assert!(c.landed >= 3 && c.success == 0, "{c:?}");
}

/// When the traffic's demand is over, the candidates run out: the episode ends
/// (truncated) instead of failing the run, and every started event has its end.
#[test]
fn an_episode_ends_when_its_demand_is_over() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = EnvConfig {
        loads: LoadPair::new(2000, 2000),
        seed: 5,
        episode_decision_steps: None,
        ..EnvConfig::default()
    };
    // Traffic for the warm-up and a few minutes after it, no more.
    cfg.scenario.demand_duration_s =
        f64::from(cfg.warmup_steps) * cfg.scenario.step_length_s + 240.0;
    cfg.max_idle_steps = 3_000;
    let mut e = Env::new(cfg).unwrap();
    e.reset().unwrap();
    let mut last = None;
    for _ in 0..20_000 {
        let s = e.step(Action::Hold).unwrap();
        if s.truncated {
            last = Some(s);
            break;
        }
    }
    let last = last.expect("the episode ended");
    assert!(
        !last.fault,
        "a demand that ran out is not a simulator fault"
    );
    let c = *e.counters();
    assert!(c.started >= 2, "events before the demand ended: {c:?}");
    consistent(&c, false);
    assert!(matches!(
        e.step(Action::Hold),
        Err(join_env::EnvError::NeedsReset)
    ));
}

/// A policy that only ever accelerates, behind the substitute shield: with the default
/// rules (the keep-lane braking rule among them) SUMO records no collision at all, not
/// even of a joiner right after the shield gave it up; with the paper's rules, which only
/// ask for 1 s of TTC to the vehicle ahead, the same drive runs joiners into it.
#[test]
fn behind_the_substitute_shield_a_joiner_is_never_left_unable_to_stop() {
    use controller::shield::{RuleSet, ShieldMode};
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let run = |rules: RuleSet| {
        let mut cfg = EnvConfig {
            loads: LoadPair::new(2000, 1500),
            seed: 3,
            episode_decision_steps: None,
            ..EnvConfig::default()
        };
        cfg.controller.shield.mode = ShieldMode::Substitute;
        cfg.controller.shield.rules = rules;
        let mut e = Env::new(cfg).unwrap();
        e.reset().unwrap();
        while e.counters().finished() < 30 {
            let s = e.step(Action::Accelerate2).unwrap();
            assert!(!s.truncated);
        }
        e.close();
        *e.counters()
    };
    let ours = run(RuleSet::Ttc);
    let paper = run(RuleSet::PaperTtc);
    // The shield did give joiners up (no lane-keeping action passed), and the ACC that
    // took over stopped each of them.
    assert!(ours.abandoned > 0, "{ours:?}");
    assert_eq!(ours.sumo_collisions, 0, "{ours:?}");
    assert!(paper.sumo_after_collisions > 0, "{paper:?}");
}

/// SUMO's SSM device reads against the events: a policy that only ever accelerates, with
/// the shield off, closes in on the vehicles ahead of its joiners, and the device records
/// their conflicts (TTC under its 3 s, DRAC over its 3 m/s²); without the device the counts
/// stay empty.
#[test]
fn the_ssm_device_records_the_conflicts_of_an_accelerating_joiner() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let run = |ssm: bool| {
        let cfg = EnvConfig {
            loads: LoadPair::new(2000, 1500),
            seed: 3,
            episode_decision_steps: None,
            ssm,
            ..EnvConfig::default()
        };
        let mut e = Env::new(cfg).unwrap();
        e.reset().unwrap();
        while e.counters().finished() < 8 {
            let s = e.step(Action::Accelerate2).unwrap();
            assert!(!s.truncated);
        }
        e.close();
        *e.counters()
    };
    let with = run(true);
    assert!(with.ssm.joiner > 0, "{:?}", with.ssm);
    let min_ttc = with.ssm.min_ttc_s.unwrap_or(f64::INFINITY);
    assert!(
        min_ttc < sim_bridge::ssm_log::TTC_THRESHOLD_S,
        "{:?}",
        with.ssm
    );
    let without = run(false);
    assert_eq!(without.ssm, join_env::ConflictCounts::default());
    // The device only observes: the same drive, event for event.
    assert_eq!(
        (
            with.success,
            with.failure,
            with.collision,
            with.decision_steps
        ),
        (
            without.success,
            without.failure,
            without.collision,
            without.decision_steps
        )
    );
}
