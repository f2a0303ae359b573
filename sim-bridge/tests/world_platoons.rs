//! The platoon world on the real SUMO: platoons form and hold their CACC gaps, the CC keys
//! the world uses take effect, joins start with a target in the selection window
//! (docs/MDP.md, Joiner and target selection).

mod world_common;

use sim_bridge::scenario::{CollisionAction, LoadPair, Scenario, ScenarioConfig, EDGE_ID};
use sim_bridge::traci::ids::{cmd, simulation};
use sim_bridge::traci::Arg;
use sim_bridge::traci::Value;
use sim_bridge::world::{JoinEnd, World, WorldConfig};
use std::sync::{Mutex, MutexGuard};

/// One SUMO at a time (the machine has two cores shared by everyone).
static SUMO: Mutex<()> = Mutex::new(());

fn one_sumo() -> MutexGuard<'static, ()> {
    SUMO.lock().unwrap_or_else(|e| e.into_inner())
}

const WARMUP: u32 = 1200;

fn world(mixed: u32, platoon: u32, seed: u64) -> World {
    world_with(mixed, platoon, seed, |_| {})
}

/// [`world`] with the default world configuration changed by `tweak`.
fn world_with(mixed: u32, platoon: u32, seed: u64, tweak: impl FnOnce(&mut WorldConfig)) -> World {
    let cfg = ScenarioConfig {
        load: LoadPair::new(mixed, platoon),
        seed,
        ..ScenarioConfig::default()
    };
    world_of(cfg, tweak)
}

/// The world of a scenario, its world configuration changed by `tweak`.
fn world_of(cfg: ScenarioConfig, tweak: impl FnOnce(&mut WorldConfig)) -> World {
    let seed = cfg.seed;
    let mut wc = WorldConfig::from_scenario(&cfg);
    tweak(&mut wc);
    let scenario = Scenario::generate(&cfg).expect("scenario");
    World::start(scenario, wc, seed).expect("SUMO starts")
}

/// After warm-up at several load pairs, platoons of 2+ members exist, every platoon-lane
/// vehicle belongs to a platoon, and settled members hold 5 m (+-0.5) to their front.
#[test]
fn platoons_form_and_hold_their_gaps() {
    let _g = one_sumo();
    for (mixed, platoon) in [(500, 500), (2000, 2000), (500, 2000), (2000, 1000)] {
        let mut w = world(mixed, platoon, 3);
        w.run_steps(WARMUP).unwrap();
        w.refresh_all().unwrap();
        let fleet = w.fleet();
        let multi = fleet
            .platoons()
            .iter()
            .filter(|p| p.members.len() >= 2)
            .count();
        assert!(
            multi >= 2,
            "({mixed},{platoon}): {multi} platoons with 2+ members"
        );
        for (_, v) in fleet.in_snapshot() {
            if v.state.lane == 1 {
                assert!(
                    v.platoon.is_some(),
                    "{} on the platoon lane outside platoons",
                    v.id
                );
            }
        }
        // Settled platoons (leader past 2000 m: more than 60 s on the road) hold 5 m gaps.
        let mut checked = 0;
        for p in fleet.platoons() {
            let lead = fleet.state(p.members[0]).unwrap();
            if lead.position < 2000.0 {
                continue;
            }
            for pair in p.members.windows(2) {
                let (front, back) = (fleet.state(pair[0]).unwrap(), fleet.state(pair[1]).unwrap());
                let gap = front.position - front.length - back.position;
                assert!((gap - 5.0).abs() < 0.5, "({mixed},{platoon}) gap {gap}");
                checked += 1;
            }
            assert!(
                (lead.speed - 33.33).abs() < 0.5,
                "leader speed {}",
                lead.speed
            );
        }
        assert!(
            checked >= 2,
            "({mixed},{platoon}): only {checked} settled gaps"
        );
    }
}

/// SUMO ignores unknown CC keys silently: read back what the world set.
#[test]
fn cc_keys_took_effect() {
    let _g = one_sumo();
    let mut w = world(1000, 1000, 5);
    w.run_steps(600).unwrap();
    let p = w
        .fleet()
        .platoons()
        .iter()
        .find(|p| p.members.len() >= 2)
        .cloned()
        .expect("a platoon");
    let leader = w.fleet().vehicle(p.members[0]).unwrap().id.clone();
    let member = w.fleet().vehicle(p.members[1]).unwrap().id.clone();
    let c = w.client();
    assert_eq!(
        c.vehicle_parameter(&leader, "carFollowModel.ccac").unwrap(),
        "1"
    );
    assert_eq!(
        c.vehicle_parameter(&member, "carFollowModel.ccac").unwrap(),
        "2"
    );
    let ds: f64 = c
        .vehicle_parameter(&leader, "carFollowModel.ccds")
        .unwrap()
        .parse()
        .unwrap();
    assert!((ds - 33.333).abs() < 0.01, "leader ccds {ds}");
    let sp: f64 = c
        .vehicle_parameter(&member, "carFollowModel.ccsp")
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(sp, 5.0);
    // ccaf/ccfa cannot be read back; their effects are checked by the gap test above and the
    // joiner test below.
}

/// SUMO runs with the scenario's collision action, seed and step length (the sumocfg
/// owns them; nothing on the command line overrides them), here non-default ones.
#[test]
fn sumo_runs_with_the_scenarios_simulation_options() {
    let _g = one_sumo();
    let cfg = ScenarioConfig {
        load: LoadPair::new(500, 500),
        collision_action: CollisionAction::Warn,
        step_length_s: 0.05,
        seed: 4_000_000_123,
        ..ScenarioConfig::default()
    };
    let mut w = world_of(cfg.clone(), |_| {});
    let c = w.client();
    assert_eq!(c.sumo_option("collision.action").unwrap(), "warn");
    assert_eq!(
        c.sumo_option("seed").unwrap(),
        sim_bridge::scenario::sumo_seed(cfg.seed).to_string()
    );
    assert_eq!(c.sumo_option("seed").unwrap(), "1852516476");
    let step: f64 = c.sumo_option("step-length").unwrap().parse().unwrap();
    assert_eq!(step, 0.05);
    assert_eq!(c.sumo_option("collision.mingap-factor").unwrap(), "0");
}

/// A join starts with the target's tail in [x - 150, x + 5]; an imposed acceleration
/// (`ccfa`) shows up in the joiner's acceleration.
#[test]
fn join_starts_in_window_and_fixed_acceleration_acts() {
    let _g = one_sumo();
    let mut w = world(1500, 1500, 11);
    w.run_steps(WARMUP).unwrap();
    let join = world_common::next_join(&mut w, 600).expect("a joiner within 60 s");
    let p = w.perception().unwrap();
    let t = p.target.unwrap();
    assert!(t.position >= p.ego.position - 150.0 && t.position <= p.ego.position + 5.0);
    assert_eq!(p.ego.lane, 0);
    assert_eq!(
        w.fleet().platoon(join.platoon).unwrap().tail(),
        Some(join.target)
    );
    w.accelerate_joiner(-1.0);
    let v0 = p.ego.speed;
    for _ in 0..20 {
        let r = w.step().unwrap();
        assert!(!r.joiner_collided);
    }
    let p = w.perception().unwrap();
    // Engine lag tau 0.5 s: after 2 s the acceleration is within 2 % of -1.
    assert!(
        (p.ego.acceleration + 1.0).abs() < 0.05,
        "acc {}",
        p.ego.acceleration
    );
    assert!(p.ego.speed < v0 - 1.0, "speed {} -> {}", v0, p.ego.speed);
}

/// The joiner's context subscription delivers the same states that polling every vehicle
/// gives at the same moment.
#[test]
fn context_states_match_polled_states() {
    let _g = one_sumo();
    let mut w = world(2000, 2000, 13);
    w.run_steps(WARMUP).unwrap();
    let join = world_common::next_join(&mut w, 600).expect("a joiner");
    w.accelerate_joiner(1.0);
    for _ in 0..7 {
        w.step().unwrap();
    }
    let seen: Vec<(u32, controller::VehicleState)> =
        w.fleet().in_snapshot().map(|(s, v)| (s, v.state)).collect();
    assert!(seen.len() >= 5, "{} vehicles around the joiner", seen.len());
    assert!(seen.iter().any(|(s, _)| *s == join.joiner));
    w.refresh_all().unwrap();
    for (slot, state) in seen {
        assert_eq!(w.fleet().state(slot), Some(&state), "vehicle {slot}");
    }
}

/// Near the start of the road vehicles enter the joiner's surroundings every few seconds:
/// after every step of a join, each vehicle within 250 m of the joiner (by polling them
/// all) is in the snapshot the perception is built from, departures of that step included.
#[test]
fn snapshot_holds_every_vehicle_near_the_joiner_including_new_ones() {
    use sim_bridge::world::JoinEnd;
    let _g = one_sumo();
    // Joiners right at the entry, where vehicles appear: without the cruise delay.
    let mut w = world_with(2000, 2000, 17, |wc| wc.selection.min_cruise_steps = 0);
    w.run_steps(WARMUP).unwrap();
    let mut checked_steps = 0;
    let mut newcomers_seen = 0;
    for _ in 0..3000 {
        if checked_steps >= 60 {
            break;
        }
        let Some(join) = w.start_join().unwrap() else {
            w.step().unwrap();
            continue;
        };
        if w.fleet().state(join.joiner).unwrap().position > 60.0 {
            w.finish_join(JoinEnd::Released);
            w.step().unwrap();
            continue;
        }
        for _ in 0..30 {
            let report = w.step().unwrap();
            if report.joiner_collided || report.joiner_left {
                break;
            }
            let seen: Vec<u32> = w.fleet().in_snapshot().map(|(s, _)| s).collect();
            let steps = w.steps();
            w.refresh_all().unwrap();
            let fleet = w.fleet();
            let x = fleet.state(join.joiner).unwrap().position;
            for (slot, v) in fleet.in_snapshot() {
                if (v.state.position - x).abs() <= 250.0 {
                    assert!(
                        seen.contains(&slot),
                        "{} at {} m, joiner at {x} m, step {steps}: not in the snapshot",
                        v.id,
                        v.state.position
                    );
                    newcomers_seen += usize::from(v.state.position < 30.0);
                }
            }
            checked_steps += 1;
        }
        w.finish_join(JoinEnd::Released);
        w.step().unwrap();
    }
    assert!(checked_steps >= 60, "{checked_steps} steps checked");
    assert!(newcomers_seen > 0, "no vehicle entered near the joiner");
}

/// Coarse windows: a joiner pushed into its predecessor collides inside windows of five
/// steps per round trip, and the world reports the collision (not a departure from the
/// network); the same run stepped singly agrees on the outcome.
#[test]
fn a_collision_inside_a_coarse_window_is_reported() {
    let _g = one_sumo();
    let mut outcomes = Vec::new();
    for max_coarse_steps in [5, 1] {
        let mut w = world_with(2000, 1000, 5, |wc| wc.max_coarse_steps = max_coarse_steps);
        w.run_steps(WARMUP).unwrap();
        let mut joined = false;
        for _ in 0..120 {
            if w.start_join().unwrap().is_some() {
                joined = true;
                break;
            }
            w.advance(5).unwrap();
        }
        assert!(joined, "a joiner within 60 s");
        let before = w.timing();
        let mut outcome = None;
        for _ in 0..200 {
            w.accelerate_joiner(2.5);
            let mut ran = 0;
            while ran < 5 {
                let a = w.advance(5 - ran).unwrap();
                ran += a.steps;
                if a.report.joiner_collided || a.report.joiner_left {
                    outcome = Some((a.report.joiner_collided, a.report.joiner_left));
                    break;
                }
            }
            if outcome.is_some() {
                break;
            }
        }
        let after = w.timing();
        let (steps, trips) = (
            after.steps - before.steps,
            after.step_round_trips - before.step_round_trips,
        );
        if max_coarse_steps == 5 {
            assert!(trips * 2 < steps, "{trips} round trips for {steps} steps");
        } else {
            assert_eq!(trips, steps);
        }
        outcomes.push(outcome);
    }
    assert_eq!(outcomes, [Some((true, false)), Some((true, false))]);
}

/// A world at (2000, 2000) whose mixed-lane CAVs are inserted as the CC type without any
/// insertion gap (the first scenario), so they rear-end slower vehicles now and then:
/// collisions to count.
fn colliding_world(max_coarse_steps: u32) -> World {
    let mut cfg = ScenarioConfig {
        load: LoadPair::new(2000, 2000),
        seed: 3,
        ..ScenarioConfig::default()
    };
    cfg.cav.safe_insertion = false;
    cfg.cav.insertion_gap_m = 0.0;
    world_of(cfg, |wc| wc.max_coarse_steps = max_coarse_steps)
}

/// The length of SUMO's collision list of the last round trip (its last step only).
fn last_round_trips_collisions(w: &mut World) -> u64 {
    w.client()
        .step_results()
        .simulation()
        .and_then(|s| s.get(simulation::COLLISIONS))
        .and_then(Value::as_collisions)
        .map_or(0, |c| c.len() as u64)
}

/// Collisions away from the joiner are counted from SUMO's running count, so coarse
/// windows miss none: single-stepped, the per-step collision lists give the same number.
#[test]
fn other_collisions_match_the_per_step_lists() {
    let _g = one_sumo();
    let mut w = colliding_world(1);
    let mut listed = 0;
    let mut reported = 0;
    for _ in 0..3000 {
        reported += u64::from(w.step().unwrap().other_collisions);
        listed += last_round_trips_collisions(&mut w);
    }
    assert!(listed > 0, "no collisions to compare");
    assert_eq!(reported, listed);
    assert_eq!(w.other_collisions(), listed);
}

/// In coarse windows (several steps per round trip) the collision list covers the last
/// step only; the world's count must still be every collision, SUMO's own running total.
#[test]
fn coarse_windows_count_every_collision() {
    let _g = one_sumo();
    let mut w = colliding_world(5);
    let mut listed = 0;
    let mut round_trips = 0;
    let mut steps = 0;
    while steps < 3000 {
        steps += w.advance(3000 - steps).unwrap().steps;
        round_trips += 1;
        listed += last_round_trips_collisions(&mut w);
    }
    assert!(
        round_trips < 1000,
        "the windows were not coarse: {round_trips}"
    );
    let total: u64 = w
        .client()
        .get(
            cmd::GET_SIM_VARIABLE,
            simulation::PARAMETER,
            "",
            Some(Arg::String(simulation::COLLISION_COUNT_KEY)),
        )
        .unwrap()
        .as_str()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(
        total > listed,
        "every collision fell on a window's last step: {total}"
    );
    assert_eq!(w.other_collisions(), total);
}

/// Runs the world until a joiner is chosen (at most 60 s).
fn start_a_join(w: &mut World) -> sim_bridge::world::Join {
    for _ in 0..600 {
        if let Some(join) = w.start_join().unwrap() {
            return join;
        }
        w.step().unwrap();
    }
    panic!("no joiner within 60 s");
}

/// A target that leaves the road (moved to its end here) is reported lost within a step
/// or two, and the joiner is not blamed for it.
#[test]
fn a_target_that_leaves_the_road_is_reported_lost() {
    let _g = one_sumo();
    let mut w = world(1500, 1500, 11);
    w.run_steps(WARMUP).unwrap();
    let join = start_a_join(&mut w);
    let id = w.fleet().vehicle(join.target).unwrap().id.clone();
    let end = w.scenario().config().road_length_m;
    w.client()
        .move_to(&id, &format!("{EDGE_ID}_1"), end - 1.0)
        .unwrap();
    let mut lost_after = None;
    for step in 1..=5 {
        let r = w.step().unwrap();
        assert!(!r.joiner_left, "step {step}: {r:?}");
        if r.target_lost {
            lost_after = Some(step);
            break;
        }
    }
    assert!(lost_after.is_some(), "the target left and nobody noticed");
    assert!(w.fleet().slot(&id).is_none(), "{id} is still in the fleet");
}

/// Several steps go in one round trip only when nothing the join depends on can happen
/// in between: with no join, or a joiner that cannot reach the end of the road within
/// the window (its speed plus 15 m/s, plus 20 m); then single steps, and single steps
/// while a lane change is pending.
#[test]
fn coarse_windows_only_where_they_lose_nothing() {
    let _g = one_sumo();
    let mut w = world(500, 500, 3);
    w.run_steps(WARMUP).unwrap();
    assert_eq!(w.advance(5).unwrap().steps, 5, "no join: one round trip");
    start_a_join(&mut w);
    let end = w.scenario().config().road_length_m;
    let (mut coarse, mut single) = (0, 0);
    // Holding its speed, the joiner drives on to the end of the road.
    for _ in 0..2000 {
        let ego = w.perception().unwrap().ego;
        let reach = f64::from(ego.position) + (f64::from(ego.speed) + 15.0) * 0.5 + 20.0;
        let advance = w.advance(5).unwrap();
        let r = advance.report;
        if r.joiner_collided || r.joiner_left {
            break;
        }
        if r.target_lost {
            // The faster platoon lane took the target to the end first; the joiner goes on.
            continue;
        }
        if reach < end {
            assert_eq!(advance.steps, 5, "at {} m, reach {reach}", ego.position);
            coarse += 1;
        } else {
            assert_eq!(advance.steps, 1, "at {} m, reach {reach}", ego.position);
            single += 1;
        }
    }
    assert!(
        coarse > 10 && single > 5,
        "{coarse} coarse, {single} single"
    );
    // After the release a window runs exactly its five steps.
    w.finish_join(sim_bridge::world::JoinEnd::Released);
    let before = w.steps();
    assert_eq!(w.advance(5).unwrap().steps, 5);
    assert_eq!(w.steps() - before, 5);
    // A new joiner, a lane change ordered: single steps until a step reports the lane.
    start_a_join(&mut w);
    w.change_lane_joiner();
    assert_eq!(w.advance(5).unwrap().steps, 1, "lane change pending");
}

/// The report says the joiner is on the platoon lane exactly from the step its lane
/// change is done; `run_steps_while` returns the steps it ran.
#[test]
fn the_lane_flag_follows_the_joiner_and_run_steps_counts() {
    let _g = one_sumo();
    let mut w = world(1500, 1500, 11);
    assert_eq!(w.run_steps_while(100, || false).unwrap(), 0);
    assert_eq!(
        w.run_steps(WARMUP).map(|()| w.steps()).unwrap(),
        u64::from(WARMUP)
    );
    let mut calls = 0;
    let ran = w
        .run_steps_while(50, || {
            calls += 1;
            calls <= 2
        })
        .unwrap();
    assert!((2..=10).contains(&ran), "two round trips ran {ran} steps");
    assert_eq!(w.run_steps_while(12, || true).unwrap(), 12);
    start_a_join(&mut w);
    assert!(!w.step().unwrap().joiner_on_platoon_lane);
    w.change_lane_joiner();
    let mut on_lane_at = None;
    for k in 1..=10 {
        let r = w.step().unwrap();
        assert!(
            !r.joiner_collided,
            "this scene's lane change is a clean one"
        );
        let ego = w.perception().unwrap().ego;
        assert_eq!(r.joiner_on_platoon_lane, ego.lane == 1, "step {k}");
        if r.joiner_on_platoon_lane {
            on_lane_at = Some(k);
            break;
        }
    }
    assert!(on_lane_at.is_some(), "the lane change never completed");
}

const MIXED_LIMIT: f32 = 100.0 / 3.6;
/// A platoon member's CC desired speed: the platoon lane's 120 km/h plus 20 km/h.
const MEMBER_CAP: f32 = 140.0 / 3.6;

/// A joiner holding +2 m/s² (SUMO's own speed checks off) stays at or under the mixed
/// lane's 27.78 m/s, in single steps and in coarse windows, and after a lane change, where
/// it closes its gap as a platoon member would, under a member's 38.89 m/s; it gets within
/// 0.2 m/s of each limit, so the limiter does not simply hold it back. (Before the
/// limiter: 39 m/s and 51 m/s.) Its overspeed is watched on the mixed lane only.
#[test]
fn the_joiners_speed_stays_under_its_lanes_limit() {
    let _g = one_sumo();
    for coarse in [1, 5] {
        let mut w = world_with(1500, 1500, 11, |c| c.max_coarse_steps = coarse);
        w.run_steps(WARMUP).unwrap();
        start_a_join(&mut w);
        w.accelerate_joiner(2.0);
        let mut top = 0.0_f32;
        let mut ran = 0;
        while ran < 300 {
            let a = w.advance(5).unwrap();
            ran += a.steps;
            assert!(!a.report.joiner_collided && !a.report.joiner_left);
            let ego = w.perception().unwrap().ego;
            assert_eq!(ego.lane, 0);
            top = top.max(ego.speed);
        }
        assert!(
            top <= MIXED_LIMIT + 1e-3,
            "coarse {coarse}: mixed lane top speed {top}"
        );
        assert!(
            top > MIXED_LIMIT - 0.2,
            "coarse {coarse}: only reached {top}"
        );
        w.change_lane_joiner();
        w.accelerate_joiner(2.0);
        let mut top = 0.0_f32;
        for _ in 0..300 {
            let r = w.step().unwrap();
            if r.joiner_collided || r.joiner_left {
                break;
            }
            if let Some(p) = w.perception() {
                if p.ego.lane == 1 {
                    top = top.max(p.ego.speed);
                }
            }
        }
        assert!(
            top <= MEMBER_CAP + 1e-3 && top > MEMBER_CAP - 0.2,
            "coarse {coarse}: platoon lane top speed {top}"
        );
        assert!(
            w.joiner_overspeed_max() <= 1e-3,
            "coarse {coarse}: the world saw {} m/s over",
            w.joiner_overspeed_max()
        );
    }
}

/// A refused command is counted (and warned about) when SUMO answers it, and shows up in
/// SUMO's log either way; a clean run has neither.
#[test]
fn refused_commands_and_sumo_errors_are_counted() {
    let _g = one_sumo();
    let mut w = world(1000, 1000, 5);
    w.run_steps(300).unwrap();
    assert_eq!(w.refused_commands(), 0);
    assert_eq!(w.sumo_error_lines(), Some(0));
    let mut batch = sim_bridge::traci::Batch::new();
    batch.set_speed_mode("ghost.1", 0);
    let replies = w.client().execute(&batch).unwrap();
    assert!(
        replies.first_failure().is_some(),
        "SUMO refuses an unknown vehicle"
    );
    w.step().unwrap();
    assert_eq!(w.sumo_error_lines(), Some(1));
}

/// Mixed-lane CAVs are inserted as the Krauss stand-in type (SUMO's insertion check is a
/// real one) and driven as the CC type with the minGap 0 of docs/MDP.md once the world has
/// taken them over: SUMO reports the CC type, minGap 0 and a CC parameter set.
#[test]
fn mixed_lane_cavs_enter_with_a_safe_gap_and_drive_with_min_gap_zero() {
    use sim_bridge::traci::ids::{cmd, vehicle};
    let _g = one_sumo();
    let mut w = world(2000, 1000, 8);
    w.run_steps(600).unwrap();
    let cavs: Vec<String> = w
        .fleet()
        .alive()
        .filter(|(_, v)| v.id.starts_with("cav."))
        .map(|(_, v)| v.id.clone())
        .collect();
    assert!(cavs.len() >= 5, "{} mixed-lane CAVs", cavs.len());
    let mut batch = sim_bridge::traci::Batch::new();
    for id in &cavs {
        batch.get_vehicle(vehicle::MIN_GAP, id);
        batch.get_vehicle(vehicle::TYPE, id);
        batch.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::PARAMETER,
            id,
            Some(sim_bridge::traci::Arg::String("carFollowModel.ccac")),
        );
    }
    let replies = w.client().execute(&batch).unwrap();
    for (i, id) in cavs.iter().enumerate() {
        let value = |k: usize| match replies.get(3 * i + k) {
            Some(sim_bridge::traci::Answer::Value(v)) => v.clone(),
            other => panic!("{id}: answer {k}: {other:?}"),
        };
        assert_eq!(value(0).as_f64(), Some(0.0), "{id}");
        assert_eq!(
            value(1).as_str(),
            Some(sim_bridge::scenario::MIXED_CAV_TYPE),
            "{id}"
        );
        // ACC (1), or FAKED_CACC/CACC for a joiner of the moment: a CC setting took.
        let ccac = value(2).as_str().map(str::to_owned).unwrap_or_default();
        assert!(["1", "2"].contains(&ccac.trim()), "{id}: ccac {ccac:?}");
    }
    let vtypes = std::fs::read_to_string(w.scenario().files().dir.join("vtypes.add.xml")).unwrap();
    let line = |id: &str| {
        vtypes
            .lines()
            .find(|l| l.contains(&format!("id=\"{id}\"")))
            .unwrap_or_else(|| panic!("no vType {id}"))
            .to_owned()
    };
    let stand_in = line(sim_bridge::scenario::MIXED_CAV_INSERTION_TYPE);
    assert!(
        stand_in.contains("carFollowModel=\"Krauss\"") && stand_in.contains("tau=\"1.5\""),
        "{stand_in}"
    );
    assert!(line(sim_bridge::scenario::MIXED_CAV_TYPE).contains("minGap=\"0\""));
    let routes = std::fs::read_to_string(w.scenario().files().dir.join("mixed.rou.xml")).unwrap();
    assert!(
        routes.contains(&format!(
            "type=\"{}\"",
            sim_bridge::scenario::MIXED_CAV_INSERTION_TYPE
        )),
        "{routes}"
    );
}

/// Over a long run in coarse windows at the highest load, with joins starting and ending
/// (vehicles leaving and entering in the same windows): no collision among the other
/// vehicles, no command SUMO refuses, nothing in SUMO's error log.
#[test]
fn a_long_coarse_run_is_clean() {
    let _g = one_sumo();
    let mut w = world(2000, 2000, 21);
    w.run_steps(WARMUP).unwrap();
    let mut ran = 0;
    while ran < 6000 {
        if w.join().is_none() {
            w.start_join().unwrap();
            w.accelerate_joiner(0.0);
        }
        let a = w.advance(5).unwrap();
        ran += a.steps;
        if a.report.concerns_join() || ran % 200 == 0 {
            w.finish_join(sim_bridge::world::JoinEnd::Released);
        }
    }
    assert!(w.steps() >= 7200);
    assert_eq!(w.other_collisions(), 0);
    assert_eq!(w.refused_commands(), 0);
    assert_eq!(w.sumo_error_lines(), Some(0));
}

/// Waits (up to 60 s) until the default shield lets the joiner change lanes, then steps
/// until it is on the platoon lane (at most 2 s): a blind lane change can be rear-ended.
fn change_lane(w: &mut World) {
    let shield = controller::shield::Shield::new(
        controller::shield::ShieldConfig::DEFAULT,
        controller::ControllerConfig::DEFAULT.decision_interval_s(),
    );
    for _ in 0..600 {
        let p = w.perception().expect("a join with a perception");
        if shield.check(&p, controller::Action::ChangeLane).is_ok() {
            break;
        }
        let r = w.step().unwrap();
        assert!(!r.joiner_collided && !r.joiner_left, "{r:?}");
    }
    w.change_lane_joiner();
    for _ in 0..20 {
        let report = w.step().unwrap();
        assert!(!report.joiner_collided && !report.joiner_left, "{report:?}");
        if report.joiner_on_platoon_lane {
            return;
        }
    }
    panic!("the lane change never completed");
}

/// Selection reads the positions it needs without a step: the round trip is timed, and
/// platoon members keep the platoon lane (only free mixed-lane CAVs and the available
/// platoons' tails are polled, each with its own lane).
#[test]
fn selection_polls_with_their_lanes_and_is_timed() {
    let _g = one_sumo();
    let mut w = world(1500, 1500, 11);
    // Early on, before any platoon is complete: a poll finds no candidate, and its round
    // trip alone is timed.
    w.run_steps(50).unwrap();
    let before = w.timing().traci;
    assert!(
        w.start_join().unwrap().is_none(),
        "no complete platoon after 5 s"
    );
    assert!(w.timing().traci > before, "the polling round trip is timed");
    w.run_steps(WARMUP).unwrap();
    let before = w.timing().traci;
    let join = start_a_join(&mut w);
    assert!(
        w.timing().traci > before,
        "the selection's round trips are timed"
    );
    let before = w.timing().traci;
    w.finish_join(JoinEnd::Released);
    // Another selection, without a step in between: one polling round trip.
    let _ = w.start_join().unwrap();
    assert!(w.timing().traci > before);
    let mut seen = 0;
    for p in w.fleet().platoons() {
        for s in p.members.iter().filter_map(|&m| w.fleet().state(m)) {
            assert_eq!(s.lane, 1, "platoon member on lane 1");
            seen += 1;
        }
    }
    assert!(seen > 0, "no platoon member in the snapshot");
    let _ = join;
}

/// How a join ends decides what the joiner becomes: released on the mixed lane it cruises
/// in no platoon (cooling down); joined behind its target it is the platoon's new tail;
/// released on the platoon lane it leads a platoon of its own.
#[test]
fn how_a_join_ends_decides_what_the_joiner_becomes() {
    let _g = one_sumo();
    let mut w = world(1500, 1500, 11);
    w.run_steps(WARMUP).unwrap();
    assert_eq!(w.landing(), None, "no join, no landing");

    let join = start_a_join(&mut w);
    assert!(
        w.landing().is_some(),
        "a join under way has a landing, whatever it is"
    );
    w.finish_join(JoinEnd::Released);
    let v = w.fleet().vehicle(join.joiner).unwrap();
    assert_eq!(v.platoon, None);
    assert!(
        v.released_at.is_some(),
        "released on the mixed lane: cooling down"
    );
    assert_eq!(w.landing(), None);

    let join = start_a_join(&mut w);
    let members = w.fleet().platoon(join.platoon).unwrap().members.len();
    change_lane(&mut w);
    w.finish_join(JoinEnd::Joined);
    w.step().unwrap();
    let p = w.fleet().platoon(join.platoon).unwrap();
    assert_eq!(p.members.len(), members + 1);
    assert_eq!(p.tail(), Some(join.joiner));
    assert_eq!(
        w.fleet().vehicle(join.joiner).unwrap().platoon,
        Some(join.platoon)
    );

    let join = start_a_join(&mut w);
    change_lane(&mut w);
    w.finish_join(JoinEnd::Released);
    w.step().unwrap();
    let v = w.fleet().vehicle(join.joiner).unwrap();
    let own = v
        .platoon
        .expect("released on the platoon lane: a platoon of its own");
    assert_ne!(own, join.platoon);
    assert_eq!(w.fleet().platoon(own).unwrap().leader(), Some(join.joiner));
    assert_eq!(v.released_at, None, "not a mixed-lane release");
}

/// With the floor on, a CAV that ends its join on the platoon lane (joined behind its
/// target, or released there as a platoon of its own) is no longer the floor's: after the
/// next step SUMO reports neither its floor's variable subscription nor a context
/// subscription around it, while it had the first as a cruising mixed-lane CAV.
#[test]
fn the_floor_stops_watching_a_cav_that_ends_its_join_on_the_platoon_lane() {
    let _g = one_sumo();
    let mut w = world_with(1500, 1500, 11, |c| c.mixed_cav_floor = true);
    w.run_steps(WARMUP).unwrap();
    for end in [JoinEnd::Joined, JoinEnd::Released] {
        let join = start_a_join(&mut w);
        let id = w.fleet().vehicle(join.joiner).unwrap().id.clone();
        w.step().unwrap();
        assert!(
            w.client().step_results().vehicle(&id).is_some(),
            "{id} as the joiner lacks the floor's own subscription"
        );
        change_lane(&mut w);
        w.finish_join(end);
        w.step().unwrap();
        assert!(w.fleet().vehicle(join.joiner).unwrap().platoon.is_some());
        let results = w.client().step_results();
        assert!(
            results.vehicle(&id).is_none(),
            "{end:?}: {id} still subscribed"
        );
        assert!(
            results.vehicle_context(&id).is_none(),
            "{end:?}: {id} still watched"
        );
    }
}

/// A joiner close behind its mixed-lane predecessor when that one brakes hard to a stop,
/// released in that instant, with the release guard for `guard_s` (0: SUMO's ACC at
/// once; the release cooldown raised to 30 s so that only the guard's own rule ends it).
/// Returns whether the ex-joiner survived, the steps the guard drove it (in single steps)
/// before SUMO's ACC took it back, and its speed 30 s after that.
fn released_behind_a_braking_predecessor(guard_s: f64) -> (bool, u32, f64) {
    let mut w = world_with(1500, 1500, 11, |c| {
        c.release_guard_s = guard_s;
        c.selection.release_cooldown_steps = 300;
    });
    w.run_steps(WARMUP).unwrap();
    let join = start_a_join(&mut w);
    let id = w.fleet().vehicle(join.joiner).unwrap().id.clone();
    let (pm, u) = close_in_behind_the_predecessor(&mut w, &id);
    // It brakes at about 3.5 m/s² to a stop, and the join is given up right then.
    w.client().slow_down(&pm, 0.0, u / 3.5).unwrap();
    w.finish_join(JoinEnd::Released);
    let mut guarded_steps = 0;
    let mut predecessor_stopped = None;
    for step in 0..400 {
        if !w.guarded().any(|s| s == join.joiner) {
            break;
        }
        let advance = w.advance(5).unwrap();
        guarded_steps += 1;
        assert_eq!(advance.steps, 1, "a guarded vehicle is driven every step");
        if w.fleet().slot(&id).is_none() {
            return (false, guarded_steps, 0.0);
        }
        if predecessor_stopped.is_none() && w.client().vehicle_speed(&pm).unwrap() <= 0.0 {
            predecessor_stopped = Some(step);
        }
    }
    assert!(!w.guarded().any(|s| s == join.joiner), "guarded for 40 s");
    if guard_s > 0.0 {
        // Calm only once the predecessor stopped braking, and then for a whole second.
        let stopped = predecessor_stopped.expect("handed over before the predecessor stopped");
        assert!(
            guarded_steps >= stopped + 11,
            "handed over {guarded_steps} steps in, the predecessor stopped at {stopped}"
        );
    }
    // SUMO's ACC again: its context subscription cancelled, it follows the predecessor
    // when that one drives off.
    w.step().unwrap();
    assert!(
        w.client().step_results().vehicle_context(&id).is_none(),
        "still watched"
    );
    for _ in 0..300 {
        w.step().unwrap();
        if w.fleet().slot(&id).is_none() {
            return (false, guarded_steps, 0.0);
        }
    }
    let speed = w.client().vehicle_speed(&id).unwrap();
    (true, guarded_steps, speed)
}

/// Drives joiner `id` to 8 m behind its mixed-lane predecessor at its speed (within 0.5 m
/// and 0.5 m/s); returns the predecessor and its speed.
fn close_in_behind_the_predecessor(w: &mut World, id: &str) -> (String, f64) {
    let mut leader = None;
    for _ in 0..600 {
        let ahead = w.client().vehicle_leader(id, 200.0).unwrap();
        let Some((pm, gap)) = ahead else {
            w.accelerate_joiner(1.0);
            w.step().unwrap();
            continue;
        };
        let v = w.client().vehicle_speed(id).unwrap();
        let u = w.client().vehicle_speed(&pm).unwrap();
        if gap < 8.5 && (v - u).abs() < 0.5 {
            leader = Some((pm, u));
            break;
        }
        // Towards 8 m, the speed difference following the gap error.
        let wanted = u + 0.3 * (gap - 8.0);
        w.accelerate_joiner(((wanted - v) as f32).clamp(-2.0, 1.5));
        let r = w.step().unwrap();
        assert!(!r.joiner_collided && !r.joiner_left, "{r:?}");
    }
    leader.expect("the joiner never got 8 m behind its predecessor")
}

/// The release guard: a joiner given up close behind a predecessor braking to a stop runs
/// into it under SUMO's ACC, and stops behind it under the car's cruise law, which hands
/// it back to SUMO's ACC once it is calm, well within the guard's time; SUMO's ACC then
/// drives it off again (its fixed acceleration released).
#[test]
fn the_release_guard_stops_an_ex_joiner_that_sumos_acc_runs_into_a_queue() {
    let _g = one_sumo();
    let (survived, guarded, _) = released_behind_a_braking_predecessor(0.0);
    assert_eq!(guarded, 0);
    assert!(
        !survived,
        "SUMO's ACC stopped in time: the scene tests nothing"
    );
    let (survived, guarded, speed) = released_behind_a_braking_predecessor(20.0);
    assert!(survived, "the guarded ex-joiner ran into its predecessor");
    assert!((1..200).contains(&guarded), "guarded for {guarded} steps");
    // (A fixed acceleration left in place would hold it far below the lane's speed.)
    assert!(
        speed > 20.0,
        "30 s after the hand-over it drives at {speed} m/s"
    );
}

/// The vehicles in each of `ids`' context subscriptions at the last step, other than
/// itself, with their positions (`None`: no subscription answered). Read before any other
/// command, which would replace the step's results.
fn watched_by(w: &mut World, ids: &[String]) -> Vec<Option<Vec<(String, f64)>>> {
    let contexts: Vec<_> = ids
        .iter()
        .map(|id| w.client().step_results().vehicle_context(id).cloned())
        .collect();
    ids.iter()
        .zip(contexts)
        .map(|(id, ctx)| {
            let ctx = ctx?;
            let others = ctx.objects.iter().filter(|(other, _)| other != id);
            Some(
                others
                    .map(|(other, _)| {
                        (
                            other.clone(),
                            w.client().vehicle_lane_position(other).unwrap(),
                        )
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The floor for every mixed-lane CAV, in one world each way:
/// - every mixed-lane CAV under SUMO's ACC watches the vehicle right ahead of it (SUMO's
///   own leader), besides at most its follower;
/// - a joiner's subscription is the full one, with vehicles behind it, and once it is
///   released on the mixed lane it watches its neighbours only again;
/// - released close behind a predecessor braking to a stop, the ex-joiner runs into it
///   under SUMO's ACC alone (the release guard's scene), and with the floor the car's
///   cruise law takes over and stops it, hands it back to SUMO's ACC once calm, and SUMO's
///   ACC drives it off again.
#[test]
fn the_floor_watches_every_mixed_lane_cav_and_stops_one_that_sumos_acc_runs_into_a_queue() {
    let _g = one_sumo();
    let run = |floor: bool, release_guard_s: f64| {
        let mut w = world_with(1500, 1500, 11, |c| {
            c.mixed_cav_floor = floor;
            c.release_guard_s = release_guard_s;
            c.selection.release_cooldown_steps = 300;
        });
        w.run_steps(WARMUP).unwrap();
        if floor {
            // Those that departed in the last step have their subscription still queued.
            let now = w.steps();
            let cruising: Vec<String> = w
                .fleet()
                .alive()
                .filter(|(_, v)| v.platoon.is_none() && v.id.starts_with("cav."))
                .filter(|(_, v)| v.departed + 1 < now)
                .map(|(_, v)| v.id.clone())
                .collect();
            assert!(cruising.len() > 5, "{cruising:?}");
            let views = watched_by(&mut w, &cruising);
            for (id, view) in cruising.iter().zip(views) {
                let view = view.unwrap_or_else(|| panic!("{id} is not watched"));
                let x = w.client().vehicle_lane_position(id).unwrap();
                let ahead: Vec<&str> = view
                    .iter()
                    .filter(|(_, other)| *other > x)
                    .map(|(other, _)| other.as_str())
                    .collect();
                // At most the one behind besides.
                assert!(view.len() <= ahead.len() + 1, "{id} at {x}: {view:?}");
                match w.client().vehicle_leader(id, 150.0).unwrap() {
                    Some((leader, gap)) if gap < 140.0 => assert_eq!(ahead, [leader], "{id}"),
                    _ => assert!(ahead.len() <= 1, "{id} at {x}: {view:?}"),
                }
            }
        }
        let join = start_a_join(&mut w);
        let id = w.fleet().vehicle(join.joiner).unwrap().id.clone();
        w.step().unwrap();
        let around = watched_by(&mut w, std::slice::from_ref(&id))
            .remove(0)
            .unwrap();
        let x = w.client().vehicle_lane_position(&id).unwrap();
        assert!(
            around.len() > 2 && around.iter().any(|(_, other)| *other < x),
            "the joiner's view: {around:?}"
        );
        let (pm, u) = close_in_behind_the_predecessor(&mut w, &id);
        w.client().slow_down(&pm, 0.0, u / 3.5).unwrap();
        w.finish_join(JoinEnd::Released);
        // Until the predecessor has stopped and the guards (if any) handed back.
        let (mut floor_steps, mut stopped) = (0, false);
        for _ in 0..400 {
            w.step().unwrap();
            if w.fleet().slot(&id).is_none() {
                return (false, floor_steps, 0.0);
            }
            let guarded = w.guarded().any(|s| s == join.joiner);
            floor_steps += u32::from(guarded);
            stopped = stopped || w.client().vehicle_speed(&pm).unwrap() <= 0.0;
            if floor_steps > 0 && !guarded && stopped {
                break;
            }
        }
        assert!(
            !w.guarded().any(|s| s == join.joiner),
            "under the floor for 40 s"
        );
        // The hand-over's subscription changes go with the next step.
        w.step().unwrap();
        if floor {
            let watched = watched_by(&mut w, std::slice::from_ref(&id))
                .remove(0)
                .expect("the ex-joiner is not watched");
            assert!(watched.len() <= 2, "{watched:?}");
        }
        // SUMO's ACC drives it off again once the predecessor does.
        for _ in 0..300 {
            w.step().unwrap();
            if w.fleet().slot(&id).is_none() {
                return (false, floor_steps, 0.0);
            }
        }
        assert_eq!(
            w.floor_takeovers() > 0,
            floor,
            "{} takeovers",
            w.floor_takeovers()
        );
        (true, floor_steps, w.client().vehicle_speed(&id).unwrap())
    };
    let (survived, steps, _) = run(false, 0.0);
    assert!(
        !survived,
        "SUMO's ACC stopped in time: the scene tests nothing"
    );
    assert_eq!(steps, 0);
    let (survived, steps, speed) = run(true, 0.0);
    assert!(
        survived,
        "the ex-joiner under the floor ran into its predecessor"
    );
    assert!(
        (1..300).contains(&steps),
        "under the floor for {steps} steps"
    );
    assert!(speed > 20.0, "after the floor it drives at {speed} m/s");
    // A release guard that runs out while the predecessor still brakes hands the ex-joiner
    // to SUMO's ACC, and the floor takes it over from there.
    let (survived, _, speed) = run(true, 1.0);
    assert!(
        survived,
        "the floor did not take over after the release guard"
    );
    assert!(speed > 20.0, "{speed} m/s");
}

/// A guarded ex-joiner that leaves the road (moved to its end here) simply ends its guard:
/// nothing is sent for the vehicle that is gone.
#[test]
fn a_guarded_vehicle_that_leaves_ends_its_guard_quietly() {
    let _g = one_sumo();
    let mut w = world_with(1000, 1000, 5, |c| c.release_guard_s = 10.0);
    w.run_steps(WARMUP).unwrap();
    let join = start_a_join(&mut w);
    // One step under the agent, so the release is guarded.
    w.step().unwrap();
    let id = w.fleet().vehicle(join.joiner).unwrap().id.clone();
    w.finish_join(JoinEnd::Released);
    assert!(w.guarded().any(|s| s == join.joiner));
    let end = w.scenario().config().road_length_m;
    w.client()
        .move_to(&id, &format!("{EDGE_ID}_0"), end - 1.0)
        .unwrap();
    let refused = w.refused_commands();
    for _ in 0..20 {
        w.step().unwrap();
    }
    assert!(w.fleet().slot(&id).is_none(), "{id} is still on the road");
    assert_eq!(w.guarded().count(), 0, "the guard outlived its vehicle");
    assert_eq!(
        w.refused_commands(),
        refused,
        "commands for the vehicle that left"
    );
}
