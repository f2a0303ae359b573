//! The simulation's side of the CAN bus: each step, the car's messages
//! ([`sim_bridge::sil::car_inputs`], [`sim_bridge::sil::join_request`]) as the frames of the project's DBC,
//! in the order the ECU expects them (`can::tx`), and the ECU's command and status frames
//! back through the bridge's receive checks (`can::BRIDGE_RX`).
//!
//! The planner's join request goes out as the periodic `JoinCommand` frame: a join
//! request message starts a new assignment (a new number), a cancellation another; the
//! frame repeats the current one every step.
//!
//! Frames carry no timestamps: every input of a step is stamped by the ECU with the
//! step's clock frame, so message timestamps (and message-level delays) do not cross the
//! bus.

use can::rx::{RxChecks, BRIDGE_RX, ECU_RX};
use can::signals::{decode_command, decode_status};
use can::{CarCommand, CycleError, Frame, JoinAssignment, JoinRequest, Status, Transmitter};
use controller::Message;

/// The bridge's end of the bus.
#[derive(Debug, Clone)]
pub struct BusLink {
    tx: Transmitter<{ ECU_RX.len() }>,
    rx: RxChecks<{ BRIDGE_RX.len() }>,
    assignment: JoinAssignment,
    frames_sent: u64,
}

impl Default for BusLink {
    fn default() -> Self {
        Self::new()
    }
}

impl BusLink {
    /// A link with fresh counters and no assignment.
    pub fn new() -> Self {
        BusLink {
            tx: Transmitter::new(&ECU_RX),
            rx: RxChecks::new(&BRIDGE_RX),
            assignment: JoinAssignment {
                request: JoinRequest::None,
                number: 0,
            },
            frames_sent: 0,
        }
    }

    /// The frames of one step at `time_ms`: `messages` (sensor, odometry and V2V ones
    /// as frames; join requests and cancellations as a new assignment), the assignment,
    /// the clock.
    pub fn step_frames(
        &mut self,
        messages: &[Message],
        time_ms: u64,
    ) -> Result<Vec<Frame>, CycleError> {
        let mut inputs = Vec::with_capacity(messages.len());
        for m in messages {
            let request = match *m {
                Message::JoinRequest { platoon_id, .. } => JoinRequest::Join(platoon_id),
                Message::CancelJoin { .. } => JoinRequest::Cancel,
                _ => {
                    inputs.push(*m);
                    continue;
                }
            };
            self.assignment = JoinAssignment {
                request,
                number: self.assignment.number.wrapping_add(1),
            };
        }
        // The clock's signal is 32 bits of ms: 49 days of simulation.
        let clock = u32::try_from(time_ms).unwrap_or(u32::MAX);
        let frames = self.tx.cycle(&inputs, &self.assignment, clock)?;
        self.frames_sent += frames.len() as u64;
        Ok(frames.to_vec())
    }

    /// Takes the ECU's frames of a step (received at `time_ms`): the command of the last
    /// good `ControlCommand` frame and the last good status, if any.
    pub fn receive(
        &mut self,
        frames: &[Frame],
        time_ms: u64,
    ) -> (Option<CarCommand>, Option<Status>) {
        let (mut command, mut status) = (None, None);
        for f in frames {
            if self.rx.check(time_ms, f).is_err() {
                continue;
            }
            if let Ok(c) = decode_command(f) {
                command = Some(c);
            } else if let Ok(s) = decode_status(f) {
                status = Some(s);
            }
        }
        (command, status)
    }

    /// Frames sent so far.
    pub fn frames_sent(&self) -> u64 {
        self.frames_sent
    }

    /// The bridge's receive checks (what it dropped of the ECU's frames).
    pub fn rx(&self) -> &RxChecks<{ BRIDGE_RX.len() }> {
        &self.rx
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::VehicleState;

    #[test]
    fn a_join_request_starts_an_assignment_that_repeats_every_step() {
        let mut link = BusLink::new();
        let ego = Message::EgoState {
            time_ms: 0,
            state: VehicleState::car(100.0, 20.0, 0),
        };
        let join = Message::JoinRequest {
            time_ms: 0,
            platoon_id: 9,
        };
        let decode = |frames: &[Frame]| -> Vec<can::Input> {
            frames
                .iter()
                .map(|f| can::signals::decode_input(f).unwrap())
                .collect()
        };
        let first = decode(&link.step_frames(&[ego, join], 0).unwrap());
        let assignment = JoinAssignment {
            request: JoinRequest::Join(9),
            number: 1,
        };
        assert_eq!(first.len(), 3, "ego, assignment, clock: {first:?}");
        assert_eq!(first[1], can::Input::Join(assignment));
        assert_eq!(first[2], can::Input::Clock { time_ms: 0 });
        let second = decode(&link.step_frames(&[ego], 100).unwrap());
        assert_eq!(second[1], can::Input::Join(assignment), "repeated");
        let cancel = Message::CancelJoin { time_ms: 200 };
        let third = decode(&link.step_frames(&[cancel], 200).unwrap());
        assert_eq!(
            third[0],
            can::Input::Join(JoinAssignment {
                request: JoinRequest::Cancel,
                number: 2
            })
        );
        assert_eq!(link.frames_sent(), 3 + 3 + 2);
    }
}
