//! The rule-based baseline policy: the comparison point for the learned policies and the
//! sanity check of the simulated world. It sees only the 15-value observation
//! (docs/MDP.md, Roles and the observation), like the learned policies.
//!
//! Idea: the joiner must end up directly behind the target (the platoon's tail), ideally
//! 10..20 m behind its front (the reward's sweet spot for `r_u`), and ahead of `lf`.
//!
//! - **Speed**: track a desired speed `v_target + clamp(k (d_target - d*), ±Δv)` with
//!   `d* = 15 m`: while the target is behind or alongside, the joiner drives up to Δv
//!   slower so the target passes; as it approaches `d*` the joiner matches its speed.
//!   The acceleration asked for is `(v_des - v_e) / T`, never more than the ACC law
//!   (SUMO's, [`crate::longitudinal::acc_law`]) allows behind `pm`, braking hard when
//!   `pm` is less than 2 s away, and not braking when `fm` is less than 2 s away (unless
//!   `pm` demands it). The nearest of the five lane-keeping accelerations is chosen.
//! - **Lane change** when all hold: the joiner is on another lane than the platoon lane;
//!   the target is known and `d_target` is in the window [11, 19] m; TTC to the target
//!   and to `lf` (and to `fp`) at least 3 s (a margin over the shield's 2 s); the
//!   bumper-to-bumper gaps to `lf` and `fp` at least 5 m; and no platoon-lane vehicle
//!   (`pp`) sits between the joiner and the target.
//!
//! From the observation alone, `lf`'s gap to the joiner's rear is `d_int - d_target`
//! (both lengths are 4 m, docs/MDP.md, Road and traffic), and a role at distance `>= R` is
//! missing (that is how [`crate::observe`] encodes it).

use crate::action::{Action, ACTION_COUNT};
use crate::longitudinal::{acc_law, LongitudinalParams};
use crate::observation::{Feature, Observation};
use crate::policy::{Decision, Policy};

/// Settings of the rule-based policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineParams {
    /// Head distance to the target the joiner steers towards, m.
    pub desired_gap: f32,
    /// Smallest `d_target` at which the lane change is taken, m.
    pub window_min: f32,
    /// Largest `d_target` at which the lane change is taken, m.
    pub window_max: f32,
    /// Minimum TTC to target, `lf` and `fp` for a lane change, s.
    pub min_ttc: f32,
    /// Minimum bumper-to-bumper gap behind the joiner (to `lf`, `fp`) for a lane change, m.
    pub min_rear_gap: f32,
    /// Desired relative speed per metre of distance error, 1/s.
    pub gap_gain: f32,
    /// Largest desired speed difference to the target, m/s.
    pub max_relative_speed: f32,
    /// Time to reach the desired speed, s.
    pub speed_time: f32,
    /// Time-to-collision below which `pm` forces braking and `fm` forbids it, s.
    pub mixed_lane_ttc: f32,
    /// Assumed vehicle length, m (the observation has none).
    pub vehicle_length: f32,
    /// Communication radius R of the observation (a distance `>= R` is a missing role), m.
    pub comm_radius: f32,
    /// ACC gains for the limit behind `pm`.
    pub longitudinal: LongitudinalParams,
}

impl BaselineParams {
    /// The defaults described in the module docs.
    pub const DEFAULT: BaselineParams = BaselineParams {
        desired_gap: 15.0,
        window_min: 11.0,
        window_max: 19.0,
        min_ttc: 3.0,
        min_rear_gap: 5.0,
        gap_gain: 0.25,
        max_relative_speed: 4.0,
        speed_time: 1.0,
        mixed_lane_ttc: 2.0,
        vehicle_length: 4.0,
        comm_radius: 200.0,
        longitudinal: LongitudinalParams::DEFAULT,
    };
}

impl Default for BaselineParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The rule-based policy (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Baseline {
    /// Thresholds and gains of the rule-based joiner.
    pub params: BaselineParams,
}

impl Baseline {
    /// A baseline with these settings.
    pub const fn new(params: BaselineParams) -> Self {
        Baseline { params }
    }

    /// The action for this observation.
    pub fn choose(&self, observation: &Observation) -> Action {
        if self.lane_change_is_good(observation) {
            Action::ChangeLane
        } else {
            nearest_lane_keeping(self.wanted_acceleration(observation))
        }
    }

    fn known(&self, distance: f32) -> bool {
        distance < self.params.comm_radius
    }

    fn lane_change_is_good(&self, o: &Observation) -> bool {
        let p = &self.params;
        let get = |feature: Feature| o.get(feature);
        let (v_e, d_target) = (get(Feature::SpeedEgo), get(Feature::DistanceTarget));
        if get(Feature::LaneEgo) == get(Feature::LanePlatoon) || !self.known(d_target) {
            return false;
        }
        if !(d_target >= p.window_min && d_target <= p.window_max) {
            return false;
        }
        let ttc_ok = |gap: f32, closing: f32| closing <= 0.0 || gap / closing >= p.min_ttc;
        // Target ahead: the joiner closes on it at v_e - v_target.
        if !ttc_ok(d_target - p.vehicle_length, v_e - get(Feature::SpeedTarget)) {
            return false;
        }
        // lf behind: its front to the joiner's rear is d_int - d_target.
        let d_int = get(Feature::DistanceInterval);
        if self.known(d_int) {
            let gap = d_int - d_target;
            if !(gap >= p.min_rear_gap && ttc_ok(gap, get(Feature::SpeedLf) - v_e)) {
                return false;
            }
        }
        let d_fp = get(Feature::DistanceFp);
        if self.known(d_fp) {
            let gap = d_fp - p.vehicle_length;
            if !(gap >= p.min_rear_gap && ttc_ok(gap, get(Feature::SpeedFp) - v_e)) {
                return false;
            }
        }
        // The vehicle directly ahead on the platoon lane must be the target itself.
        let d_pp = get(Feature::DistancePp);
        !(self.known(d_pp) && d_pp < d_target - 0.5)
    }

    fn wanted_acceleration(&self, o: &Observation) -> f32 {
        let p = &self.params;
        let get = |feature: Feature| o.get(feature);
        let v_e = get(Feature::SpeedEgo);
        let d_target = get(Feature::DistanceTarget);
        let mut accel = if self.known(d_target) {
            let correction = (p.gap_gain * (d_target - p.desired_gap))
                .max(-p.max_relative_speed)
                .min(p.max_relative_speed);
            (get(Feature::SpeedTarget) + correction - v_e) / p.speed_time
        } else {
            0.0
        };
        let d_fm = get(Feature::DistanceFm);
        if self.known(d_fm) {
            let closing = get(Feature::SpeedFm) - v_e;
            let gap = d_fm - p.vehicle_length;
            if closing > 0.0 && gap / closing < p.mixed_lane_ttc {
                accel = accel.max(0.0);
            }
        }
        let d_pm = get(Feature::DistancePm);
        if self.known(d_pm) {
            let gap = d_pm - p.vehicle_length;
            accel = accel.min(acc_law(v_e, get(Feature::SpeedPm), gap, &p.longitudinal));
            let closing = v_e - get(Feature::SpeedPm);
            if closing > 0.0 && gap / closing < p.mixed_lane_ttc {
                accel = accel.min(-2.0);
            }
        }
        accel
    }
}

/// The lane-keeping action whose acceleration is nearest to `accel` (ties to the lower
/// acceleration; NaN gives Hold).
fn nearest_lane_keeping(accel: f32) -> Action {
    if accel.is_nan() {
        return Action::Hold;
    }
    let mut best = Action::Hold;
    let mut best_distance = f32::INFINITY;
    for action in Action::ALL {
        let Some(a) = action.acceleration() else {
            continue;
        };
        let distance = libm::fabsf(a - accel);
        if distance <= best_distance {
            best = action;
            best_distance = distance;
        }
    }
    best
}

impl Policy for Baseline {
    fn decide(&self, observation: &Observation) -> Decision {
        let action = self.choose(observation);
        let mut outputs = [0.0; ACTION_COUNT];
        if let Some(slot) = outputs.get_mut(action.index()) {
            *slot = 1.0;
        }
        Decision { action, outputs }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observation::observe;
    use crate::perception::{Perception, RoadConfig, VehicleState};

    /// An observation with every role missing (lane limits, R), the joiner at 25 m/s on
    /// the mixed lane, then `set` applied.
    fn obs(set: &[(Feature, f32)]) -> Observation {
        let mut o = [0.0; crate::OBSERVATION_LEN];
        for f in Feature::ALL {
            o[f.index()] = match f {
                Feature::SpeedEgo => 25.0,
                Feature::SpeedPm | Feature::SpeedFm => 27.78,
                Feature::LaneEgo => 0.0,
                Feature::LanePlatoon => 1.0,
                Feature::SpeedPp | Feature::SpeedFp | Feature::SpeedTarget | Feature::SpeedLf => {
                    33.33
                }
                _ => 200.0,
            };
        }
        for &(f, v) in set {
            o[f.index()] = v;
        }
        Observation(o)
    }

    fn wanted(params: BaselineParams, set: &[(Feature, f32)]) -> f32 {
        Baseline::new(params).wanted_acceleration(&obs(set))
    }

    /// The speed law by hand: v_des = v_target + clamp(k (d - d*), ±Δv), reached in T.
    #[test]
    fn wanted_acceleration_tracks_the_target_by_hand() {
        use Feature::*;
        let d = BaselineParams::DEFAULT;
        // Nothing to track: hold.
        assert_eq!(wanted(d, &[]), 0.0);
        // Target 10 m behind at 30: 0.25 (-10 - 15) = -6.25, clamped to -4: (26 - 25) / 1.
        assert_eq!(
            wanted(d, &[(SpeedTarget, 30.0), (DistanceTarget, -10.0)]),
            1.0
        );
        // 19 m ahead: +1 m/s: (31 - 25) / 1 = 6; in 2 s instead: 3.
        let ahead = [(SpeedTarget, 30.0), (DistanceTarget, 19.0)];
        assert_eq!(wanted(d, &ahead), 6.0);
        let slow = BaselineParams {
            speed_time: 2.0,
            ..d
        };
        assert_eq!(wanted(slow, &ahead), 3.0);
        // Clamped above too: 0.25 (45 - 15) = 7.5 -> 4: (34 - 25) / 1.
        assert_eq!(
            wanted(d, &[(SpeedTarget, 30.0), (DistanceTarget, 45.0)]),
            9.0
        );
    }

    /// A follower on the mixed lane less than 2 s away forbids braking; one further away or
    /// slower does not.
    #[test]
    fn a_close_fast_follower_forbids_braking() {
        use Feature::*;
        let d = BaselineParams::DEFAULT;
        // The target asks for -5 (v_des 20).
        let brake = [(SpeedTarget, 20.0), (DistanceTarget, 15.0)];
        assert_eq!(wanted(d, &brake), -5.0);
        // fm 10 m behind (gap 6 m), 5 m/s faster: 1.2 s.
        let close = [brake[0], brake[1], (SpeedFm, 30.0), (DistanceFm, 10.0)];
        assert_eq!(wanted(d, &close), 0.0);
        // 20 m behind (gap 16 m): 3.2 s, braking allowed.
        let far = [brake[0], brake[1], (SpeedFm, 30.0), (DistanceFm, 20.0)];
        assert_eq!(wanted(d, &far), -5.0);
        // Close but slower: not closing.
        let slower = [brake[0], brake[1], (SpeedFm, 20.0), (DistanceFm, 10.0)];
        assert_eq!(wanted(d, &slower), -5.0);
        // Exactly 2 s (gap 10 m at 5 m/s) is not under 2 s.
        let exactly = [brake[0], brake[1], (SpeedFm, 30.0), (DistanceFm, 14.0)];
        assert_eq!(wanted(d, &exactly), -5.0);
        // Overlapping but at the same speed: not closing either.
        let level = [brake[0], brake[1], (SpeedFm, 25.0), (DistanceFm, 3.0)];
        assert_eq!(wanted(d, &level), -5.0);
    }

    /// Behind `pm`: never more than the ACC law allows, and at least -2 m/s² of braking when
    /// it is less than 2 s away, even where the ACC law would brake less.
    #[test]
    fn a_close_slow_predecessor_caps_and_forces_braking() {
        use Feature::*;
        let d = BaselineParams::DEFAULT;
        let acc = |v: f32, v_pm: f32, gap: f32| acc_law(v, v_pm, gap, &d.longitudinal);
        // At 2 m/s, pm standing 3.9 m ahead (head distance 7.9): 1.95 s; ACC alone -1.4.
        let slow = [(SpeedEgo, 2.0), (SpeedPm, 0.0), (DistancePm, 7.9)];
        assert!(acc(2.0, 0.0, 3.9) > -2.0);
        assert_eq!(wanted(d, &slow), -2.0);
        // 4.1 m ahead: 2.05 s, only the ACC law (and the nothing-to-track 0).
        let farther = [(SpeedEgo, 2.0), (SpeedPm, 0.0), (DistancePm, 8.1)];
        assert_eq!(wanted(d, &farther), acc(2.0, 0.0, 4.1).min(0.0));
        // Exactly 2 s (4 m at 2 m/s) is not under 2 s.
        let exactly = [(SpeedEgo, 2.0), (SpeedPm, 0.0), (DistancePm, 8.0)];
        assert_eq!(wanted(d, &exactly), acc(2.0, 0.0, 4.0).min(0.0));
        assert!(acc(2.0, 0.0, 4.0) > -2.0);
        // Overlapping at the same speed: not closing, only the ACC law.
        let level = [(SpeedEgo, 2.0), (SpeedPm, 2.0), (DistancePm, 3.0)];
        assert_eq!(wanted(d, &level), acc(2.0, 2.0, -1.0).min(0.0));
        assert!(acc(2.0, 2.0, -1.0) > -2.0);
        // The target wants +6, a pm 40 m ahead at equal speed caps it at the ACC law.
        let capped = [
            (SpeedTarget, 30.0),
            (DistanceTarget, 19.0),
            (SpeedPm, 25.0),
            (DistancePm, 40.0),
        ];
        assert_eq!(wanted(d, &capped), acc(25.0, 25.0, 36.0).min(6.0));
        assert!(acc(25.0, 25.0, 36.0) < 6.0);
    }

    /// The lane change needs every condition; each one alone breaks it.
    #[test]
    fn each_lane_change_condition_is_needed() {
        use Feature::*;
        let b = Baseline::default();
        // Target 15 m ahead at the joiner's speed; lf's front 31 m behind the joiner's
        // rear (d_int 46), 1 m/s faster; fp = lf; pp = the target.
        let good: [(Feature, f32); 8] = [
            (SpeedEgo, 30.0),
            (SpeedTarget, 30.0),
            (DistanceTarget, 15.0),
            (DistanceInterval, 46.0),
            (SpeedLf, 31.0),
            (DistanceFp, 35.0),
            (SpeedFp, 31.0),
            (DistancePp, 15.0),
        ];
        let with = |changes: &[(Feature, f32)]| {
            let mut all = good.to_vec();
            all.extend_from_slice(changes);
            b.lane_change_is_good(&obs(&all))
        };
        assert!(with(&[]));
        assert!(!with(&[(LaneEgo, 1.0)]), "already on the platoon lane");
        assert!(!with(&[(DistanceTarget, 200.0)]), "target unknown");
        assert!(
            with(&[(DistanceTarget, 11.0), (DistancePp, 11.0)]),
            "window's lower edge"
        );
        assert!(!with(&[(DistanceTarget, 10.9), (DistancePp, 10.9)]));
        assert!(
            with(&[(DistanceTarget, 19.0), (DistancePp, 19.0)]),
            "window's upper edge"
        );
        assert!(!with(&[(DistanceTarget, 19.1), (DistancePp, 19.1)]));
        // Closing on the target: gap 11 m at 3.5 m/s is 3.14 s, at 4 m/s 2.75 s.
        assert!(with(&[(SpeedTarget, 26.5)]));
        assert!(!with(&[(SpeedTarget, 26.0)]));
        // lf: a rear gap under 5 m, or closing under 3 s (31 m at 11 m/s: 2.8 s).
        assert!(!with(&[(DistanceInterval, 19.9)]), "lf 4.9 m behind");
        assert!(
            with(&[(DistanceInterval, 20.1), (SpeedLf, 30.0)]),
            "lf 5.1 m behind, not closing"
        );
        assert!(!with(&[(SpeedLf, 41.0)]));
        assert!(with(&[(SpeedLf, 40.0)]), "31 m at 10 m/s: 3.1 s");
        // fp: gap 31 m; under 5 m, or closing under 3 s.
        assert!(!with(&[(DistanceFp, 8.9)]));
        assert!(!with(&[(SpeedFp, 41.0)]));
        assert!(with(&[(DistanceFp, 200.0)]), "no fp");
        assert!(
            with(&[(DistanceFp, 30.0), (SpeedFp, 36.0)]),
            "26 m at 6 m/s: 4.3 s"
        );
        // A platoon-lane vehicle between the joiner and the target.
        assert!(!with(&[(DistancePp, 14.4)]));
        assert!(
            with(&[(DistancePp, 14.5)]),
            "within 0.5 m of the target is the target"
        );
    }

    fn decide(p: &Perception) -> Decision {
        Baseline::default().decide(&observe(p, &RoadConfig::DEFAULT).unwrap())
    }

    #[test]
    fn target_just_ahead_in_a_safe_gap_changes_lane() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        p.predecessor_platoon = p.target;
        // lf front at 965: gap to the joiner's rear 31 m, closing 1 m/s.
        p.following_leader = Some(VehicleState::car(965.0, 31.0, 1));
        p.follower_platoon = p.following_leader;
        let d = decide(&p);
        assert_eq!(d.action, Action::ChangeLane);
        assert_eq!(d.outputs, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn target_behind_is_let_pass() {
        // Target 30 m behind at 33 m/s, joiner at 30: v_des = 33 - 4 = 29: -1 m/s².
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(970.0, 33.0, 1));
        assert_eq!(decide(&p).action, Action::Brake1);
    }

    #[test]
    fn target_far_ahead_is_caught_up_with() {
        // 40 m ahead at equal speed: v_des = 30 + min(0.25 * 25, 4) = 34: +4 -> +2.
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(1040.0, 30.0, 1));
        assert_eq!(decide(&p).action, Action::Accelerate2);
        // 17 m ahead but closing at 4 m/s: TTC 13/4 = 3.25 s passes; at 6 m/s, 2.17 s no.
        p.target = Some(VehicleState::car(1017.0, 26.0, 1));
        assert_eq!(decide(&p).action, Action::ChangeLane);
        p.target = Some(VehicleState::car(1017.0, 24.0, 1));
        assert_ne!(decide(&p).action, Action::ChangeLane);
    }

    #[test]
    fn close_or_fast_following_leader_blocks_the_change() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        // gap 996 - 985 = 11 m, closing 4 m/s: 2.75 s < 3 s.
        p.following_leader = Some(VehicleState::car(985.0, 34.0, 1));
        assert_ne!(decide(&p).action, Action::ChangeLane);
        // A third vehicle between joiner and target on the platoon lane.
        p.following_leader = None;
        p.predecessor_platoon = Some(VehicleState::car(1005.0, 30.0, 1));
        assert_ne!(decide(&p).action, Action::ChangeLane);
    }

    #[test]
    fn slow_predecessor_forces_braking_and_no_target_never_changes() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.predecessor_mixed = Some(VehicleState::car(1030.0, 20.0, 0)); // gap 26 m closing 10: 2.6 s
                                                                        // ACC law: -(1/1.5)(10 + 0.1(-26 + 45 + 2)) = -8.07: strongest braking.
        assert_eq!(decide(&p).action, Action::Brake2);
        let alone = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        assert_eq!(decide(&alone).action, Action::Hold);
    }

    #[test]
    fn already_on_the_platoon_lane_or_nan_never_changes() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 1));
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        assert_ne!(decide(&p).action, Action::ChangeLane);
        let nan = Observation([f32::NAN; 15]);
        assert_eq!(Baseline::default().decide(&nan).action, Action::Hold);
    }
}
