//! The controller as a node on the bus: frames in, one tick per clock frame, command and
//! status frames out. No I/O, no allocation: the hil ECU program (and a firmware image)
//! wraps it around its socket.
//!
//! Contract, per simulation step: the bridge sends the step's input frames and then its
//! `SimClock` frame. Every frame passes the receive checks ([`crate::rx::ECU_RX`]) first;
//! a frame that fails them is dropped and counted. Inputs are held until the clock frame,
//! stamped with its time, delivered to the controller in the order they came, and then
//! the controller ticks at that time. A change of the planner's assignment number is
//! delivered as a join request (or cancellation) stamped like the other inputs.

use controller::{Command, Controller, Message, Policy};
use heapless::Vec;

use crate::e2e::Counter;
use crate::frame::Frame;
use crate::rx::{DropReason, RxChecks, ECU_RX};
use crate::signals::{decode_input, encode_command, saturated_acceleration, Input, JoinRequest};

/// Inputs held per step: ego, four objects, the planner's frame and the beacons of two
/// full platoons with room to spare.
pub const PENDING_CAPACITY: usize = 32;

/// What one tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// The step's time, ms.
    pub time_ms: u64,
    /// The controller's command.
    pub command: Command,
    /// The `ControlCommand` frame, then the `ControllerStatus` frame; `None` when the
    /// command could not be encoded (a NaN acceleration: then nothing is sent and the
    /// bridge's deadline passes, its documented fallback).
    pub frames: Option<(Frame, Frame)>,
}

/// Counts of what the node did not pass on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EcuCounts {
    /// Frames that passed the checks but do not decode (an undefined value-table entry).
    pub undecodable: u32,
    /// Inputs dropped because a step brought more than [`PENDING_CAPACITY`].
    pub overflow: u32,
    /// Messages the controller rejected (it falls back for a tick on each fault).
    pub rejected: u32,
    /// Ticks whose command could not be encoded.
    pub unencodable: u32,
    /// Ticks whose acceleration was beyond the `ControlCommand` range and went out
    /// saturated.
    pub saturated: u32,
}

/// The controller behind its receive checks.
#[derive(Debug, Clone)]
pub struct Ecu<P: Policy> {
    controller: Controller<P>,
    rx: RxChecks<{ ECU_RX.len() }>,
    pending: Vec<Input, PENDING_CAPACITY>,
    last_clock_ms: u64,
    assignment: Option<u8>,
    command_counter: Counter,
    status_counter: Counter,
    counts: EcuCounts,
}

impl<P: Policy> Ecu<P> {
    /// A node around `controller`, nothing received yet.
    pub fn new(controller: Controller<P>) -> Self {
        Ecu {
            controller,
            rx: RxChecks::new(&ECU_RX),
            pending: Vec::new(),
            last_clock_ms: 0,
            assignment: None,
            command_counter: Counter::default(),
            status_counter: Counter::default(),
            counts: EcuCounts::default(),
        }
    }

    /// Takes one received frame; on a good clock frame, runs the tick and returns it.
    pub fn receive(&mut self, frame: &Frame) -> Option<TickOutput> {
        // Receive times are the last clock's: the node runs on the simulation's time.
        if self.rx.check(self.last_clock_ms, frame).is_err() {
            return None;
        }
        let input = match decode_input(frame) {
            Ok(input) => input,
            Err(_) => {
                self.counts.undecodable = self.counts.undecodable.saturating_add(1);
                return None;
            }
        };
        match input {
            Input::Clock { time_ms } => Some(self.tick(u64::from(time_ms))),
            other => {
                if self.pending.push(other).is_err() {
                    self.counts.overflow = self.counts.overflow.saturating_add(1);
                }
                None
            }
        }
    }

    fn tick(&mut self, time_ms: u64) -> TickOutput {
        self.last_clock_ms = time_ms;
        let pending = core::mem::take(&mut self.pending);
        // By reference: heapless's owning iterator keeps a bounds check (a panic path)
        // in its drop.
        for input in &pending {
            let message = match *input {
                Input::Join(assignment) => {
                    if self.assignment == Some(assignment.number) {
                        continue;
                    }
                    self.assignment = Some(assignment.number);
                    match assignment.request {
                        JoinRequest::None => continue,
                        JoinRequest::Join(platoon_id) => Message::JoinRequest {
                            time_ms,
                            platoon_id,
                        },
                        JoinRequest::Cancel => Message::CancelJoin { time_ms },
                    }
                }
                other => match other.into_message(time_ms) {
                    Some(m) => m,
                    None => continue,
                },
            };
            if self.controller.receive(message).is_err() {
                self.counts.rejected = self.counts.rejected.saturating_add(1);
            }
        }
        let command = self.controller.tick(time_ms);
        if saturated_acceleration(command.acceleration) != command.acceleration
            && !command.acceleration.is_nan()
        {
            self.counts.saturated = self.counts.saturated.saturating_add(1);
        }
        let frames = encode_command(
            &command,
            self.rx.dropped().total(),
            self.command_counter,
            self.status_counter,
        )
        .ok();
        match frames {
            Some(_) => {
                self.command_counter = self.command_counter.next();
                self.status_counter = self.status_counter.next();
            }
            None => self.counts.unencodable = self.counts.unencodable.saturating_add(1),
        }
        TickOutput {
            time_ms,
            command,
            frames,
        }
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<P> {
        &self.controller
    }

    /// The receive checks (drop counts, message validity).
    pub fn rx(&self) -> &RxChecks<{ ECU_RX.len() }> {
        &self.rx
    }

    /// Frames dropped for `reason`.
    pub fn dropped(&self, reason: DropReason) -> u32 {
        self.rx.dropped().get(reason)
    }

    /// What the node did not pass on besides dropped frames.
    pub fn counts(&self) -> EcuCounts {
        self.counts
    }
}
