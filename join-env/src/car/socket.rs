//! The bridge to a car's controller running as a separate ECU program on a SocketCAN bus
//! (Linux; `vcan0` in the VM of `hil/vm/vcan-vm.sh` where the kernel has none): it starts
//! one `pj-ecu` process per car, sends each step's frames on the interface
//! ([`super::bus::BusLink`]), waits for the command and status frames up to a deadline,
//! logs every frame in candump's format and times the loop. Frame faults
//! ([`super::frame_faults`]) sit between the bridge and the bus when asked. The full
//! command and decision of each tick come from the ECU's measurement channel
//! (`can::measure`), never from the bus: what drives the car is only what crossed it.
//! `train eval --runtime vcan` runs it with SUMO and judges the events.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command as Process, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::bus::BusLink;
use super::frame_faults::{FrameFaultCounts, FrameFaultInjector};
use can::measure::{MeasuredTick, TICK_PREFIX};
use can::signals::{decode_command, decode_status};
use can::socket::Bus;
use can::{CandumpLine, CarCommand, Frame};
use controller::state_machine::LastDecision;
use controller::trace::{self, Record};
use controller::{Command, ControllerConfig, Message};

/// What one step over the bus gave.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BridgeTick {
    /// The controller's full command, from the measurement channel.
    pub command: Option<Command>,
    /// The decision it made on this tick, if any.
    pub decision: Option<LastDecision>,
    /// What the car carries out: the command frame's content (the last one held when it
    /// missed the deadline).
    pub actuated: CarCommand,
    /// Frames sent to the ECU.
    pub frames_sent: u64,
    /// Frames received from it.
    pub frames_received: u64,
    /// Frames the ECU dropped since the step before (its status frame says).
    pub ecu_dropped: u64,
    /// The command frame missed the deadline.
    pub missed: bool,
    /// What the frame faults did.
    pub injected: FrameFaultCounts,
}

/// How the ECU runs.
#[derive(Debug, Clone)]
pub struct SocketSettings {
    /// The SocketCAN interface, e.g. `vcan0`.
    pub interface: String,
    /// The `pj-ecu` program.
    pub ecu: PathBuf,
    /// Its policy argument: `scripted` or `model:PATH`.
    pub policy: String,
    /// A candump log of every frame, appended to, if wanted.
    pub log: Option<PathBuf>,
    /// How long the bridge waits for the ECU's two frames after a step's last frame.
    pub deadline: Duration,
}

/// What the real bus did: latency and deadline misses.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SocketCounts {
    /// Steps whose command frame missed the deadline (the last command was held).
    pub deadline_misses: u64,
    /// Steps timed.
    pub steps: u64,
    /// Mean time from a step's first frame sent to the ECU's status frame received, ms.
    pub latency_ms_mean: f64,
    /// The longest such time, ms.
    pub latency_ms_max: f64,
    /// ECU processes started (one per event).
    pub ecus_started: u64,
}

impl SocketCounts {
    /// Adds another run's counts.
    pub fn add(&mut self, o: &SocketCounts) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let SocketCounts {
            steps,
            deadline_misses,
            latency_ms_mean,
            latency_ms_max,
            ecus_started,
        } = *o;
        let total = self.steps + steps;
        if total > 0 {
            self.latency_ms_mean = (self.latency_ms_mean * self.steps as f64
                + latency_ms_mean * steps as f64)
                / total as f64;
        }
        self.steps = total;
        self.deadline_misses += deadline_misses;
        self.latency_ms_max = self.latency_ms_max.max(latency_ms_max);
        self.ecus_started += ecus_started;
    }

    fn record(&mut self, latency: Duration) {
        let ms = latency.as_secs_f64() * 1e3;
        self.latency_ms_mean =
            (self.latency_ms_mean * self.steps as f64 + ms) / (self.steps + 1) as f64;
        self.steps += 1;
        self.latency_ms_max = self.latency_ms_max.max(ms);
    }
}

/// One car: its ECU process and the bridge's end of the bus.
pub struct SocketBridge {
    bus: Bus,
    link: BusLink,
    ecu: Child,
    ecu_out: BufReader<ChildStdout>,
    pending: Vec<Message>,
    held: CarCommand,
    log: Option<(BufWriter<File>, String)>,
    deadline: Duration,
    faults: FrameFaultInjector,
    step: u64,
    start_ms: Option<u64>,
    /// The ECU's dropped-frame count as its last status said.
    ecu_dropped: u64,
}

fn other(what: String) -> io::Error {
    io::Error::other(what)
}

impl SocketBridge {
    /// Starts the car's ECU with `config` and waits until it listens.
    pub fn start(
        settings: &SocketSettings,
        config: &ControllerConfig,
        faults: FrameFaultInjector,
        counts: &mut SocketCounts,
    ) -> io::Result<SocketBridge> {
        // The configuration as a trace's start record (`controller::trace`): f32 limits
        // such as infinities survive it, which JSON cannot hold.
        let mut bytes = trace::file_header().to_vec();
        let mut record = [0u8; trace::MAX_RECORD_LEN + 2];
        let n = trace::encode_record(&Record::Start(*config), &mut record)
            .map_err(|e| other(format!("the ECU's configuration: {e}")))?;
        bytes.extend_from_slice(record.get(..n).unwrap_or_default());
        let config_file = tempfile::Builder::new()
            .prefix("pj-ecu-config")
            .suffix(".pjt")
            .tempfile()?;
        std::fs::write(config_file.path(), &bytes)?;
        let mut ecu = Process::new(&settings.ecu)
            .args([
                "--interface",
                &settings.interface,
                "--policy",
                &settings.policy,
                "--measure",
                "--config",
            ])
            .arg(config_file.path())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| other(format!("starting the ECU {}: {e}", settings.ecu.display())))?;
        let mut ecu_out = BufReader::new(
            ecu.stdout
                .take()
                .ok_or_else(|| other("the ECU's stdout".into()))?,
        );
        let mut line = String::new();
        ecu_out.read_line(&mut line)?;
        if line.trim() != "ready" {
            let _ = ecu.kill();
            return Err(other(format!("the ECU did not get ready: {line:?}")));
        }
        counts.ecus_started += 1;
        let log = match &settings.log {
            Some(path) => Some((
                BufWriter::new(File::options().create(true).append(true).open(path)?),
                settings.interface.clone(),
            )),
            None => None,
        };
        Ok(SocketBridge {
            bus: Bus::open(&settings.interface)?,
            link: BusLink::new(),
            ecu,
            ecu_out,
            pending: Vec::new(),
            held: CarCommand {
                acceleration: 0.0,
                lane_change: None,
            },
            log,
            deadline: settings.deadline,
            faults,
            step: 0,
            start_ms: None,
            ecu_dropped: 0,
        })
    }

    /// Queues a message of the car's for the next step.
    pub fn receive(&mut self, message: Message) {
        self.pending.push(message);
    }

    fn log(&mut self, frame: &Frame) -> io::Result<()> {
        // Wall-clock seconds, as `candump -l` writes them.
        let time_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        if let Some((w, interface)) = &mut self.log {
            writeln!(
                w,
                "{}",
                CandumpLine {
                    time_s,
                    interface,
                    frame
                }
            )?;
        }
        Ok(())
    }

    /// One step at `now`: the frames out, the ECU's answer in (or the deadline), and its
    /// measurement.
    pub fn tick(&mut self, now: u64, counts: &mut SocketCounts) -> io::Result<BridgeTick> {
        let mut step = BridgeTick::default();
        let made = self
            .link
            .step_frames(&self.pending, now)
            .map_err(|e| other(e.to_string()))?;
        self.pending.clear();
        let event_ms = now - *self.start_ms.get_or_insert(now);
        let frames = self.faults.pass(self.step, event_ms, &made);
        self.step += 1;
        step.frames_sent = frames.len() as u64;
        let sent = Instant::now();
        for f in &frames {
            self.bus.send(f)?;
            self.log(f)?;
        }
        let mut answers = Vec::with_capacity(2);
        let (mut command, mut status) = (None, None);
        while command.is_none() || status.is_none() {
            let left = self.deadline.saturating_sub(sent.elapsed());
            let Some(f) = self.bus.receive(left)? else {
                break;
            };
            self.log(&f)?;
            answers.push(f);
            if decode_command(&f).is_ok() {
                command = Some(f);
            } else if decode_status(&f).is_ok() {
                status = Some(f);
            }
        }
        step.frames_received = answers.len() as u64;
        let (received, reported) = self.link.receive(&answers, now);
        match received {
            Some(c) if status.is_some() => {
                counts.record(sent.elapsed());
                self.held = c;
            }
            Some(c) => self.held = c,
            None => {
                counts.deadline_misses += 1;
                step.missed = true;
            }
        }
        // The ECU's status carries its count of dropped frames.
        if let Some(s) = reported {
            let total = u64::from(s.dropped_frames);
            step.ecu_dropped = total.saturating_sub(self.ecu_dropped);
            self.ecu_dropped = total;
        }
        let tick = self.measured(now)?;
        step.command = Some(tick.command);
        step.decision = tick.decision.map(|d| d.to_last_decision());
        step.actuated = self.held;
        step.injected = self.faults.take_counts();
        Ok(step)
    }

    /// The ECU's measurement of the tick at `now` (a late one's lines are skipped).
    fn measured(&mut self, now: u64) -> io::Result<MeasuredTick> {
        let mut line = String::new();
        loop {
            line.clear();
            if self.ecu_out.read_line(&mut line)? == 0 {
                return Err(other("the ECU stopped".into()));
            }
            let Some(json) = line.trim_end().strip_prefix(TICK_PREFIX) else {
                continue;
            };
            let tick: MeasuredTick = serde_json::from_str(json)
                .map_err(|e| other(format!("the ECU's measurement: {e}")))?;
            if tick.time_ms >= now {
                return Ok(tick);
            }
        }
    }
}

impl Drop for SocketBridge {
    fn drop(&mut self) {
        if let Some((w, _)) = &mut self.log {
            let _ = w.flush();
        }
        // The end of its input stops the ECU; it reports and exits.
        drop(self.ecu.stdin.take());
        let mut rest = String::new();
        let _ = io::Read::read_to_string(&mut self.ecu_out, &mut rest);
        let _ = self.ecu.wait();
    }
}
