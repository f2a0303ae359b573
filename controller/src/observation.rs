//! The 15-value observation of the policy: the one definition that training, simulation
//! and firmware all use (docs/MDP.md, Roles and the observation).
//!
//! Order: `v_e, v_pm, v_fm, v_pp, v_fp, v_target, v_lf, d_pm, d_fm, d_pp, d_fp, d_target,
//! d_int, l_e, l_p`, written once, as [`Feature::ALL`]: every index and name of a feature
//! comes from [`Feature`].
//!
//! - Distances are head distances (front bumper to front bumper), absolute, except
//!   `d_target` (signed: target position minus joiner position, negative when the
//!   target is behind) and `d_int` (absolute distance from the rear of the target to the
//!   front of `lf`).
//! - A missing vehicle contributes its lane's speed limit and the communication radius R.
//!   A vehicle whose head distance to the joiner exceeds R counts as missing (it is out
//!   of V2V range), so a simulator that sees farther gives the same vector as the car.
//!   `d_int` is R when the target or `lf` is missing.
//! - `l_e` and `l_p` are the lane indices of the joiner and of the platoon lane.

use crate::perception::{Perception, RoadConfig, Role, VehicleState};

/// Length of the observation vector.
pub const OBSERVATION_LEN: usize = 15;

/// One value of the observation; its discriminant is its index in the vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum Feature {
    /// `v_e`: the joiner's speed, m/s.
    SpeedEgo = 0,
    /// `v_pm`: speed of the predecessor on the mixed lane, m/s.
    SpeedPm,
    /// `v_fm`: speed of the follower on the mixed lane, m/s.
    SpeedFm,
    /// `v_pp`: speed of the predecessor on the platoon lane, m/s.
    SpeedPp,
    /// `v_fp`: speed of the follower on the platoon lane, m/s.
    SpeedFp,
    /// `v_target`: speed of the target (the platoon's last member), m/s.
    SpeedTarget,
    /// `v_lf`: speed of `lf`, the vehicle behind the target, m/s.
    SpeedLf,
    /// `d_pm`: head distance to the mixed-lane predecessor, m.
    DistancePm,
    /// `d_fm`: head distance to the mixed-lane follower, m.
    DistanceFm,
    /// `d_pp`: head distance to the platoon-lane predecessor, m.
    DistancePp,
    /// `d_fp`: head distance to the platoon-lane follower, m.
    DistanceFp,
    /// `d_target`: target position minus joiner position (signed), m.
    DistanceTarget,
    /// `d_int`: from the rear of the target to the front of `lf`, m.
    DistanceInterval,
    /// `l_e`: the joiner's lane index.
    LaneEgo,
    /// `l_p`: the platoon lane's index.
    LanePlatoon,
}

impl Feature {
    /// Every feature, in vector order (`ALL[i].index() == i`).
    pub const ALL: [Feature; OBSERVATION_LEN] = [
        Feature::SpeedEgo,
        Feature::SpeedPm,
        Feature::SpeedFm,
        Feature::SpeedPp,
        Feature::SpeedFp,
        Feature::SpeedTarget,
        Feature::SpeedLf,
        Feature::DistancePm,
        Feature::DistanceFm,
        Feature::DistancePp,
        Feature::DistanceFp,
        Feature::DistanceTarget,
        Feature::DistanceInterval,
        Feature::LaneEgo,
        Feature::LanePlatoon,
    ];

    /// Its index in the observation vector.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Its short name (`v_e`, `d_int`, ...), for logs and CSV headers.
    pub const fn name(self) -> &'static str {
        match self {
            Feature::SpeedEgo => "v_e",
            Feature::SpeedPm => "v_pm",
            Feature::SpeedFm => "v_fm",
            Feature::SpeedPp => "v_pp",
            Feature::SpeedFp => "v_fp",
            Feature::SpeedTarget => "v_target",
            Feature::SpeedLf => "v_lf",
            Feature::DistancePm => "d_pm",
            Feature::DistanceFm => "d_fm",
            Feature::DistancePp => "d_pp",
            Feature::DistanceFp => "d_fp",
            Feature::DistanceTarget => "d_target",
            Feature::DistanceInterval => "d_int",
            Feature::LaneEgo => "l_e",
            Feature::LanePlatoon => "l_p",
        }
    }

    /// The least and the greatest value this feature takes on `road` ([`observe`]'s
    /// rules; the bounds of a Gymnasium `Box`): speeds from 0 with no upper bound
    /// (drivers keep their own desired speeds, above a lane's limit too); head distances
    /// 0 to R (R for a missing vehicle); `d_target` -R to R; `d_int` from 0, unbounded
    /// above (two vehicles up to R on either side of the joiner, plus a length); lanes
    /// between the road's two lane indices.
    pub fn range(self, road: &RoadConfig) -> (f32, f32) {
        let r = road.comm_radius;
        let lanes = (
            f32::from(road.mixed_lane.min(road.platoon_lane)),
            f32::from(road.mixed_lane.max(road.platoon_lane)),
        );
        match self {
            Feature::SpeedEgo
            | Feature::SpeedPm
            | Feature::SpeedFm
            | Feature::SpeedPp
            | Feature::SpeedFp
            | Feature::SpeedTarget
            | Feature::SpeedLf
            | Feature::DistanceInterval => (0.0, f32::INFINITY),
            Feature::DistancePm
            | Feature::DistanceFm
            | Feature::DistancePp
            | Feature::DistanceFp => (0.0, r),
            Feature::DistanceTarget => (-r, r),
            Feature::LaneEgo | Feature::LanePlatoon => lanes,
        }
    }
}

/// The observation vector.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation(pub [f32; OBSERVATION_LEN]);

impl Observation {
    /// The values in vector order.
    pub fn as_array(&self) -> &[f32; OBSERVATION_LEN] {
        &self.0
    }

    /// The value of one feature.
    pub fn get(&self, feature: Feature) -> f32 {
        // The discriminants are 0..OBSERVATION_LEN, so this is never the fallback.
        self.0.get(feature.index()).copied().unwrap_or(f32::NAN)
    }
}

/// Why no observation could be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ObservationError {
    /// A field of the joiner (`None`) or of the vehicle in a role is NaN or infinite.
    NonFinite(Option<Role>),
    /// The road configuration has a non-finite or non-positive speed limit or radius.
    InvalidRoad,
}

impl core::fmt::Display for ObservationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ObservationError::NonFinite(None) => write!(f, "joiner state is not finite"),
            ObservationError::NonFinite(Some(role)) => {
                write!(f, "state of vehicle `{}` is not finite", role.short_name())
            }
            ObservationError::InvalidRoad => {
                write!(
                    f,
                    "road config needs finite, positive speed limits and radius"
                )
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ObservationError {}

/// Builds the observation from a perception (see the module docs for the exact rules).
pub fn observe(
    perception: &Perception,
    road: &RoadConfig,
) -> Result<Observation, ObservationError> {
    let valid = |x: f32| x.is_finite() && x > 0.0;
    if !(valid(road.mixed_speed_limit)
        && valid(road.platoon_speed_limit)
        && valid(road.comm_radius))
    {
        return Err(ObservationError::InvalidRoad);
    }
    perception
        .check_finite()
        .map_err(ObservationError::NonFinite)?;

    let ego = &perception.ego;
    let radius = road.comm_radius;
    // A role is perceived only within R (head distance) of the joiner.
    let in_range = |role: Role| -> Option<&VehicleState> {
        perception
            .get(role)
            .filter(|v| libm::fabsf(v.position - ego.position) <= radius)
    };
    let speed = |role: Role| in_range(role).map_or(road.speed_limit_for(role), |v| v.speed);
    let distance =
        |role: Role| in_range(role).map_or(radius, |v| libm::fabsf(v.position - ego.position));

    let target = in_range(Role::Target);
    let following_leader = in_range(Role::FollowingLeader);
    let d_target = target.map_or(radius, |t| t.position - ego.position);
    let d_int = match (target, following_leader) {
        (Some(t), Some(lf)) => libm::fabsf(t.rear() - lf.position),
        _ => radius,
    };

    Ok(Observation(Feature::ALL.map(|feature| match feature {
        Feature::SpeedEgo => ego.speed,
        Feature::SpeedPm => speed(Role::PredecessorMixed),
        Feature::SpeedFm => speed(Role::FollowerMixed),
        Feature::SpeedPp => speed(Role::PredecessorPlatoon),
        Feature::SpeedFp => speed(Role::FollowerPlatoon),
        Feature::SpeedTarget => speed(Role::Target),
        Feature::SpeedLf => speed(Role::FollowingLeader),
        Feature::DistancePm => distance(Role::PredecessorMixed),
        Feature::DistanceFm => distance(Role::FollowerMixed),
        Feature::DistancePp => distance(Role::PredecessorPlatoon),
        Feature::DistanceFp => distance(Role::FollowerPlatoon),
        Feature::DistanceTarget => d_target,
        Feature::DistanceInterval => d_int,
        Feature::LaneEgo => f32::from(ego.lane),
        Feature::LanePlatoon => f32::from(road.platoon_lane),
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each error says what is wrong, and with which vehicle.
    #[test]
    fn errors_say_what_is_wrong() {
        use core::fmt::Write as _;
        let text = |e: ObservationError| {
            let mut out = heapless::String::<128>::new();
            write!(out, "{e}").unwrap();
            out
        };
        assert_eq!(
            text(ObservationError::NonFinite(None)),
            "joiner state is not finite"
        );
        assert_eq!(
            text(ObservationError::NonFinite(Some(Role::FollowerPlatoon))),
            "state of vehicle `fp` is not finite"
        );
        assert!(text(ObservationError::InvalidRoad).contains("speed limits and radius"));
    }

    #[test]
    fn features_are_in_vector_order_with_distinct_names() {
        for (i, feature) in Feature::ALL.iter().enumerate() {
            assert_eq!(feature.index(), i);
            let o = Observation(core::array::from_fn(|j| j as f32));
            assert_eq!(o.get(*feature), i as f32);
            for other in &Feature::ALL[..i] {
                assert_ne!(feature.name(), other.name());
            }
        }
        assert_eq!(Feature::ALL[0].name(), "v_e");
        assert_eq!(Feature::ALL[12].name(), "d_int");
        assert_eq!(Feature::ALL[14].name(), "l_p");
    }

    #[test]
    fn joiner_alone_gets_limits_and_radius() {
        let p = Perception::alone(VehicleState::car(1000.0, 25.0, 0));
        let o = observe(&p, &RoadConfig::DEFAULT).unwrap();
        let lm = (100.0f64 / 3.6) as f32;
        let lp = (120.0f64 / 3.6) as f32;
        assert_eq!(
            o.0,
            [25.0, lm, lm, lp, lp, lp, lp, 200.0, 200.0, 200.0, 200.0, 200.0, 200.0, 0.0, 1.0]
        );
    }

    #[test]
    fn full_scene_by_hand() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 25.0, 0));
        p.predecessor_mixed = Some(VehicleState::car(1030.0, 24.0, 0));
        p.follower_mixed = Some(VehicleState::car(980.0, 26.0, 0));
        p.predecessor_platoon = Some(VehicleState::car(1012.0, 33.0, 1));
        p.follower_platoon = Some(VehicleState::car(960.0, 32.0, 1));
        p.target = Some(VehicleState::car(990.0, 31.0, 1)); // behind the joiner: d_target < 0
        p.following_leader = Some(VehicleState::car(950.0, 30.0, 1));
        let o = observe(&p, &RoadConfig::DEFAULT).unwrap();
        // d_int = |(990 - 4) - 950| = 36
        assert_eq!(
            o.0,
            [
                25.0, 24.0, 26.0, 33.0, 32.0, 31.0, 30.0, 30.0, 20.0, 12.0, 40.0, -10.0, 36.0, 0.0,
                1.0
            ]
        );
    }

    #[test]
    fn vehicles_beyond_radius_count_as_missing() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 25.0, 0));
        p.predecessor_mixed = Some(VehicleState::car(1200.5, 10.0, 0));
        p.target = Some(VehicleState::car(1150.0, 31.0, 1));
        p.following_leader = Some(VehicleState::car(790.0, 30.0, 1)); // 210 m behind: missing
        let o = observe(&p, &RoadConfig::DEFAULT).unwrap();
        assert_eq!(o.0[1], (100.0f64 / 3.6) as f32);
        assert_eq!(o.0[7], 200.0);
        assert_eq!(o.0[11], 150.0);
        assert_eq!(o.0[6], (120.0f64 / 3.6) as f32);
        assert_eq!(
            o.0[12], 200.0,
            "d_int falls back to R when lf is out of range"
        );
    }

    #[test]
    fn non_finite_input_names_the_role() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 25.0, 0));
        p.follower_platoon = Some(VehicleState::car(f32::NAN, 25.0, 1));
        assert_eq!(
            observe(&p, &RoadConfig::DEFAULT),
            Err(ObservationError::NonFinite(Some(Role::FollowerPlatoon)))
        );
        p.ego.speed = f32::INFINITY;
        assert_eq!(
            observe(&p, &RoadConfig::DEFAULT),
            Err(ObservationError::NonFinite(None))
        );
        let road = RoadConfig {
            comm_radius: 0.0,
            ..RoadConfig::DEFAULT
        };
        assert_eq!(
            observe(&Perception::default(), &road),
            Err(ObservationError::InvalidRoad)
        );
    }
}
