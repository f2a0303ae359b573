//! A CAN frame as the codec sees it: a standard (11-bit) id and up to [`MAX_LEN`] bytes.
//!
//! Frames from the bus are untrusted: [`Frame::new`] refuses ids above 11 bits and
//! payloads longer than [`MAX_LEN`]; whether a length fits its message is the receive
//! checks' business ([`crate::rx`]).

/// Longest payload of any frame in the DBC (the CAN FD beacon).
pub const MAX_LEN: usize = 16;

use embedded_can::StandardId;

/// One frame: id, length and payload.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    id: StandardId,
    len: u8,
    data: [u8; MAX_LEN],
}

/// Why bytes are not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The id does not fit 11 bits.
    ExtendedId(u32),
    /// More than [`MAX_LEN`] bytes.
    TooLong(usize),
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrameError::ExtendedId(id) => write!(f, "id {id:#x} is not a standard 11-bit id"),
            FrameError::TooLong(n) => write!(f, "{n} bytes, more than the {MAX_LEN} of any frame"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FrameError {}

impl Frame {
    /// A frame with this id and payload.
    pub fn new(id: u32, payload: &[u8]) -> Result<Frame, FrameError> {
        let id = u16::try_from(id)
            .ok()
            .and_then(StandardId::new)
            .ok_or(FrameError::ExtendedId(id))?;
        let mut data = [0; MAX_LEN];
        data.get_mut(..payload.len())
            .ok_or(FrameError::TooLong(payload.len()))?
            .copy_from_slice(payload);
        Ok(Frame {
            id,
            // At most MAX_LEN (16), checked just above.
            len: payload.len() as u8,
            data,
        })
    }

    /// The standard id.
    pub const fn id(&self) -> StandardId {
        self.id
    }

    /// The id as a number.
    pub fn raw_id(&self) -> u16 {
        self.id.as_raw()
    }

    /// A frame of a message of the DBC.
    pub(crate) fn of(id: StandardId, payload: &[u8]) -> Result<Frame, FrameError> {
        Frame::new(u32::from(id.as_raw()), payload)
    }

    /// The payload.
    pub fn data(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&[])
    }

    /// True for payloads longer than classic CAN's 8 bytes (sent as CAN FD).
    pub fn is_fd(&self) -> bool {
        self.len > 8
    }
}

impl core::fmt::Debug for Frame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Display::fmt(self, f)
    }
}

impl core::fmt::Display for Frame {
    /// candump's notation: `123#0011AABB`, `123##0…` for CAN FD (flags 0).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:03X}#", self.id.as_raw())?;
        if self.is_fd() {
            write!(f, "#0")?;
        }
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// One line of a candump log (`candump -l` format): `(seconds) interface frame`, e.g.
/// `(12.300000) vcan0 100#0011AABB`. Read by can-utils' tools and by `cantools`.
#[derive(Debug, Clone, Copy)]
pub struct CandumpLine<'a> {
    /// Timestamp, s.
    pub time_s: f64,
    /// Interface name.
    pub interface: &'a str,
    /// The frame.
    pub frame: &'a Frame,
}

impl core::fmt::Display for CandumpLine<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "({:.6}) {} {}", self.time_s, self.interface, self.frame)
    }
}
