//! The controller's messages and commands as frames of the DBC, both ways.
//!
//! The bridge encodes what the car's sensors, radio and planner deliver
//! ([`encode_message`]) and the ECU decodes it ([`decode_input`]); the ECU encodes its
//! command and status ([`encode_command`]) and the bridge decodes them
//! ([`decode_command`], [`decode_status`]). Frames carry no timestamps: every input of a
//! step is stamped with the step's [`Input::Clock`] (docs/CAN.md).
//!
//! Physical values go through the DBC's factor and offset: encoding truncates towards
//! the signal's minimum (the generated setters' rounding), so a decoded value is up to one
//! step of resolution below the sent one. Values outside a signal's range, and NaN or
//! infinite ones, are refused with [`EncodeError`] before anything is sent.

use controller::messages::Millis;
use controller::{Command, Message, PlatoonInfo, SensorRole, VehicleState};

use crate::e2e::{Counter, Protected};
use crate::frame::{Frame, MAX_LEN};
use embedded_can::{Id, StandardId};

use crate::frames::{self, CanError, ControlCommandLaneChange, JoinCommandRequest, Messages};

/// Why a message could not be put into a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// A value is NaN or infinite.
    NotFinite(&'static str),
    /// A value is outside its signal's range in the DBC.
    OutOfRange(&'static str),
    /// The generated codec refused an all-zero payload of the message's own size (a
    /// codec defect; the tests build every message this way).
    Blank(&'static str),
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::NotFinite(what) => write!(f, "{what} is not finite"),
            EncodeError::OutOfRange(what) => write!(f, "{what} is outside its DBC range"),
            EncodeError::Blank(message) => write!(f, "the codec refused a blank {message}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for EncodeError {}

/// Why a frame is not an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// Not a frame this side receives.
    NotAnInput(u16),
    /// The payload length is not the message's.
    WrongLength(u16),
    /// A value-table signal holds a value the DBC does not define.
    Undefined(&'static str),
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DecodeError::NotAnInput(id) => write!(f, "frame {id:#05x} is not received here"),
            DecodeError::WrongLength(id) => write!(f, "frame {id:#05x} has the wrong length"),
            DecodeError::Undefined(what) => {
                write!(f, "{what} holds a value the DBC does not define")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DecodeError {}

/// What the planner asks for, as the `JoinCommand` frame carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JoinRequest {
    /// No join.
    None,
    /// Join this platoon.
    Join(u32),
    /// Cancel the join under way.
    Cancel,
}

/// The planner's assignment: what it asks for and its number (a new number is a new
/// request).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JoinAssignment {
    /// The request.
    pub request: JoinRequest,
    /// The planner's number for it.
    pub number: u8,
}

/// One decoded input frame, not yet stamped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// The step's clock: stamp the step's inputs with it, then tick.
    Clock {
        /// The simulation time, ms.
        time_ms: u32,
    },
    /// The vehicle's own state.
    Ego(VehicleState),
    /// A sensor role's object (`None`: nothing there).
    Sensor(SensorRole, Option<VehicleState>),
    /// A platoon member's beacon.
    V2v {
        /// The sender's id.
        vehicle_id: u32,
        /// Its state.
        state: VehicleState,
        /// Its platoon and place.
        platoon: PlatoonInfo,
    },
    /// The planner's assignment.
    Join(JoinAssignment),
}

impl Input {
    /// The controller message for a sensor, radio or odometry input stamped `time_ms`
    /// (`None` for the clock and the planner's assignment, which are not messages).
    pub fn into_message(self, time_ms: Millis) -> Option<Message> {
        match self {
            Input::Ego(state) => Some(Message::EgoState { time_ms, state }),
            Input::Sensor(role, state) => Some(Message::Sensor {
                time_ms,
                role,
                state,
            }),
            Input::V2v {
                vehicle_id,
                state,
                platoon,
            } => Some(Message::V2v {
                time_ms,
                vehicle_id,
                state,
                platoon,
            }),
            Input::Clock { .. } | Input::Join(_) => None,
        }
    }
}

/// The vehicle-state signals every state frame shares (`Lane`, `Length`, `Position`,
/// `Speed`, `Acceleration`).
trait StateSignals: Protected {
    fn set_state(&mut self, state: &VehicleState) -> Result<(), EncodeError>;
    fn state(&self) -> VehicleState;
}

macro_rules! state_signals {
    ($($message:ident),*) => {$(
        impl StateSignals for frames::$message {
            fn set_state(&mut self, s: &VehicleState) -> Result<(), EncodeError> {
                for (what, v) in [
                    ("position", s.position),
                    ("speed", s.speed),
                    ("acceleration", s.acceleration),
                    ("length", s.length),
                ] {
                    if !v.is_finite() {
                        return Err(EncodeError::NotFinite(what));
                    }
                }
                self.set_lane(s.lane).map_err(|_| EncodeError::OutOfRange("lane"))?;
                self.set_length(s.length).map_err(|_| EncodeError::OutOfRange("length"))?;
                self.set_position(s.position)
                    .map_err(|_| EncodeError::OutOfRange("position"))?;
                self.set_speed(s.speed).map_err(|_| EncodeError::OutOfRange("speed"))?;
                self.set_acceleration(s.acceleration)
                    .map_err(|_| EncodeError::OutOfRange("acceleration"))
            }
            fn state(&self) -> VehicleState {
                VehicleState {
                    position: self.position(),
                    speed: self.speed(),
                    acceleration: self.acceleration(),
                    length: self.length(),
                    lane: self.lane(),
                }
            }
        }
    )*};
}

state_signals!(EgoState, ObjectPm, ObjectFm, ObjectPp, ObjectFp, V2vBeacon);

/// A message with every bit 0, to set signals on.
fn blank<M>() -> Result<M, EncodeError>
where
    M: Protected + for<'a> TryFrom<&'a [u8]>,
{
    const ZEROS: [u8; MAX_LEN] = [0; MAX_LEN];
    ZEROS
        .get(..M::SIZE)
        .and_then(|zeros| M::try_from(zeros).ok())
        .ok_or(EncodeError::Blank(M::NAME))
}

fn finish<M: Protected>(mut message: M, counter: Counter) -> Result<Frame, EncodeError> {
    message.protect(counter);
    Frame::of(M::ID, message.payload()).map_err(|_| EncodeError::Blank(M::NAME))
}

fn state_frame<M>(state: &VehicleState, counter: Counter) -> Result<Frame, EncodeError>
where
    M: StateSignals + for<'a> TryFrom<&'a [u8]>,
{
    let mut m = blank::<M>()?;
    m.set_state(state)?;
    finish(m, counter)
}

/// The CAN id a message goes out on.
pub const fn message_id(message: &Message) -> StandardId {
    match message {
        Message::EgoState { .. } => <frames::EgoState as Protected>::ID,
        Message::Sensor { role, .. } => sensor_id(*role),
        Message::V2v { .. } => <frames::V2vBeacon as Protected>::ID,
        Message::JoinRequest { .. } | Message::CancelJoin { .. } => {
            <frames::JoinCommand as Protected>::ID
        }
    }
}

const fn sensor_id(role: SensorRole) -> StandardId {
    match role {
        SensorRole::PredecessorMixed => <frames::ObjectPm as Protected>::ID,
        SensorRole::FollowerMixed => <frames::ObjectFm as Protected>::ID,
        SensorRole::PredecessorPlatoon => <frames::ObjectPp as Protected>::ID,
        SensorRole::FollowerPlatoon => <frames::ObjectFp as Protected>::ID,
    }
}

/// The frame of an odometry, sensor or V2V message, with alive counter `counter`; `None`
/// for the planner's messages, which go out as [`encode_join`].
pub fn encode_message(message: &Message, counter: Counter) -> Option<Result<Frame, EncodeError>> {
    Some(match message {
        Message::EgoState { state, .. } => state_frame::<frames::EgoState>(state, counter),
        Message::Sensor { role, state, .. } => {
            // No object: every signal 0, so Length 0.
            let none = VehicleState {
                position: 0.0,
                speed: 0.0,
                acceleration: 0.0,
                length: 0.0,
                lane: 0,
            };
            let state = state.as_ref().unwrap_or(&none);
            match role {
                SensorRole::PredecessorMixed => state_frame::<frames::ObjectPm>(state, counter),
                SensorRole::FollowerMixed => state_frame::<frames::ObjectFm>(state, counter),
                SensorRole::PredecessorPlatoon => state_frame::<frames::ObjectPp>(state, counter),
                SensorRole::FollowerPlatoon => state_frame::<frames::ObjectFp>(state, counter),
            }
        }
        Message::V2v {
            vehicle_id,
            state,
            platoon,
            ..
        } => encode_beacon(*vehicle_id, state, platoon, counter),
        Message::JoinRequest { .. } | Message::CancelJoin { .. } => return None,
    })
}

fn encode_beacon(
    vehicle_id: u32,
    state: &VehicleState,
    platoon: &PlatoonInfo,
    counter: Counter,
) -> Result<Frame, EncodeError> {
    let mut m = blank::<frames::V2vBeacon>()?;
    m.set_state(state)?;
    let id16 = |what, v: u32| u16::try_from(v).map_err(|_| EncodeError::OutOfRange(what));
    m.set_vehicle_id(id16("vehicle id", vehicle_id)?)
        .map_err(|_| EncodeError::OutOfRange("vehicle id"))?;
    m.set_platoon_id(id16("platoon id", platoon.platoon_id)?)
        .map_err(|_| EncodeError::OutOfRange("platoon id"))?;
    m.set_member_index(platoon.index)
        .map_err(|_| EncodeError::OutOfRange("member index"))?;
    m.set_platoon_size(platoon.size)
        .map_err(|_| EncodeError::OutOfRange("platoon size"))?;
    finish(m, counter)
}

/// The planner's assignment as a `JoinCommand` frame.
pub fn encode_join(assignment: &JoinAssignment, counter: Counter) -> Result<Frame, EncodeError> {
    let mut m = blank::<frames::JoinCommand>()?;
    let (request, platoon) = match assignment.request {
        JoinRequest::None => (JoinCommandRequest::None, 0),
        JoinRequest::Join(p) => (JoinCommandRequest::Join, p),
        JoinRequest::Cancel => (JoinCommandRequest::Cancel, 0),
    };
    m.set_request(request)
        .map_err(|_| EncodeError::OutOfRange("request"))?;
    let platoon = u16::try_from(platoon).map_err(|_| EncodeError::OutOfRange("platoon id"))?;
    m.set_platoon_id(platoon)
        .map_err(|_| EncodeError::OutOfRange("platoon id"))?;
    m.set_assignment(assignment.number)
        .map_err(|_| EncodeError::OutOfRange("assignment"))?;
    finish(m, counter)
}

/// The simulation clock frame.
pub fn encode_clock(time_ms: u32, counter: Counter) -> Result<Frame, EncodeError> {
    let mut m = blank::<frames::SimClock>()?;
    m.set_time_ms(time_ms)
        .map_err(|_| EncodeError::OutOfRange("time"))?;
    finish(m, counter)
}

/// Decodes an input frame the ECU receives (after its receive checks passed).
pub fn decode_input(frame: &Frame) -> Result<Input, DecodeError> {
    let raw_id = frame.raw_id();
    let sensor =
        |role, state: VehicleState| Input::Sensor(role, (state.length > 0.0).then_some(state));
    let message = Messages::from_can_message(Id::Standard(frame.id()), frame.data()).map_err(
        |e| match e {
            CanError::UnknownMessageId(_) => DecodeError::NotAnInput(raw_id),
            _ => DecodeError::WrongLength(raw_id),
        },
    )?;
    Ok(match message {
        Messages::SimClock(m) => Input::Clock {
            time_ms: m.time_ms(),
        },
        Messages::EgoState(m) => Input::Ego(m.state()),
        Messages::ObjectPm(m) => sensor(SensorRole::PredecessorMixed, m.state()),
        Messages::ObjectFm(m) => sensor(SensorRole::FollowerMixed, m.state()),
        Messages::ObjectPp(m) => sensor(SensorRole::PredecessorPlatoon, m.state()),
        Messages::ObjectFp(m) => sensor(SensorRole::FollowerPlatoon, m.state()),
        Messages::V2vBeacon(m) => Input::V2v {
            vehicle_id: u32::from(m.vehicle_id()),
            state: m.state(),
            platoon: PlatoonInfo {
                platoon_id: u32::from(m.platoon_id()),
                index: m.member_index(),
                size: m.platoon_size(),
            },
        },
        Messages::JoinCommand(m) => {
            let request = match m.request() {
                JoinCommandRequest::None => JoinRequest::None,
                JoinCommandRequest::Join => JoinRequest::Join(u32::from(m.platoon_id())),
                JoinCommandRequest::Cancel => JoinRequest::Cancel,
                JoinCommandRequest::_Other(_) => return Err(DecodeError::Undefined("request")),
            };
            Input::Join(JoinAssignment {
                request,
                number: m.assignment(),
            })
        }
        Messages::ControlCommand(_) | Messages::ControllerStatus(_) => {
            return Err(DecodeError::NotAnInput(raw_id))
        }
    })
}

/// What the car's actuators carry out: the `ControlCommand` frame's content.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CarCommand {
    /// Acceleration request, m/s².
    pub acceleration: f32,
    /// Change to this lane, if any.
    pub lane_change: Option<u8>,
}

impl From<&Command> for CarCommand {
    /// The actuator part of a controller's command, as it is before any bus.
    fn from(command: &Command) -> Self {
        CarCommand {
            acceleration: command.acceleration,
            lane_change: command.lane_change,
        }
    }
}

/// The controller's state and reason, as the `ControllerStatus` frame carries them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    /// The state's code (`JoinState` order).
    pub state: u8,
    /// The reason's code (`Reason::code`).
    pub reason: u8,
    /// Frames the ECU's receive checks dropped so far (saturating at the signal's top).
    pub dropped_frames: u16,
}

/// The acceleration request as the `ControlCommand` frame can carry it: clamped to the
/// signal's range (±20 m/s², beyond any car's actuators: a request past it asks for the
/// most there is). NaN stays NaN (and is refused).
pub fn saturated_acceleration(acceleration: f32) -> f32 {
    acceleration.clamp(
        frames::ControlCommand::ACCELERATION_REQUEST_MIN,
        frames::ControlCommand::ACCELERATION_REQUEST_MAX,
    )
}

/// The command and status frames of one tick (the acceleration saturated, see
/// [`saturated_acceleration`]).
pub fn encode_command(
    command: &Command,
    dropped_frames: u32,
    command_counter: Counter,
    status_counter: Counter,
) -> Result<(Frame, Frame), EncodeError> {
    if !command.acceleration.is_finite() {
        return Err(EncodeError::NotFinite("acceleration request"));
    }
    let mut c = blank::<frames::ControlCommand>()?;
    c.set_acceleration_request(saturated_acceleration(command.acceleration))
        .map_err(|_| EncodeError::OutOfRange("acceleration request"))?;
    let lane = match command.lane_change {
        None => ControlCommandLaneChange::Keep,
        Some(0) => ControlCommandLaneChange::ToLane0,
        Some(1) => ControlCommandLaneChange::ToLane1,
        Some(_) => return Err(EncodeError::OutOfRange("lane change")),
    };
    c.set_lane_change(lane)
        .map_err(|_| EncodeError::OutOfRange("lane change"))?;
    let mut s = blank::<frames::ControllerStatus>()?;
    s.set_state_raw_val(command.state.code());
    s.set_reason_raw_val(command.reason.code());
    s.set_dropped_frames(u16::try_from(dropped_frames).unwrap_or(u16::MAX))
        .map_err(|_| EncodeError::OutOfRange("dropped frames"))?;
    Ok((finish(c, command_counter)?, finish(s, status_counter)?))
}

/// Decodes a `ControlCommand` frame.
pub fn decode_command(frame: &Frame) -> Result<CarCommand, DecodeError> {
    let id = frame.raw_id();
    if frame.id() != <frames::ControlCommand as Protected>::ID {
        return Err(DecodeError::NotAnInput(id));
    }
    let m =
        frames::ControlCommand::try_from(frame.data()).map_err(|_| DecodeError::WrongLength(id))?;
    let lane_change = match m.lane_change() {
        ControlCommandLaneChange::Keep => None,
        ControlCommandLaneChange::ToLane0 => Some(0),
        ControlCommandLaneChange::ToLane1 => Some(1),
        ControlCommandLaneChange::_Other(_) => return Err(DecodeError::Undefined("lane change")),
    };
    Ok(CarCommand {
        acceleration: m.acceleration_request(),
        lane_change,
    })
}

/// Decodes a `ControllerStatus` frame.
pub fn decode_status(frame: &Frame) -> Result<Status, DecodeError> {
    let id = frame.raw_id();
    if frame.id() != <frames::ControllerStatus as Protected>::ID {
        return Err(DecodeError::NotAnInput(id));
    }
    let m = frames::ControllerStatus::try_from(frame.data())
        .map_err(|_| DecodeError::WrongLength(id))?;
    Ok(Status {
        state: m.state_raw_val(),
        reason: m.reason_raw_val(),
        dropped_frames: m.dropped_frames(),
    })
}
