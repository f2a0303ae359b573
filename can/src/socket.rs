//! The codec's frames on a Linux SocketCAN interface (feature `socket`), through the
//! `socketcan` crate: one CAN FD socket per node, which carries classic frames too.
//!
//! Receiving skips what is not a data frame of a standard id (remote and error frames,
//! extended ids), counting it; everything else goes to the receive checks as it came.

use std::io;
use std::time::{Duration, Instant};

use embedded_can::Frame as _;
use socketcan::{CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, Socket};
use std::format;

use crate::frame::Frame;

/// One node's socket on an interface.
#[derive(Debug)]
pub struct Bus {
    socket: CanFdSocket,
    skipped: u64,
}

impl Bus {
    /// Opens `interface` (e.g. `vcan0`) for CAN FD and classic frames.
    pub fn open(interface: &str) -> io::Result<Bus> {
        let socket = CanFdSocket::open(interface).map_err(|e| {
            io::Error::new(e.kind(), format!("opening CAN interface {interface}: {e}"))
        })?;
        Ok(Bus { socket, skipped: 0 })
    }

    /// Sends one frame (CAN FD when longer than 8 bytes).
    pub fn send(&self, frame: &Frame) -> io::Result<()> {
        let id = frame.id();
        if frame.is_fd() {
            let f = CanFdFrame::new(id, frame.data())
                .ok_or_else(|| io::Error::other(format!("{frame}: not a CAN FD frame")))?;
            self.socket.write_frame(&f)
        } else {
            let f = CanDataFrame::new(id, frame.data())
                .ok_or_else(|| io::Error::other(format!("{frame}: not a CAN frame")))?;
            self.socket.write_frame(&f)
        }
    }

    /// The next data frame, waiting at most `timeout`; `None` when none came in time.
    pub fn receive(&mut self, timeout: Duration) -> io::Result<Option<Frame>> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let any = match self.socket.read_frame_timeout(left) {
                Ok(f) => f,
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None)
                }
                Err(e) => return Err(e),
            };
            let (id, data) = match &any {
                CanAnyFrame::Normal(f) => (f.id(), f.data()),
                CanAnyFrame::Fd(f) => (f.id(), f.data()),
                CanAnyFrame::Remote(_) | CanAnyFrame::Error(_) => {
                    self.skipped += 1;
                    continue;
                }
            };
            let embedded_can::Id::Standard(id) = id else {
                self.skipped += 1;
                continue;
            };
            match Frame::new(u32::from(id.as_raw()), data) {
                Ok(f) => return Ok(Some(f)),
                Err(_) => self.skipped += 1,
            }
        }
    }

    /// Frames skipped as not ours (remote, error, extended-id or over-long frames).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }
}
