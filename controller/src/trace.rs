//! Traces: what a car's controller received and what it commanded, in order and with
//! their timestamps, so that a run can be replayed elsewhere (a firmware image, a later
//! build) and checked command for command.
//!
//! # Format, version 4
//!
//! - The file starts with [`MAGIC`] (8 bytes) and [`VERSION`] (`u16`, little endian).
//! - Then frames: a `u16` little-endian length and that many bytes of one [`Record`] in
//!   postcard (the serde format of the flash blob; field order as declared here).
//! - The first record is a [`Record::Policy`] naming the policy; every controller that
//!   the trace holds begins with a [`Record::Start`] (its configuration: a new controller
//!   is built from it), followed by the [`Record::Message`]s it received and one
//!   [`Record::Tick`] per tick with the command that tick returned.
//! - A change of layout (a field, a record kind, the framing) is a new version; readers
//!   refuse versions they do not know. Version 2: the controller configuration's shield
//!   has the DRAC settings; version 3: the configuration has `target_grace_ms`; version
//!   4: the shield has its braking model.
//!
//! Reading needs neither `std` nor an allocator ([`TraceReader`] iterates over a byte
//! slice); writing a record takes a caller's buffer ([`encode_record`]). [`replay`] runs
//! a trace through fresh controllers and reports the first tick whose command differs,
//! bit for bit.

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::messages::Message;
use crate::policy::Policy;
use crate::state_machine::{Command, Controller, ControllerConfig, LastDecision};

/// The first 8 bytes of a trace.
pub const MAGIC: [u8; 8] = *b"PJTRACE\0";
/// The format version this code reads and writes.
pub const VERSION: u16 = 4;
/// Bytes before the first frame: the magic and the version.
pub const FILE_HEADER_LEN: usize = MAGIC.len() + 2;
/// The longest record [`encode_record`] writes, bytes (far more than the largest record
/// needs; a reader takes any frame length).
pub const MAX_RECORD_LEN: usize = 512;
/// The longest frame: a record and its 2-byte length.
pub const MAX_FRAME_LEN: usize = MAX_RECORD_LEN + 2;

/// The longest policy name a trace keeps, bytes.
pub const POLICY_NAME_LEN: usize = 96;

/// One entry of a trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// Which policy drove (for example `model:models/ppo-ttc-veto.blob` or `scripted`).
    Policy(heapless::String<POLICY_NAME_LEN>),
    /// A new controller starts with this configuration (one per join attempt).
    Start(ControllerConfig),
    /// A message the controller received.
    Message(Message),
    /// A tick at `now_ms` and the command it returned.
    Tick {
        /// The tick's time, ms.
        now_ms: u64,
        /// What the controller commanded.
        command: Command,
    },
}

/// What is wrong with a trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceError {
    /// It does not start with [`MAGIC`].
    NotATrace,
    /// It is of a version this code does not read.
    Version(u16),
    /// It ends inside the frame that starts at byte `at`.
    Truncated {
        /// Where the frame starts.
        at: usize,
    },
    /// The record of the frame at byte `at` does not decode, or does not fill its frame.
    BadRecord {
        /// Where the frame starts.
        at: usize,
    },
    /// A record came before the [`Record::Start`] that gives it a controller.
    NoController {
        /// Where its frame starts.
        at: usize,
    },
    /// The buffer given for encoding is too small.
    BufferTooSmall,
}

impl core::fmt::Display for TraceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TraceError::NotATrace => write!(f, "not a trace (no PJTRACE magic)"),
            TraceError::Version(v) => {
                write!(
                    f,
                    "trace format version {v}; this build reads version {VERSION}"
                )
            }
            TraceError::Truncated { at } => {
                write!(f, "the trace ends inside the frame at byte {at}")
            }
            TraceError::BadRecord { at } => write!(f, "the record at byte {at} does not decode"),
            TraceError::NoController { at } => {
                write!(
                    f,
                    "the record at byte {at} comes before any controller start"
                )
            }
            TraceError::BufferTooSmall => write!(f, "the buffer is too small for the record"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TraceError {}

/// The file header: [`MAGIC`] and [`VERSION`].
pub fn file_header() -> [u8; FILE_HEADER_LEN] {
    let mut header = [0u8; FILE_HEADER_LEN];
    let (magic, version) = header.split_at_mut(MAGIC.len());
    magic.copy_from_slice(&MAGIC);
    version.copy_from_slice(&VERSION.to_le_bytes());
    header
}

/// Encodes `record` as one frame into `out`; returns the frame's length.
pub fn encode_record(record: &Record, out: &mut [u8]) -> Result<usize, TraceError> {
    let (length, body) = out
        .split_at_mut_checked(2)
        .ok_or(TraceError::BufferTooSmall)?;
    let body_len = body.len().min(MAX_RECORD_LEN);
    let body = body.get_mut(..body_len).ok_or(TraceError::BufferTooSmall)?;
    let used = postcard::to_slice(record, body)
        .map_err(|_| TraceError::BufferTooSmall)?
        .len();
    let n = u16::try_from(used).map_err(|_| TraceError::BufferTooSmall)?;
    length.copy_from_slice(&n.to_le_bytes());
    Ok(used + 2)
}

/// The records of a trace, in order; stops at the first error.
#[derive(Debug, Clone)]
pub struct TraceReader<'a> {
    bytes: &'a [u8],
    position: usize,
    failed: bool,
}

impl<'a> TraceReader<'a> {
    /// Checks the file header of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Result<TraceReader<'a>, TraceError> {
        let magic = bytes.get(..MAGIC.len()).ok_or(TraceError::NotATrace)?;
        if magic != MAGIC {
            return Err(TraceError::NotATrace);
        }
        let version = bytes
            .get(MAGIC.len()..FILE_HEADER_LEN)
            .and_then(|v| v.try_into().ok())
            .map(u16::from_le_bytes)
            .ok_or(TraceError::Truncated { at: MAGIC.len() })?;
        if version != VERSION {
            return Err(TraceError::Version(version));
        }
        Ok(TraceReader {
            bytes,
            position: FILE_HEADER_LEN,
            failed: false,
        })
    }

    /// Where the next frame starts.
    pub fn position(&self) -> usize {
        self.position
    }

    fn frame(&mut self) -> Result<Record, TraceError> {
        let at = self.position;
        let length = self
            .bytes
            .get(at..at + 2)
            .and_then(|l| l.try_into().ok())
            .map(u16::from_le_bytes)
            .ok_or(TraceError::Truncated { at })?;
        let length = usize::from(length);
        let body = self
            .bytes
            .get(at + 2..at + 2 + length)
            .ok_or(TraceError::Truncated { at })?;
        let (record, rest) =
            postcard::take_from_bytes::<Record>(body).map_err(|_| TraceError::BadRecord { at })?;
        if !rest.is_empty() {
            return Err(TraceError::BadRecord { at });
        }
        self.position = at + 2 + length;
        Ok(record)
    }
}

impl Iterator for TraceReader<'_> {
    type Item = Result<Record, TraceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.position >= self.bytes.len() {
            return None;
        }
        let record = self.frame();
        self.failed = record.is_err();
        Some(record)
    }
}

/// What a replay found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Replayed {
    /// Controllers started.
    pub controllers: u32,
    /// Ticks run (a differing one included).
    pub ticks: u64,
    /// Messages fed.
    pub messages: u64,
    /// The first tick whose command differs from the trace's (bit for bit), if any.
    pub first_difference: Option<Difference>,
}

/// A tick that commanded otherwise than the trace says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    /// Which tick, counted over the whole trace from 0.
    pub tick: u64,
    /// Its time, ms.
    pub now_ms: u64,
    /// What the trace holds.
    pub recorded: Command,
    /// What the controller commanded now.
    pub replayed: Command,
}

/// The same command, to the bit of its acceleration.
pub fn same_command(a: &Command, b: &Command) -> bool {
    a.acceleration.to_bits() == b.acceleration.to_bits()
        && a.lane_change == b.lane_change
        && a.state == b.state
        && a.reason == b.reason
}

/// One replayed tick: what the trace holds and what the controller commanded now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayedTick {
    /// Which tick, counted over the whole trace from 0.
    pub index: u64,
    /// Its time, ms.
    pub now_ms: u64,
    /// What the trace holds.
    pub recorded: Command,
    /// What the controller commanded now.
    pub replayed: Command,
    /// The action the policy asked for, when this tick ran it (one tick in five with the
    /// default 0.5 s decision interval).
    pub decided: Option<Action>,
}

impl ReplayedTick {
    /// The replayed command is the recorded one, bit for bit.
    pub fn matches(&self) -> bool {
        same_command(&self.recorded, &self.replayed)
    }
}

/// A replay driven one tick at a time, so that a caller can watch (print, time) each
/// tick: [`Replayer::next_tick`] feeds the records up to the next [`Record::Tick`], and
/// [`Replayer::tick`] runs that tick. [`replay`] is this loop, stopping at the first
/// difference.
#[derive(Debug)]
pub struct Replayer<'t, 'p, P: Policy> {
    reader: TraceReader<'t>,
    policy: &'p P,
    controller: Option<Controller<&'p P>>,
    due: Option<(u64, Command)>,
    replayed: Replayed,
}

impl<'t, 'p, P: Policy> Replayer<'t, 'p, P> {
    /// A replay of `trace` with `policy` (checks the trace's header).
    pub fn new(trace: &'t [u8], policy: &'p P) -> Result<Self, TraceError> {
        Ok(Replayer {
            reader: TraceReader::new(trace)?,
            policy,
            controller: None,
            due: None,
            replayed: Replayed {
                controllers: 0,
                ticks: 0,
                messages: 0,
                first_difference: None,
            },
        })
    }

    /// Starts controllers and feeds messages up to the next tick record; `Ok(false)` at
    /// the end of the trace. A tick already due is left due.
    pub fn next_tick(&mut self) -> Result<bool, TraceError> {
        while self.due.is_none() {
            let at = self.reader.position();
            let Some(record) = self.reader.next() else {
                return Ok(false);
            };
            match record? {
                Record::Policy(_) => {}
                Record::Start(config) => {
                    self.controller = Some(Controller::new(config, self.policy));
                    self.replayed.controllers += 1;
                }
                Record::Message(message) => {
                    let c = self
                        .controller
                        .as_mut()
                        .ok_or(TraceError::NoController { at })?;
                    // A rejected message was rejected when recorded too; the tick shows it.
                    let _ = c.receive(message);
                    self.replayed.messages += 1;
                }
                Record::Tick { now_ms, command } => {
                    if self.controller.is_none() {
                        return Err(TraceError::NoController { at });
                    }
                    self.due = Some((now_ms, command));
                }
            }
        }
        Ok(true)
    }

    /// Runs the tick [`Replayer::next_tick`] found (`None` when none is due) and records
    /// the first difference.
    pub fn tick(&mut self) -> Option<ReplayedTick> {
        let (now_ms, recorded) = self.due.take()?;
        let c = self.controller.as_mut()?;
        let replayed = c.tick(now_ms);
        let decided = c
            .last_decision()
            .filter(|d| d.time_ms == now_ms)
            .map(|d| d.requested);
        let tick = ReplayedTick {
            index: self.replayed.ticks,
            now_ms,
            recorded,
            replayed,
            decided,
        };
        self.replayed.ticks += 1;
        if !tick.matches() && self.replayed.first_difference.is_none() {
            self.replayed.first_difference = Some(Difference {
                tick: tick.index,
                now_ms,
                recorded,
                replayed,
            });
        }
        Some(tick)
    }

    /// The running controller's last policy decision ([`Controller::last_decision`]).
    pub fn last_decision(&self) -> Option<&LastDecision> {
        self.controller.as_ref()?.last_decision()
    }

    /// What the replay found so far.
    pub fn replayed(&self) -> Replayed {
        self.replayed
    }
}

/// Feeds every message of `trace` to fresh controllers running `policy` (one per
/// [`Record::Start`]), ticks them when the trace did and compares each command with the
/// recorded one; stops at the first difference.
pub fn replay<P: Policy>(trace: &[u8], policy: &P) -> Result<Replayed, TraceError> {
    let mut replayer = Replayer::new(trace, policy)?;
    while replayer.next_tick()? {
        if replayer.tick().is_some_and(|t| !t.matches()) {
            break;
        }
    }
    Ok(replayer.replayed())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::Baseline;
    use crate::messages::PlatoonInfo;
    use crate::perception::VehicleState;
    use crate::JoinState;

    /// A short trace recorded from a controller: cruising, a join request, ticks.
    fn recorded() -> ([u8; 4096], usize) {
        let mut out = [0u8; 4096];
        out[..FILE_HEADER_LEN].copy_from_slice(&file_header());
        let mut n = FILE_HEADER_LEN;
        let push = |r: &Record, out: &mut [u8; 4096], n: &mut usize| {
            *n += encode_record(r, &mut out[*n..]).unwrap();
        };
        let policy = heapless::String::try_from("baseline").unwrap();
        push(&Record::Policy(policy), &mut out, &mut n);
        let config = ControllerConfig::DEFAULT;
        push(&Record::Start(config), &mut out, &mut n);
        let mut car = Controller::new(config, Baseline::default());
        for tick in 0..12u64 {
            let now = tick * 100;
            let mut messages = heapless::Vec::<Message, 8>::new();
            for role in crate::SensorRole::ALL {
                messages
                    .push(Message::Sensor {
                        time_ms: now,
                        role,
                        state: None,
                    })
                    .unwrap();
            }
            let ego = VehicleState::car(1000.0 + 2.5 * tick as f32, 25.0, 0);
            messages
                .push(Message::EgoState {
                    time_ms: now,
                    state: ego,
                })
                .unwrap();
            messages
                .push(Message::V2v {
                    time_ms: now,
                    vehicle_id: 12,
                    state: VehicleState::car(990.0 + 3.0 * tick as f32, 30.0, 1),
                    platoon: PlatoonInfo {
                        platoon_id: 1,
                        index: 0,
                        size: 1,
                    },
                })
                .unwrap();
            if tick == 2 {
                messages
                    .push(Message::JoinRequest {
                        time_ms: now,
                        platoon_id: 1,
                    })
                    .unwrap();
            }
            for m in messages {
                let _ = car.receive(m);
                push(&Record::Message(m), &mut out, &mut n);
            }
            let command = car.tick(now);
            push(
                &Record::Tick {
                    now_ms: now,
                    command,
                },
                &mut out,
                &mut n,
            );
        }
        assert_ne!(car.state(), JoinState::Cruising, "the join began");
        (out, n)
    }

    #[test]
    fn a_recorded_trace_replays_to_the_same_commands() {
        let (bytes, n) = recorded();
        let r = replay(&bytes[..n], &Baseline::default()).unwrap();
        assert_eq!(
            (r.controllers, r.ticks, r.messages, r.first_difference),
            (1, 12, 73, None)
        );
        let records: Result<heapless::Vec<Record, 128>, _> =
            TraceReader::new(&bytes[..n]).unwrap().collect();
        let records = records.unwrap();
        assert!(matches!(&records[0], Record::Policy(p) if p == "baseline"));
        assert_eq!(records.len(), 1 + 1 + 73 + 12);
    }

    /// Stepping tick by tick: every tick comes out once, in order, and the policy's
    /// decisions show on the ticks that ran it (at the request, then every 0.5 s).
    #[test]
    fn the_replayer_shows_each_tick_and_its_decision() {
        let (bytes, n) = recorded();
        let policy = Baseline::default();
        let mut replayer = Replayer::new(&bytes[..n], &policy).unwrap();
        let mut ticks = heapless::Vec::<ReplayedTick, 16>::new();
        while replayer.next_tick().unwrap() {
            // Asking again before the tick runs finds the same tick still due.
            assert!(replayer.next_tick().unwrap());
            let tick = replayer.tick().unwrap();
            // The last decision is this tick's exactly when it decided.
            let last = replayer.last_decision().map(|d| (d.time_ms, d.requested));
            if let Some(action) = tick.decided {
                assert_eq!(last, Some((tick.now_ms, action)));
            } else {
                assert_ne!(last.map(|(t, _)| t), Some(tick.now_ms));
            }
            ticks.push(tick).unwrap();
            assert!(replayer.tick().is_none(), "one tick per record");
        }
        assert_eq!(ticks.len(), 12);
        for (i, t) in ticks.iter().enumerate() {
            assert_eq!((t.index, t.now_ms), (i as u64, i as u64 * 100));
            assert!(t.matches());
        }
        let decided: heapless::Vec<u64, 16> = ticks
            .iter()
            .filter(|t| t.decided.is_some())
            .map(|t| t.index)
            .collect();
        assert_eq!(decided, [2, 7]);
        assert_eq!(replayer.replayed(), replay(&bytes[..n], &policy).unwrap());
    }

    #[test]
    fn another_policy_differs_and_the_first_difference_is_reported() {
        let (bytes, n) = recorded();
        // A policy that always brakes: the first decision (at the request, tick 2)
        // commands otherwise; the ticks before it replay alike.
        let r = replay(&bytes[..n], &Always(crate::Action::Brake2)).unwrap();
        let d = r.first_difference.expect("a difference");
        assert_eq!((d.tick, d.now_ms), (2, 200));
        assert_eq!(r.ticks, 3, "the differing tick counts as run");
        assert!(!same_command(&d.recorded, &d.replayed));
        // Bit for bit: -0.0 == 0.0 as numbers, not as commands.
        let zero = d.recorded;
        let negative_zero = Command {
            acceleration: -0.0,
            ..Command {
                acceleration: 0.0,
                ..zero
            }
        };
        assert!(!same_command(
            &Command {
                acceleration: 0.0,
                ..zero
            },
            &negative_zero
        ));
    }

    struct Always(crate::Action);
    impl Policy for Always {
        fn decide(&self, _: &crate::Observation) -> crate::Decision {
            crate::Decision {
                action: self.0,
                outputs: [0.0; 6],
            }
        }
    }

    #[test]
    fn bad_traces_are_named() {
        let (bytes, n) = recorded();
        assert_eq!(
            TraceReader::new(b"PJTRACE").unwrap_err(),
            TraceError::NotATrace
        );
        assert_eq!(
            TraceReader::new(b"NOTATRACE!").unwrap_err(),
            TraceError::NotATrace
        );
        // A version 1 trace (before the shield's DRAC settings), a version 2 one (before
        // the join's grace period), a version 3 one (before the shield's braking model)
        // and a future one.
        for version in [1, 2, 3, 5] {
            let mut other = bytes;
            other[8] = version;
            assert_eq!(
                TraceReader::new(&other[..n]).unwrap_err(),
                TraceError::Version(u16::from(version))
            );
        }
        assert_eq!(
            TraceReader::new(&bytes[..9]).unwrap_err(),
            TraceError::Truncated { at: 8 }
        );
        // Cut inside the last frame: the records before it still come, then the error.
        let mut reader = TraceReader::new(&bytes[..n - 3]).unwrap();
        let last = reader.by_ref().take_while(Result::is_ok).count();
        assert_eq!(last, 1 + 1 + 73 + 11);
        assert!(matches!(
            replay(&bytes[..n - 3], &Baseline::default()),
            Err(TraceError::Truncated { .. })
        ));
        // A frame whose record does not decode, and one longer than allowed.
        let mut bad = bytes;
        bad[FILE_HEADER_LEN + 2] = 0xff;
        assert_eq!(
            replay(&bad[..n], &Baseline::default()),
            Err(TraceError::BadRecord {
                at: FILE_HEADER_LEN
            })
        );
        let mut long = bytes;
        long[FILE_HEADER_LEN..FILE_HEADER_LEN + 2].copy_from_slice(&600u16.to_le_bytes());
        assert_eq!(
            TraceReader::new(&long[..n]).unwrap().next(),
            Some(Err(TraceError::BadRecord {
                at: FILE_HEADER_LEN
            }))
        );
        // A message before any controller.
        let mut orphan = [0u8; 128];
        orphan[..FILE_HEADER_LEN].copy_from_slice(&file_header());
        let m = Record::Message(Message::JoinRequest {
            time_ms: 0,
            platoon_id: 1,
        });
        let k = encode_record(&m, &mut orphan[FILE_HEADER_LEN..]).unwrap();
        assert_eq!(
            replay(&orphan[..FILE_HEADER_LEN + k], &Baseline::default()),
            Err(TraceError::NoController {
                at: FILE_HEADER_LEN
            })
        );
        assert_eq!(
            encode_record(&m, &mut [0u8; 3]),
            Err(TraceError::BufferTooSmall)
        );
        assert_eq!(
            encode_record(&m, &mut [0u8; 1]),
            Err(TraceError::BufferTooSmall)
        );
    }

    /// After an error the reader stops.
    #[test]
    fn a_reader_stops_at_its_first_error() {
        let (bytes, n) = recorded();
        let mut long = bytes;
        long[FILE_HEADER_LEN..FILE_HEADER_LEN + 2].copy_from_slice(&600u16.to_le_bytes());
        let mut reader = TraceReader::new(&long[..n]).unwrap();
        assert!(matches!(reader.next(), Some(Err(_))));
        assert_eq!(reader.next(), None);
    }

    /// The largest record (a configuration) fits a frame buffer, which is a record and
    /// its 2-byte length.
    #[test]
    fn frames_hold_the_largest_record() {
        assert_eq!(MAX_FRAME_LEN, MAX_RECORD_LEN + 2);
        assert_eq!(FILE_HEADER_LEN, 10);
        let mut frame = [0u8; MAX_FRAME_LEN];
        let n = encode_record(&Record::Start(ControllerConfig::DEFAULT), &mut frame).unwrap();
        assert!(n > 100 && n < MAX_FRAME_LEN, "{n}");
        assert_eq!(usize::from(u16::from_le_bytes([frame[0], frame[1]])), n - 2);
    }

    #[test]
    fn errors_say_what_is_wrong() {
        use core::fmt::Write as _;
        let texts = [
            (TraceError::NotATrace, "not a trace (no PJTRACE magic)"),
            (
                TraceError::Version(5),
                "trace format version 5; this build reads version 4",
            ),
            (
                TraceError::Truncated { at: 12 },
                "the trace ends inside the frame at byte 12",
            ),
            (
                TraceError::BadRecord { at: 12 },
                "the record at byte 12 does not decode",
            ),
            (
                TraceError::NoController { at: 12 },
                "the record at byte 12 comes before any controller start",
            ),
            (
                TraceError::BufferTooSmall,
                "the buffer is too small for the record",
            ),
        ];
        for (e, text) in texts {
            let mut shown = heapless::String::<96>::new();
            write!(shown, "{e}").unwrap();
            assert_eq!(shown, text);
        }
    }
}
