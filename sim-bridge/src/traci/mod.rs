//! Our own TraCI client: drives SUMO over its TCP protocol (API version 22).
//!
//! Layers, from the bytes up (smoltcp style: checked parsing, representation apart from
//! transport):
//! - [`codec`]: a checked [`Reader`] over reply bytes and the request encoders;
//! - [`Value`]: typed values, plus the variables SUMO writes in a layout of their own
//!   (vehicle neighbours 0xbf, simulation collisions 0x23);
//! - [`Batch`]: commands queued into one message; [`Replies`]: their answers decoded in
//!   order, with the subscription results of the step ([`SubscriptionResults`]);
//! - [`Client`]: the socket (TCP_NODELAY, buffered reads, reused buffers) and, when it
//!   started SUMO itself ([`Client::spawn`] with a [`SumoConfig`]), the child process,
//!   killed and reaped on drop.
//!
//! Choices where the protocol or the task (docs/MDP.md) leave room:
//! - A simulation step always travels last in its message. SUMO executes commands that
//!   follow a step in the same message before the step but answers them after its
//!   results, so the pairing of answers would break; [`Batch::simulation_step`] therefore
//!   only marks the batch, and the step is appended when it is sent.
//! - A refused command is an [`Answer::Failed`] in the batch's replies, not an `Err` for
//!   the whole batch: SUMO keeps executing the rest of the message, and one vehicle that
//!   left the network must not hide the step's results. The single-command conveniences
//!   on [`Client`] turn a refusal into [`Error::Command`].
//! - Status responses: SUMO writes their length as one byte that wraps for long messages,
//!   so it is read and ignored, as the reference client does; every other length is
//!   checked. Collisions (0x23) carry a compound count that does not match their payload
//!   (5 for one collision); it is ignored too.
//! - Steady state allocates nothing for numeric subscriptions: buffers, the replies and
//!   the step results' entries are reused from step to step.
//! - Subscriptions run from now to the end of the simulation (begin and end are SUMO's
//!   "invalid" double); SUMO drops a vehicle's subscription when it arrives.

pub mod batch;
mod client;
pub mod codec;
mod error;
pub mod ids;
mod process;
mod reply;
mod value;

pub use batch::{Arg, Batch, ContextFilter, ViewSchema};
pub use client::Client;
pub use codec::Reader;
pub use error::{CommandFailed, DecodeError, Error, FailureKind, Problem, Result};
pub use process::SumoConfig;
pub use reply::{
    Answer, ContextResults, Replies, SubscriptionResponse, SubscriptionResults, VarValues,
};
pub use value::{Collision, Value};

#[cfg(test)]
mod tests;
