//! Building requests: a [`Batch`] queues commands into one TraCI message.

use std::path::Path;

use super::codec::put;
use super::error::Error;
use super::ids::{cmd, gui, vehicle, INVALID_DOUBLE};

/// A typed argument of a get, set or subscription (the "typed value" of the protocol).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Arg<'a> {
    /// Unsigned byte (0x07).
    UByte(u8),
    /// Signed byte (0x08).
    Byte(i8),
    /// int32 (0x09).
    Int(i32),
    /// double (0x0b).
    Double(f64),
    /// string (0x0c).
    String(&'a str),
    /// string list (0x0e).
    StringList(&'a [&'a str]),
    /// compound (0x0f) of typed values.
    Compound(&'a [Arg<'a>]),
    /// colour (0x11): red, green, blue, alpha.
    Color([u8; 4]),
}

impl Arg<'_> {
    fn encode(&self, buf: &mut Vec<u8>) -> Result<(), Error> {
        use super::ids::ty;
        match *self {
            Arg::UByte(v) => put::typed_ubyte(buf, v),
            Arg::Byte(v) => put::typed_byte(buf, v),
            Arg::Int(v) => put::typed_i32(buf, v),
            Arg::Double(v) => put::typed_f64(buf, v),
            Arg::String(s) => put::typed_string(buf, s)?,
            Arg::StringList(items) => {
                put::u8(buf, ty::STRING_LIST);
                put::i32(buf, put::len_i32(items.len())?);
                for s in items {
                    put::string(buf, s)?;
                }
            }
            Arg::Compound(items) => {
                put::compound(buf, put::len_i32(items.len())?);
                for item in items {
                    item.encode(buf)?;
                }
            }
            Arg::Color(rgba) => {
                put::u8(buf, ty::COLOR);
                buf.extend_from_slice(&rgba);
            }
        }
        Ok(())
    }
}

/// A context-subscription filter (command 0x7e); it applies to the vehicle context
/// subscription queued just before it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContextFilter<'a> {
    /// Only these lanes, relative to the ego lane (0 = own lane, -1 = right, 1 = left).
    Lanes(&'a [i8]),
    /// Leave out vehicles on opposite-direction lanes.
    NoOpposite,
    /// Only vehicles at most this far ahead (m).
    Downstream(f64),
    /// Only vehicles at most this far behind (m).
    Upstream(f64),
    /// Only the leaders and followers on the lanes kept.
    LeadFollow,
}

/// A colouring scheme that sumo-gui ships with (the names are SUMO's own).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewSchema {
    /// `"standard"`: white ground, vehicles as triangles.
    Standard,
    /// `"real world"`: green ground, vehicles drawn as cars; both draw a vehicle's own
    /// colour (checked on sumo-gui 1.28).
    RealWorld,
}

impl ViewSchema {
    /// The scheme's name in sumo-gui.
    pub fn name(self) -> &'static str {
        match self {
            ViewSchema::Standard => "standard",
            ViewSchema::RealWorld => "real world",
        }
    }
}

/// What the decoder expects as the answer to one queued command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Expect {
    /// Only a status response (set commands, unsubscribe, filters, close).
    Status { command: u8 },
    /// getVersion: status, then the version response.
    Version,
    /// A get: status, then the response command. The object id lies in the batch's
    /// bytes at `id_at..id_at + id_len` (to check that the answer is about it).
    Get {
        command: u8,
        var: u8,
        id_at: usize,
        id_len: usize,
    },
    /// A subscription with variables: status, then the subscription response.
    Subscribe { command: u8 },
    /// simulationStep: status, then the subscription results.
    Step,
}

/// Commands queued to travel in one TraCI message, answered in order (one round trip).
///
/// Each method returns the index of its answer in
/// [`Replies::answers`](super::Replies::answers). A simulation step requested with
/// [`Batch::simulation_step`] always travels last, after every other command, whatever
/// the order of the calls: SUMO runs the commands that follow a step in the same
/// message *before* the step but answers them after it, which would break the in-order
/// pairing of answers. Sets therefore apply before the step, gets see the state before it.
///
/// A batch is reusable: [`Batch::clear`] keeps its buffers.
#[derive(Debug, Default, Clone)]
pub struct Batch {
    pub(crate) bytes: Vec<u8>,
    pub(crate) expects: Vec<Expect>,
    step: Option<StepRequest>,
    encode_error: Option<EncodeProblem>,
}

/// The simulation step a batch ends with.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StepRequest {
    target_time: f64,
    /// SUMO answers only the step (several steps at once; see
    /// [`Batch::simulation_steps_unanswered`]).
    unanswered: bool,
}

/// An encoding error remembered until the batch is sent (keeps the queueing API infallible).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct EncodeProblem(&'static str);

impl Batch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Removes every queued command, keeping the allocated buffers.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.expects.clear();
        self.step = None;
        self.encode_error = None;
    }

    /// Number of answers the batch will get (queued commands, plus the step if any).
    pub fn len(&self) -> usize {
        self.expects.len() + usize::from(self.step.is_some())
    }

    /// True when nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Requests a simulation step to `target_time` seconds (0 = exactly one step), sent
    /// last; its answer is the last one. Calling it again replaces the target.
    pub fn simulation_step(&mut self, target_time: f64) -> usize {
        self.step = Some(StepRequest {
            target_time,
            unanswered: false,
        });
        self.expects.len()
    }

    /// Requests the simulation steps up to `target_time` seconds, which must be more than
    /// one step ahead, in the same message as the queued commands. SUMO 1.28 carries those
    /// commands out first but sends only the step's answer when the step spans several
    /// simulation steps (tests `commands_before_a_multi_step_lose_their_answers` and
    /// `commands_before_a_multi_step_take_effect`), so their answers decode as
    /// [`Answer::Unanswered`](super::Answer::Unanswered): meant for set commands whose
    /// refusals the caller would ignore anyway. With [`Batch::simulation_step`] such a
    /// batch fails to decode instead.
    pub fn simulation_steps_unanswered(&mut self, target_time: f64) -> usize {
        self.step = Some(StepRequest {
            target_time,
            unanswered: true,
        });
        self.expects.len()
    }

    /// True when every queued command only answers with a status (sets, unsubscriptions,
    /// filters): losing the answers loses no value.
    pub fn only_status_commands(&self) -> bool {
        self.expects
            .iter()
            .all(|e| matches!(e, Expect::Status { .. }))
    }

    /// True when the batch ends with a simulation step.
    pub fn has_step(&self) -> bool {
        self.step.is_some()
    }

    /// Queues getVersion.
    pub fn get_version(&mut self) -> usize {
        let start = put::begin_command(&mut self.bytes, cmd::GET_VERSION);
        self.finish(start, Expect::Version)
    }

    /// Queues close (SUMO ends when its last client closes).
    pub fn close(&mut self) -> usize {
        let start = put::begin_command(&mut self.bytes, cmd::CLOSE);
        self.finish(
            start,
            Expect::Status {
                command: cmd::CLOSE,
            },
        )
    }

    /// Queues a get of variable `var` of `object` in the domain of `get_command`
    /// (e.g. [`cmd::GET_VEHICLE_VARIABLE`]), with an optional parameter.
    pub fn get(&mut self, get_command: u8, var: u8, object: &str, param: Option<Arg<'_>>) -> usize {
        let start = put::begin_command(&mut self.bytes, get_command);
        put::u8(&mut self.bytes, var);
        let id_at = self.bytes.len() + 4;
        let mut result = put::string(&mut self.bytes, object);
        if let (Ok(()), Some(param)) = (&result, param) {
            result = param.encode(&mut self.bytes);
        }
        self.note(result);
        self.finish(
            start,
            Expect::Get {
                command: get_command,
                var,
                id_at,
                id_len: object.len(),
            },
        )
    }

    /// Queues a set of variable `var` of `object` in the domain of `set_command`
    /// (e.g. [`cmd::SET_VEHICLE_VARIABLE`]) to `value`.
    pub fn set(&mut self, set_command: u8, var: u8, object: &str, value: Arg<'_>) -> usize {
        let start = put::begin_command(&mut self.bytes, set_command);
        put::u8(&mut self.bytes, var);
        let result =
            put::string(&mut self.bytes, object).and_then(|()| value.encode(&mut self.bytes));
        self.note(result);
        self.finish(
            start,
            Expect::Status {
                command: set_command,
            },
        )
    }

    /// Queues a variable subscription (`subscribe_command`, e.g.
    /// [`cmd::SUBSCRIBE_VEHICLE_VARIABLE`]) to `vars` of `object` for the whole run; each
    /// variable may carry a parameter (e.g. the leader's look-ahead distance). The answer
    /// holds the current values; every later step delivers them again. An empty `vars`
    /// removes the subscription.
    pub fn subscribe(
        &mut self,
        subscribe_command: u8,
        object: &str,
        vars: &[(u8, Option<Arg<'_>>)],
    ) -> usize {
        let start = put::begin_command(&mut self.bytes, subscribe_command);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        let result = self.subscription_body(object, None, vars);
        self.note(result);
        let expect = if vars.is_empty() {
            Expect::Status {
                command: subscribe_command,
            }
        } else {
            Expect::Subscribe {
                command: subscribe_command,
            }
        };
        self.finish(start, expect)
    }

    /// Queues a context subscription (`context_command`, e.g.
    /// [`cmd::SUBSCRIBE_VEHICLE_CONTEXT`]): `vars` of every object of the domain
    /// `object_domain` (a get command id, e.g. [`cmd::GET_VEHICLE_VARIABLE`]) within
    /// `range` metres of `object`. Empty `vars` removes it.
    pub fn subscribe_context(
        &mut self,
        context_command: u8,
        object: &str,
        object_domain: u8,
        range: f64,
        vars: &[(u8, Option<Arg<'_>>)],
    ) -> usize {
        let start = put::begin_command(&mut self.bytes, context_command);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        let result = self.subscription_body(object, Some((object_domain, range)), vars);
        self.note(result);
        let expect = if vars.is_empty() {
            Expect::Status {
                command: context_command,
            }
        } else {
            Expect::Subscribe {
                command: context_command,
            }
        };
        self.finish(start, expect)
    }

    /// Queues a filter for the vehicle context subscription queued just before.
    pub fn add_context_filter(&mut self, filter: ContextFilter<'_>) -> usize {
        let start = put::begin_command(&mut self.bytes, cmd::ADD_SUBSCRIPTION_FILTER);
        let b = &mut self.bytes;
        match filter {
            ContextFilter::Lanes(lanes) => {
                put::u8(b, 0x01);
                // SUMO reads the count and the lanes as raw bytes; it ignores more than 255.
                let n = lanes.len().min(255);
                put::u8(b, n as u8);
                b.extend(lanes.iter().take(n).map(|&l| l as u8));
            }
            ContextFilter::NoOpposite => put::u8(b, 0x02),
            ContextFilter::Downstream(d) => {
                put::u8(b, 0x03);
                put::typed_f64(b, d);
            }
            ContextFilter::Upstream(d) => {
                put::u8(b, 0x04);
                put::typed_f64(b, d);
            }
            ContextFilter::LeadFollow => put::u8(b, 0x05),
        }
        self.finish(
            start,
            Expect::Status {
                command: cmd::ADD_SUBSCRIPTION_FILTER,
            },
        )
    }

    // ---- vehicle conveniences -------------------------------------------------------

    /// Queues a get of vehicle variable `var` (no parameter), e.g. [`vehicle::SPEED`].
    pub fn get_vehicle(&mut self, var: u8, vehicle_id: &str) -> usize {
        self.get(cmd::GET_VEHICLE_VARIABLE, var, vehicle_id, None)
    }

    /// Queues the leader within `lookahead` m (answer: compound of id and gap; see
    /// [`Value::as_leader`](super::Value::as_leader)).
    pub fn get_vehicle_leader(&mut self, vehicle_id: &str, lookahead: f64) -> usize {
        self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::LEADER,
            vehicle_id,
            Some(Arg::Double(lookahead)),
        )
    }

    /// Queues a get of a generic vehicle parameter, e.g. `"carFollowModel.ccsa"`.
    pub fn get_vehicle_parameter(&mut self, vehicle_id: &str, key: &str) -> usize {
        self.get(
            cmd::GET_VEHICLE_VARIABLE,
            vehicle::PARAMETER,
            vehicle_id,
            Some(Arg::String(key)),
        )
    }

    /// Queues setSpeed (m/s; a negative speed hands control back to the car-following model).
    pub fn set_vehicle_speed(&mut self, vehicle_id: &str, speed: f64) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::SPEED,
            vehicle_id,
            Arg::Double(speed),
        )
    }

    /// Queues slowDown: reach `speed` linearly within `duration` s.
    pub fn slow_down(&mut self, vehicle_id: &str, speed: f64, duration: f64) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::SLOW_DOWN,
            vehicle_id,
            Arg::Compound(&[Arg::Double(speed), Arg::Double(duration)]),
        )
    }

    /// Queues setAcceleration: hold `acceleration` (m/s^2) for `duration` s.
    pub fn set_vehicle_acceleration(
        &mut self,
        vehicle_id: &str,
        acceleration: f64,
        duration: f64,
    ) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::ACCELERATION,
            vehicle_id,
            Arg::Compound(&[Arg::Double(acceleration), Arg::Double(duration)]),
        )
    }

    /// Queues setType: the vehicle takes the vType `type_id` (its car-following model
    /// and parameters with it).
    pub fn set_type(&mut self, vehicle_id: &str, type_id: &str) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::TYPE,
            vehicle_id,
            Arg::String(type_id),
        )
    }

    /// Queues setMinGap (m): the vehicle's own minimum gap to its leader.
    pub fn set_min_gap(&mut self, vehicle_id: &str, min_gap: f64) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::MIN_GAP,
            vehicle_id,
            Arg::Double(min_gap),
        )
    }

    /// Queues the speed mode bit set (0 = no safety checks at all; 31 = SUMO's default).
    pub fn set_speed_mode(&mut self, vehicle_id: &str, mode: i32) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::SPEED_MODE,
            vehicle_id,
            Arg::Int(mode),
        )
    }

    /// Queues the lane-change mode bit set (0 = no own lane changes and no safety checks
    /// for TraCI requests; 1621 = SUMO's default).
    pub fn set_lane_change_mode(&mut self, vehicle_id: &str, mode: i32) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::LANE_CHANGE_MODE,
            vehicle_id,
            Arg::Int(mode),
        )
    }

    /// Queues changeLane to lane `lane_index` of the current edge, kept for `duration` s.
    pub fn change_lane(&mut self, vehicle_id: &str, lane_index: i8, duration: f64) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::CHANGE_LANE,
            vehicle_id,
            Arg::Compound(&[Arg::Byte(lane_index), Arg::Double(duration)]),
        )
    }

    /// Queues moveTo: place the vehicle on `lane_id` at `position` m (reason 0 = automatic).
    pub fn move_to(&mut self, vehicle_id: &str, lane_id: &str, position: f64) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::MOVE_TO,
            vehicle_id,
            Arg::Compound(&[Arg::String(lane_id), Arg::Double(position), Arg::Int(0)]),
        )
    }

    /// Queues setParameter, e.g. key `"carFollowModel.ccds"`, value `"33.33"`. SUMO ignores
    /// unknown CC keys silently: check that a key took effect.
    pub fn set_vehicle_parameter(&mut self, vehicle_id: &str, key: &str, value: &str) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::PARAMETER,
            vehicle_id,
            Arg::Compound(&[Arg::String(key), Arg::String(value)]),
        )
    }

    /// Queues setColor: sumo-gui draws the vehicle in `rgba` from now on (plain sumo
    /// accepts it too and draws nothing).
    pub fn set_vehicle_color(&mut self, vehicle_id: &str, rgba: [u8; 4]) -> usize {
        self.set(
            cmd::SET_VEHICLE_VARIABLE,
            vehicle::COLOR,
            vehicle_id,
            Arg::Color(rgba),
        )
    }

    /// Queues a subscription to plain vehicle variables (no parameters) of one vehicle.
    pub fn subscribe_vehicle(&mut self, vehicle_id: &str, vars: &[u8]) -> usize {
        self.subscribe_plain(cmd::SUBSCRIBE_VEHICLE_VARIABLE, vehicle_id, vars)
    }

    /// Queues the removal of a vehicle's variable subscription.
    pub fn unsubscribe_vehicle(&mut self, vehicle_id: &str) -> usize {
        self.subscribe(cmd::SUBSCRIBE_VEHICLE_VARIABLE, vehicle_id, &[])
    }

    // ---- simulation conveniences ----------------------------------------------------

    /// Queues a get of simulation variable `var`, e.g. [`super::ids::simulation::TIME`].
    pub fn get_simulation(&mut self, var: u8) -> usize {
        self.get(cmd::GET_SIM_VARIABLE, var, "", None)
    }

    /// Queues a subscription to simulation variables (departed, arrived, collisions, ...).
    pub fn subscribe_simulation(&mut self, vars: &[u8]) -> usize {
        self.subscribe_plain(cmd::SUBSCRIBE_SIM_VARIABLE, "", vars)
    }

    // ---- GUI (sumo-gui only: plain sumo refuses these) --------------------------------

    /// Queues trackVehicle: `view` (e.g. [`gui::DEFAULT_VIEW`]) follows `vehicle_id`
    /// until it leaves the network; an empty id stops following.
    pub fn gui_track_vehicle(&mut self, view: &str, vehicle_id: &str) -> usize {
        self.set(
            cmd::SET_GUI_VARIABLE,
            gui::TRACK_VEHICLE,
            view,
            Arg::String(vehicle_id),
        )
    }

    /// Queues setZoom: `zoom` percent, 100 fitting the whole network into `view`.
    pub fn gui_set_zoom(&mut self, view: &str, zoom: f64) -> usize {
        self.set(
            cmd::SET_GUI_VARIABLE,
            gui::VIEW_ZOOM,
            view,
            Arg::Double(zoom),
        )
    }

    /// Queues setSchema: `view` is drawn with the colouring scheme `schema`.
    pub fn gui_set_schema(&mut self, view: &str, schema: ViewSchema) -> usize {
        self.set(
            cmd::SET_GUI_VARIABLE,
            gui::VIEW_SCHEMA,
            view,
            Arg::String(schema.name()),
        )
    }

    /// Queues screenshot: sumo-gui saves `view` into `file` after the next simulation
    /// step, `size` (width, height) pixels or, with `None`, the view's own size; the
    /// format follows the extension (`.png`). A file name that is not UTF-8 or a size past
    /// `i32` fails the batch when it is sent.
    pub fn gui_screenshot(&mut self, view: &str, file: &Path, size: Option<(u32, u32)>) -> usize {
        let name = file.to_str();
        let (width, height) = match size {
            Some((w, h)) => (i32::try_from(w).ok(), i32::try_from(h).ok()),
            None => (Some(-1), Some(-1)),
        };
        if name.is_none() {
            self.note(Err(Error::Encode("screenshot file name is not UTF-8")));
        }
        if width.is_none() || height.is_none() {
            self.note(Err(Error::Encode("screenshot size past i32")));
        }
        self.set(
            cmd::SET_GUI_VARIABLE,
            gui::SCREENSHOT,
            view,
            Arg::Compound(&[
                Arg::String(name.unwrap_or_default()),
                Arg::Int(width.unwrap_or(-1)),
                Arg::Int(height.unwrap_or(-1)),
            ]),
        )
    }

    // ---- encoding -------------------------------------------------------------------

    /// Appends the complete message (int32 length, the commands, the step) to `out`.
    pub fn encode_message(&self, out: &mut Vec<u8>) -> Result<(), Error> {
        if let Some(EncodeProblem(what)) = self.encode_error {
            return Err(Error::Encode(what));
        }
        let start = out.len();
        out.extend_from_slice(&[0; 4]);
        out.extend_from_slice(&self.bytes);
        if let Some(step) = self.step {
            out.extend_from_slice(&[1 + 1 + 8, cmd::SIMULATION_STEP]);
            put::f64(out, step.target_time);
        }
        let total = put::len_i32(out.len() - start)?.to_be_bytes();
        if let Some(field) = out.get_mut(start..start + 4) {
            field.copy_from_slice(&total);
        }
        Ok(())
    }

    /// The object id of a get at `id_at..id_at + id_len` (empty if out of range).
    pub(crate) fn object_at(&self, id_at: usize, id_len: usize) -> &[u8] {
        self.bytes.get(id_at..id_at + id_len).unwrap_or(&[])
    }

    pub(crate) fn step_target(&self) -> Option<f64> {
        self.step.map(|s| s.target_time)
    }

    pub(crate) fn step_unanswered(&self) -> bool {
        self.step.is_some_and(|s| s.unanswered)
    }

    fn subscribe_plain(&mut self, command: u8, object: &str, vars: &[u8]) -> usize {
        let start = put::begin_command(&mut self.bytes, command);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        put::f64(&mut self.bytes, INVALID_DOUBLE);
        let result = put::string(&mut self.bytes, object);
        self.note(result);
        let n = vars.len().min(255);
        if n < vars.len() {
            self.encode_error
                .get_or_insert(EncodeProblem("more than 255 subscribed variables"));
        }
        put::u8(&mut self.bytes, n as u8);
        self.bytes.extend_from_slice(vars.get(..n).unwrap_or(&[]));
        let expect = if vars.is_empty() {
            Expect::Status { command }
        } else {
            Expect::Subscribe { command }
        };
        self.finish(start, expect)
    }

    fn subscription_body(
        &mut self,
        object: &str,
        context: Option<(u8, f64)>,
        vars: &[(u8, Option<Arg<'_>>)],
    ) -> Result<(), Error> {
        put::string(&mut self.bytes, object)?;
        if let Some((domain, range)) = context {
            put::u8(&mut self.bytes, domain);
            put::f64(&mut self.bytes, range);
        }
        let n = u8::try_from(vars.len())
            .map_err(|_| Error::Encode("more than 255 subscribed variables"))?;
        put::u8(&mut self.bytes, n);
        for (var, param) in vars {
            put::u8(&mut self.bytes, *var);
            if let Some(param) = param {
                param.encode(&mut self.bytes)?;
            }
        }
        Ok(())
    }

    fn note(&mut self, result: Result<(), Error>) {
        if let Err(Error::Encode(what)) = result {
            self.encode_error.get_or_insert(EncodeProblem(what));
        }
    }

    fn finish(&mut self, start: usize, expect: Expect) -> usize {
        if let Err(Error::Encode(what)) = put::end_command(&mut self.bytes, start) {
            self.encode_error.get_or_insert(EncodeProblem(what));
        }
        let expect = match expect {
            Expect::Get {
                command,
                var,
                id_at,
                id_len,
            } => Expect::Get {
                command,
                var,
                id_at: self.rebase(start, id_at),
                id_len,
            },
            other => other,
        };
        self.expects.push(expect);
        self.expects.len() - 1
    }

    /// Offsets recorded while the command still had the 6-byte header move 4 bytes back
    /// when [`put::end_command`] switched it to the 2-byte short header.
    fn rebase(&self, start: usize, offset: usize) -> usize {
        match self.bytes.get(start) {
            Some(0) => offset,
            _ => offset.saturating_sub(4),
        }
    }
}
