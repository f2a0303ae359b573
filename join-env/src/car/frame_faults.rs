//! Faults at the frame level, on the bus between the bridge and the ECU (`super::bus`):
//! frames dropped, delayed, duplicated, reordered, their CRC corrupted, their alive
//! counter repeated or skipped, payload bits flipped, or a sender stopped.
//!
//! A [`FrameFaultSpec`] says how much of each; a [`FrameFaultInjector`] applies it to each
//! step's frames with its own seeded random numbers (the same seed, the same faults). The
//! clock frame and the planner's assignment pass untouched: the clock is the loop's step
//! marker, not a message of the car, and the assignment is the planner's link. Per frame,
//! in this order: a stopped sender's frame is gone; then drop; CRC corruption; counter
//! repeat (the counter of the frame sent last on that id, CRC made right) or skip (3 ahead
//! of that one, CRC right); a bit flip; duplication; delay (frames arrive `delay_ms` later,
//! whole steps); what is due is sent, and neighbours swap places with the reorder chance.
//!
//! Spec text (`train eval --runtime can --frame-faults`): comma-separated `key=value`:
//! `drop=P`, `delay=MS` (a multiple of the 100 ms step), `dup=P`, `reorder=P`, `crc=P`,
//! `repeat=P`, `skip=P`, `flip=P`, `stop=MESSAGE@MS` (the DBC's message, e.g.
//! `EgoState@5000`: silent from that time of each event on). Shares are probabilities in
//! [0, 1]; an empty text or `none` is no fault.

use std::collections::VecDeque;
use std::fmt;
use std::str::FromStr;

use can::e2e::{self, Counter, Protected};
use can::rx::ECU_RX;
use can::{frames, Frame, StandardId};

use super::spec::{self, SpecError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The loop's step, ms (frames are delayed by whole steps).
const STEP_MS: u32 = 100;

/// How much of each fault.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct FrameFaultSpec {
    /// Share of frames dropped.
    pub drop: f64,
    /// Every frame arrives this much later, ms (whole steps).
    pub delay_ms: u32,
    /// Share of frames sent twice.
    pub duplicate: f64,
    /// Chance that two neighbours in a step's frames swap places.
    pub reorder: f64,
    /// Share of frames with a wrong CRC.
    pub crc: f64,
    /// Share of frames that repeat the previous counter on their id.
    pub repeat: f64,
    /// Share of frames whose counter skips 3 ahead.
    pub skip: f64,
    /// Share of frames with one payload bit flipped (CRC left as it was).
    pub flip: f64,
    /// A message that stops being sent, and from when in each event, ms.
    #[serde(skip)]
    pub stop: Option<(StandardId, u32)>,
}

impl FrameFaultSpec {
    /// No fault.
    pub const NONE: FrameFaultSpec = FrameFaultSpec {
        drop: 0.0,
        delay_ms: 0,
        duplicate: 0.0,
        reorder: 0.0,
        crc: 0.0,
        repeat: 0.0,
        skip: 0.0,
        flip: 0.0,
        stop: None,
    };

    /// True when it changes nothing.
    pub fn is_none(&self) -> bool {
        *self == FrameFaultSpec::NONE
    }
}

impl FromStr for FrameFaultSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<FrameFaultSpec, SpecError> {
        let mut spec = FrameFaultSpec::NONE;
        for part in spec::parts("frame fault spec", text) {
            let part = part?;
            match part.key {
                "drop" => spec.drop = part.share()?,
                "delay" => {
                    let ms = part.millis()?;
                    if !ms.is_multiple_of(STEP_MS) {
                        return Err(part.error("a delay must be a multiple of the 100 ms step"));
                    }
                    spec.delay_ms = ms;
                }
                "dup" => spec.duplicate = part.share()?,
                "reorder" => spec.reorder = part.share()?,
                "crc" => spec.crc = part.share()?,
                "repeat" => spec.repeat = part.share()?,
                "skip" => spec.skip = part.share()?,
                "flip" => spec.flip = part.share()?,
                "stop" => {
                    let (name, at) = part
                        .value
                        .split_once('@')
                        .ok_or(part.error("stop=MESSAGE@MS, e.g. stop=EgoState@5000"))?;
                    let row = ECU_RX.iter().find(|r| r.name == name).ok_or(
                        part.error("not a message the ECU receives (see can/dbc/platoon.dbc)"),
                    )?;
                    let at: u32 = at
                        .parse()
                        .map_err(|_| part.error("not a whole number of milliseconds"))?;
                    spec.stop = Some((row.id, at));
                }
                _ => {
                    return Err(part.error(
                        "unknown fault (drop, delay, dup, reorder, crc, repeat, skip, flip, stop)",
                    ))
                }
            }
        }
        Ok(spec)
    }
}

impl fmt::Display for FrameFaultSpec {
    /// The spec text, with only what differs from no fault.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        for (key, p) in [
            ("drop", self.drop),
            ("dup", self.duplicate),
            ("reorder", self.reorder),
            ("crc", self.crc),
            ("repeat", self.repeat),
            ("skip", self.skip),
            ("flip", self.flip),
        ] {
            if p > 0.0 {
                parts.push(format!("{key}={p}"));
            }
        }
        if self.delay_ms > 0 {
            parts.push(format!("delay={}", self.delay_ms));
        }
        if let Some((id, at)) = self.stop {
            let name = ECU_RX.iter().find(|r| r.id == id).map_or("?", |r| r.name);
            parts.push(format!("stop={name}@{at}"));
        }
        if parts.is_empty() {
            write!(f, "none")
        } else {
            write!(f, "{}", parts.join(","))
        }
    }
}

/// What an injector did, by fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FrameFaultCounts {
    /// Frames that came in (clock and assignment not counted).
    pub frames: u64,
    /// Dropped.
    pub dropped: u64,
    /// Not sent because their sender had stopped.
    pub stopped: u64,
    /// CRC made wrong.
    pub crc: u64,
    /// Counter repeated.
    pub repeated: u64,
    /// Counter skipped ahead.
    pub skipped: u64,
    /// A bit flipped.
    pub flipped: u64,
    /// Sent twice.
    pub duplicated: u64,
    /// Swapped with a neighbour.
    pub reordered: u64,
}

impl FrameFaultCounts {
    /// Adds another injector's counts.
    pub fn add(&mut self, o: &FrameFaultCounts) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let FrameFaultCounts {
            frames,
            dropped,
            stopped,
            crc,
            repeated,
            skipped,
            flipped,
            duplicated,
            reordered,
        } = *o;
        self.frames += frames;
        self.dropped += dropped;
        self.stopped += stopped;
        self.crc += crc;
        self.repeated += repeated;
        self.skipped += skipped;
        self.flipped += flipped;
        self.duplicated += duplicated;
        self.reordered += reordered;
    }
}

/// Applies a [`FrameFaultSpec`] to the frames of each step of one event.
#[derive(Debug, Clone)]
pub struct FrameFaultInjector {
    spec: FrameFaultSpec,
    rng: ChaCha8Rng,
    /// Frames held back by the delay, with the step they are due at.
    delayed: VecDeque<(u64, Frame)>,
    /// The last counter sent on each id (for repeats).
    last_counter: Vec<(StandardId, Counter)>,
    counts: FrameFaultCounts,
}

fn passes_untouched(frame: &Frame) -> bool {
    let id = frame.id();
    id == <frames::SimClock as Protected>::ID || id == <frames::JoinCommand as Protected>::ID
}

/// The frame with its counter set to `counter` and its CRC made right for it.
fn with_counter(frame: &Frame, counter: Counter) -> Frame {
    let mut data = frame.data().to_vec();
    e2e::reprotect(frame.id(), &mut data, counter);
    Frame::new(u32::from(frame.raw_id()), &data).unwrap_or(*frame)
}

impl FrameFaultInjector {
    /// An injector for one event, seeded.
    pub fn new(spec: FrameFaultSpec, seed: u64) -> Self {
        FrameFaultInjector {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            delayed: VecDeque::new(),
            last_counter: Vec::new(),
            counts: FrameFaultCounts::default(),
        }
    }

    /// What it did so far.
    pub fn counts(&self) -> FrameFaultCounts {
        self.counts
    }

    /// What it did since the last call (or since it was made).
    pub fn take_counts(&mut self) -> FrameFaultCounts {
        std::mem::take(&mut self.counts)
    }

    /// The frames to send for one step: `frames` (the bridge's, in order, the clock last)
    /// after the faults; `event_ms` is the time since the event began.
    pub fn pass(&mut self, step: u64, event_ms: u64, frames: &[Frame]) -> Vec<Frame> {
        let mut untouched = Vec::new();
        let mut now = Vec::new();
        for f in frames {
            if passes_untouched(f) {
                untouched.push(*f);
                continue;
            }
            if self.spec.is_none() {
                self.counts.frames += 1;
                now.push(*f);
                continue;
            }
            self.counts.frames += 1;
            for out in self.one(f, event_ms) {
                self.delayed
                    .push_back((step + u64::from(self.spec.delay_ms / STEP_MS), out));
            }
        }
        while self.delayed.front().is_some_and(|&(due, _)| due <= step) {
            if let Some((_, f)) = self.delayed.pop_front() {
                now.push(f);
            }
        }
        if self.spec.reorder > 0.0 {
            for i in 1..now.len() {
                if self.rng.gen_bool(self.spec.reorder) {
                    now.swap(i - 1, i);
                    self.counts.reordered += 1;
                }
            }
        }
        // The clock closes the step, after the assignment.
        now.extend(untouched);
        now
    }

    /// One frame's faults: what goes out for it (none, one or two frames).
    fn one(&mut self, frame: &Frame, event_ms: u64) -> Vec<Frame> {
        let s = self.spec;
        if s.stop
            .is_some_and(|(id, at)| id == frame.id() && event_ms >= u64::from(at))
        {
            self.counts.stopped += 1;
            return Vec::new();
        }
        if s.drop > 0.0 && self.rng.gen_bool(s.drop) {
            self.counts.dropped += 1;
            return Vec::new();
        }
        let id = frame.id();
        let previous = self
            .last_counter
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, c)| *c);
        let mut out = *frame;
        if s.crc > 0.0 && self.rng.gen_bool(s.crc) {
            let mut data = out.data().to_vec();
            if let Some(b) = data.first_mut() {
                *b ^= 0x5a;
            }
            out = Frame::new(u32::from(out.raw_id()), &data).unwrap_or(out);
            self.counts.crc += 1;
        } else if s.repeat > 0.0 && previous.is_some() && self.rng.gen_bool(s.repeat) {
            if let Some(p) = previous {
                out = with_counter(&out, p);
                self.counts.repeated += 1;
            }
        } else if s.skip > 0.0 && previous.is_some() && self.rng.gen_bool(s.skip) {
            if let Some(p) = previous {
                out = with_counter(&out, p.next().next().next());
                self.counts.skipped += 1;
            }
        }
        if s.flip > 0.0 && self.rng.gen_bool(s.flip) {
            let mut data = out.data().to_vec();
            // A bit of the payload after the CRC and counter byte.
            let bits = data.len().saturating_sub(2) * 8;
            if bits > 0 {
                let bit = 16 + self.rng.gen_range(0..bits);
                if let Some(b) = data.get_mut(bit / 8) {
                    *b ^= 1 << (bit % 8);
                }
                out = Frame::new(u32::from(out.raw_id()), &data).unwrap_or(out);
                self.counts.flipped += 1;
            }
        }
        // The counter as sent: a stuck counter repeats what went out last.
        if let Some(c) = e2e::counter_of(out.data()) {
            match self.last_counter.iter_mut().find(|(i, _)| *i == id) {
                Some(slot) => slot.1 = c,
                None => self.last_counter.push((id, c)),
            }
        }
        if s.duplicate > 0.0 && self.rng.gen_bool(s.duplicate) {
            self.counts.duplicated += 1;
            return vec![out, out];
        }
        vec![out]
    }
}

#[cfg(test)]
mod tests;
