//! Decoding replies: the answers to a [`Batch`], in order, and the subscription results a
//! simulation step delivers.

use super::batch::{Batch, Expect};
use super::codec::Reader;
use super::error::{CommandFailed, DecodeError, Error, FailureKind, Problem};
use super::ids::{cmd, status};
use super::value::Value;

/// The answer to one queued command.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    /// A command without a result (set, unsubscribe, filter, close) succeeded.
    Done,
    /// getVersion.
    Version {
        /// TraCI API version.
        api: i32,
        /// SUMO's software string, e.g. "SUMO 1.28.0".
        software: String,
    },
    /// A get: the value.
    Value(Value),
    /// A subscription: the current values (later steps deliver them again).
    Subscribed(SubscriptionResponse),
    /// simulationStep: the results are in [`Replies::step`].
    Stepped,
    /// SUMO refused the command; later commands of the batch still ran.
    Failed(CommandFailed),
    /// Sent with [`Batch::simulation_steps_unanswered`]: carried out, answer not sent.
    Unanswered,
}

impl Answer {
    /// `Err` for [`Answer::Failed`], the answer otherwise.
    pub fn ok(&self) -> Result<&Answer, CommandFailed> {
        match self {
            Answer::Failed(failed) => Err(failed.clone()),
            other => Ok(other),
        }
    }
}

/// Values of the variables of one object in a subscription response, in subscription
/// order. A variable SUMO could not evaluate carries SUMO's message instead.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VarValues {
    values: Vec<(u8, Result<Value, String>)>,
}

impl VarValues {
    /// The value of `var`, if subscribed and evaluated.
    pub fn get(&self, var: u8) -> Option<&Value> {
        self.values
            .iter()
            .find(|(v, _)| *v == var)
            .and_then(|(_, value)| value.as_ref().ok())
    }

    /// `var` as a double.
    pub fn f64(&self, var: u8) -> Option<f64> {
        self.get(var).and_then(Value::as_f64)
    }

    /// `var` as an int.
    pub fn i32(&self, var: u8) -> Option<i32> {
        self.get(var).and_then(Value::as_i32)
    }

    /// `var` as a string.
    pub fn str(&self, var: u8) -> Option<&str> {
        self.get(var).and_then(Value::as_str)
    }

    /// `var` as x, y.
    pub fn position(&self, var: u8) -> Option<(f64, f64)> {
        self.get(var).and_then(Value::as_position)
    }

    /// `var` as a string list.
    pub fn string_list(&self, var: u8) -> Option<&[String]> {
        self.get(var).and_then(Value::as_string_list)
    }

    /// Every variable with its value or SUMO's error message.
    pub fn iter(&self) -> impl Iterator<Item = (u8, Result<&Value, &str>)> {
        self.values
            .iter()
            .map(|(var, value)| (*var, value.as_ref().map_err(String::as_str)))
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

/// Context results: the objects around the subscribed one, each with its variables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContextResults {
    /// Domain of the objects (its get command id, e.g. 0xa4 for vehicles).
    pub domain: u8,
    /// The objects in range (SUMO sorts them by id) and their values.
    pub objects: Vec<(String, VarValues)>,
}

/// One subscription's results.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SubscriptionResponse {
    /// Response id: subscribe command + 0x10 (0xe4 vehicle variables, 0xeb simulation
    /// variables, 0x94 vehicle context).
    pub response: u8,
    /// The subscribed object ("" for the simulation).
    pub object: String,
    /// Variable subscription values (empty for a context subscription).
    pub values: VarValues,
    /// Context subscription results.
    pub context: Option<ContextResults>,
}

/// The subscription results delivered with the last simulation step.
#[derive(Debug, Clone, Default)]
pub struct SubscriptionResults {
    // Entries beyond `len` are kept for reuse: their strings and vectors keep their
    // capacity, so steady-state stepping with numeric variables allocates nothing.
    responses: Vec<SubscriptionResponse>,
    len: usize,
}

impl SubscriptionResults {
    /// All subscription responses of the step.
    pub fn responses(&self) -> &[SubscriptionResponse] {
        self.responses.get(..self.len).unwrap_or(&[])
    }

    /// Vehicle variable subscriptions: (vehicle id, values).
    pub fn vehicles(&self) -> impl Iterator<Item = (&str, &VarValues)> {
        self.of(cmd::SUBSCRIBE_VEHICLE_VARIABLE + cmd::SUBSCRIBE_RESPONSE_OFFSET)
    }

    /// The values of one vehicle's variable subscription (a linear search; iterate
    /// [`SubscriptionResults::vehicles`] to visit all).
    pub fn vehicle(&self, id: &str) -> Option<&VarValues> {
        self.vehicles()
            .find(|(v, _)| *v == id)
            .map(|(_, values)| values)
    }

    /// The simulation variable subscription's values.
    pub fn simulation(&self) -> Option<&VarValues> {
        self.of(cmd::SUBSCRIBE_SIM_VARIABLE + cmd::SUBSCRIBE_RESPONSE_OFFSET)
            .next()
            .map(|(_, values)| values)
    }

    /// The context results around `id` (vehicle context subscription).
    pub fn vehicle_context(&self, id: &str) -> Option<&ContextResults> {
        self.context(cmd::SUBSCRIBE_VEHICLE_CONTEXT, id)
    }

    /// The results of the context subscription `context_command` (e.g.
    /// [`cmd::SUBSCRIBE_EDGE_CONTEXT`]) around `object`.
    pub fn context(&self, context_command: u8, object: &str) -> Option<&ContextResults> {
        let response = context_command.wrapping_add(cmd::SUBSCRIBE_RESPONSE_OFFSET);
        self.responses()
            .iter()
            .find(|r| r.response == response && r.object == object)
            .and_then(|r| r.context.as_ref())
    }

    fn of(&self, response: u8) -> impl Iterator<Item = (&str, &VarValues)> {
        self.responses()
            .iter()
            .filter(move |r| r.response == response)
            .map(|r| (r.object.as_str(), &r.values))
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    fn next_slot(&mut self) -> &mut SubscriptionResponse {
        if self.len == self.responses.len() {
            self.responses.push(SubscriptionResponse::default());
        }
        self.len += 1;
        let slot = self.len - 1;
        // `slot` < len <= responses.len() by construction above.
        let entry = &mut self.responses[slot];
        entry.object.clear();
        entry.values.values.clear();
        entry.context = None;
        entry
    }
}

/// The decoded reply to a [`Batch`]; reusable across round trips.
#[derive(Debug, Clone, Default)]
pub struct Replies {
    answers: Vec<Answer>,
    step: SubscriptionResults,
}

impl Replies {
    /// An empty set of replies.
    pub fn new() -> Self {
        Self::default()
    }

    /// The answers, one per queued command, in order (the step's last).
    pub fn answers(&self) -> &[Answer] {
        &self.answers
    }

    /// Answer `index`.
    pub fn get(&self, index: usize) -> Option<&Answer> {
        self.answers.get(index)
    }

    /// The value answered to the get at `index`; a refused command gives its error.
    pub fn value(&self, index: usize) -> Result<&Value, Error> {
        match self.answers.get(index) {
            Some(Answer::Value(value)) => Ok(value),
            Some(Answer::Failed(failed)) => Err(Error::Command(failed.clone())),
            _ => Err(Error::NotAValue(index)),
        }
    }

    /// The first refused command, if any.
    pub fn first_failure(&self) -> Option<&CommandFailed> {
        self.answers.iter().find_map(|a| match a {
            Answer::Failed(failed) => Some(failed),
            _ => None,
        })
    }

    /// `Err` with the first refused command.
    pub fn check(&self) -> Result<(), CommandFailed> {
        match self.first_failure() {
            Some(failed) => Err(failed.clone()),
            None => Ok(()),
        }
    }

    /// Subscription results of the step in this batch (empty without a step).
    pub fn step(&self) -> &SubscriptionResults {
        &self.step
    }

    /// Decodes `reply` (a whole message without its 4-byte length) as the answer to
    /// `batch`, replacing what was here. Never panics, whatever the bytes.
    pub fn decode(&mut self, batch: &Batch, reply: &[u8]) -> Result<(), DecodeError> {
        self.answers.clear();
        self.step.clear();
        let mut r = Reader::new(reply);
        if batch.step_unanswered() {
            self.answers
                .extend(batch.expects.iter().map(|_| Answer::Unanswered));
        } else {
            for expect in batch.expects.iter().copied() {
                let answer = decode_answer(&mut r, batch, expect, &mut self.step)?;
                self.answers.push(answer);
            }
        }
        if batch.step_target().is_some() {
            let answer = decode_answer(&mut r, batch, Expect::Step, &mut self.step)?;
            self.answers.push(answer);
        }
        if r.is_empty() {
            Ok(())
        } else {
            Err(r.error("end of reply", Problem::TrailingBytes(r.remaining())))
        }
    }
}

fn decode_answer(
    r: &mut Reader<'_>,
    batch: &Batch,
    expect: Expect,
    step: &mut SubscriptionResults,
) -> Result<Answer, DecodeError> {
    let command = match expect {
        Expect::Status { command } | Expect::Subscribe { command } => command,
        Expect::Get { command, .. } => command,
        Expect::Version => cmd::GET_VERSION,
        Expect::Step => cmd::SIMULATION_STEP,
    };
    if let Some(failed) = decode_status(r, command)? {
        if let Expect::Subscribe { command } = expect {
            skip_failed_subscription_response(r, command)?;
        }
        return Ok(Answer::Failed(failed));
    }
    match expect {
        Expect::Status { .. } => Ok(Answer::Done),
        Expect::Version => {
            let (end, _) = response_header(r, cmd::GET_VERSION)?;
            let api = r.i32("API version")?;
            let software = r.string("software version")?.to_owned();
            expect_end(r, end)?;
            Ok(Answer::Version { api, software })
        }
        Expect::Get {
            command,
            var,
            id_at,
            id_len,
        } => {
            let (end, _) = response_header(r, command.wrapping_add(cmd::GET_RESPONSE_OFFSET))?;
            let var_at = r.position();
            let found_var = r.u8("get response variable")?;
            if found_var != var {
                return Err(DecodeError {
                    what: "get response variable",
                    offset: var_at,
                    problem: Problem::UnexpectedVariable {
                        expected: var,
                        found: found_var,
                    },
                });
            }
            let object_at = r.position();
            let object = r.string("get response object")?;
            let expected = batch.object_at(id_at, id_len);
            if object.as_bytes() != expected {
                return Err(DecodeError {
                    what: "get response object",
                    offset: object_at,
                    problem: Problem::UnexpectedObject {
                        expected: String::from_utf8_lossy(expected).into_owned(),
                        found: object.to_owned(),
                    },
                });
            }
            let value = Value::decode_variable(command, var, r)?;
            expect_end(r, end)?;
            Ok(Answer::Value(value))
        }
        Expect::Subscribe { command } => {
            let mut response = SubscriptionResponse::default();
            decode_subscription(r, &mut response)?;
            let expected = command.wrapping_add(cmd::SUBSCRIBE_RESPONSE_OFFSET);
            if response.response != expected {
                return Err(r.error(
                    "subscription response",
                    Problem::UnexpectedCommand {
                        expected,
                        found: response.response,
                    },
                ));
            }
            Ok(Answer::Subscribed(response))
        }
        Expect::Step => {
            // Each response takes at least a length, an id, an object string and a count.
            let n = r.count(1 + 1 + 4 + 1, "number of subscription responses")?;
            for _ in 0..n {
                decode_subscription(r, step.next_slot())?;
            }
            Ok(Answer::Stepped)
        }
    }
}

/// Reads a status response `[len u8][command][status][description]`; `Some` when the
/// command failed. SUMO writes the length as one byte that wraps for long descriptions,
/// so (like the reference client) it is read and not trusted.
fn decode_status(r: &mut Reader<'_>, command: u8) -> Result<Option<CommandFailed>, DecodeError> {
    r.u8("status length")?;
    let id_at = r.position();
    let found = r.u8("status command")?;
    if found != command {
        return Err(DecodeError {
            what: "status command",
            offset: id_at,
            problem: Problem::UnexpectedCommand {
                expected: command,
                found,
            },
        });
    }
    let status_at = r.position();
    let code = r.u8("status code")?;
    let message = r.string("status description")?;
    let kind = match code {
        status::OK => return Ok(None),
        status::NOT_IMPLEMENTED => FailureKind::NotImplemented,
        status::ERROR => FailureKind::Error,
        other => {
            return Err(DecodeError {
                what: "status code",
                offset: status_at,
                problem: Problem::UnknownStatus(other),
            })
        }
    };
    Ok(Some(CommandFailed {
        command,
        kind,
        message: message.to_owned(),
    }))
}

/// Reads a response command's length and id; returns the offset where it ends.
fn response_header(r: &mut Reader<'_>, expected: u8) -> Result<(usize, u8), DecodeError> {
    let start = r.position();
    let available = r.remaining();
    let len = r.command_length("response length")?;
    let end = start.saturating_add(len);
    if len < 2 || len > available {
        return Err(DecodeError {
            what: "response length",
            offset: start,
            problem: Problem::BadLength(len as i64),
        });
    }
    let id_at = r.position();
    let found = r.u8("response id")?;
    if found != expected {
        return Err(DecodeError {
            what: "response id",
            offset: id_at,
            problem: Problem::UnexpectedCommand { expected, found },
        });
    }
    Ok((end, found))
}

fn expect_end(r: &Reader<'_>, end: usize) -> Result<(), DecodeError> {
    let pos = r.position();
    if pos == end {
        Ok(())
    } else {
        Err(DecodeError {
            what: "end of response",
            offset: pos,
            problem: if pos < end {
                Problem::TrailingBytes(end - pos)
            } else {
                Problem::BadLength(end as i64)
            },
        })
    }
}

/// Variable subscriptions answer with ids 0xe0..=0xef and 0x64..=0x6b (the ranges the
/// reference client uses); every other response id is a context subscription.
fn is_variable_subscription(response: u8) -> bool {
    (0xe0..=0xef).contains(&response) || (0x64..=0x6b).contains(&response)
}

/// A subscription response:
/// `[len][response][object][context domain, if context][n vars]` then, for a variable
/// subscription, n `[var][status][value]`; for a context subscription an int32 object
/// count and, per object, `[id]` and n `[var][status][value]`.
fn decode_subscription(
    r: &mut Reader<'_>,
    into: &mut SubscriptionResponse,
) -> Result<(), DecodeError> {
    let start = r.position();
    let len = r.command_length("subscription length")?;
    let end = start.saturating_add(len);
    into.response = r.u8("subscription response id")?;
    into.object.push_str(r.string("subscription object")?);
    if is_variable_subscription(into.response) {
        let vars = r.u8("subscription variable count")?;
        // Variable subscription ids are subscribe + 0x10 = get + 0x40.
        let get_command = into.response.wrapping_sub(0x40);
        decode_vars(r, get_command, vars, &mut into.values)?;
    } else {
        let domain = r.u8("context domain")?;
        let vars = r.u8("context variable count")?;
        let n = r.count(4, "context object count")?;
        let mut objects = Vec::with_capacity(n);
        for _ in 0..n {
            let id = r.string("context object")?.to_owned();
            let mut values = VarValues::default();
            decode_vars(r, domain, vars, &mut values)?;
            objects.push((id, values));
        }
        into.context = Some(ContextResults { domain, objects });
    }
    expect_end(r, end)
}

fn decode_vars(
    r: &mut Reader<'_>,
    get_command: u8,
    n: u8,
    into: &mut VarValues,
) -> Result<(), DecodeError> {
    for _ in 0..n {
        let var = r.u8("subscribed variable")?;
        let status_at = r.position();
        let value = match r.u8("subscribed variable status")? {
            status::OK => Ok(Value::decode_variable(get_command, var, r)?),
            status::ERROR | status::NOT_IMPLEMENTED => {
                Err(r.typed_string("subscribed variable error")?.to_owned())
            }
            other => {
                return Err(DecodeError {
                    what: "subscribed variable status",
                    offset: status_at,
                    problem: Problem::UnknownStatus(other),
                })
            }
        };
        into.values.push((var, value));
    }
    Ok(())
}

/// After a refused subscription SUMO still appends the (partial) subscription response;
/// skip it when it is there (an extended-length command with the response id).
fn skip_failed_subscription_response(r: &mut Reader<'_>, command: u8) -> Result<(), DecodeError> {
    let mut peek = r.clone();
    let is_response = peek.u8("peek").ok() == Some(0)
        && peek.i32("peek").is_ok()
        && peek.u8("peek").ok() == Some(command.wrapping_add(cmd::SUBSCRIBE_RESPONSE_OFFSET));
    if is_response {
        let start = r.position();
        let len = r.command_length("failed subscription length")?;
        r.seek_to(start.saturating_add(len), "failed subscription response")?;
    }
    Ok(())
}
