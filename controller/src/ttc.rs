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
