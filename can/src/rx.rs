//! Receive checks, a table per message in the style of opendbc's safety layer.
//!
//! Each [`RxCheck`] row names a message the node receives with its length and its expected
//! period and timeout (both from the DBC's `GenMsgCycleTime`). Every row is E2E protected:
//! [`RxCheck::of`] takes only a [`Protected`] message (one with the `Crc` and `Counter`
//! signals), so a row has no flag for it. [`RxChecks::check`] runs every received frame
//! through its row:
//!
//! - an unknown id, a wrong length, a wrong CRC, counter 15, a repeated counter or a
//!   counter out of sequence: the frame is **dropped** and counted by [`DropReason`];
//! - after a counter more than 2 but at most [`RESYNC_MAX_DELTA`] ahead (frames lost) the
//!   next frame is checked against it, so the sequence is taken up again; a counter
//!   further off (behind) leaves the sequence as it was;
//! - each CRC or counter error raises the message's error count by one (up to
//!   [`MAX_ERRORS`]), each good frame lowers it by one; when it reaches [`MAX_ERRORS`] the
//!   message is **invalid**, and its good frames are dropped too
//!   ([`DropReason::MessageInvalid`]) until the count is back at 0, so an invalid message
//!   needs [`MAX_ERRORS`] good frames in a row, more than the last one, to be trusted again;
//! - a periodic message not received for its timeout is reported by
//!   [`RxChecks::timed_out`]; nothing is delivered for it, so the controller's own
//!   timeouts make its data stale and the controller falls back as documented
//!   (docs/CAN.md).
//!
//! Invariants: `check` never panics, whatever the bytes; counts saturate.

use embedded_can::StandardId;

use crate::e2e::{self, Counter, E2eStatus, Protected};
use crate::frame::Frame;
use crate::frames;

/// Errors (CRC or counter) in a row, net of good frames, that make a message invalid.
pub const MAX_ERRORS: u8 = 5;

/// Largest counter jump taken as lost frames (the receiver then follows the new
/// sequence); a larger step is a frame from behind (stale or reordered).
pub const RESYNC_MAX_DELTA: u8 = 7;

/// Periods a periodic message may be missing before it has timed out.
pub const TIMEOUT_PERIODS: u32 = 3;

/// One received message's checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxCheck {
    /// The message's name in the DBC.
    pub name: &'static str,
    /// CAN id.
    pub id: StandardId,
    /// Payload length, bytes.
    pub len: usize,
    /// Expected period, ms; 0 for messages sent on events (no timeout).
    pub period_ms: u32,
}

impl RxCheck {
    /// The row of message `M`, from the DBC.
    pub const fn of<M: Protected>() -> RxCheck {
        RxCheck {
            name: M::NAME,
            id: M::ID,
            len: M::SIZE,
            period_ms: M::PERIOD_MS,
        }
    }

    /// Time without a good frame after which the message has timed out, ms (`None` for
    /// event messages).
    pub const fn timeout_ms(&self) -> Option<u64> {
        if self.period_ms == 0 {
            None
        } else {
            Some(self.period_ms as u64 * TIMEOUT_PERIODS as u64)
        }
    }
}

/// What the controller's ECU receives.
pub const ECU_RX: [RxCheck; 8] = [
    RxCheck::of::<frames::SimClock>(),
    RxCheck::of::<frames::EgoState>(),
    RxCheck::of::<frames::ObjectPm>(),
    RxCheck::of::<frames::ObjectFm>(),
    RxCheck::of::<frames::ObjectPp>(),
    RxCheck::of::<frames::ObjectFp>(),
    RxCheck::of::<frames::V2vBeacon>(),
    RxCheck::of::<frames::JoinCommand>(),
];

/// What the simulation bridge receives from the ECU.
pub const BRIDGE_RX: [RxCheck; 2] = [
    RxCheck::of::<frames::ControlCommand>(),
    RxCheck::of::<frames::ControllerStatus>(),
];

/// Why a frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// No row for its id.
    UnknownId,
    /// Not the message's length.
    WrongLength,
    /// Wrong CRC.
    WrongCrc,
    /// Counter value 15.
    InvalidCounter,
    /// The last accepted frame's counter again.
    Repeated,
    /// Counter too far ahead or behind.
    WrongSequence,
    /// The message is invalid after repeated errors.
    MessageInvalid,
}

impl DropReason {
    /// Every reason, in [`DropCounts`] order.
    pub const ALL: [DropReason; 7] = [
        DropReason::UnknownId,
        DropReason::WrongLength,
        DropReason::WrongCrc,
        DropReason::InvalidCounter,
        DropReason::Repeated,
        DropReason::WrongSequence,
        DropReason::MessageInvalid,
    ];

    /// Snake-case name for reports.
    pub const fn name(self) -> &'static str {
        match self {
            DropReason::UnknownId => "unknown_id",
            DropReason::WrongLength => "wrong_length",
            DropReason::WrongCrc => "wrong_crc",
            DropReason::InvalidCounter => "invalid_counter",
            DropReason::Repeated => "repeated",
            DropReason::WrongSequence => "wrong_sequence",
            DropReason::MessageInvalid => "message_invalid",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

impl core::fmt::Display for DropReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Dropped frames by reason (saturating).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DropCounts([u32; DropReason::ALL.len()]);

impl DropCounts {
    /// Frames dropped for `reason`.
    pub fn get(&self, reason: DropReason) -> u32 {
        self.0.get(reason.index()).copied().unwrap_or(0)
    }

    /// All dropped frames.
    pub fn total(&self) -> u32 {
        self.0.iter().fold(0u32, |a, n| a.saturating_add(*n))
    }

    fn add(&mut self, reason: DropReason) {
        if let Some(n) = self.0.get_mut(reason.index()) {
            *n = n.saturating_add(1);
        }
    }
}

/// One message's receive state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct RxState {
    last_counter: Option<Counter>,
    last_ok_ms: Option<u64>,
    errors: u8,
    invalid: bool,
    lost: u32,
}

/// The receive checks of one node: its table and each message's state.
#[derive(Debug, Clone)]
pub struct RxChecks<const N: usize> {
    table: &'static [RxCheck; N],
    state: [RxState; N],
    dropped: DropCounts,
}

impl<const N: usize> RxChecks<N> {
    /// Fresh checks for `table` (nothing received yet).
    pub fn new(table: &'static [RxCheck; N]) -> Self {
        RxChecks {
            table,
            state: [RxState::default(); N],
            dropped: DropCounts::default(),
        }
    }

    /// Runs `frame`, received at `now_ms`, through its checks: `Ok` to take it, else why
    /// it was dropped (and counted).
    pub fn check(&mut self, now_ms: u64, frame: &Frame) -> Result<(), DropReason> {
        let verdict = self.verdict(now_ms, frame);
        if let Err(reason) = verdict {
            self.dropped.add(reason);
        }
        verdict
    }

    fn verdict(&mut self, now_ms: u64, frame: &Frame) -> Result<(), DropReason> {
        let Some(i) = self.table.iter().position(|r| r.id == frame.id()) else {
            return Err(DropReason::UnknownId);
        };
        let (Some(row), Some(state)) = (self.table.get(i), self.state.get_mut(i)) else {
            return Err(DropReason::UnknownId);
        };
        if frame.data().len() != row.len {
            return Err(DropReason::WrongLength);
        }
        let (status, counter) = e2e::check(row.id, frame.data(), state.last_counter);
        if !status.is_ok() {
            state.errors = state.errors.saturating_add(1).min(MAX_ERRORS);
            state.invalid |= state.errors >= MAX_ERRORS;
            // A jump ahead means frames were lost: take up the sender's sequence again
            // (E2E profile 1's resynchronisation), or two losses in a row would refuse
            // every frame until the counter came round. A counter behind is a stale or
            // reordered frame and moves nothing.
            if let (E2eStatus::WrongSequence, Some(last), Some(c)) =
                (status, state.last_counter, counter)
            {
                if last.delta_to(c) <= RESYNC_MAX_DELTA {
                    state.last_counter = Some(c);
                }
            }
            return Err(match status {
                E2eStatus::WrongCrc => DropReason::WrongCrc,
                E2eStatus::InvalidCounter => DropReason::InvalidCounter,
                E2eStatus::Repeated => DropReason::Repeated,
                _ => DropReason::WrongSequence,
            });
        }
        if status == E2eStatus::OkSomeLost {
            state.lost = state.lost.saturating_add(1);
        }
        state.last_counter = counter;
        state.errors = state.errors.saturating_sub(1);
        if state.invalid {
            state.invalid = state.errors > 0;
            return Err(DropReason::MessageInvalid);
        }
        state.last_ok_ms = Some(now_ms);
        Ok(())
    }

    /// Frames dropped so far, by reason.
    pub fn dropped(&self) -> &DropCounts {
        &self.dropped
    }

    /// Frames known lost (counter gaps of one) on the message `id`.
    pub fn lost(&self, id: StandardId) -> u32 {
        self.row(id).map_or(0, |(_, s)| s.lost)
    }

    /// True when message `id` is invalid after repeated errors.
    pub fn is_invalid(&self, id: StandardId) -> bool {
        self.row(id).is_some_and(|(_, s)| s.invalid)
    }

    /// True when periodic message `id` has not been taken for its timeout at `now_ms`
    /// (or never, once the timeout has passed since time 0).
    pub fn timed_out(&self, id: StandardId, now_ms: u64) -> bool {
        let Some((row, state)) = self.row(id) else {
            return false;
        };
        match row.timeout_ms() {
            None => false,
            Some(timeout) => now_ms.saturating_sub(state.last_ok_ms.unwrap_or(0)) > timeout,
        }
    }

    /// The table.
    pub fn table(&self) -> &'static [RxCheck; N] {
        self.table
    }

    fn row(&self, id: StandardId) -> Option<(&RxCheck, &RxState)> {
        let i = self.table.iter().position(|r| r.id == id)?;
        Some((self.table.get(i)?, self.state.get(i)?))
    }
}
