//! The car's controller as a separate ECU program on a SocketCAN bus (Linux; `vcan0` in
//! the VM of `hil/vm/vcan-vm.sh` where the kernel has none): one `pj-ecu` process per
//! event (one car), the step's frames sent on the interface, its command and status
//! frames awaited up to a deadline and the command carried out. The evaluation's
//! bookkeeping (the full command and decision of each tick) comes from the ECU's
//! measurement channel (`can::measure`), never from the bus; what drives the car is only
//! what crossed the bus.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command as Process, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use can::measure::{MeasuredTick, TICK_PREFIX};
use can::signals::{decode_command, decode_status};
use can::socket::Bus;
use can::{CandumpLine, CarCommand, Frame};
use controller::state_machine::LastDecision;
use controller::trace::{self, Record};
use controller::{Command, ControllerConfig, Message};
use sim_bridge::sil::bus::BusLink;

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
        let steps = self.steps + o.steps;
        if steps > 0 {
            self.latency_ms_mean = (self.latency_ms_mean * self.steps as f64
                + o.latency_ms_mean * o.steps as f64)
                / steps as f64;
        }
        self.steps = steps;
        self.deadline_misses += o.deadline_misses;
        self.latency_ms_max = self.latency_ms_max.max(o.latency_ms_max);
        self.ecus_started += o.ecus_started;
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
pub(super) struct SocketCar {
    bus: Bus,
    link: BusLink,
    ecu: Child,
    ecu_out: BufReader<ChildStdout>,
    pending: Vec<Message>,
    held: CarCommand,
    last_decision: Option<LastDecision>,
    log: Option<(BufWriter<File>, String)>,
    deadline: Duration,
}

fn other(what: String) -> io::Error {
    io::Error::other(what)
}

impl SocketCar {
    /// Starts the event's ECU with `config` and waits until it listens.
    pub(super) fn start(
        settings: &SocketSettings,
        config: &ControllerConfig,
        counts: &mut SocketCounts,
    ) -> io::Result<SocketCar> {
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
        Ok(SocketCar {
            bus: Bus::open(&settings.interface)?,
            link: BusLink::new(),
            ecu,
            ecu_out,
            pending: Vec::new(),
            held: CarCommand {
                acceleration: 0.0,
                lane_change: None,
            },
            last_decision: None,
            log,
            deadline: settings.deadline,
        })
    }

    pub(super) fn receive(&mut self, message: Message) {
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
    pub(super) fn tick(
        &mut self,
        now: u64,
        counts: &mut SocketCounts,
    ) -> io::Result<(Command, CarCommand)> {
        let frames = self
            .link
            .step_frames(&self.pending, now)
            .map_err(|e| other(e.to_string()))?;
        self.pending.clear();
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
        match self.link.receive(&answers, now).0 {
            Some(c) if status.is_some() => {
                counts.record(sent.elapsed());
                self.held = c;
            }
            Some(c) => self.held = c,
            None => counts.deadline_misses += 1,
        }
        let tick = self.measured(now)?;
        self.last_decision = tick.decision.map(|d| d.to_last_decision());
        Ok((tick.command, self.held))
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

    pub(super) fn last_decision(&self) -> Option<&LastDecision> {
        self.last_decision.as_ref()
    }
}

impl Drop for SocketCar {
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
