//! Longitudinal control: CC, ACC and CACC with the equations and defaults of SUMO's
//! `MSCFModel_CC` (the Plexe model; docs/MDP.md, SUMO's CC model as used), the first-order
//! engine lag, and a jerk limit.
//!
//! The equations are SUMO's, term for term, so a later comparison against SUMO's own
//! CACC can expect the same numbers:
//!
//! - CC (Rajamani eq. 5.5, `Ki = 0`): `a = min(ccAccel, max(-ccDecel, -kp (v - v_des)))`.
//! - ACC (eq. 6.18): `a = -(1/h) (v - v_front + λ (-gap + h v + 2))`, where `gap` is
//!   SUMO's `gap2pred`: front car's rear bumper minus ego's front bumper (the CAVs have
//!   minGap 0). The 2 m standstill distance is the constant inside the formula, not part
//!   of the gap. SUMO takes CC when `gap > 250 m` (radar range) or when CC asks for less,
//!   i.e. `min(CC, ACC)` within range; with no front car it is CC alone.
//! - CACC (eq. 7.39):
//!   `a = α1 a_front + α2 a_leader + α3 (v - v_front) + α4 (v - v_leader) + α5 (spacing - gap)`
//!   with α1 = 1 - C1, α2 = C1, α3 = -(2ξ - C1 (ξ + √(ξ² - 1))) ωn,
//!   α4 = -C1 (ξ + √(ξ² - 1)) ωn, α5 = -ωn². With ξ < 1 the root is NaN, as in SUMO.
//! - Engine (`FirstOrderLagModel`): `a_next = min(accel, max(-decel, α u + (1 - α) a))`,
//!   `α = dt / (τ + dt)`; `accel`/`decel` are the vType limits (2.5 / 4 for the CAV).
//!
//! CACC's `a_front`/`a_leader` are the [`VehicleState::acceleration`] of `front` and
//! `leader`. SUMO feeds CACC, by default (`useControllerAcceleration` on), the
//! *commanded* acceleration `u` of those vehicles, not their actual one: to reproduce
//! SUMO, fill that field with `u` (the `u` of `ccsa`, or what a member's V2V beacon
//! announces), as a real platoon member's beacon would.
//!
//! Speed limiter ([`speed_limited_command`]): through the lag, a vehicle holding a
//! positive acceleration keeps speeding up after the command drops to 0, so capping the
//! command only when the limit is reached overshoots it. The lag has an exact invariant:
//! the *settling speed* `s = v + τ a` (where the speed ends up if the command goes to 0
//! now) moves by `u dt` per step, `s' = s + u dt`, whatever `a` is (from
//! `a' = a + α (u - a)`, `v' = v + dt a'` and `(τ + dt) α = dt`). Keeping `s` at or below
//! the limit keeps `v` there too (while `a >= 0`, `v <= s`; while `a < 0` the speed
//! falls), so the limiter caps the command at `(v_max - s) / horizon`.
//!
//! Limits, as SUMO applies them (checked on SUMO 1.28, `sim-bridge/tests/cacc_vs_sumo.rs`):
//! before the engine lag the next speed `v + u dt` is held in `[0, v + accel dt]` and, for
//! SUMO's own CC laws, under the CC desired speed ([`actuator_command`]; SUMO's
//! `uMin`/`uMax` are unbounded by default, so nothing limits braking there); after it the
//! acceleration is held in `[-decel, accel]` ([`engine_lag`]). Under a fixed acceleration
//! (`ccfa`, how the world applies this controller's commands) SUMO does not apply the CC
//! desired speed, only the lane's limit times the vehicle's speed factor, so the
//! controller applies its own ([`limit_command`]).
//! Nothing here panics: limits are applied with `max`/`min`, never `f32::clamp` (which
//! panics on a bad range), so a misconfigured limit gives a wrong number, not a crash.

use crate::perception::VehicleState;
use crate::ttc::{decel_to_stay_behind, gap};

/// Gains and limits of the longitudinal controllers (SUMO's CC-model defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LongitudinalParams {
    /// CC proportional gain `kp`, 1/s.
    pub cc_kp: f32,
    /// CC acceleration bound `ccAccel`, m/s².
    pub cc_accel: f32,
    /// CC deceleration bound `ccDecel`, m/s² (positive).
    pub cc_decel: f32,
    /// ACC headway `h`, s.
    pub acc_headway: f32,
    /// ACC gain `λ`, 1/s.
    pub acc_lambda: f32,
    /// Radar range: beyond this gap ACC yields to CC, m.
    pub radar_range: f32,
    /// CACC `C1` (weight of the leader).
    pub cacc_c1: f32,
    /// CACC damping ratio `ξ`.
    pub cacc_xi: f32,
    /// CACC bandwidth `ωn`, rad/s.
    pub cacc_omega_n: f32,
    /// CACC constant spacing (bumper to bumper), m.
    pub cacc_spacing: f32,
    /// Engine lag time constant `τ`, s.
    pub engine_tau: f32,
    /// Control step `dt`, s (SUMO's step length).
    pub step: f32,
    /// vType maximum acceleration, m/s².
    pub max_accel: f32,
    /// vType maximum deceleration, m/s² (positive).
    pub max_decel: f32,
    /// Maximum |jerk| of the commanded acceleration, m/s³ (`f32::INFINITY`: no limit).
    pub max_jerk: f32,
}

impl LongitudinalParams {
    /// SUMO's CC-model defaults and the CAV vType (docs/MDP.md, Road and traffic); no jerk
    /// limit.
    pub const DEFAULT: LongitudinalParams = LongitudinalParams {
        cc_kp: 1.0,
        cc_accel: 1.5,
        cc_decel: 1.5,
        acc_headway: 1.5,
        acc_lambda: 0.1,
        radar_range: 250.0,
        cacc_c1: 0.5,
        cacc_xi: 1.0,
        cacc_omega_n: 0.2,
        cacc_spacing: 5.0,
        engine_tau: 0.5,
        step: 0.1,
        max_accel: 2.5,
        max_decel: 4.0,
        max_jerk: f32::INFINITY,
    };
}

impl Default for LongitudinalParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Cruise control towards `desired_speed`, m/s².
pub fn cc(ego_speed: f32, desired_speed: f32, params: &LongitudinalParams) -> f32 {
    let a = -params.cc_kp * (ego_speed - desired_speed);
    a.max(-params.cc_decel).min(params.cc_accel)
}

/// The bare ACC law for a bumper-to-bumper `gap` to a front car at `front_speed`, m/s².
pub fn acc_law(ego_speed: f32, front_speed: f32, gap: f32, params: &LongitudinalParams) -> f32 {
    let h = params.acc_headway;
    -1.0 / h * (ego_speed - front_speed + params.acc_lambda * (-gap + h * ego_speed + 2.0))
}

/// ACC as SUMO applies it: CC towards `desired_speed`, limited by the ACC law behind
/// `front` when its gap is within radar range.
pub fn acc(
    ego: &VehicleState,
    front: Option<&VehicleState>,
    desired_speed: f32,
    params: &LongitudinalParams,
) -> f32 {
    let cruise = cc(ego.speed, desired_speed, params);
    let Some(front) = front else {
        return cruise;
    };
    let gap = gap(ego, front);
    let follow = acc_law(ego.speed, front.speed, gap, params);
    // SUMO: `if (gap2pred > 250 || cc < acc) cc else acc`.
    if gap > params.radar_range || cruise < follow {
        cruise
    } else {
        follow
    }
}

/// How much room the collision-avoidance floor of [`guarded_acc`] keeps to the front car
/// when both have stopped, m (bumper to bumper).
pub const FLOOR_MARGIN_M: f32 = 1.0;

/// The deceleration, m/s² (>= 0; infinity when none is enough), that keeps `ego` at least
/// [`FLOOR_MARGIN_M`] behind `front` should `front` go on braking as it does now until it
/// stops ([`decel_to_stay_behind`]). The engine lag counts as a response time of `τ`
/// (a first-order lag from 0 reaches a held command like a dead time of `τ` would), at the
/// speed the current acceleration reaches through it when that is positive.
pub fn decel_to_keep_behind(
    ego: &VehicleState,
    front: &VehicleState,
    params: &LongitudinalParams,
) -> f32 {
    let mut follower = *ego;
    follower.speed = ego.speed + params.engine_tau * ego.acceleration.max(0.0);
    decel_to_stay_behind(
        &follower,
        front.speed,
        -front.acceleration,
        gap(ego, front) - FLOOR_MARGIN_M,
        params.engine_tau,
    )
}

/// [`acc`] with a collision-avoidance floor, the car's own cruise law: SUMO's ACC has
/// none (behind a queue it can brake far less than it takes to stop; docs/DESIGN.md). Once
/// staying behind `front` ([`decel_to_keep_behind`]) takes more than CC's comfortable
/// deceleration `ccDecel`, the command brakes at least that much, up to the vType's
/// deceleration limit (when nothing is enough, the limit). Below that onset the command is
/// SUMO's ACC unchanged (and so is it beyond radar range), so the floor binds only where
/// the ACC would run out of room:
/// the deceleration needed grows continuously as a pair closes, and at the onset it is
/// still one the car has.
pub fn guarded_acc(
    ego: &VehicleState,
    front: Option<&VehicleState>,
    desired_speed: f32,
    params: &LongitudinalParams,
) -> f32 {
    let law = acc(ego, front, desired_speed, params);
    let Some(front) = front else {
        return law;
    };
    // Beyond radar range SUMO's ACC does not see the car, and neither does the floor.
    if gap(ego, front) > params.radar_range {
        return law;
    }
    // Non-finite input makes `needed` infinite: the vType's limit.
    let needed = decel_to_keep_behind(ego, front, params);
    if needed > params.cc_decel {
        law.min(-needed.min(params.max_decel))
    } else {
        law
    }
}

/// The CACC gains α1..α5 (see the module docs).
pub fn cacc_gains(params: &LongitudinalParams) -> [f32; 5] {
    let (c1, xi, wn) = (params.cacc_c1, params.cacc_xi, params.cacc_omega_n);
    let root = libm::sqrtf(xi * xi - 1.0);
    [
        1.0 - c1,
        c1,
        -(2.0 * xi - c1 * (xi + root)) * wn,
        -(xi + root) * wn * c1,
        -wn * wn,
    ]
}

/// CACC behind `front` in a platoon led by `leader` (both with speed and acceleration,
/// from V2V), `gap` (bumper to bumper) behind the front vehicle, m/s². SUMO measures the
/// gap with the radar (the vehicle actually ahead on the lane) and takes only speeds and
/// accelerations from V2V.
pub fn cacc(
    ego: &VehicleState,
    gap: f32,
    front: &VehicleState,
    leader: &VehicleState,
    params: &LongitudinalParams,
) -> f32 {
    let [a1, a2, a3, a4, a5] = cacc_gains(params);
    let spacing_error = -gap + params.cacc_spacing;
    a1 * front.acceleration
        + a2 * leader.acceleration
        + a3 * (ego.speed - front.speed)
        + a4 * (ego.speed - leader.speed)
        + a5 * spacing_error
}

/// One step of the first-order engine lag: the acceleration the vehicle reaches after
/// one `step` from `current` when `commanded` is asked for, within the vType limits.
pub fn engine_lag(current: f32, commanded: f32, params: &LongitudinalParams) -> f32 {
    let alpha = params.step / (params.engine_tau + params.step);
    (alpha * commanded + (1.0 - alpha) * current)
        .max(-params.max_decel)
        .min(params.max_accel)
}

/// The speed the vehicle settles at when its command drops to 0 now: `v + τ a`, m/s
/// (see the module docs).
pub fn settling_speed(speed: f32, acceleration: f32, params: &LongitudinalParams) -> f32 {
    speed + params.engine_tau * acceleration
}

/// The speed limiter: the command to hold for the next `horizon` s (one or more steps)
/// instead of `requested`, so that the speed stays at or below `max_speed` then and
/// afterwards. It is `requested` when that is safe, never more, and at least the vType's
/// deceleration limit (a vehicle already above the limit brakes back towards it). A
/// non-positive or non-finite `horizon` counts as one step.
pub fn speed_limited_command(
    speed: f32,
    acceleration: f32,
    requested: f32,
    max_speed: f32,
    horizon: f32,
    params: &LongitudinalParams,
) -> f32 {
    let horizon = if horizon.is_finite() && horizon > 0.0 {
        horizon
    } else {
        params.step
    };
    let headroom = max_speed - settling_speed(speed, acceleration, params);
    requested
        .min(headroom / horizon)
        .max(-params.max_decel)
        .min(params.max_accel)
}

/// The command as SUMO's CC model carries it out, before the engine lag: the next speed
/// `v + u dt` stays at or above 0, at or below `v + accel dt` (the model's maximum next
/// speed) and at or below `speed_cap` (the CC desired speed, which SUMO makes the
/// vehicle's speed limit through its speed factor, or the vType's maximum speed if lower).
/// Braking has no limit here: the engine lag's deceleration limit is the only one, as in
/// SUMO (a command of -6 m/s² brakes harder through the lag than one of -4).
pub fn actuator_command(
    speed: f32,
    requested: f32,
    speed_cap: f32,
    params: &LongitudinalParams,
) -> f32 {
    requested
        .min(params.max_accel)
        .min((speed_cap - speed) / params.step)
        .max(-speed / params.step)
}

/// Limits the change from `previous` to `requested` to `max_jerk * step`.
pub fn limit_jerk(previous: f32, requested: f32, params: &LongitudinalParams) -> f32 {
    let max_change = params.max_jerk * params.step;
    if !max_change.is_finite() || max_change < 0.0 {
        return requested;
    }
    requested
        .max(previous - max_change)
        .min(previous + max_change)
}

/// A commanded acceleration after the jerk limit and SUMO's limits before the engine lag
/// ([`actuator_command`] at the vehicle's `speed` and `speed_cap`); with the speed unknown,
/// only the acceleration limit.
pub fn limit_command(
    previous: f32,
    requested: f32,
    speed: Option<f32>,
    speed_cap: f32,
    params: &LongitudinalParams,
) -> f32 {
    let smooth = limit_jerk(previous, requested, params);
    match speed {
        Some(speed) => actuator_command(speed, smooth, speed_cap, params),
        None => smooth.min(params.max_accel),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: LongitudinalParams = LongitudinalParams::DEFAULT;

    fn car(position: f32, speed: f32, acceleration: f32) -> VehicleState {
        VehicleState {
            position,
            speed,
            acceleration,
            length: 4.0,
            lane: 0,
        }
    }

    fn close(a: f32, b: f32) {
        assert!((a - b).abs() < 1e-5, "{a} != {b}");
    }

    #[test]
    fn cc_is_proportional_and_bounded() {
        close(cc(27.0, 27.5, &P), 0.5);
        close(cc(20.0, 27.5, &P), 1.5);
        close(cc(33.0, 27.5, &P), -1.5);
    }

    #[test]
    fn acc_by_hand() {
        // v 30, front 28, gap 40: -(1/1.5)(2 + 0.1(-40 + 45 + 2)) = -(2.7)/1.5 = -1.8
        close(acc_law(30.0, 28.0, 40.0, &P), -1.8);
        let ego = car(1000.0, 30.0, 0.0);
        let front = car(1044.0, 28.0, 0.0); // gap 1044 - 4 - 1000 = 40
        close(acc(&ego, Some(&front), 27.78, &P), -1.8);
        // Far ahead (gap 260 > 250): CC alone even though the ACC law would brake.
        let far = car(1264.0, 10.0, 0.0);
        close(acc(&ego, Some(&far), 33.0, &P), 1.5);
        // Within range but CC asks for less: CC. v 30 -> desired 25: -1.5; ACC for a
        // gap of 100 m at equal speed: -(1/1.5)(0.1(-100 + 47)) = 3.5333.
        let fast = car(1104.0, 30.0, 0.0);
        close(acc_law(30.0, 30.0, 100.0, &P), 5.3 / 1.5);
        close(acc(&ego, Some(&fast), 25.0, &P), -1.5);
        close(acc(&ego, None, 25.0, &P), -1.5);
        // At exactly the radar range the front car still counts: the ACC law brakes.
        let edge = car(1254.0, 10.0, 0.0); // gap 250
        close(
            acc(&ego, Some(&edge), 33.0, &P),
            acc_law(30.0, 10.0, 250.0, &P),
        );
        assert!(acc_law(30.0, 10.0, 250.0, &P) < 1.5);
    }

    /// The smallest gap of a follower under `law` (SUMO's engine: command, lag, speed >= 0)
    /// behind a leader braking at `leader_decel` until it stops, over 60 s.
    fn smallest_gap(
        law: fn(&VehicleState, Option<&VehicleState>, f32, &LongitudinalParams) -> f32,
        (speed, gap0): (f32, f32),
        (leader_speed, leader_decel): (f32, f32),
    ) -> f32 {
        let mut ego = car(0.0, speed, 0.0);
        let mut front = car(gap0 + 4.0, leader_speed, -leader_decel);
        let mut smallest = gap(&ego, &front);
        for _ in 0..600 {
            let u = law(&ego, Some(&front), 30.0, &P);
            let (v, a) = sumo_step(ego.speed, ego.acceleration, u);
            ego.position += v * P.step;
            (ego.speed, ego.acceleration) = (v, a);
            front.speed = (front.speed - leader_decel * P.step).max(0.0);
            front.position += front.speed * P.step;
            if front.speed == 0.0 {
                front.acceleration = 0.0;
            }
            smallest = smallest.min(gap(&ego, &front));
        }
        smallest
    }

    #[test]
    fn the_floor_stops_the_car_where_sumos_acc_runs_into_the_queue() {
        // 20 m/s, 25 m behind a car at 20 m/s that brakes at 4 m/s² to a stop: SUMO's ACC
        // starts at -0.47 m/s² and runs into it; the floor keeps the margin.
        close(acc_law(20.0, 20.0, 25.0, &P), -0.7 / 1.5);
        assert!(smallest_gap(acc, (20.0, 25.0), (20.0, 4.0)) < 0.0);
        assert!(smallest_gap(guarded_acc, (20.0, 25.0), (20.0, 4.0)) > 0.0);

        // In a queue: 8 m behind at 8 m/s when the car ahead brakes at 4 m/s², and 3 m
        // behind at 3 m/s when it brakes at 2 m/s². The floor stops the car about the
        // ACC's 2 m standstill distance behind.
        for (speed, gap0, decel) in [(8.0, 8.0, 4.0), (3.0, 3.0, 2.0)] {
            assert!(smallest_gap(acc, (speed, gap0), (speed, decel)) < 0.0);
            assert!(smallest_gap(guarded_acc, (speed, gap0), (speed, decel)) > FLOOR_MARGIN_M);
        }
    }

    #[test]
    fn the_floor_leaves_the_acc_alone_below_its_onset() {
        // Far behind a slower car: a little braking would do, so the ACC law decides.
        let ego = car(0.0, 30.0, 0.0);
        let front = car(104.0, 28.0, 0.0);
        assert!(decel_to_keep_behind(&ego, &front, &P) < P.cc_decel);
        assert_eq!(
            guarded_acc(&ego, Some(&front), 30.0, &P),
            acc(&ego, Some(&front), 30.0, &P)
        );
        assert_eq!(guarded_acc(&ego, None, 25.0, &P), acc(&ego, None, 25.0, &P));
        // Exactly at the onset the law still decides: 2 m/s, 2.5 m behind a car at
        // 0.5 m/s: 1.5² / (2 (1.5 - 1.5 * 0.5)) = 1.5 = ccDecel, while the law asks
        // -(1.5 + 0.1 (-2.5 + 3 + 2)) / 1.5 = -1.1667.
        let ego = car(0.0, 2.0, 0.0);
        let front = car(6.5, 0.5, 0.0);
        assert_eq!(decel_to_keep_behind(&ego, &front, &P), P.cc_decel);
        close(guarded_acc(&ego, Some(&front), 30.0, &P), -1.75 / 1.5);
        // No room left behind a braking car: the vType's limit, where the law asks for
        // only -(0.1 (-0.5 + 15 + 2)) / 1.5 = -1.1.
        let ego = car(0.0, 10.0, 0.0);
        let front = car(4.5, 10.0, -4.0);
        assert_eq!(decel_to_keep_behind(&ego, &front, &P), f32::INFINITY);
        close(acc(&ego, Some(&front), 30.0, &P), -1.1);
        close(guarded_acc(&ego, Some(&front), 30.0, &P), -P.max_decel);
        // Non-finite input: the limit too, not the law's NaN (`f32::min` drops it).
        let broken = car(4.5, f32::NAN, -4.0);
        assert!(acc(&ego, Some(&broken), 30.0, &P).is_nan());
        assert_eq!(guarded_acc(&ego, Some(&broken), 30.0, &P), -P.max_decel);
        // Beyond radar range the floor, like SUMO's ACC, does not see a stopped car
        // (36 m/s, 260 m: stopping would take 2.7 m/s²): CC alone.
        let fast = car(0.0, 36.0, 0.0);
        let far = car(264.0, 0.0, 0.0);
        assert!(decel_to_keep_behind(&fast, &far, &P) > P.cc_decel);
        assert_eq!(guarded_acc(&fast, Some(&far), 30.0, &P), cc(36.0, 30.0, &P));
        // At exactly radar range it does, as SUMO's ACC: a car at 36 m/s braking at
        // 4 m/s² stops 162 m on; 1296 / (2 (249 + 162 - 18)) = 1.6489, more than the
        // CC's -1.5 that the law gives there.
        let edge = car(254.0, 36.0, -4.0);
        close(acc(&fast, Some(&edge), 30.0, &P), -1.5);
        close(guarded_acc(&fast, Some(&edge), 30.0, &P), -1296.0 / 786.0);
        // By hand: 20 m/s, 30 m behind a stopped car, no acceleration: room
        // 30 - 1 - 20 * 0.5 = 19, 400 / 38 = 10.53 m/s², more than the car has; the ACC
        // law asks more still, -(20 + 0.1 (-30 + 30 + 2)) / 1.5 = -13.4667: the law.
        let queue = car(34.0, 0.0, 0.0);
        let ego = car(0.0, 20.0, 0.0);
        close(decel_to_keep_behind(&ego, &queue, &P), 400.0 / 38.0);
        close(guarded_acc(&ego, Some(&queue), 30.0, &P), -20.2 / 1.5);
        // 10 m/s, 30 m behind it, accelerating at 1 m/s²: counted at 10.5 m/s, room
        // 29 - 5.25 = 23.75, 110.25 / 47.5 = 2.3211; the ACC law asks
        // -(10 + 0.1 (-30 + 15 + 2)) / 1.5 = -5.8, more: the law.
        let ego = car(0.0, 10.0, 1.0);
        close(decel_to_keep_behind(&ego, &queue, &P), 110.25 / 47.5);
        close(guarded_acc(&ego, Some(&queue), 30.0, &P), -5.8);
        // The worked case of the ACC's weakness: 1.9 m/s, 3 m behind a car at 1.66 m/s
        // braking at 1 m/s²: the law asks -(0.24 + 0.1 (-3 + 2.85 + 2)) / 1.5 = -0.2833;
        // stopping 1 m behind it takes 3.61 / (2 (2 + 1.3778 - 0.95)) = 0.7437, below the
        // onset, so the law. At 1.5 m behind, the speeds meet while both move: after the
        // 0.5 s response the leader is at 1.16 m/s, closing 0.74 m/s with
        // 0.5 - 0.24 * 0.5 - 0.5 * 0.25 = 0.255 m of room, met in 0.689 s, before it
        // stops (1.16 s): 1 + 0.74² / 0.51 = 2.0737, above the onset.
        let ego = car(0.0, 1.9, 0.0);
        close(
            acc(&ego, Some(&car(7.0, 1.66, -1.0)), 30.0, &P),
            -0.425 / 1.5,
        );
        close(
            guarded_acc(&ego, Some(&car(7.0, 1.66, -1.0)), 30.0, &P),
            -0.425 / 1.5,
        );
        let close_in = car(5.5, 1.66, -1.0);
        let needed = 1.0 + 0.74 * 0.74 / 0.51;
        close(decel_to_keep_behind(&ego, &close_in, &P), needed);
        close(guarded_acc(&ego, Some(&close_in), 30.0, &P), -needed);
    }

    #[test]
    fn cacc_gains_and_law_by_hand() {
        // ξ = 1: root 0; α3 = -(2 - 0.5) 0.2 = -0.3, α4 = -0.5 * 0.2 = -0.1, α5 = -0.04.
        let g = cacc_gains(&P);
        for (x, y) in g.iter().zip([0.5, 0.5, -0.3, -0.1, -0.04]) {
            close(*x, y);
        }
        // ego v 30, front v 31 a 0.2 at gap 7 m, leader v 32 a 0.4:
        // 0.5*0.2 + 0.5*0.4 - 0.3*(-1) - 0.1*(-2) - 0.04*(5 - 7) = 0.1+0.2+0.3+0.2+0.08
        let ego = car(1000.0, 30.0, 0.0);
        let front = car(1011.0, 31.0, 0.2);
        let leader = car(1040.0, 32.0, 0.4);
        close(cacc(&ego, gap(&ego, &front), &front, &leader, &P), 0.88);
        // The gap is the one given (the radar's), not the V2V front's position: 2 m more
        // is 0.04 * 2 more.
        close(cacc(&ego, 9.0, &front, &leader, &P), 0.96);
        // ξ = 2, c1 = 0.4, ωn = 0.5: root √3; α3 = -(4 - 0.4 (2 + √3)) 0.5 = -1.2535898,
        // α4 = -0.4 (2 + √3) 0.5 = -0.7464102, α5 = -0.25 (the root term matters here).
        let q = LongitudinalParams {
            cacc_xi: 2.0,
            cacc_c1: 0.4,
            cacc_omega_n: 0.5,
            ..P
        };
        let g = cacc_gains(&q);
        for (x, y) in g.iter().zip([0.6, 0.4, -1.253_59, -0.746_41, -0.25]) {
            close(*x, y);
        }
        // 0.6*0.2 + 0.4*0.4 + 1.2535898 + 0.7464102*2 + 0.25*2 = 3.5264102
        close(cacc(&ego, 7.0, &front, &leader, &q), 3.526_41);
    }

    #[test]
    fn engine_lag_and_limits() {
        // α = 0.1 / 0.6 = 1/6: from 0 towards 3: 0.5; towards -30: limited to -4.
        close(engine_lag(0.0, 3.0, &P), 0.5);
        close(engine_lag(-3.0, -30.0, &P), -4.0);
        close(engine_lag(2.4, 3.0, &P), 2.5);
        // Inside the limits: 5/6 of the current plus 1/6 of the command.
        close(engine_lag(1.2, 0.0, &P), 1.0);
        close(engine_lag(-1.2, 1.2, &P), -0.8);
    }

    /// SUMO's engine: the command clamped to the vType limits, then the lag; speed >= 0.
    fn sumo_step(v: f32, a: f32, u: f32) -> (f32, f32) {
        let alpha = P.step / (P.engine_tau + P.step);
        let u = u.clamp(-P.max_decel, P.max_accel);
        let a = alpha * u + (1.0 - alpha) * a;
        ((v + P.step * a).max(0.0), a)
    }

    #[test]
    fn settling_speed_moves_by_the_command_only() {
        // s' = s + u dt for any a: from v 20, a 1.8 with u -2 for one step:
        // a' = (1/6)(-2) + (5/6)(1.8) = 1.1667, v' = 20.11667, s' = 20.11667 + 0.58333 = 20.7
        // = (20 + 0.9) - 0.2.
        let (v, a) = sumo_step(20.0, 1.8, -2.0);
        close(v, 20.116_667);
        close(
            settling_speed(v, a, &P),
            settling_speed(20.0, 1.8, &P) - 0.2,
        );
    }

    #[test]
    fn speed_limiter_holds_the_limit_through_the_lag() {
        // +2 m/s² held from 25 m/s under a 27.78 m/s limit, re-planned every 5 steps (a
        // decision interval) and every step: never above the limit, and it gets there.
        for window in [1_u32, 5] {
            let (mut v, mut a) = (25.0_f32, 0.0_f32);
            let mut top = 0.0_f32;
            for _ in 0..40 {
                let u = speed_limited_command(v, a, 2.0, 27.78, window as f32 * P.step, &P);
                for _ in 0..window {
                    (v, a) = sumo_step(v, a, u);
                    top = top.max(v);
                }
            }
            assert!(top <= 27.78 + 1e-4, "window {window}: top speed {top}");
            assert!(v > 27.7, "window {window}: ends at {v}");
        }
        // Without it the same command overshoots (the case it exists for).
        let (mut v, mut a) = (25.0_f32, 0.0_f32);
        for _ in 0..20 {
            (v, a) = sumo_step(v, a, 2.0);
        }
        assert!(v > 27.78);
        // Braking requests pass unchanged; far below the limit so do accelerations.
        close(speed_limited_command(27.0, 0.5, -2.0, 27.78, 0.5, &P), -2.0);
        close(speed_limited_command(10.0, 0.0, 2.0, 27.78, 0.5, &P), 2.0);
        // Above the limit: brake back, within the vType's deceleration.
        close(speed_limited_command(30.0, 0.0, 0.0, 27.78, 0.5, &P), -4.0);
        // Headroom by hand: v 27, a 1 -> s 27.5; (27.78 - 27.5) / 0.5 = 0.56.
        close(speed_limited_command(27.0, 1.0, 2.0, 27.78, 0.5, &P), 0.56);
        // A bad horizon counts as one step: 0.28 / 0.1 = 2.8 -> requested 2.
        close(
            speed_limited_command(27.0, 1.0, 2.0, 27.78, f32::NAN, &P),
            2.0,
        );
        // So do an infinite and a zero one (v 27.5, a 0.2 -> s 27.6; 0.18 / 0.1 = 1.8).
        for bad in [f32::INFINITY, 0.0, -1.0] {
            close(speed_limited_command(27.5, 0.2, 2.0, 27.78, bad, &P), 1.8);
        }
    }

    #[test]
    fn jerk_limit() {
        let p = LongitudinalParams { max_jerk: 4.0, ..P };
        close(limit_jerk(0.0, 2.0, &p), 0.4);
        close(limit_jerk(1.0, -2.0, &p), 0.6);
        close(limit_jerk(1.0, 1.1, &p), 1.1);
        close(limit_jerk(0.0, 2.0, &P), 2.0);
        // No braking limit before the lag; the acceleration limit, the speed cap and a
        // speed of at least 0 apply (SUMO's).
        close(limit_command(0.0, -9.0, Some(20.0), 30.0, &P), -9.0);
        close(limit_command(0.0, 3.0, Some(20.0), 30.0, &P), 2.5);
        close(limit_command(0.0, 3.0, None, 30.0, &P), 2.5);
        close(limit_command(0.0, -9.0, None, 30.0, &P), -9.0);
        close(limit_command(0.0, 2.0, Some(29.9), 30.0, &P), 1.0);
        close(limit_command(0.0, -9.0, Some(0.5), 30.0, &P), -5.0);
        close(limit_command(0.0, 1.0, Some(31.0), 30.0, &P), -10.0);
        // The jerk limit comes first: 4 m/s³ over 0.1 s from 0 is 0.4, under every cap.
        close(limit_command(0.0, 3.0, Some(20.0), 30.0, &p), 0.4);
        // A zero jerk limit holds the acceleration; a negative one is no limit.
        let held = LongitudinalParams { max_jerk: 0.0, ..P };
        close(limit_jerk(1.0, 2.0, &held), 1.0);
        let none = LongitudinalParams {
            max_jerk: -1.0,
            ..P
        };
        close(limit_jerk(1.0, 2.0, &none), 2.0);
    }
}
