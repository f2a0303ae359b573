//! Joiner and target selection (docs/MDP.md, Joiner and target selection) and the joiner's
//! perception (docs/MDP.md, Roles and the observation), computed from the [`Fleet`] alone.
//!
//! Everything here is a linear scan over the live vehicles (a few hundred at most), which is
//! cheaper than keeping sorted lane lists up to date every simulation step.

use controller::roles::{neighbours, platoon_roles, Beacon};
use controller::{Perception, PlatoonInfo, RoadConfig, VehicleState};
use rand::Rng;

use super::fleet::{Fleet, Platoon, PlatoonId, Slot, VehicleKind};

/// The selection rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionRules {
    /// Mixed lane index.
    pub mixed_lane: u8,
    /// Platoon lane index.
    pub platoon_lane: u8,
    /// The target's tail may be this far behind the joiner (head positions), m (150).
    pub window_behind: f32,
    /// ... and this far ahead of it, m (5).
    pub window_ahead: f32,
    /// A platoon with this many members is full (8).
    pub max_platoon_size: usize,
    /// A CAV is a candidate only this many simulation steps after its departure (50 =
    /// 5 s): SUMO inserts CC vehicles with tiny gaps that only its own safe-speed check
    /// keeps apart, and taking such a vehicle over (speed mode 0) before its ACC has
    /// opened the gap can make a collision certain whatever the agent does.
    pub min_cruise_steps: u64,
    /// A CAV released from a join attempt (abandonment, timeout, lost target) is a
    /// candidate again only this many simulation steps later (100 = 10 s), so one vehicle
    /// cannot make a string of attempts, e.g. of vetoed ones, in a row.
    pub release_cooldown_steps: u64,
    /// A CAV is a candidate only while its front is at most this far from the road's
    /// start, m: a join is the whole maneuver, gap closing included, and one started
    /// near the end of the road would be cut short by it (the target leaving, at
    /// 30 m/s, within a minute). [`SelectionRules::ROAD_AHEAD_M`] before the end.
    pub last_start_m: f32,
}

impl SelectionRules {
    /// Road a joiner needs ahead of it when its attempt begins, m: 100 decisions (50 s)
    /// and the gap closing took up to about 70 s at 25-33 m/s when the events were made
    /// whole, most of them under 60 s in all; 2,000 m leave the first 3 km of the
    /// 5 km road to start from.
    pub const ROAD_AHEAD_M: f32 = 2000.0;

    /// The release cooldown, s ([`SelectionRules::release_cooldown_steps`] in simulated
    /// time): also the longest a release guard can run.
    pub const RELEASE_COOLDOWN_S: f64 = 10.0;
}

/// A platoon is available when it is complete (all members departed), no join or split is
/// under way in it and it is not full. With one destination for everybody the paper's
/// destination-order rule always holds, so it is not checked.
pub(crate) fn available(platoon: &Platoon, rules: &SelectionRules) -> bool {
    !platoon.busy && platoon.still_departing == 0 && platoon.members.len() < rules.max_platoon_size
}

fn tail_in_window(fleet: &Fleet, platoon: &Platoon, x: f32, rules: &SelectionRules) -> bool {
    platoon
        .tail()
        .and_then(|t| fleet.state(t))
        .is_some_and(|t| {
            t.position >= x - rules.window_behind && t.position <= x + rules.window_ahead
        })
}

/// Picks a joiner uniformly among the candidates (mixed-lane CAVs outside platoons, not in
/// `driven`, with at least one available platoon whose tail is in the window), then one of
/// its available platoons uniformly. `driven`: the vehicles the world's guards drive. The
/// `scratch` buffers are reused to keep the step loop allocation-free. Returns the joiner,
/// the platoon and its tail (the target).
pub(crate) fn choose_join(
    fleet: &Fleet,
    rules: &SelectionRules,
    driven: &[Slot],
    rng: &mut impl Rng,
    candidates: &mut Vec<Slot>,
    platoons: &mut Vec<PlatoonId>,
) -> Option<(Slot, PlatoonId, Slot)> {
    candidates.clear();
    let open = |p: &&Platoon| available(p, rules);
    for (slot, v) in fleet.in_snapshot() {
        if v.kind != VehicleKind::Cav || v.platoon.is_some() || v.state.lane != rules.mixed_lane {
            continue;
        }
        if driven.contains(&slot) {
            continue;
        }
        if fleet.snapshot().saturating_sub(v.departed) < rules.min_cruise_steps {
            continue;
        }
        if v.released_at
            .is_some_and(|at| fleet.snapshot().saturating_sub(at) < rules.release_cooldown_steps)
        {
            continue;
        }
        let x = v.state.position;
        if x > rules.last_start_m {
            continue;
        }
        if fleet
            .platoons()
            .iter()
            .filter(open)
            .any(|p| tail_in_window(fleet, p, x, rules))
        {
            candidates.push(slot);
        }
    }
    if candidates.is_empty() {
        return None;
    }
    let joiner = *candidates.get(rng.gen_range(0..candidates.len()))?;
    let x = fleet.state(joiner)?.position;
    platoons.clear();
    platoons.extend(
        fleet
            .platoons()
            .iter()
            .filter(open)
            .filter(|p| tail_in_window(fleet, p, x, rules))
            .map(|p| p.id),
    );
    let platoon = *platoons.get(rng.gen_range(0..platoons.len()))?;
    let target = fleet.platoon(platoon)?.tail()?;
    Some((joiner, platoon, target))
}

/// The nearest live vehicle on `lane` strictly ahead of (`ahead`) or at/behind position `x`,
/// other than those in `except`.
pub(crate) fn nearest_on_lane(
    fleet: &Fleet,
    lane: u8,
    x: f32,
    ahead: bool,
    except: &[Slot],
) -> Option<(Slot, VehicleState)> {
    let mut best: Option<(Slot, VehicleState)> = None;
    for (slot, v) in fleet.in_snapshot() {
        if except.contains(&slot) || v.state.lane != lane {
            continue;
        }
        let p = v.state.position;
        let on_side = if ahead { p > x } else { p <= x };
        if !on_side {
            continue;
        }
        let closer = best.is_none_or(|(_, b)| {
            if ahead {
                p < b.position
            } else {
                p > b.position
            }
        });
        if closer {
            best = Some((slot, v.state));
        }
    }
    best
}

/// The joiner's perception, by `controller::roles` (the car's own role assignment) over
/// every vehicle of the current snapshot: the lane neighbours, and the platoon roles from
/// the fleet's platoons as their members' beacons would state them. No range here:
/// `controller::observe` applies the communication radius.
pub(crate) fn perceive(
    fleet: &Fleet,
    rules: &SelectionRules,
    joiner: Slot,
    target_platoon: PlatoonId,
) -> Option<Perception> {
    let ego = *fleet.state(joiner)?;
    let road = RoadConfig {
        mixed_lane: rules.mixed_lane,
        platoon_lane: rules.platoon_lane,
        ..RoadConfig::DEFAULT
    };
    let others = fleet
        .in_snapshot()
        .filter(|&(slot, _)| slot != joiner)
        .map(|(_, v)| v.state);
    let n = neighbours(&ego, others, &road, f32::INFINITY);
    let roles = platoon_roles(target_platoon.0, beacons(fleet, joiner), rules.platoon_lane);
    Some(Perception {
        ego,
        predecessor_mixed: n.predecessor_mixed,
        follower_mixed: n.follower_mixed,
        predecessor_platoon: n.predecessor_platoon,
        follower_platoon: n.follower_platoon,
        target: roles.target.map(|b| b.state),
        target_leader: roles.target_leader.map(|b| b.state),
        following_leader: roles.following_leader.map(|b| b.state),
    })
}

/// The beacon every platoon member of the current snapshot (but `except`) would send: its
/// slot as id, its state, its platoon and place.
pub(crate) fn beacons(fleet: &Fleet, except: Slot) -> impl Iterator<Item = Beacon> + Clone + '_ {
    fleet.platoons().iter().flat_map(move |p| {
        let size = u8::try_from(p.members.len()).unwrap_or(u8::MAX);
        p.members
            .iter()
            .enumerate()
            .filter(move |&(_, &member)| member != except)
            .filter_map(move |(index, &member)| {
                fleet.state(member).map(|&state| Beacon {
                    id: member,
                    state,
                    platoon: PlatoonInfo {
                        platoon_id: p.id.0,
                        index: u8::try_from(index).unwrap_or(u8::MAX),
                        size,
                    },
                })
            })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const RULES: SelectionRules = SelectionRules {
        mixed_lane: 0,
        platoon_lane: 1,
        window_behind: 150.0,
        window_ahead: 5.0,
        max_platoon_size: 8,
        min_cruise_steps: 0,
        release_cooldown_steps: 0,
        last_start_m: f32::INFINITY,
    };

    fn put(fleet: &mut Fleet, id: &str, kind: VehicleKind, lane: u8, x: f32, v: f32) -> Slot {
        let s = fleet.insert(id, kind, 4.0, 0);
        fleet.vehicle_mut(s).unwrap().stamp = Some(0);
        let st = &mut fleet.vehicle_mut(s).unwrap().state;
        st.lane = lane;
        st.position = x;
        st.speed = v;
        s
    }

    /// Platoon A: 3 members, tail at 1000; platoon B: 2 members, leader at 960.
    fn scene() -> (Fleet, PlatoonId, PlatoonId, Vec<Slot>) {
        let mut f = Fleet::new();
        let mut c = Vec::new();
        let a: Vec<Slot> = [1018.0, 1009.0, 1000.0]
            .iter()
            .enumerate()
            .map(|(i, &x)| put(&mut f, &format!("a{i}"), VehicleKind::Cav, 1, x, 33.0))
            .collect();
        let pa = f.new_platoon(a[0], None, 0, &mut c);
        f.append(pa, a[1], &mut c);
        f.append(pa, a[2], &mut c);
        let b0 = put(&mut f, "b0", VehicleKind::Cav, 1, 960.0, 32.0);
        let b1 = put(&mut f, "b1", VehicleKind::Cav, 1, 951.0, 32.0);
        let pb = f.new_platoon(b0, None, 0, &mut c);
        f.append(pb, b1, &mut c);
        (f, pa, pb, vec![a[0], a[1], a[2], b0, b1])
    }

    #[test]
    fn a_cav_is_a_candidate_only_after_cruising_a_while() {
        let rules = SelectionRules {
            min_cruise_steps: 50,
            ..RULES
        };
        let (mut f, _, _, mut slots) = scene();
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1100.0, 27.0);
        slots.push(j);
        f.vehicle_mut(j).unwrap().departed = 10;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        let at = |f: &mut Fleet, step: u64| {
            for &s in &slots {
                f.vehicle_mut(s).unwrap().stamp = Some(step);
            }
            f.set_snapshot(step);
        };
        at(&mut f, 59);
        assert!(choose_join(&f, &rules, &[], &mut rng, &mut cand, &mut plat).is_none());
        at(&mut f, 60);
        assert_eq!(
            choose_join(&f, &rules, &[], &mut rng, &mut cand, &mut plat).map(|x| x.0),
            Some(j)
        );
    }

    /// Beyond the last start position nobody is a candidate: the maneuver needs road.
    #[test]
    fn a_cav_near_the_end_of_the_road_is_no_candidate() {
        let (f, _, _, _) = scene();
        let mut f = f;
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1100.0, 27.0);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        let rules = |last_start_m| SelectionRules {
            last_start_m,
            ..RULES
        };
        assert!(choose_join(&f, &rules(1099.0), &[], &mut rng, &mut cand, &mut plat).is_none());
        assert_eq!(
            choose_join(&f, &rules(1100.0), &[], &mut rng, &mut cand, &mut plat).map(|x| x.0),
            Some(j)
        );
    }

    #[test]
    fn a_cav_a_guard_drives_is_no_candidate() {
        let (mut f, _, _, mut slots) = scene();
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1100.0, 27.0);
        slots.push(j);
        for &s in &slots {
            f.vehicle_mut(s).unwrap().stamp = Some(300);
        }
        f.set_snapshot(300);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        assert!(choose_join(&f, &RULES, &[j], &mut rng, &mut cand, &mut plat).is_none());
        assert_eq!(
            choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).map(|x| x.0),
            Some(j)
        );
    }

    #[test]
    fn a_released_cav_is_a_candidate_again_only_after_the_cool_down() {
        let rules = SelectionRules {
            release_cooldown_steps: 100,
            ..RULES
        };
        let (mut f, _, _, mut slots) = scene();
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1100.0, 27.0);
        slots.push(j);
        f.vehicle_mut(j).unwrap().released_at = Some(200);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        let at = |f: &mut Fleet, step: u64| {
            for &s in &slots {
                f.vehicle_mut(s).unwrap().stamp = Some(step);
            }
            f.set_snapshot(step);
        };
        at(&mut f, 299);
        assert!(choose_join(&f, &rules, &[], &mut rng, &mut cand, &mut plat).is_none());
        at(&mut f, 300);
        assert_eq!(
            choose_join(&f, &rules, &[], &mut rng, &mut cand, &mut plat).map(|x| x.0),
            Some(j)
        );
    }

    #[test]
    fn window_and_availability_decide_candidates() {
        let (mut f, pa, pb, s) = scene();
        // Joiner at 1100: A's tail 1000 in [950, 1105], B's tail 951 in it too.
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1100.0, 27.0);
        // An HDV and a CAV too far ahead (tails must be >= x - 150 = 1250): not candidates.
        put(&mut f, "hdv.1", VehicleKind::Hdv, 0, 1050.0, 25.0);
        put(&mut f, "cav.2", VehicleKind::Cav, 0, 1400.0, 27.0);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        let mut seen = std::collections::HashSet::new();
        for _ in 0..50 {
            let (joiner, p, target) =
                choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).unwrap();
            assert_eq!(joiner, j);
            assert_eq!(target, f.platoon(p).unwrap().tail().unwrap());
            seen.insert(p);
        }
        assert_eq!(seen.len(), 2, "both platoons in the window get picked");
        // A busy, B full: nothing available.
        f.set_busy(pa, true);
        let mut c = Vec::new();
        for i in 0..6 {
            let m = put(
                &mut f,
                &format!("b{}", i + 2),
                VehicleKind::Cav,
                1,
                940.0 - 9.0 * i as f32,
                32.0,
            );
            f.append(pb, m, &mut c);
        }
        assert_eq!(f.platoon(pb).unwrap().members.len(), 8);
        assert!(choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).is_none());
        f.set_busy(pa, false);
        assert_eq!(
            choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).map(|x| x.1),
            Some(pa)
        );
        let _ = s;
    }

    #[test]
    fn window_edges() {
        let (mut f, pa, _, _) = scene();
        // Tail of A at 1000: joiner at 995 is exactly at x + 5; at 994.9 the tail is too far ahead.
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 995.0, 27.0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        let got = choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat);
        assert_eq!(got.map(|g| (g.0, g.1)), Some((j, pa)));
        f.vehicle_mut(j).unwrap().state.position = 994.9;
        // B's tail (951) is still in [844.9, 999.9].
        assert_ne!(
            choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).map(|g| g.1),
            Some(pa)
        );
        f.vehicle_mut(j).unwrap().state.position = 1150.0; // A's tail exactly 150 behind
        let got = choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat);
        assert_eq!(got.map(|g| g.1), Some(pa));
        f.vehicle_mut(j).unwrap().state.position = 1150.1;
        assert!(choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).is_none());
    }

    #[test]
    fn perception_roles() {
        let (mut f, pa, _, s) = scene();
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 1005.0, 27.0);
        let pm = put(&mut f, "hdv.1", VehicleKind::Hdv, 0, 1040.0, 26.0);
        let fm = put(&mut f, "cav.2", VehicleKind::Cav, 0, 980.0, 27.5);
        put(&mut f, "hdv.2", VehicleKind::Hdv, 0, 900.0, 26.0); // farther behind: not fm
        let p = perceive(&f, &RULES, j, pa).unwrap();
        let at = |slot| *f.state(slot).unwrap();
        assert_eq!(p.ego, at(j));
        assert_eq!(p.predecessor_mixed, Some(at(pm)));
        assert_eq!(p.follower_mixed, Some(at(fm)));
        assert_eq!(
            p.predecessor_platoon,
            Some(at(s[1])),
            "a1 at 1009 is ahead of 1005"
        );
        assert_eq!(
            p.follower_platoon,
            Some(at(s[2])),
            "the tail at 1000 is behind"
        );
        assert_eq!(p.target, Some(at(s[2])));
        assert_eq!(p.target_leader, Some(at(s[0])));
        assert_eq!(p.following_leader, Some(at(s[3])), "B's leader follows A");
    }

    #[test]
    fn joiner_on_the_platoon_lane_is_never_its_own_lf() {
        let (mut f, pa, _, s) = scene();
        // Just landed 12 m behind A's tail (1000), ahead of B's leader (960).
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 1, 988.0, 30.0);
        let p = perceive(&f, &RULES, j, pa).unwrap();
        assert_eq!(p.following_leader, Some(*f.state(s[3]).unwrap()));
        assert_eq!(p.predecessor_platoon, Some(*f.state(s[2]).unwrap()));
        assert_eq!(p.follower_platoon, Some(*f.state(s[3]).unwrap()));
    }

    #[test]
    fn perception_without_neighbours() {
        let mut f = Fleet::new();
        let mut c = Vec::new();
        let t = put(&mut f, "t", VehicleKind::Cav, 1, 500.0, 33.0);
        let pt = f.new_platoon(t, None, 0, &mut c);
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 0, 520.0, 27.0);
        let p = perceive(&f, &RULES, j, pt).unwrap();
        assert_eq!(p.predecessor_mixed, None);
        assert_eq!(p.follower_mixed, None);
        assert_eq!(p.predecessor_platoon, None);
        assert_eq!(p.follower_platoon.map(|v| v.position), Some(500.0));
        assert_eq!(
            p.target_leader.map(|v| v.position),
            Some(500.0),
            "a one-vehicle platoon leads itself"
        );
        assert_eq!(p.following_leader, None);
    }

    #[test]
    fn a_platoon_with_the_largest_size_is_full() {
        let (f, pa, _, _) = scene();
        let p = f.platoon(pa).unwrap();
        assert_eq!(p.members.len(), 3);
        let rules = |max_platoon_size| SelectionRules {
            max_platoon_size,
            ..RULES
        };
        assert!(available(p, &rules(4)));
        assert!(!available(p, &rules(3)), "3 members of at most 3: full");
    }

    #[test]
    fn a_free_cav_on_the_platoon_lane_is_no_candidate() {
        let (mut f, _, _, _) = scene();
        // In the window of both platoons, but on the platoon lane.
        put(&mut f, "cav.1", VehicleKind::Cav, 1, 1100.0, 27.0);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut cand, mut plat) = (Vec::new(), Vec::new());
        assert!(choose_join(&f, &RULES, &[], &mut rng, &mut cand, &mut plat).is_none());
    }

    #[test]
    fn the_nearest_on_a_lane_ahead_is_strictly_ahead_and_behind_includes_level() {
        let (f, _, _, s) = scene();
        // Lane 1: 1018, 1009, 1000, 960, 951.
        let near = |x, ahead| nearest_on_lane(&f, 1, x, ahead, &[]).map(|n| n.0);
        assert_eq!(near(1000.0, true), Some(s[1]), "1000 itself is not ahead");
        assert_eq!(near(1000.0, false), Some(s[2]), "1000 itself is at/behind");
        assert_eq!(
            near(1005.0, false),
            Some(s[2]),
            "the nearest behind, not the first"
        );
        assert_eq!(near(970.0, false), Some(s[3]));
        assert_eq!(
            near(955.0, true),
            Some(s[3]),
            "the nearest ahead, not the first"
        );
        assert_eq!(near(1020.0, true), None);
        assert_eq!(
            nearest_on_lane(&f, 1, 1005.0, false, &[s[2]]).map(|n| n.0),
            Some(s[3])
        );
    }

    #[test]
    fn of_two_level_vehicles_the_first_in_the_fleet_is_the_nearest() {
        let mut f = Fleet::new();
        let first = put(&mut f, "x", VehicleKind::Cav, 1, 500.0, 30.0);
        put(&mut f, "y", VehicleKind::Cav, 1, 500.0, 30.0);
        assert_eq!(
            nearest_on_lane(&f, 1, 490.0, true, &[]).map(|n| n.0),
            Some(first)
        );
        assert_eq!(
            nearest_on_lane(&f, 1, 510.0, false, &[]).map(|n| n.0),
            Some(first)
        );
    }

    #[test]
    fn perception_follows_the_rules_lane_numbers() {
        // Lanes swapped: the platoon lane is 0, the mixed lane 1.
        let rules = SelectionRules {
            mixed_lane: 1,
            platoon_lane: 0,
            ..RULES
        };
        let mut f = Fleet::new();
        let mut c = Vec::new();
        let t = put(&mut f, "t", VehicleKind::Cav, 0, 500.0, 33.0);
        let pt = f.new_platoon(t, None, 0, &mut c);
        let j = put(&mut f, "cav.1", VehicleKind::Cav, 1, 490.0, 27.0);
        let pm = put(&mut f, "h", VehicleKind::Hdv, 1, 530.0, 27.0);
        let p = perceive(&f, &rules, j, pt).unwrap();
        assert_eq!(p.predecessor_mixed, f.state(pm).copied());
        assert_eq!(p.predecessor_platoon, f.state(t).copied());
        assert_eq!(p.target, f.state(t).copied());
    }
}
