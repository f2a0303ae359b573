//! What the joiner knows: its own state and the vehicles around it, by role.
//!
//! Positions are longitudinal coordinates of the **front bumper** along the road (SUMO's
//! lane position on a straight road), so the head distance of two vehicles is the
//! difference of their positions whatever lane each is on.

/// One vehicle's kinematic state as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct VehicleState {
    /// Front-bumper position along the road, m.
    pub position: f32,
    /// Speed, m/s.
    pub speed: f32,
    /// Acceleration, m/s² (needed by CACC for the front vehicle and the leader).
    pub acceleration: f32,
    /// Vehicle length, m.
    pub length: f32,
    /// Lane index (0 = outer/mixed lane).
    pub lane: u8,
}

impl VehicleState {
    /// Length of the vehicles, HDVs and CAVs (docs/MDP.md, Road and traffic), m.
    pub const CAR_LENGTH: f32 = 4.0;

    /// A 4 m car ([`Self::CAR_LENGTH`]) at `position` with `speed` on `lane`, not
    /// accelerating: the usual vehicle of scenes built by hand.
    pub const fn car(position: f32, speed: f32, lane: u8) -> Self {
        VehicleState {
            position,
            speed,
            acceleration: 0.0,
            length: Self::CAR_LENGTH,
            lane,
        }
    }

    /// Position of the rear bumper, m.
    pub fn rear(&self) -> f32 {
        self.position - self.length
    }

    /// True when every field is a finite number.
    pub fn is_finite(&self) -> bool {
        self.position.is_finite()
            && self.speed.is_finite()
            && self.acceleration.is_finite()
            && self.length.is_finite()
    }
}

/// The roles of the surrounding vehicles (docs/MDP.md, Roles and the observation;
/// `TargetLeader` is the paper's `V_lt`, used by CACC after the join).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Role {
    /// `pm`: the joiner's predecessor on the mixed lane.
    PredecessorMixed,
    /// `fm`: the joiner's follower on the mixed lane.
    FollowerMixed,
    /// `pp`: the vehicle directly ahead of the joiner's position on the platoon lane.
    PredecessorPlatoon,
    /// `fp`: the vehicle directly behind the joiner's position on the platoon lane.
    FollowerPlatoon,
    /// `target`: the last member of the target platoon.
    Target,
    /// `lt`: the leader of the target platoon.
    TargetLeader,
    /// `lf`: the leader of the platoon that follows the target platoon.
    FollowingLeader,
}

impl Role {
    /// All roles, in a fixed order.
    pub const ALL: [Role; 7] = [
        Role::PredecessorMixed,
        Role::FollowerMixed,
        Role::PredecessorPlatoon,
        Role::FollowerPlatoon,
        Role::Target,
        Role::TargetLeader,
        Role::FollowingLeader,
    ];

    /// Short name as used in the paper and in logs (`pm`, `fm`, `pp`, `fp`, `target`, `lt`, `lf`).
    pub const fn short_name(self) -> &'static str {
        match self {
            Role::PredecessorMixed => "pm",
            Role::FollowerMixed => "fm",
            Role::PredecessorPlatoon => "pp",
            Role::FollowerPlatoon => "fp",
            Role::Target => "target",
            Role::TargetLeader => "lt",
            Role::FollowingLeader => "lf",
        }
    }

    /// True when the role is a vehicle on the platoon lane.
    pub const fn on_platoon_lane(self) -> bool {
        !matches!(self, Role::PredecessorMixed | Role::FollowerMixed)
    }
}

/// Road facts the observation needs (defaults: docs/MDP.md, Road and traffic).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoadConfig {
    /// Index of the mixed lane (HDVs and CAVs).
    pub mixed_lane: u8,
    /// Index of the platoon lane (CAVs only).
    pub platoon_lane: u8,
    /// Speed limit of the mixed lane, m/s; stands in for a missing mixed-lane vehicle.
    pub mixed_speed_limit: f32,
    /// Speed limit of the platoon lane, m/s; stands in for a missing platoon-lane vehicle.
    pub platoon_speed_limit: f32,
    /// Communication radius R, m: vehicles farther than this (head distance) are not
    /// perceived, and R stands in for a missing vehicle's distance.
    pub comm_radius: f32,
}

impl RoadConfig {
    /// docs/MDP.md, Road and traffic: lane 0 mixed at 100 km/h, lane 1 platoon at 120 km/h,
    /// R = 200 m.
    pub const DEFAULT: RoadConfig = RoadConfig {
        mixed_lane: 0,
        platoon_lane: 1,
        // In f64 and then rounded once, as the scenario's (f64) speeds reach the world: a
        // division in f32 would give 33.333336 for the platoon lane, not 33.333332.
        mixed_speed_limit: (100.0f64 / 3.6) as f32,
        platoon_speed_limit: (120.0f64 / 3.6) as f32,
        comm_radius: 200.0,
    };

    /// The speed limit of the lane a role's vehicle drives on.
    pub fn speed_limit_for(&self, role: Role) -> f32 {
        if role.on_platoon_lane() {
            self.platoon_speed_limit
        } else {
            self.mixed_speed_limit
        }
    }
}

impl Default for RoadConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The joiner and the seven roles around it; a role is `None` when no such vehicle is
/// known (none exists, or it is out of range, or its data went stale).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Perception {
    /// The joiner itself.
    pub ego: VehicleState,
    /// `pm`.
    pub predecessor_mixed: Option<VehicleState>,
    /// `fm`.
    pub follower_mixed: Option<VehicleState>,
    /// `pp`.
    pub predecessor_platoon: Option<VehicleState>,
    /// `fp`.
    pub follower_platoon: Option<VehicleState>,
    /// `target`: the last member of the target platoon.
    pub target: Option<VehicleState>,
    /// `lt`: the leader of the target platoon.
    pub target_leader: Option<VehicleState>,
    /// `lf`: the leader of the platoon following the target platoon.
    pub following_leader: Option<VehicleState>,
}

impl Perception {
    /// A perception of the joiner alone (every role missing).
    pub const fn alone(ego: VehicleState) -> Self {
        Perception {
            ego,
            predecessor_mixed: None,
            follower_mixed: None,
            predecessor_platoon: None,
            follower_platoon: None,
            target: None,
            target_leader: None,
            following_leader: None,
        }
    }

    /// The vehicle in `role`, if known.
    pub fn get(&self, role: Role) -> Option<&VehicleState> {
        self.field(role).as_ref()
    }

    /// Sets (or clears, with `None`) the vehicle in `role`.
    pub fn set(&mut self, role: Role, vehicle: Option<VehicleState>) {
        *self.field_mut(role) = vehicle;
    }

    fn field(&self, role: Role) -> &Option<VehicleState> {
        match role {
            Role::PredecessorMixed => &self.predecessor_mixed,
            Role::FollowerMixed => &self.follower_mixed,
            Role::PredecessorPlatoon => &self.predecessor_platoon,
            Role::FollowerPlatoon => &self.follower_platoon,
            Role::Target => &self.target,
            Role::TargetLeader => &self.target_leader,
            Role::FollowingLeader => &self.following_leader,
        }
    }

    fn field_mut(&mut self, role: Role) -> &mut Option<VehicleState> {
        match role {
            Role::PredecessorMixed => &mut self.predecessor_mixed,
            Role::FollowerMixed => &mut self.follower_mixed,
            Role::PredecessorPlatoon => &mut self.predecessor_platoon,
            Role::FollowerPlatoon => &mut self.follower_platoon,
            Role::Target => &mut self.target,
            Role::TargetLeader => &mut self.target_leader,
            Role::FollowingLeader => &mut self.following_leader,
        }
    }

    /// The first role (in [`Role::ALL`] order) whose vehicle has a non-finite field,
    /// `None` for the ego vehicle itself; `Ok` when everything is finite.
    pub fn check_finite(&self) -> Result<(), Option<Role>> {
        if !self.ego.is_finite() {
            return Err(None);
        }
        for role in Role::ALL {
            if let Some(v) = self.get(role) {
                if !v.is_finite() {
                    return Err(Some(role));
                }
            }
        }
        Ok(())
    }
}
