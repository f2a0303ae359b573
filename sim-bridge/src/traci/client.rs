//! The connection to SUMO: one round trip per [`Batch`].

use std::io::{self, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

use super::batch::{Arg, Batch};
use super::error::{DecodeError, Error, Problem, Result};
use super::ids::{cmd, gui, simulation, vehicle, API_VERSION};
use super::process::{SumoConfig, SumoProcess};
use super::reply::{Answer, Replies, SubscriptionResults, VarValues};
use super::value::{Collision, Value};

/// Largest reply accepted (a guard against a corrupt length, not a real limit: a step
/// with 200 vehicles and 10 variables is about 30 KiB).
const MAX_REPLY: usize = 256 * 1024 * 1024;

/// A TraCI connection, optionally owning the SUMO process it talks to.
///
/// Every call is one round trip. [`Client::execute`] sends a whole [`Batch`] in one
/// message; the single-command methods (`vehicle_speed`, `set_vehicle_speed`, ...) are
/// conveniences for set-up and tests and return SUMO's refusal as
/// [`Error::Command`]. After an I/O error or a timeout the connection is unusable
/// (further calls give [`Error::Closed`]); a reply that does not decode leaves it usable.
#[derive(Debug)]
pub struct Client {
    writer: TcpStream,
    reader: BufReader<TcpStream>,
    reply_timeout: Duration,
    send: Vec<u8>,
    recv: Vec<u8>,
    replies: Replies,
    scratch: Batch,
    step_batch: Batch,
    broken: bool,
    // Declared last: dropped (SUMO killed and reaped) after the sockets are closed.
    process: Option<SumoProcess>,
}

impl Client {
    /// Starts SUMO for `config`, connects to it and checks the API version. If another
    /// process took the chosen port before SUMO could bind it, SUMO is started again on a
    /// new port (up to 3 attempts).
    pub fn spawn(config: &SumoConfig) -> Result<Client> {
        let mut attempt = 1;
        loop {
            match Client::spawn_once(config) {
                Err(Error::SumoExited { log_tail, .. })
                    if attempt < SPAWN_ATTEMPTS && is_port_clash(&log_tail) =>
                {
                    attempt += 1;
                }
                result => return result,
            }
        }
    }

    fn spawn_once(config: &SumoConfig) -> Result<Client> {
        let (mut process, addr) = SumoProcess::start(config)?;
        let deadline = Instant::now() + config.connect_timeout;
        let stream = loop {
            match TcpStream::connect_timeout(&addr, Duration::from_secs(1)) {
                Ok(stream) => break stream,
                Err(e) => {
                    if let Some(status) = process.try_exit() {
                        return Err(process.exited_error(status));
                    }
                    if Instant::now() >= deadline {
                        return Err(Error::Spawn(format!(
                            "no TraCI server on {addr} after {:?} ({e}); SUMO log:\n{}",
                            config.connect_timeout,
                            process.log_tail()
                        )));
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        };
        let mut client = Client::from_stream(stream, config.reply_timeout, Some(process))?;
        let (api, software) = client.version()?;
        if api != API_VERSION {
            return Err(Error::Version {
                expected: API_VERSION,
                found: api,
                software,
            });
        }
        Ok(client)
    }

    /// Connects to a TraCI server that is already running (no process is owned).
    pub fn connect(addr: SocketAddr, reply_timeout: Duration) -> Result<Client> {
        let stream = TcpStream::connect_timeout(&addr, reply_timeout)?;
        Client::from_stream(stream, reply_timeout, None)
    }

    fn from_stream(
        stream: TcpStream,
        reply_timeout: Duration,
        process: Option<SumoProcess>,
    ) -> Result<Client> {
        // Requests are written whole; Nagle would hold each one back for the previous ACK.
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(reply_timeout))?;
        stream.set_write_timeout(Some(reply_timeout))?;
        let reader = BufReader::with_capacity(64 * 1024, stream.try_clone()?);
        let mut step_batch = Batch::new();
        step_batch.simulation_step(0.0);
        Ok(Client {
            writer: stream,
            reader,
            reply_timeout,
            send: Vec::with_capacity(4096),
            recv: Vec::with_capacity(64 * 1024),
            replies: Replies::new(),
            scratch: Batch::new(),
            step_batch,
            broken: false,
            process,
        })
    }

    /// Process id of the SUMO this client started.
    pub fn sumo_pid(&self) -> Option<u32> {
        self.process.as_ref().map(SumoProcess::pid)
    }

    /// SUMO's log file (stdout and stderr) if this client started it.
    pub fn log_path(&self) -> Option<&Path> {
        self.process.as_ref().map(SumoProcess::log_path)
    }

    /// Sends every command of `batch` in one message and decodes the answers in order.
    /// A command SUMO refuses is an [`Answer::Failed`] (the others still ran); only
    /// transport, decoding and process errors are `Err`.
    pub fn execute(&mut self, batch: &Batch) -> Result<&Replies> {
        self.round_trip(batch)?;
        Ok(&self.replies)
    }

    /// One simulation step with nothing else; returns the subscription results.
    pub fn step(&mut self) -> Result<&SubscriptionResults> {
        let batch = std::mem::take(&mut self.step_batch);
        let result = self.round_trip(&batch);
        self.step_batch = batch;
        result?;
        self.replies.check()?;
        Ok(self.replies.step())
    }

    /// The subscription results of the last step sent (by [`Client::step`] or a batch).
    pub fn step_results(&self) -> &SubscriptionResults {
        self.replies.step()
    }

    /// TraCI API version and SUMO's software string.
    pub fn version(&mut self) -> Result<(i32, String)> {
        match self.single(Batch::get_version)? {
            Answer::Version { api, software } => Ok((*api, software.clone())),
            _ => Err(Error::NotAValue(0)),
        }
    }

    /// Tells SUMO to close and waits (up to 5 s) for the process to end; kills it otherwise.
    pub fn close(mut self) -> Result<()> {
        let mut batch = Batch::new();
        batch.close();
        let result = self.round_trip(&batch).map(|_| ());
        if let Some(process) = self.process.as_mut() {
            if process.wait_exit(Duration::from_secs(5)).is_none() {
                process.kill();
            }
        }
        result
    }

    // ---- single-command conveniences ------------------------------------------------

    /// Gets any variable (one round trip).
    pub fn get(
        &mut self,
        get_command: u8,
        var: u8,
        object: &str,
        param: Option<Arg<'_>>,
    ) -> Result<Value> {
        match self.single(|b| b.get(get_command, var, object, param))? {
            Answer::Value(value) => Ok(value.clone()),
            _ => Err(Error::NotAValue(0)),
        }
    }

    /// Sets any variable (one round trip).
    pub fn set(&mut self, set_command: u8, var: u8, object: &str, value: Arg<'_>) -> Result<()> {
        self.single(|b| b.set(set_command, var, object, value))
            .map(|_| ())
    }

    /// A double vehicle variable (speed, lane position, acceleration, length, ...).
    pub fn vehicle_f64(&mut self, var: u8, vehicle_id: &str) -> Result<f64> {
        let value = self.get(cmd::GET_VEHICLE_VARIABLE, var, vehicle_id, None)?;
        value
            .as_f64()
            .ok_or_else(|| type_error("vehicle variable", &value))
    }

    /// Speed in m/s.
    pub fn vehicle_speed(&mut self, vehicle_id: &str) -> Result<f64> {
        self.vehicle_f64(vehicle::SPEED, vehicle_id)
    }

    /// Distance of the front bumper from the lane start, m.
    pub fn vehicle_lane_position(&mut self, vehicle_id: &str) -> Result<f64> {
        self.vehicle_f64(vehicle::LANE_POSITION, vehicle_id)
    }

    /// Current acceleration, m/s^2.
    pub fn vehicle_acceleration(&mut self, vehicle_id: &str) -> Result<f64> {
        self.vehicle_f64(vehicle::ACCELERATION, vehicle_id)
    }

    /// Vehicle length, m.
    pub fn vehicle_length(&mut self, vehicle_id: &str) -> Result<f64> {
        self.vehicle_f64(vehicle::LENGTH, vehicle_id)
    }

    /// Position of the front bumper (x, y), m.
    pub fn vehicle_position(&mut self, vehicle_id: &str) -> Result<(f64, f64)> {
        let value = self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::POSITION,
            vehicle_id,
            None,
        )?;
        value
            .as_position()
            .ok_or_else(|| type_error("vehicle position", &value))
    }

    /// Lane index (0 = rightmost).
    pub fn vehicle_lane_index(&mut self, vehicle_id: &str) -> Result<i32> {
        let value = self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::LANE_INDEX,
            vehicle_id,
            None,
        )?;
        value
            .as_i32()
            .ok_or_else(|| type_error("vehicle lane index", &value))
    }

    /// The leader within `lookahead` m and the gap to it, `None` if there is none.
    pub fn vehicle_leader(
        &mut self,
        vehicle_id: &str,
        lookahead: f64,
    ) -> Result<Option<(String, f64)>> {
        let value = self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::LEADER,
            vehicle_id,
            Some(Arg::Double(lookahead)),
        )?;
        match &value {
            Value::Compound(_) => Ok(value.as_leader().map(|(id, gap)| (id.to_owned(), gap))),
            other => Err(type_error("vehicle leader", other)),
        }
    }

    /// A generic vehicle parameter, e.g. `"carFollowModel.ccsa"`.
    pub fn vehicle_parameter(&mut self, vehicle_id: &str, key: &str) -> Result<String> {
        let value = self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::PARAMETER,
            vehicle_id,
            Some(Arg::String(key)),
        )?;
        match value {
            Value::String(s) => Ok(s),
            other => Err(type_error("vehicle parameter", &other)),
        }
    }

    /// The colour sumo-gui draws the vehicle in (RGBA).
    pub fn vehicle_color(&mut self, vehicle_id: &str) -> Result<[u8; 4]> {
        match self.get(cmd::GET_VEHICLE_VARIABLE, vehicle::COLOR, vehicle_id, None)? {
            Value::Color(rgba) => Ok(rgba),
            other => Err(type_error("vehicle colour", &other)),
        }
    }

    /// The vehicle sumo-gui's `view` follows (empty when none; sumo-gui only).
    pub fn gui_tracked_vehicle(&mut self, view: &str) -> Result<String> {
        match self.get(cmd::GET_GUI_VARIABLE, gui::TRACK_VEHICLE, view, None)? {
            Value::String(id) => Ok(id),
            other => Err(type_error("tracked vehicle", &other)),
        }
    }

    /// The zoom of sumo-gui's `view`, percent (sumo-gui only).
    pub fn gui_zoom(&mut self, view: &str) -> Result<f64> {
        let value = self.get(cmd::GET_GUI_VARIABLE, gui::VIEW_ZOOM, view, None)?;
        value
            .as_f64()
            .ok_or_else(|| type_error("view zoom", &value))
    }

    /// Ids of all vehicles in the network.
    pub fn vehicle_ids(&mut self) -> Result<Vec<String>> {
        match self.get(cmd::GET_VEHICLE_VARIABLE, vehicle::ID_LIST, "", None)? {
            Value::StringList(ids) => Ok(ids),
            other => Err(type_error("vehicle id list", &other)),
        }
    }

    /// setSpeed (negative: back to the car-following model).
    pub fn set_vehicle_speed(&mut self, vehicle_id: &str, speed: f64) -> Result<()> {
        self.single(|b| b.set_vehicle_speed(vehicle_id, speed))
            .map(|_| ())
    }

    /// slowDown to `speed` within `duration` s.
    pub fn slow_down(&mut self, vehicle_id: &str, speed: f64, duration: f64) -> Result<()> {
        self.single(|b| b.slow_down(vehicle_id, speed, duration))
            .map(|_| ())
    }

    /// setAcceleration for `duration` s.
    pub fn set_vehicle_acceleration(
        &mut self,
        vehicle_id: &str,
        acceleration: f64,
        duration: f64,
    ) -> Result<()> {
        self.single(|b| b.set_vehicle_acceleration(vehicle_id, acceleration, duration))
            .map(|_| ())
    }

    /// Speed mode bit set.
    pub fn set_speed_mode(&mut self, vehicle_id: &str, mode: i32) -> Result<()> {
        self.single(|b| b.set_speed_mode(vehicle_id, mode))
            .map(|_| ())
    }

    /// Lane-change mode bit set.
    pub fn set_lane_change_mode(&mut self, vehicle_id: &str, mode: i32) -> Result<()> {
        self.single(|b| b.set_lane_change_mode(vehicle_id, mode))
            .map(|_| ())
    }

    /// changeLane to `lane_index` for `duration` s.
    pub fn change_lane(&mut self, vehicle_id: &str, lane_index: i8, duration: f64) -> Result<()> {
        self.single(|b| b.change_lane(vehicle_id, lane_index, duration))
            .map(|_| ())
    }

    /// moveTo a lane position.
    pub fn move_to(&mut self, vehicle_id: &str, lane_id: &str, position: f64) -> Result<()> {
        self.single(|b| b.move_to(vehicle_id, lane_id, position))
            .map(|_| ())
    }

    /// setParameter, e.g. `("carFollowModel.ccds", "30")`.
    pub fn set_vehicle_parameter(
        &mut self,
        vehicle_id: &str,
        key: &str,
        value: &str,
    ) -> Result<()> {
        self.single(|b| b.set_vehicle_parameter(vehicle_id, key, value))
            .map(|_| ())
    }

    /// Subscribes to plain variables of a vehicle; returns their current values.
    pub fn subscribe_vehicle(&mut self, vehicle_id: &str, vars: &[u8]) -> Result<VarValues> {
        match self.single(|b| b.subscribe_vehicle(vehicle_id, vars))? {
            Answer::Subscribed(response) => Ok(response.values.clone()),
            _ => Ok(VarValues::default()),
        }
    }

    /// Subscribes to simulation variables; returns their current values.
    pub fn subscribe_simulation(&mut self, vars: &[u8]) -> Result<VarValues> {
        match self.single(|b| b.subscribe_simulation(vars))? {
            Answer::Subscribed(response) => Ok(response.values.clone()),
            _ => Ok(VarValues::default()),
        }
    }

    /// Simulation time, s.
    pub fn simulation_time(&mut self) -> Result<f64> {
        let value = self.get(cmd::GET_SIM_VARIABLE, simulation::TIME, "", None)?;
        value
            .as_f64()
            .ok_or_else(|| type_error("simulation time", &value))
    }

    /// The value SUMO runs with for option `name` (e.g. `"collision.action"`), as a
    /// string.
    pub fn sumo_option(&mut self, name: &str) -> Result<String> {
        let value = self.get(cmd::GET_SIM_VARIABLE, simulation::OPTION, name, None)?;
        value
            .as_str()
            .map(str::to_owned)
            .ok_or_else(|| type_error("option", &value))
    }

    /// Vehicles in the network plus those waiting to be inserted.
    pub fn min_expected_number(&mut self) -> Result<i32> {
        let value = self.get(
            cmd::GET_SIM_VARIABLE,
            simulation::MIN_EXPECTED_NUMBER,
            "",
            None,
        )?;
        value
            .as_i32()
            .ok_or_else(|| type_error("min expected number", &value))
    }

    /// Ids of the vehicles that departed in the last step.
    pub fn departed_ids(&mut self) -> Result<Vec<String>> {
        self.simulation_strings(simulation::DEPARTED_IDS)
    }

    /// Ids of the vehicles that arrived in the last step.
    pub fn arrived_ids(&mut self) -> Result<Vec<String>> {
        self.simulation_strings(simulation::ARRIVED_IDS)
    }

    /// Ids of the vehicles in a collision in the last step.
    pub fn colliding_ids(&mut self) -> Result<Vec<String>> {
        self.simulation_strings(simulation::COLLIDING_IDS)
    }

    /// The collisions of the last step.
    pub fn collisions(&mut self) -> Result<Vec<Collision>> {
        match self.get(cmd::GET_SIM_VARIABLE, simulation::COLLISIONS, "", None)? {
            Value::Collisions(list) => Ok(list),
            other => Err(type_error("collisions", &other)),
        }
    }

    fn simulation_strings(&mut self, var: u8) -> Result<Vec<String>> {
        match self.get(cmd::GET_SIM_VARIABLE, var, "", None)? {
            Value::StringList(ids) => Ok(ids),
            other => Err(type_error("simulation id list", &other)),
        }
    }

    // ---- transport ------------------------------------------------------------------

    /// One command in the reusable scratch batch; a refusal becomes `Err`.
    fn single(&mut self, queue: impl FnOnce(&mut Batch) -> usize) -> Result<&Answer> {
        let mut batch = std::mem::take(&mut self.scratch);
        batch.clear();
        queue(&mut batch);
        let result = self.round_trip(&batch);
        self.scratch = batch;
        result?;
        match self.replies.answers().first() {
            Some(Answer::Failed(failed)) => Err(Error::Command(failed.clone())),
            Some(answer) => Ok(answer),
            None => Err(Error::NotAValue(0)),
        }
    }

    fn round_trip(&mut self, batch: &Batch) -> Result<()> {
        if self.broken {
            return Err(Error::Closed);
        }
        self.send.clear();
        batch.encode_message(&mut self.send)?;
        let io = self.exchange();
        if let Err(e) = io {
            self.broken = true;
            return Err(self.io_error(e));
        }
        self.replies.decode(batch, &self.recv)?;
        Ok(())
    }

    /// Writes the request and reads the whole reply into `recv`.
    fn exchange(&mut self) -> io::Result<()> {
        self.writer.write_all(&self.send)?;
        let mut header = [0u8; 4];
        self.reader.read_exact(&mut header)?;
        let total = i32::from_be_bytes(header);
        let body = usize::try_from(total)
            .ok()
            .and_then(|t| t.checked_sub(4))
            .filter(|&b| b <= MAX_REPLY)
            .ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    DecodeError {
                        what: "message length",
                        offset: 0,
                        problem: Problem::BadLength(i64::from(total)),
                    },
                )
            })?;
        self.recv.clear();
        self.recv.resize(body, 0);
        self.reader.read_exact(&mut self.recv)
    }

    /// Classifies a transport error: timeout, SUMO gone, corrupt length, or plain I/O.
    fn io_error(&mut self, e: io::Error) -> Error {
        if matches!(
            e.kind(),
            io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
        ) {
            return Error::Timeout(self.reply_timeout);
        }
        if e.kind() == io::ErrorKind::InvalidData {
            if let Some(decode) = e
                .get_ref()
                .and_then(|inner| inner.downcast_ref::<DecodeError>())
            {
                return Error::Decode(decode.clone());
            }
        }
        if let Some(process) = self.process.as_mut() {
            // A closed socket usually means SUMO is exiting; give it a moment to finish.
            if let Some(status) = process.wait_exit(Duration::from_secs(2)) {
                return process.exited_error(status);
            }
        }
        Error::Io(e)
    }
}

/// Attempts at starting SUMO when the free port was taken in between.
const SPAWN_ATTEMPTS: u32 = 3;

/// True when SUMO's log says it could not listen on its port (SUMO 1.28 prints
/// "Unable to create listening socket: Address already in use").
fn is_port_clash(log: &str) -> bool {
    log.contains("Unable to create listening socket")
}

fn type_error(what: &'static str, value: &Value) -> Error {
    Error::Decode(DecodeError {
        what,
        offset: 0,
        problem: Problem::UnexpectedValue(format!("{value:?}")),
    })
}

#[cfg(test)]
mod tests {
    use super::is_port_clash;

    #[test]
    fn recognises_sumos_port_clash_message() {
        // Printed by SUMO 1.28 started on a port that is already listened on.
        let log = "Error: tcpip::Socket::accept() Unable to create listening socket: Address already in use\nQuitting (on error).\n";
        assert!(is_port_clash(log));
        assert!(!is_port_clash(
            "Error: Could not load net 'missing.net.xml'.\nQuitting (on error).\n"
        ));
    }
}
