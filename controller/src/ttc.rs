//! Time-to-collision and the deceleration rate to avoid a crash, SUMO's SSM definitions
//! (docs/MDP.md, Reward; Safety shield): the one TTC and the one DRAC of the project.
//!
//! For a follower F and a leader L: `gap = x_L - x_F - length_L` (bumper to bumper);
//! `TTC = gap / (v_F - v_L)` when `v_F > v_L`, otherwise infinite; `gap <= 0` gives 0.
//! Lanes are ignored: for a lane change the joiner is projected onto the target lane.
//! Non-finite input gives 0 s, the most conservative answer, so a shield that compares
//! against a threshold refuses rather than allows.
//!
//! The deceleration rate to avoid a crash ([`drac`]) is SSM's too, and [`drac_after`]
//! the same for a follower that brakes only after a response time (the shield's).
//!
//! `sim-bridge/tests/traci_vs_sumo_outputs.rs` holds the TTC and the DRAC against what
//! SUMO's own SSM device writes for a closing pair, to 1e-3 (vehicles with `minGap` 0,
//! like the project's CAVs; whether SSM subtracts a follower's `minGap` is not checked).

use crate::perception::VehicleState;

/// Bumper-to-bumper gap from the follower's front to the leader's rear, m.
pub fn gap(follower: &VehicleState, leader: &VehicleState) -> f32 {
    leader.position - leader.length - follower.position
}

/// TTC of `follower` closing on `leader`, s (`f32::INFINITY` when not closing).
pub fn ttc(follower: &VehicleState, leader: &VehicleState) -> f32 {
    if !(follower.is_finite() && leader.is_finite()) {
        return 0.0;
    }
    let gap = gap(follower, leader);
    if gap <= 0.0 {
        return 0.0;
    }
    let closing_speed = follower.speed - leader.speed;
    if closing_speed > 0.0 {
        gap / closing_speed
    } else {
        f32::INFINITY
    }
}

/// Deceleration rate to avoid a crash of `follower` behind `leader`, m/s², SUMO's SSM
/// definition: `DRAC = (v_F - v_L)² / (2 gap)` when `v_F > v_L` (0 otherwise), the gap
/// bumper to bumper; a gap <= 0 while closing, or non-finite input, gives infinity.
pub fn drac(follower: &VehicleState, leader: &VehicleState) -> f32 {
    drac_after(follower, leader.speed, gap(follower, leader), 0.0)
}

/// The DRAC of a follower that starts braking only after `response_s` (its engine lag):
/// the follower at `follower.speed` closes on a leader holding `leader_speed` across `gap`
/// m, and first covers `response_s` of the closing at full speed difference, so
/// `DRAC = Δv² / (2 (gap - Δv response_s))`; infinity when that leaves no gap, 0 when it
/// does not close. With `response_s` 0 this is [`drac`].
pub fn drac_after(follower: &VehicleState, leader_speed: f32, gap: f32, response_s: f32) -> f32 {
    let closing = follower.speed - leader_speed;
    if !(closing.is_finite() && gap.is_finite() && response_s.is_finite()) {
        return f32::INFINITY;
    }
    if closing <= 0.0 {
        return 0.0;
    }
    let room = gap - closing * response_s;
    if room <= 0.0 {
        f32::INFINITY
    } else {
        closing * closing / (2.0 * room)
    }
}

/// The constant deceleration a follower needs to stay behind a leader that **brakes**:
/// [`drac_after`] generalised to a leader at `leader_speed` decelerating at
/// `leader_decel` m/s² (0 or less: it holds its speed) until it stops. The follower at
/// `follower.speed` starts braking after `response_s`, `gap` m behind. The answer is the
/// smallest constant deceleration that keeps the gap positive throughout:
///
/// - it must stop behind the point where the leader stops:
///   `v² / (2 (gap + u² / (2 d) - v ρ))`;
/// - and where the two would reach the same speed while the leader still moves, it must
///   shed the closing speed left after the response time within the room left:
///   `d + c² / (2 room)`. That binds only when the speeds meet before the leader stops
///   (`2 room / c` at most the leader's time to stop after the response time): behind a
///   leader about to stop, stopping behind it is all that is needed.
///
/// With `leader_decel` 0 this is [`drac_after`]. Infinity when no deceleration is enough
/// or for non-finite input; 0 when nothing closes.
pub fn decel_to_stay_behind(
    follower: &VehicleState,
    leader_speed: f32,
    leader_decel: f32,
    gap: f32,
    response_s: f32,
) -> f32 {
    let (v, u, d) = (follower.speed, leader_speed, leader_decel);
    if !(v.is_finite() && u.is_finite() && d.is_finite() && gap.is_finite()) {
        return f32::INFINITY;
    }
    if d <= 0.0 {
        return drac_after(follower, leader_speed, gap, response_s);
    }
    // No gap behind a braking leader (or no finite response time): nothing is enough.
    if gap <= 0.0 || !response_s.is_finite() {
        return f32::INFINITY;
    }
    // A negative response time would brake before now.
    let response_s = response_s.max(0.0);
    let (v, u) = (v.max(0.0), u.max(0.0));
    let mut needed = 0.0_f32;
    // While both move: over the response time the leader slows and the follower does not.
    let leader_after = u - d * response_s;
    if leader_after > 0.0 {
        let closing = v - leader_after;
        if closing > 0.0 {
            let room = gap - (v - u) * response_s - 0.5 * d * response_s * response_s;
            if room <= 0.0 {
                return f32::INFINITY;
            }
            let leader_stops_in = leader_after / d;
            if 2.0 * room / closing <= leader_stops_in {
                needed = d + closing * closing / (2.0 * room);
            }
            if needed.is_nan() {
                return f32::INFINITY;
            }
        }
    }
    // Stopping behind where the leader stops.
    if v > 0.0 {
        let room = gap + u * u / (2.0 * d) - v * response_s;
        if room <= 0.0 {
            return f32::INFINITY;
        }
        let stop = v * v / (2.0 * room);
        // Speeds so large that the squares overflow: not a car, refused.
        if stop.is_nan() {
            return f32::INFINITY;
        }
        needed = needed.max(stop);
    }
    needed
}

/// TTC between two vehicles whose order is not known: the one farther ahead (by front
/// position; `a` on a tie) is the leader.
pub fn ttc_between(a: &VehicleState, b: &VehicleState) -> f32 {
    if a.position >= b.position {
        ttc(b, a)
    } else {
        ttc(a, b)
    }
}

/// Bumper-to-bumper gap between two vehicles whose order is not known (see [`ttc_between`]).
pub fn gap_between(a: &VehicleState, b: &VehicleState) -> f32 {
    if a.position >= b.position {
        gap(b, a)
    } else {
        gap(a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(position: f32, speed: f32) -> VehicleState {
        VehicleState {
            position,
            speed,
            acceleration: 0.0,
            length: 4.0,
            lane: 0,
        }
    }

    /// SSM's DRAC: (Δv)² / (2 gap) while closing; the response time eats gap first.
    #[test]
    fn drac_by_hand() {
        // gap 46 m, closing at 2 m/s: 4 / 92.
        assert_eq!(drac(&car(50.0, 30.0), &car(100.0, 28.0)), 4.0 / 92.0);
        assert_eq!(drac(&car(50.0, 28.0), &car(100.0, 30.0)), 0.0);
        assert_eq!(drac(&car(50.0, 28.0), &car(100.0, 28.0)), 0.0);
        assert_eq!(drac(&car(97.0, 30.0), &car(100.0, 28.0)), f32::INFINITY);
        // 20 m/s faster, 40 m gap: 400 / 80 = 5; after 0.5 s of response 400 / 60.
        let f = car(0.0, 30.0);
        assert_eq!(drac_after(&f, 10.0, 40.0, 0.0), 5.0);
        assert_eq!(drac_after(&f, 10.0, 40.0, 0.5), 400.0 / 60.0);
        assert_eq!(drac_after(&f, 10.0, 10.0, 0.5), f32::INFINITY);
        assert_eq!(drac_after(&f, f32::NAN, 40.0, 0.5), f32::INFINITY);
        assert_eq!(drac_after(&f, 31.0, 40.0, 0.5), 0.0);
    }

    /// A braking leader: the larger of stopping behind it and shedding the closing
    /// speed while both move, the latter only where the speeds meet before it stops.
    #[test]
    fn decel_to_stay_behind_a_braking_leader_by_hand() {
        let f = car(0.0, 11.0);
        // Holding its speed it is the DRAC after the response time.
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, 0.0, 20.0, 0.5),
            drac_after(&f, 10.0, 20.0, 0.5)
        );
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, -1.0, 20.0, 0.5),
            drac_after(&f, 10.0, 20.0, 0.5)
        );
        // Leader 10 m/s braking at 4 (stops 12.5 m on, 2 s after the response time),
        // 20 m ahead: the speeds would meet only after it stops, so stopping behind it
        // binds: 121 / (2 (20 + 12.5 - 5.5)) = 2.24.
        let b = decel_to_stay_behind(&f, 10.0, 4.0, 20.0, 0.5);
        assert!((b - 121.0 / 54.0).abs() < 1e-6, "{b}");
        // Braking at 0.5 from 25 m/s, the follower at 30 m/s 30 m behind: after 0.5 s
        // the leader is at 24.75, closing at 5.25 with 30 - 2.5 - 0.0625 m left; the
        // speeds meet 10.5 s later, before the leader stops (49.5 s): 0.5 + 5.25² / 54.875.
        let b = decel_to_stay_behind(&car(0.0, 30.0), 25.0, 0.5, 30.0, 0.5);
        assert!((b - (0.5 + 5.25 * 5.25 / 54.875)).abs() < 1e-5, "{b}");
        // Behind a stopped leader it is the stopping distance.
        let b = decel_to_stay_behind(&f, 0.0, 4.0, 30.0, 0.5);
        assert!((b - 121.0 / 49.0).abs() < 1e-6, "{b}");
        // No room at all, no gap, standing still, bad input.
        assert_eq!(decel_to_stay_behind(&f, 0.0, 4.0, 5.0, 0.5), f32::INFINITY);
        assert_eq!(decel_to_stay_behind(&f, 12.0, 4.0, 0.0, 0.5), f32::INFINITY);
        assert_eq!(
            decel_to_stay_behind(&car(0.0, 0.0), 1.0, 4.0, -0.1, 0.5),
            f32::INFINITY
        );
        assert_eq!(
            decel_to_stay_behind(&car(0.0, 0.0), 0.0, 4.0, 1.0, 0.5),
            0.0
        );
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, f32::NAN, 20.0, 0.5),
            f32::INFINITY
        );
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, 4.0, 20.0, f32::INFINITY),
            f32::INFINITY
        );
        // Infinite speeds or gap: refused (an infinite gap would otherwise need nothing).
        assert_eq!(
            decel_to_stay_behind(&car(0.0, f32::INFINITY), 10.0, 4.0, 20.0, 0.5),
            f32::INFINITY
        );
        assert_eq!(
            decel_to_stay_behind(&f, f32::INFINITY, 4.0, 20.0, 0.5),
            f32::INFINITY
        );
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, 4.0, f32::INFINITY, 0.5),
            f32::INFINITY
        );
        // A negative response time counts as none.
        assert_eq!(
            decel_to_stay_behind(&f, 10.0, 4.0, 20.0, -1.0),
            decel_to_stay_behind(&f, 10.0, 4.0, 20.0, 0.0)
        );
        // Squares that overflow: refused, not 0 or NaN.
        let fast = car(0.0, 2e19);
        assert_eq!(
            decel_to_stay_behind(&fast, 2e19, 1.0, 20.0, 0.5),
            f32::INFINITY
        );
    }

    #[test]
    fn closing_follower() {
        // gap = 100 - 4 - 50 = 46 m, closing at 2 m/s -> 23 s
        assert_eq!(ttc(&car(50.0, 30.0), &car(100.0, 28.0)), 23.0);
        assert_eq!(gap(&car(50.0, 30.0), &car(100.0, 28.0)), 46.0);
    }

    #[test]
    fn not_closing_is_infinite() {
        assert_eq!(ttc(&car(50.0, 28.0), &car(100.0, 28.0)), f32::INFINITY);
        assert_eq!(ttc(&car(50.0, 20.0), &car(100.0, 28.0)), f32::INFINITY);
    }

    #[test]
    fn overlap_is_zero() {
        assert_eq!(ttc(&car(97.0, 20.0), &car(100.0, 28.0)), 0.0);
        assert_eq!(
            ttc(&car(96.0, 20.0), &car(100.0, 28.0)),
            0.0,
            "gap exactly 0"
        );
    }

    #[test]
    fn unordered_pair_picks_the_leader() {
        let (a, b) = (car(100.0, 28.0), car(50.0, 30.0));
        assert_eq!(ttc_between(&a, &b), 23.0);
        assert_eq!(ttc_between(&b, &a), 23.0);
        assert_eq!(gap_between(&b, &a), 46.0);
    }

    #[test]
    fn non_finite_is_conservative() {
        assert_eq!(ttc(&car(f32::NAN, 30.0), &car(100.0, 28.0)), 0.0);
        assert_eq!(ttc(&car(50.0, 30.0), &car(100.0, f32::INFINITY)), 0.0);
    }
}
