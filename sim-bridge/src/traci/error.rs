//! Error types of the TraCI client.

use std::fmt;
use std::time::Duration;

/// What was wrong with a reply's bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Problem {
    /// The bytes ended early.
    Truncated {
        /// Bytes the field needs.
        needed: usize,
        /// Bytes that were left.
        available: usize,
    },
    /// A length or count is negative or larger than the rest of the reply.
    BadLength(i64),
    /// A type tag other than the one the variable has.
    UnexpectedType {
        /// Tag expected.
        expected: u8,
        /// Tag found.
        found: u8,
    },
    /// A type tag this client does not decode.
    UnknownType(u8),
    /// A reply to a different command than the one sent at that place.
    UnexpectedCommand {
        /// Command (or response) id expected.
        expected: u8,
        /// Id found.
        found: u8,
    },
    /// A get reply for a different variable.
    UnexpectedVariable {
        /// Variable id expected.
        expected: u8,
        /// Variable id found.
        found: u8,
    },
    /// A get reply for a different object.
    UnexpectedObject {
        /// Object id expected.
        expected: String,
        /// Object id found.
        found: String,
    },
    /// A status byte other than OK, not implemented or error.
    UnknownStatus(u8),
    /// A string that is not UTF-8.
    NotUtf8,
    /// Compound values nested deeper than this client accepts.
    TooDeep,
    /// Bytes left over after everything expected was read.
    TrailingBytes(usize),
    /// A well-formed value of another kind than the variable has (shown).
    UnexpectedValue(String),
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Truncated { needed, available } => {
                write!(f, "truncated: needs {needed} bytes, {available} left")
            }
            Problem::BadLength(n) => write!(f, "bad length or count {n}"),
            Problem::UnexpectedType { expected, found } => {
                write!(f, "type 0x{found:02x} where 0x{expected:02x} was expected")
            }
            Problem::UnknownType(t) => write!(f, "unknown type tag 0x{t:02x}"),
            Problem::UnexpectedCommand { expected, found } => {
                write!(
                    f,
                    "answer for 0x{found:02x} where 0x{expected:02x} was expected"
                )
            }
            Problem::UnexpectedVariable { expected, found } => {
                write!(
                    f,
                    "variable 0x{found:02x} where 0x{expected:02x} was expected"
                )
            }
            Problem::UnexpectedObject { expected, found } => {
                write!(f, "object {found:?} where {expected:?} was expected")
            }
            Problem::UnknownStatus(s) => write!(f, "unknown status 0x{s:02x}"),
            Problem::NotUtf8 => f.write_str("string is not UTF-8"),
            Problem::TooDeep => f.write_str("compound values nested too deep"),
            Problem::TrailingBytes(n) => write!(f, "{n} bytes left over"),
            Problem::UnexpectedValue(v) => write!(f, "unexpected value {v}"),
        }
    }
}

/// A reply that does not decode: which field, where in the message, and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed TraCI reply: {what} at byte {offset}: {problem}")]
pub struct DecodeError {
    /// The field being read (for example "status description").
    pub what: &'static str,
    /// Offset of the field in the reply message (after its 4-byte length).
    pub offset: usize,
    /// What was wrong.
    pub problem: Problem,
}

/// The status SUMO gave a command that did not succeed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// Status 0xFF: the command was understood and failed.
    Error,
    /// Status 0x01: SUMO does not implement the command.
    NotImplemented,
}

impl fmt::Display for FailureKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FailureKind::Error => "error",
            FailureKind::NotImplemented => "not implemented",
        })
    }
}

/// A command SUMO answered with a non-OK status.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("TraCI command 0x{command:02x} failed ({kind}): {message}")]
pub struct CommandFailed {
    /// The command id.
    pub command: u8,
    /// Error or not implemented.
    pub kind: FailureKind,
    /// SUMO's description.
    pub message: String,
}

/// Everything that can go wrong while talking to SUMO.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// SUMO answered a command with an error status.
    #[error(transparent)]
    Command(#[from] CommandFailed),
    /// The reply bytes do not decode.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// No reply within the socket read timeout.
    #[error("no reply from SUMO within {0:?}")]
    Timeout(Duration),
    /// The SUMO process ended (or was never reachable); its exit status and the end of its log.
    #[error("SUMO exited ({status}); end of its log:\n{log_tail}")]
    SumoExited {
        /// Exit status as the OS reports it ("exit status: 1", "signal: 9 (SIGKILL)").
        status: String,
        /// The last lines of SUMO's output, if it was logged to a file.
        log_tail: String,
    },
    /// SUMO speaks another TraCI API version.
    #[error("SUMO speaks TraCI API {found} ({software}); this client needs {expected}")]
    Version {
        /// Version this client speaks.
        expected: i32,
        /// Version SUMO reported.
        found: i32,
        /// SUMO's software string.
        software: String,
    },
    /// The SUMO binary or its options are not usable.
    #[error("cannot start SUMO: {0}")]
    Spawn(String),
    /// An earlier I/O error or timeout left the connection unusable (the framing of the
    /// stream is lost); start a new client.
    #[error("the TraCI connection is unusable after an earlier I/O error or timeout")]
    Closed,
    /// A request this client cannot encode (for example a string longer than 2 GiB).
    #[error("cannot encode request: {0}")]
    Encode(&'static str),
    /// The answer at this index is not a value (it belongs to a set, a subscription or the step).
    #[error("answer {0} is not a value")]
    NotAValue(usize),
    /// Any other socket or file error.
    #[error("I/O error talking to SUMO: {0}")]
    Io(#[from] std::io::Error),
}

/// Result alias of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;
