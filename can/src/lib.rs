//! The vehicle bus of the platoon-joining controller: one DBC (`dbc/platoon.dbc`) for every
//! frame, the `no_std` codec generated from it at build time by `dbc-codegen`
//! ([`frames`]), end-to-end protection ([`e2e`]), table-driven receive checks ([`rx`]),
//! the controller's messages as frames ([`signals`]), the sending side ([`tx`]) and the controller as a bus node
//! ([`ecu`]).
//!
//! The same crate is linked by the simulation bridge (`sim-bridge`) and by the ECU side
//! (`hil`), so no frame layout is written twice. docs/CAN.md describes the frames, their
//! resolution and the checks.
//!
//! No allocation and no panics: every received byte sequence is either a frame and an
//! input or a counted drop (fuzzed in `tests/fuzz.rs`).
#![no_std]
#![warn(missing_docs)]

#[cfg(feature = "std")]
extern crate std;

#[cfg(feature = "std")]
pub mod demo;
pub mod e2e;
pub mod ecu;
pub mod frame;
#[cfg(feature = "std")]
pub mod measure;
pub mod rx;
pub mod signals;
#[cfg(feature = "socket")]
pub mod socket;
pub mod tx;

/// The codec generated from `dbc/platoon.dbc` (one struct per message, value tables as
/// enums).
// Its accessors slice each message's fixed-size byte array by ranges the DBC fixed at
// build time, so they cannot go out of bounds; the crate's own code has no such slicing.
#[allow(missing_docs, clippy::all, clippy::pedantic, clippy::indexing_slicing)]
pub mod frames {
    include!(concat!(env!("OUT_DIR"), "/frames.rs"));
}

pub use e2e::Counter;
pub use ecu::{Ecu, TickOutput};
pub use embedded_can::StandardId;
pub use frame::{CandumpLine, Frame, FrameError};
pub use rx::{DropReason, RxCheck, RxChecks, BRIDGE_RX, ECU_RX};
pub use signals::{
    CarCommand, DecodeError, EncodeError, Input, JoinAssignment, JoinRequest, Status,
};
pub use tx::{CycleError, Transmitter};

/// The DBC file's text, for tools that read it at run time (the candump log checks).
pub const DBC: &str = include_str!("../dbc/platoon.dbc");
