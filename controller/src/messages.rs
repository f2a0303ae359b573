//! The inputs of the [`crate::state_machine::Controller`]: timestamped messages from the
//! vehicle's own odometry, its perception sensors and V2V, plus the join commands of the
//! (external) planner that picks the target platoon (docs/MDP.md, Joiner and target
//! selection).
//!
//! Timestamps are milliseconds on the controller's clock (`u64`, so they never wrap).
//! Every vehicle state is validated on arrival ([`InputLimits`]); a bad one is rejected
//! with a [`MessageError`] naming the field, and the controller falls back for a tick.

use crate::perception::{Role, VehicleState};

/// Milliseconds on the controller's clock.
pub type Millis = u64;

/// The four roles the vehicle's own sensors report (the platoon roles come from V2V).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SensorRole {
    /// `pm`: the predecessor on the mixed lane.
    PredecessorMixed,
    /// `fm`: the follower on the mixed lane.
    FollowerMixed,
    /// `pp`: the vehicle directly ahead on the platoon lane.
    PredecessorPlatoon,
    /// `fp`: the vehicle directly behind on the platoon lane.
    FollowerPlatoon,
}

impl SensorRole {
    /// All sensor roles, in slot order.
    pub const ALL: [SensorRole; 4] = [
        SensorRole::PredecessorMixed,
        SensorRole::FollowerMixed,
        SensorRole::PredecessorPlatoon,
        SensorRole::FollowerPlatoon,
    ];

    /// The perception role.
    pub const fn role(self) -> Role {
        match self {
            SensorRole::PredecessorMixed => Role::PredecessorMixed,
            SensorRole::FollowerMixed => Role::FollowerMixed,
            SensorRole::PredecessorPlatoon => Role::PredecessorPlatoon,
            SensorRole::FollowerPlatoon => Role::FollowerPlatoon,
        }
    }

    /// Its index in the controller's sensor table.
    pub(crate) const fn index(self) -> usize {
        self as usize
    }
}

/// A platoon member's place, as its V2V beacon announces it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct PlatoonInfo {
    /// The platoon's id.
    pub platoon_id: u32,
    /// The member's position in the platoon, 0 = leader.
    pub index: u8,
    /// Number of members, >= 1.
    pub size: u8,
}

/// One input message.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Message {
    /// The vehicle's own state.
    EgoState {
        /// When it was measured.
        time_ms: Millis,
        /// Position, speed, acceleration and lane from the vehicle's own sensors.
        state: VehicleState,
    },
    /// What a sensor sees in one role; `None` = it sees nothing there (a fresh "empty").
    Sensor {
        /// When it was measured.
        time_ms: Millis,
        /// Which neighbour the object is (sensor fusion assigned it).
        role: SensorRole,
        /// The vehicle in that role, if any.
        state: Option<VehicleState>,
    },
    /// A V2V beacon of a platoon member.
    V2v {
        /// When it was sent.
        time_ms: Millis,
        /// The sender's id.
        vehicle_id: u32,
        /// The sender's state.
        state: VehicleState,
        /// The sender's platoon.
        platoon: PlatoonInfo,
    },
    /// The planner asks to join this platoon (accepted while cruising).
    JoinRequest {
        /// When it was issued.
        time_ms: Millis,
        /// The target platoon.
        platoon_id: u32,
    },
    /// The planner withdraws the join request (before the join completes).
    CancelJoin {
        /// When it was issued.
        time_ms: Millis,
    },
}

/// The field of a vehicle state that failed validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Field {
    /// Position.
    Position,
    /// Speed.
    Speed,
    /// Acceleration.
    Acceleration,
    /// Length.
    Length,
    /// Lane index.
    Lane,
}

impl Field {
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Position => "position",
            Field::Speed => "speed",
            Field::Acceleration => "acceleration",
            Field::Length => "length",
            Field::Lane => "lane",
        }
    }
}

/// Why a message was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum MessageError {
    /// A field is NaN or infinite.
    NonFinite(Field),
    /// A field is outside [`InputLimits`].
    OutOfRange(Field),
    /// Platoon info with size 0 or index >= size.
    InvalidPlatoonInfo,
    /// Older than what is already held for the same source (ignored, not a fault).
    Outdated,
    /// The V2V table is full of fresh entries.
    V2vTableFull,
    /// A join request while a join is already under way.
    JoinInProgress,
    /// Stamped further ahead of the controller's clock than the allowed skew.
    FromTheFuture,
}

impl Message {
    /// When the message's data was valid (every message carries its timestamp).
    pub fn time_ms(&self) -> Millis {
        match *self {
            Message::EgoState { time_ms, .. }
            | Message::Sensor { time_ms, .. }
            | Message::V2v { time_ms, .. }
            | Message::JoinRequest { time_ms, .. }
            | Message::CancelJoin { time_ms } => time_ms,
        }
    }
}

impl MessageError {
    /// True when the error means bad data (the controller then falls back for a tick).
    pub const fn is_fault(self) -> bool {
        !matches!(self, MessageError::Outdated | MessageError::JoinInProgress)
    }
}

impl core::fmt::Display for MessageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MessageError::NonFinite(field) => write!(f, "{} is not finite", field.name()),
            MessageError::OutOfRange(field) => write!(f, "{} is out of range", field.name()),
            MessageError::InvalidPlatoonInfo => write!(f, "platoon index/size inconsistent"),
            MessageError::Outdated => write!(f, "older than the data held"),
            MessageError::V2vTableFull => write!(f, "V2V table full"),
            MessageError::JoinInProgress => write!(f, "a join is already under way"),
            MessageError::FromTheFuture => write!(f, "timestamp ahead of the clock"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for MessageError {}

/// Plausibility limits for every received vehicle state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputLimits {
    /// Largest plausible speed, m/s (speeds must be in `0..=max_speed`).
    pub max_speed: f32,
    /// Largest plausible |acceleration|, m/s².
    pub max_abs_acceleration: f32,
    /// Largest plausible vehicle length, m (lengths must be in `(0, max_length]`).
    pub max_length: f32,
    /// Number of lanes (lane indices must be below it).
    pub lane_count: u8,
}

impl InputLimits {
    /// 70 m/s, 15 m/s², 30 m, 2 lanes.
    pub const DEFAULT: InputLimits = InputLimits {
        max_speed: 70.0,
        max_abs_acceleration: 15.0,
        max_length: 30.0,
        lane_count: 2,
    };

    /// Checks one vehicle state.
    pub fn check(&self, state: &VehicleState) -> Result<(), MessageError> {
        let fields = [
            (Field::Position, state.position),
            (Field::Speed, state.speed),
            (Field::Acceleration, state.acceleration),
            (Field::Length, state.length),
        ];
        for (field, value) in fields {
            if !value.is_finite() {
                return Err(MessageError::NonFinite(field));
            }
        }
        if !(state.speed >= 0.0 && state.speed <= self.max_speed) {
            return Err(MessageError::OutOfRange(Field::Speed));
        }
        if libm::fabsf(state.acceleration) > self.max_abs_acceleration
            || self.max_abs_acceleration.is_nan()
        {
            return Err(MessageError::OutOfRange(Field::Acceleration));
        }
        if !(state.length > 0.0 && state.length <= self.max_length) {
            return Err(MessageError::OutOfRange(Field::Length));
        }
        if state.lane >= self.lane_count {
            return Err(MessageError::OutOfRange(Field::Lane));
        }
        Ok(())
    }
}

impl Default for InputLimits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::fmt::Write as _;

    fn text(e: MessageError) -> heapless::String<64> {
        let mut out = heapless::String::new();
        write!(out, "{e}").unwrap();
        out
    }

    #[test]
    fn errors_name_the_field_and_the_problem() {
        let cases = [
            (
                MessageError::NonFinite(Field::Position),
                "position is not finite",
            ),
            (
                MessageError::NonFinite(Field::Acceleration),
                "acceleration is not finite",
            ),
            (
                MessageError::OutOfRange(Field::Speed),
                "speed is out of range",
            ),
            (
                MessageError::OutOfRange(Field::Length),
                "length is out of range",
            ),
            (
                MessageError::OutOfRange(Field::Lane),
                "lane is out of range",
            ),
            (
                MessageError::InvalidPlatoonInfo,
                "platoon index/size inconsistent",
            ),
            (MessageError::Outdated, "older than the data held"),
            (MessageError::V2vTableFull, "V2V table full"),
            (MessageError::JoinInProgress, "a join is already under way"),
            (MessageError::FromTheFuture, "timestamp ahead of the clock"),
        ];
        for (error, expected) in cases {
            assert_eq!(text(error), expected);
        }
    }

    /// Each limit at its edge passes and just past it fails, naming the field.
    #[test]
    fn plausibility_limits_at_their_edges() {
        let limits = InputLimits::DEFAULT;
        let ok = VehicleState::car(100.0, 20.0, 1);
        assert_eq!(limits.check(&ok), Ok(()));
        let with = |edit: fn(&mut VehicleState)| {
            let mut v = ok;
            edit(&mut v);
            limits.check(&v)
        };
        let out = |field| Err(MessageError::OutOfRange(field));
        assert_eq!(with(|v| v.speed = 0.0), Ok(()));
        assert_eq!(with(|v| v.speed = 70.0), Ok(()));
        assert_eq!(with(|v| v.speed = 70.1), out(Field::Speed));
        assert_eq!(with(|v| v.speed = -0.1), out(Field::Speed));
        assert_eq!(with(|v| v.acceleration = 15.0), Ok(()));
        assert_eq!(with(|v| v.acceleration = -15.0), Ok(()));
        assert_eq!(with(|v| v.acceleration = 15.1), out(Field::Acceleration));
        assert_eq!(with(|v| v.acceleration = -20.0), out(Field::Acceleration));
        assert_eq!(with(|v| v.length = 30.0), Ok(()));
        assert_eq!(with(|v| v.length = 30.1), out(Field::Length));
        assert_eq!(with(|v| v.length = 0.0), out(Field::Length));
        assert_eq!(with(|v| v.length = -1.0), out(Field::Length));
        assert_eq!(with(|v| v.lane = 2), out(Field::Lane));
        assert_eq!(
            with(|v| v.position = f32::NAN),
            Err(MessageError::NonFinite(Field::Position))
        );
        // A limit that is NaN accepts nothing.
        let broken = InputLimits {
            max_abs_acceleration: f32::NAN,
            ..limits
        };
        assert_eq!(broken.check(&ok), out(Field::Acceleration));
    }
}
