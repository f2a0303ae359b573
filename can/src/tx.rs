//! The sending side: an alive counter per message, and one transmit cycle's frames (what
//! the car's sensors and V2V put on the bus per simulation step) in the order the ECU
//! expects them (docs/CAN.md): the inputs, the planner's assignment, and the clock last.

use controller::Message;
use embedded_can::StandardId;
use heapless::Vec;

use crate::e2e::{Counter, Protected};
use crate::frame::Frame;
use crate::frames;
use crate::rx::RxCheck;
use crate::signals::{
    encode_clock, encode_join, encode_message, message_id, EncodeError, JoinAssignment,
};

/// Frames one transmit cycle may bring: ego, four objects, the assignment, the clock and the
/// beacons, as many as the ECU holds ([`crate::ecu::PENDING_CAPACITY`]) and a few more
/// (so that overflowing it can be tested).
pub const CYCLE_CAPACITY: usize = 40;

/// Why a cycle's frames could not be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CycleError {
    /// A message could not be encoded.
    Encode(EncodeError),
    /// More than [`CYCLE_CAPACITY`] frames.
    TooManyFrames,
    /// A message on an id this transmitter does not send.
    NotSent(u16),
}

impl core::fmt::Display for CycleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CycleError::Encode(e) => write!(f, "{e}"),
            CycleError::TooManyFrames => {
                write!(f, "more than {CYCLE_CAPACITY} frames in one transmit cycle")
            }
            CycleError::NotSent(id) => write!(f, "id {id:#05x} is not sent by this node"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CycleError {}

/// The alive counters of the messages a node sends (the rows of the receiver's table).
#[derive(Debug, Clone)]
pub struct Transmitter<const N: usize> {
    ids: [StandardId; N],
    next: [Counter; N],
}

impl<const N: usize> Transmitter<N> {
    /// Counters at 0 for every message of `table`.
    pub fn new(table: &[RxCheck; N]) -> Self {
        Transmitter {
            ids: table.map(|row| row.id),
            next: [Counter::default(); N],
        }
    }

    /// The counter for the next frame on `id` (and advances it); `None` for an id not sent.
    pub fn counter(&mut self, id: StandardId) -> Option<Counter> {
        let i = self.ids.iter().position(|&x| x == id)?;
        let slot = self.next.get_mut(i)?;
        let c = *slot;
        *slot = c.next();
        Some(c)
    }

    /// One transmit cycle's frames: `messages` in order, the planner's `assignment`, then
    /// the clock at `time_ms`.
    pub fn cycle(
        &mut self,
        messages: &[Message],
        assignment: &JoinAssignment,
        time_ms: u32,
    ) -> Result<Vec<Frame, CYCLE_CAPACITY>, CycleError> {
        let mut out = Vec::new();
        for m in messages {
            let id = message_id(m);
            let counter = self.counter(id).ok_or(CycleError::NotSent(id.as_raw()))?;
            if let Some(frame) = encode_message(m, counter) {
                let frame = frame.map_err(CycleError::Encode)?;
                out.push(frame).map_err(|_| CycleError::TooManyFrames)?;
            }
        }
        let join_id = <frames::JoinCommand as Protected>::ID;
        let counter = self
            .counter(join_id)
            .ok_or(CycleError::NotSent(join_id.as_raw()))?;
        let join = encode_join(assignment, counter).map_err(CycleError::Encode)?;
        out.push(join).map_err(|_| CycleError::TooManyFrames)?;
        let clock_id = <frames::SimClock as Protected>::ID;
        let counter = self
            .counter(clock_id)
            .ok_or(CycleError::NotSent(clock_id.as_raw()))?;
        let clock = encode_clock(time_ms, counter).map_err(CycleError::Encode)?;
        out.push(clock).map_err(|_| CycleError::TooManyFrames)?;
        Ok(out)
    }
}
