//! End-to-end protection in the style of AUTOSAR E2E profile 1.
//!
//! Every frame of the DBC carries a `Crc` signal in byte 0 and a 4-bit alive `Counter` in
//! the low nibble of byte 1 (profile 1's default offsets 0 and 8).
//!
//! - CRC: CRC-8/SAE-J1850 (polynomial 0x1D, initial value 0xFF, final XOR 0xFF, not
//!   reflected: AUTOSAR's `Crc_CalculateCRC8`), computed over the data id and then over
//!   the payload without its CRC byte.
//! - Data id: the frame's CAN id, fed to the CRC as two bytes, low byte first (profile 1's
//!   `DATAID_BOTH` mode). A frame copied onto another id therefore fails its CRC.
//! - Counter: 0..=14, +1 per frame sent on an id, 14 wraps to 0; 15 is never sent
//!   (profile 1). The receiver accepts a counter 1 or 2 ahead of the last accepted one
//!   (profile 1's `MaxDeltaCounter` of 2: one lost frame is tolerated, and counted);
//!   a repeated counter, a larger jump or an older counter is a counter error.

use embedded_can::StandardId;

use crate::frames;

/// The CRC of profile 1.
const CRC8: crc::Crc<u8> = crc::Crc::<u8>::new(&crc::CRC_8_SAE_J1850);

/// Largest counter value sent.
pub const COUNTER_MAX: u8 = 14;

/// Largest accepted step from the last accepted counter (1 = no frame lost).
pub const MAX_DELTA_COUNTER: u8 = 2;

/// The CRC of a payload sent on `id` (byte 0, the CRC itself, is left out).
pub fn crc(id: StandardId, payload: &[u8]) -> u8 {
    let mut digest = CRC8.digest();
    digest.update(&id.as_raw().to_le_bytes());
    digest.update(payload.get(1..).unwrap_or(&[]));
    digest.finalize()
}

/// An alive counter value, 0..=[`COUNTER_MAX`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counter(u8);

impl Counter {
    /// The counter `value`, or `None` above [`COUNTER_MAX`].
    pub const fn new(value: u8) -> Option<Counter> {
        if value <= COUNTER_MAX {
            Some(Counter(value))
        } else {
            None
        }
    }

    /// Its value.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// The value after it (14 wraps to 0).
    pub const fn next(self) -> Counter {
        if self.0 >= COUNTER_MAX {
            Counter(0)
        } else {
            Counter(self.0 + 1)
        }
    }

    /// How far `received` is ahead of `self`, 0..=14 (0 = the same value).
    pub const fn delta_to(self, received: Counter) -> u8 {
        (received.0 + (COUNTER_MAX + 1) - self.0) % (COUNTER_MAX + 1)
    }
}

/// Where the counter sits: the low nibble of byte 1, the same in every frame of the DBC
/// (`frames` tests it).
const COUNTER_MASK: u8 = 0x0f;

/// A payload's alive counter; `None` for 15 or a payload of less than 2 bytes.
pub fn counter_of(payload: &[u8]) -> Option<Counter> {
    payload.get(1).and_then(|b| Counter::new(b & COUNTER_MASK))
}

/// Gives a payload sent on `id` the alive counter `counter` and then the CRC that goes
/// with it (for raw payloads; messages of the codec use [`Protected::protect`]).
pub fn reprotect(id: StandardId, payload: &mut [u8], counter: Counter) {
    if let Some(b) = payload.get_mut(1) {
        *b = (*b & !COUNTER_MASK) | counter.get();
    }
    let crc = crc(id, payload);
    if let Some(b) = payload.first_mut() {
        *b = crc;
    }
}

/// What profile 1's check says about a received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eStatus {
    /// CRC right, counter the next one (or the first one seen).
    Ok,
    /// CRC right, counter 2 ahead: one frame was lost before it.
    OkSomeLost,
    /// The CRC does not match.
    WrongCrc,
    /// Counter value 15, never sent.
    InvalidCounter,
    /// The same counter as the last accepted frame (a duplicate).
    Repeated,
    /// A counter more than [`MAX_DELTA_COUNTER`] ahead, or behind (reordered or stale).
    WrongSequence,
}

impl E2eStatus {
    /// True when the frame is taken.
    pub const fn is_ok(self) -> bool {
        matches!(self, E2eStatus::Ok | E2eStatus::OkSomeLost)
    }
}

/// Checks a frame's CRC and its counter against the last accepted one (`None` before the
/// first frame on the id). Returns the status and the frame's counter (`None` when the CRC
/// or the counter value is bad).
pub fn check(
    id: StandardId,
    payload: &[u8],
    last: Option<Counter>,
) -> (E2eStatus, Option<Counter>) {
    let (Some(&sent_crc), Some(&counter_byte)) = (payload.first(), payload.get(1)) else {
        return (E2eStatus::WrongCrc, None);
    };
    if sent_crc != crc(id, payload) {
        return (E2eStatus::WrongCrc, None);
    }
    let Some(counter) = Counter::new(counter_byte & COUNTER_MASK) else {
        return (E2eStatus::InvalidCounter, None);
    };
    let status = match last.map(|l| l.delta_to(counter)) {
        None | Some(1) => E2eStatus::Ok,
        Some(0) => E2eStatus::Repeated,
        Some(d) if d <= MAX_DELTA_COUNTER => E2eStatus::OkSomeLost,
        Some(_) => E2eStatus::WrongSequence,
    };
    (status, Some(counter))
}

/// A generated message with the E2E signals `Crc` and `Counter`.
pub trait Protected: Sized {
    /// The message's CAN id.
    const ID: StandardId;
    /// The message's name in the DBC.
    const NAME: &'static str;
    /// Its payload length, bytes.
    const SIZE: usize;
    /// Its period in the DBC (`GenMsgCycleTime`), ms; 0 for event messages.
    const PERIOD_MS: u32;
    /// The payload.
    fn payload(&self) -> &[u8];
    /// Sets the alive counter.
    fn set_counter(&mut self, counter: Counter);
    /// Sets the CRC byte.
    fn set_crc_byte(&mut self, crc: u8);

    /// Sets the counter and then the CRC over the finished payload.
    fn protect(&mut self, counter: Counter) {
        self.set_counter(counter);
        let crc = crc(Self::ID, self.payload());
        self.set_crc_byte(crc);
    }
}

macro_rules! protected {
    ($($message:ident: $period:expr),* $(,)?) => {$(
        impl Protected for frames::$message {
            const ID: StandardId = match frames::$message::MESSAGE_ID {
                embedded_can::Id::Standard(id) => id,
                embedded_can::Id::Extended(_) => panic!("every DBC frame has a standard id"),
            };
            const NAME: &'static str = stringify!($message);
            const SIZE: usize = frames::$message::MESSAGE_SIZE;
            const PERIOD_MS: u32 = $period;
            fn payload(&self) -> &[u8] {
                self.raw()
            }
            fn set_counter(&mut self, counter: Counter) {
                self.set_counter_raw_val(counter.get());
            }
            fn set_crc_byte(&mut self, crc: u8) {
                self.set_crc_raw_val(crc);
            }
        }
    )*};
}

// Periods from the DBC's `GenMsgCycleTime`; the codec has none for event messages.
protected!(
    SimClock: frames::SimClock::MESSAGE_CYCLE_TIME_MS,
    EgoState: frames::EgoState::MESSAGE_CYCLE_TIME_MS,
    ObjectPm: frames::ObjectPm::MESSAGE_CYCLE_TIME_MS,
    ObjectFm: frames::ObjectFm::MESSAGE_CYCLE_TIME_MS,
    ObjectPp: frames::ObjectPp::MESSAGE_CYCLE_TIME_MS,
    ObjectFp: frames::ObjectFp::MESSAGE_CYCLE_TIME_MS,
    V2vBeacon: 0,
    JoinCommand: frames::JoinCommand::MESSAGE_CYCLE_TIME_MS,
    ControlCommand: frames::ControlCommand::MESSAGE_CYCLE_TIME_MS,
    ControllerStatus: frames::ControllerStatus::MESSAGE_CYCLE_TIME_MS,
);
