//! The run-time [`Controller`]: a state machine fed timestamped [`Message`]s and ticked
//! every 100 ms, returning one [`Command`] per tick.
//!
//! ```text
//! Cruising --JoinRequest--> Joining --action 0--> ChangingLane --on platoon lane--> GapClosing
//!    ^                         |  (decision every 5th tick,          |                  |
//!    |                         |   shield, actions 1..5)            |      gap ≈ spacing
//!    +------ Abandoned <-------+------------------------------------+                  v
//!            (one tick)   veto, decision limit, lane-change timeout,              Platooning
//!                         target lost, cancel, persistent data fault
//! ```
//!
//! - **Cruising**: ACC ([`crate::longitudinal::acc`]) towards the cruise speed behind the
//!   predecessor on the current lane.
//! - **Joining**: on the first tick and then every `decision_every` ticks the policy
//!   decides on [`crate::observe`]'s observation; the [`Shield`] filters the action. A
//!   lane-keeping action's acceleration is held until the next decision. A veto
//!   abandons the join (the paper's shield); a substitute is applied instead.
//! - **ChangingLane**: the lane change is commanded at constant speed (acceleration 0)
//!   until the ego state reports the platoon lane. It is re-checked on every tick: with
//!   stale data it is not commanded (fallback), and a shield refusal aborts it (even in
//!   substitute mode: there is no action to substitute half-way). The target (old tail)
//!   and its leader are latched by vehicle id here, so later platoon-size updates cannot
//!   swap them.
//! - **GapClosing** / **Platooning**: CACC behind the latched target, led by its leader;
//!   Platooning once the gap is within `gap_tolerance` of the spacing and the speed
//!   within `speed_tolerance` of the target's.
//! - **Abandoned**: lasts one tick (ACC, no lane change), then Cruising.
//!
//! Data roles: `pm`, `fm`, `pp`, `fp` from [`Message::Sensor`]; `target` (the tail:
//! index `size - 1` of the requested platoon), `lt` (its index 0) and `lf` (the nearest
//! platoon leader behind the target on the platoon lane) from [`Message::V2v`].
//!
//! **Safe fallback** (no lane change, ACC, a [`Reason::Fallback`] naming the [`Fault`]):
//! a rejected message (NaN, out of range) makes the next tick a fallback; data needed
//! now that is older than its timeout is stale. A sensor that never reported counts as
//! stale (unknown is not empty). A V2V beacon older than `v2v_timeout_ms` is stale for
//! `v2v_forget_ms`, then forgotten (the vehicle left range). The fallback ACC follows the
//! fresh predecessor; when it is stale it follows the last one dead-reckoned at constant
//! speed and never accelerates; without a fresh ego state it holds the acceleration at 0.
//! More than `max_fallback_ticks` fallbacks in a row during a join abandon it. A
//! timestamp beyond the clock (last tick + one period + `max_clock_skew_ms`) is rejected,
//! and held data stamped in the future is dropped at the tick, so a bogus clock cannot
//! keep data "fresh".
//! Every commanded acceleration passes the jerk limit and the vType limits
//! ([`crate::longitudinal::limit_command`]); the default jerk limit is off, so that the
//! actions mean what they meant in training.

use heapless::Vec;

use crate::action::Action;
use crate::longitudinal::{acc, cacc, cc, limit_command, LongitudinalParams};
use crate::messages::{InputLimits, Message, MessageError, Millis, PlatoonInfo, SensorRole};
use crate::observation::{observe, ObservationError};
use crate::perception::{Perception, RoadConfig, Role, VehicleState};
use crate::policy::Policy;
use crate::shield::{Shield, ShieldConfig, ShieldMode, ShieldOutcome, Verdict};
use crate::ttc::gap;

/// How many V2V senders the controller tracks at once.
pub const V2V_CAPACITY: usize = 24;

/// The controller's states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JoinState {
    /// ACC on the current lane, no join requested.
    Cruising,
    /// Policy decisions towards a lane change.
    Joining,
    /// Lane change commanded, not yet on the platoon lane.
    ChangingLane,
    /// On the platoon lane behind the target, CACC closing the gap.
    GapClosing,
    /// Gap closed; CACC member of the platoon.
    Platooning,
    /// The join was given up this tick; Cruising next.
    Abandoned,
}

impl JoinState {
    /// Name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            JoinState::Cruising => "Cruising",
            JoinState::Joining => "Joining",
            JoinState::ChangingLane => "ChangingLane",
            JoinState::GapClosing => "GapClosing",
            JoinState::Platooning => "Platooning",
            JoinState::Abandoned => "Abandoned",
        }
    }
}

/// Data problems that force the safe fallback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// No ego state yet, or it is older than the sensor timeout.
    EgoStale,
    /// A sensor role's data is missing or older than the sensor timeout.
    SensorStale(Role),
    /// A V2V role's beacon is older than the V2V timeout (but not yet forgotten).
    V2vStale(Role),
    /// A message was rejected.
    Rejected(MessageError),
    /// The observation could not be built.
    Observation(ObservationError),
    /// The policy returned a NaN or infinite output (e.g. weights that overflow), so its
    /// argmax means nothing.
    PolicyOutput,
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Fault::EgoStale => write!(f, "ego state stale"),
            Fault::SensorStale(r) => write!(f, "sensor data for `{}` stale", r.short_name()),
            Fault::V2vStale(r) => write!(f, "V2V data for `{}` stale", r.short_name()),
            Fault::Rejected(e) => write!(f, "message rejected: {e}"),
            Fault::Observation(e) => write!(f, "observation: {e}"),
            Fault::PolicyOutput => write!(f, "policy output is not finite"),
        }
    }
}

/// Why a join was given up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AbandonCause {
    /// The shield (veto mode) refused the policy's action.
    ShieldVeto(Verdict),
    /// More decisions than `max_decisions` without a lane change.
    DecisionLimit,
    /// The lane change did not complete in time.
    LaneChangeTimeout,
    /// The target platoon's tail is not (or no longer) heard.
    TargetLost,
    /// The planner cancelled.
    Cancelled,
    /// Too many fallback ticks in a row.
    PersistentFault(Fault),
}

/// Why this tick's command is what it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reason {
    /// Cruising with ACC.
    Cruise,
    /// A policy decision, allowed by the shield.
    Decision(Action),
    /// A policy decision replaced by the shield.
    Substituted {
        /// What the policy asked for.
        requested: Action,
        /// What is applied.
        applied: Action,
        /// Why the request was refused.
        verdict: Verdict,
    },
    /// Between decisions: the last action's acceleration is held.
    Holding(Action),
    /// The lane change is under way.
    ChangingLane,
    /// CACC closing the gap.
    GapClosing,
    /// CACC in the platoon.
    Platooning,
    /// The join was abandoned.
    Abandoned(AbandonCause),
    /// Safe fallback (no lane change, ACC).
    Fallback(Fault),
}

impl Reason {
    /// A stable numeric code for logs and CAN frames.
    pub const fn code(&self) -> u8 {
        match self {
            Reason::Cruise => 0,
            Reason::Decision(_) => 1,
            Reason::Substituted { .. } => 2,
            Reason::Holding(_) => 3,
            Reason::ChangingLane => 4,
            Reason::GapClosing => 5,
            Reason::Platooning => 6,
            Reason::Abandoned(AbandonCause::ShieldVeto(_)) => 10,
            Reason::Abandoned(AbandonCause::DecisionLimit) => 11,
            Reason::Abandoned(AbandonCause::LaneChangeTimeout) => 12,
            Reason::Abandoned(AbandonCause::TargetLost) => 13,
            Reason::Abandoned(AbandonCause::Cancelled) => 14,
            Reason::Abandoned(AbandonCause::PersistentFault(_)) => 15,
            Reason::Fallback(Fault::EgoStale) => 20,
            Reason::Fallback(Fault::SensorStale(_)) => 21,
            Reason::Fallback(Fault::V2vStale(_)) => 22,
            Reason::Fallback(Fault::Rejected(_)) => 23,
            Reason::Fallback(Fault::Observation(_)) => 24,
            Reason::Fallback(Fault::PolicyOutput) => 25,
        }
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Reason::Cruise => write!(f, "cruising (ACC)"),
            Reason::Decision(a) => write!(f, "policy chose {a:?}, shield allowed"),
            Reason::Substituted {
                requested,
                applied,
                verdict,
            } if requested == applied => write!(
                f,
                "policy chose {requested:?}, shield refused it on the current state \
                 ({verdict}) but kept it as the safest over the decision interval"
            ),
            Reason::Substituted {
                requested,
                applied,
                verdict,
            } => write!(
                f,
                "policy chose {requested:?}, shield refused ({verdict}), applied {applied:?}"
            ),
            Reason::Holding(a) => write!(f, "holding {a:?} until the next decision"),
            Reason::ChangingLane => write!(f, "lane change under way"),
            Reason::GapClosing => write!(f, "CACC closing the gap"),
            Reason::Platooning => write!(f, "CACC in the platoon"),
            Reason::Abandoned(AbandonCause::ShieldVeto(v)) => {
                write!(f, "abandoned: shield vetoed ({v})")
            }
            Reason::Abandoned(AbandonCause::PersistentFault(fault)) => {
                write!(f, "abandoned: persistent fault ({fault})")
            }
            Reason::Abandoned(cause) => write!(f, "abandoned: {cause:?}"),
            Reason::Fallback(fault) => write!(f, "fallback to ACC: {fault}"),
        }
    }
}

/// What the controller asks of the vehicle for the next 100 ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Commanded longitudinal acceleration, m/s² (after jerk and vType limits).
    pub acceleration: f32,
    /// Change to this lane, if any.
    pub lane_change: Option<u8>,
    /// The state after this tick.
    pub state: JoinState,
    /// Why.
    pub reason: Reason,
}

/// Settings of the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// Lanes, limits and R.
    pub road: RoadConfig,
    /// The shield.
    pub shield: ShieldConfig,
    /// CC/ACC/CACC gains, engine and jerk limits.
    pub longitudinal: LongitudinalParams,
    /// Plausibility limits of received states.
    pub limits: InputLimits,
    /// ACC desired speed on the mixed lane, m/s (SPEC: 100 km/h).
    pub cruise_speed: f32,
    /// Tick period, ms (also the jerk limit's step).
    pub tick_ms: u32,
    /// A decision every this many ticks (SPEC: 5 x 100 ms = 0.5 s).
    pub decision_every: u8,
    /// Sensor and ego data older than this is stale, ms.
    pub sensor_timeout_ms: u32,
    /// V2V data older than this is stale, ms.
    pub v2v_timeout_ms: u32,
    /// V2V data older than this is forgotten, ms.
    pub v2v_forget_ms: u32,
    /// Decisions per join before it ends as a timeout: 100 (50 s) by default, which the
    /// simulation environment reads too. A target 150 m behind at the lanes' speed
    /// difference of 5.6 m/s needs 27 s just to come alongside; with 60 decisions a
    /// quarter of the rule-based baseline's low-load attempts timed out that way.
    pub max_decisions: u16,
    /// Time allowed for the lane change, ms.
    pub lane_change_timeout_ms: u32,
    /// Consecutive fallback ticks tolerated during a join.
    pub max_fallback_ticks: u8,
    /// How far ahead of the controller's clock a timestamp may be, ms: a message stamped
    /// later than the last tick + one tick period + this is rejected, and held data
    /// stamped later than the current tick + this is dropped (a bogus future timestamp
    /// must not keep data "fresh").
    pub max_clock_skew_ms: u32,
    /// Gap error below which gap closing is done, m.
    pub gap_tolerance: f32,
    /// Speed difference below which gap closing is done, m/s.
    pub speed_tolerance: f32,
}

impl ControllerConfig {
    /// SPEC defaults; 300 ms sensor, 500 ms V2V timeouts.
    pub const DEFAULT: ControllerConfig = ControllerConfig {
        road: RoadConfig::DEFAULT,
        shield: ShieldConfig::DEFAULT,
        longitudinal: LongitudinalParams::DEFAULT,
        limits: InputLimits::DEFAULT,
        cruise_speed: 100.0 / 3.6,
        tick_ms: 100,
        decision_every: 5,
        sensor_timeout_ms: 300,
        v2v_timeout_ms: 500,
        v2v_forget_ms: 2000,
        max_decisions: 100,
        lane_change_timeout_ms: 3000,
        max_fallback_ticks: 5,
        max_clock_skew_ms: 100,
        gap_tolerance: 0.5,
        speed_tolerance: 0.5,
    };
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Stamped<T> {
    time_ms: Millis,
    value: T,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct V2vEntry {
    vehicle_id: u32,
    time_ms: Millis,
    state: VehicleState,
    platoon: PlatoonInfo,
}

/// Freshness of one piece of data at a tick.
enum Freshness<T> {
    Fresh(T),
    Stale(T),
    Unknown,
}

/// Where a join attempt stands.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Join {
    platoon_id: u32,
    decisions: u16,
    ticks_to_decision: u8,
    action: Action,
    cancelled: bool,
    lane_change_started_ms: Millis,
    target_id: u32,
    leader_id: u32,
}

/// The platoon-joining controller, generic over the decision policy.
#[derive(Debug, Clone)]
pub struct Controller<P: Policy> {
    config: ControllerConfig,
    shield: Shield,
    policy: P,
    state: JoinState,
    ego: Option<Stamped<VehicleState>>,
    sensors: [Option<Stamped<Option<VehicleState>>>; 4],
    v2v: Vec<V2vEntry, V2V_CAPACITY>,
    join: Option<Join>,
    pending_fault: Option<Fault>,
    fallback_ticks: u8,
    last_acceleration: f32,
    last_tick_ms: Option<Millis>,
}

impl<P: Policy> Controller<P> {
    /// A controller in Cruising with no data yet.
    pub fn new(config: ControllerConfig, policy: P) -> Self {
        Controller {
            config,
            shield: Shield::new(config.shield),
            policy,
            state: JoinState::Cruising,
            ego: None,
            sensors: [None; 4],
            v2v: Vec::new(),
            join: None,
            pending_fault: None,
            fallback_ticks: 0,
            last_acceleration: 0.0,
            last_tick_ms: None,
        }
    }

    /// The current state.
    pub fn state(&self) -> JoinState {
        self.state
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// Takes one message. Bad data is rejected (and makes the next tick a fallback when
    /// [`MessageError::is_fault`]); nothing is stored from a rejected message.
    pub fn receive(&mut self, message: Message) -> Result<(), MessageError> {
        let result = self.store(message);
        if let Err(error) = result {
            if error.is_fault() {
                self.pending_fault = Some(Fault::Rejected(error));
            }
        }
        result
    }

    fn store(&mut self, message: Message) -> Result<(), MessageError> {
        if let Some(last) = self.last_tick_ms {
            let latest = last
                .saturating_add(Millis::from(self.config.tick_ms))
                .saturating_add(Millis::from(self.config.max_clock_skew_ms));
            if message_time(&message) > latest {
                return Err(MessageError::FromTheFuture);
            }
        }
        match message {
            Message::EgoState { time_ms, state } => {
                self.config.limits.check(&state)?;
                store_latest(&mut self.ego, time_ms, state)
            }
            Message::Sensor {
                time_ms,
                role,
                state,
            } => {
                if let Some(s) = &state {
                    self.config.limits.check(s)?;
                }
                match self.sensors.get_mut(role.slot()) {
                    Some(slot) => store_latest(slot, time_ms, state),
                    None => Ok(()),
                }
            }
            Message::V2v {
                time_ms,
                vehicle_id,
                state,
                platoon,
            } => {
                self.config.limits.check(&state)?;
                if platoon.size == 0 || platoon.index >= platoon.size {
                    return Err(MessageError::InvalidPlatoonInfo);
                }
                self.store_v2v(V2vEntry {
                    vehicle_id,
                    time_ms,
                    state,
                    platoon,
                })
            }
            Message::JoinRequest { platoon_id, .. } => match self.state {
                JoinState::Cruising | JoinState::Abandoned => {
                    self.join = Some(Join {
                        platoon_id,
                        decisions: 0,
                        ticks_to_decision: 0,
                        action: Action::Hold,
                        cancelled: false,
                        lane_change_started_ms: 0,
                        target_id: 0,
                        leader_id: 0,
                    });
                    Ok(())
                }
                _ => Err(MessageError::JoinInProgress),
            },
            Message::CancelJoin { .. } => {
                if let Some(join) = &mut self.join {
                    join.cancelled = true;
                }
                Ok(())
            }
        }
    }

    fn store_v2v(&mut self, entry: V2vEntry) -> Result<(), MessageError> {
        if let Some(known) = self
            .v2v
            .iter_mut()
            .find(|e| e.vehicle_id == entry.vehicle_id)
        {
            if entry.time_ms < known.time_ms {
                return Err(MessageError::Outdated);
            }
            *known = entry;
            return Ok(());
        }
        if self.v2v.is_full() {
            // Make room by replacing the oldest beacon if it has been forgotten anyway
            // (in place: `swap_remove` would carry a bounds-check panic path).
            let forget = Millis::from(self.config.v2v_forget_ms);
            return match self.v2v.iter_mut().min_by_key(|e| e.time_ms) {
                Some(oldest) if entry.time_ms.saturating_sub(oldest.time_ms) > forget => {
                    *oldest = entry;
                    Ok(())
                }
                _ => Err(MessageError::V2vTableFull),
            };
        }
        self.v2v.push(entry).map_err(|_| MessageError::V2vTableFull)
    }

    /// Runs one control step at `now_ms` and returns the command.
    pub fn tick(&mut self, now_ms: Millis) -> Command {
        self.last_tick_ms = Some(now_ms);
        let forget = Millis::from(self.config.v2v_forget_ms);
        let latest = now_ms.saturating_add(Millis::from(self.config.max_clock_skew_ms));
        self.v2v
            .retain(|e| now_ms.saturating_sub(e.time_ms) <= forget && e.time_ms <= latest);
        if self.ego.is_some_and(|e| e.time_ms > latest) {
            self.ego = None;
        }
        for slot in &mut self.sensors {
            if slot.is_some_and(|s| s.time_ms > latest) {
                *slot = None;
            }
        }

        let (state, accel, lane_change, reason) = self.step(now_ms);
        let acceleration = limit_command(self.last_acceleration, accel, &self.tick_params());
        // A NaN command (impossible with valid data, but never sent) becomes 0.
        let acceleration = if acceleration.is_finite() {
            acceleration
        } else {
            0.0
        };
        self.last_acceleration = acceleration;
        self.state = state;
        if matches!(reason, Reason::Fallback(_)) {
            self.fallback_ticks = self.fallback_ticks.saturating_add(1);
        } else {
            self.fallback_ticks = 0;
        }
        Command {
            acceleration,
            lane_change,
            state,
            reason,
        }
    }

    fn tick_params(&self) -> LongitudinalParams {
        LongitudinalParams {
            step: self.config.tick_ms as f32 / 1000.0,
            ..self.config.longitudinal
        }
    }

    /// The state machine: next state, wanted acceleration, lane change, reason.
    fn step(&mut self, now: Millis) -> (JoinState, f32, Option<u8>, Reason) {
        let Some(ego) = self.ego_at(now) else {
            return self.join_fallback(now, None, Fault::EgoStale);
        };
        if let Some(fault) = self.pending_fault.take() {
            return self.join_fallback(now, Some(&ego), fault);
        }
        let Some(mut join) = self.join else {
            return self.cruise(now, &ego);
        };
        if join.cancelled && !self.on_platoon_lane_phase() {
            return self.abandon(now, Some(&ego), AbandonCause::Cancelled);
        }
        let result = match self.state {
            JoinState::Cruising | JoinState::Abandoned | JoinState::Joining => {
                // A pending request starts the join now, so a fallback keeps Joining.
                self.state = JoinState::Joining;
                self.joining(now, &ego, &mut join)
            }
            JoinState::ChangingLane => self.changing_lane(now, &ego, &join),
            JoinState::GapClosing | JoinState::Platooning => self.platooning(now, &ego, &join),
        };
        if self.join.is_some() {
            self.join = Some(join);
        }
        result
    }

    fn cruise(&self, now: Millis, ego: &VehicleState) -> (JoinState, f32, Option<u8>, Reason) {
        match self.front_on_lane(now, ego) {
            Freshness::Fresh((_, front)) => (
                JoinState::Cruising,
                acc(
                    ego,
                    front.as_ref(),
                    self.desired_speed(ego),
                    &self.config.longitudinal,
                ),
                None,
                Reason::Cruise,
            ),
            Freshness::Stale(_) | Freshness::Unknown => {
                let role = self.front_role(ego).role();
                let (_, a, _, r) = self.fallback(now, Some(*ego), Fault::SensorStale(role));
                (JoinState::Cruising, a, None, r)
            }
        }
    }

    fn joining(
        &mut self,
        now: Millis,
        ego: &VehicleState,
        join: &mut Join,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        if join.ticks_to_decision > 0 {
            join.ticks_to_decision -= 1;
            let accel = join.action.acceleration().unwrap_or(0.0);
            return (
                JoinState::Joining,
                accel,
                None,
                Reason::Holding(join.action),
            );
        }
        // A decision tick: every input must be fresh.
        let perception = match self.perception(now, ego, join.platoon_id) {
            Ok(p) => p,
            Err(Some(fault)) => return self.join_fallback(now, Some(ego), fault),
            Err(None) => return self.abandon(now, Some(ego), AbandonCause::TargetLost),
        };
        let observation = match observe(&perception.perception, &self.config.road) {
            Ok(o) => o,
            Err(e) => return self.join_fallback(now, Some(ego), Fault::Observation(e)),
        };
        if join.decisions >= self.config.max_decisions {
            return self.abandon(now, Some(ego), AbandonCause::DecisionLimit);
        }
        let decision = self.policy.decide(&observation);
        if !decision.outputs.iter().all(|v| v.is_finite()) {
            return self.join_fallback(now, Some(ego), Fault::PolicyOutput);
        }
        join.decisions = join.decisions.saturating_add(1);
        join.ticks_to_decision = self.config.decision_every.saturating_sub(1);
        let requested = decision.action;
        let (applied, reason) = match self.shield.filter(&perception.perception, requested) {
            ShieldOutcome::Allowed => (requested, Reason::Decision(requested)),
            ShieldOutcome::Vetoed(verdict) => {
                return self.abandon(now, Some(ego), AbandonCause::ShieldVeto(verdict));
            }
            ShieldOutcome::Substituted(applied, verdict) => (
                applied,
                Reason::Substituted {
                    requested,
                    applied,
                    verdict,
                },
            ),
        };
        join.action = applied;
        match applied.acceleration() {
            Some(accel) => (JoinState::Joining, accel, None, reason),
            None => {
                join.lane_change_started_ms = now;
                join.target_id = perception.target_id;
                join.leader_id = perception.leader_id;
                (
                    JoinState::ChangingLane,
                    0.0,
                    Some(self.config.road.platoon_lane),
                    reason,
                )
            }
        }
    }

    fn changing_lane(
        &mut self,
        now: Millis,
        ego: &VehicleState,
        join: &Join,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        if ego.lane == self.config.road.platoon_lane {
            return self.platooning(now, ego, join);
        }
        let elapsed = now.saturating_sub(join.lane_change_started_ms);
        if elapsed > Millis::from(self.config.lane_change_timeout_ms) {
            return self.abandon(now, Some(ego), AbandonCause::LaneChangeTimeout);
        }
        // The lane change is re-checked on every tick until it completes: without
        // fresh data it is not commanded, and a shield refusal aborts it.
        let perception = match self.perception(now, ego, join.platoon_id) {
            Ok(p) => p.perception,
            Err(Some(fault)) => return self.join_fallback(now, Some(ego), fault),
            Err(None) => return self.abandon(now, Some(ego), AbandonCause::TargetLost),
        };
        if self.config.shield.mode != ShieldMode::Off {
            if let Err(verdict) = self.shield.check(&perception, Action::ChangeLane) {
                return self.abandon(now, Some(ego), AbandonCause::ShieldVeto(verdict));
            }
        }
        (
            JoinState::ChangingLane,
            0.0,
            Some(self.config.road.platoon_lane),
            Reason::ChangingLane,
        )
    }

    fn platooning(
        &mut self,
        now: Millis,
        ego: &VehicleState,
        join: &Join,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        let front = match self.v2v_by_id(now, join.target_id) {
            Freshness::Fresh(v) => v,
            Freshness::Stale(_) | Freshness::Unknown => {
                let (_, a, _, r) = self.fallback(now, Some(*ego), Fault::V2vStale(Role::Target));
                let state = if self.state == JoinState::Platooning {
                    JoinState::Platooning
                } else {
                    JoinState::GapClosing
                };
                return (state, a, None, r);
            }
        };
        // A one-vehicle target platoon is its own leader.
        let leader = match self.v2v_by_id(now, join.leader_id) {
            Freshness::Fresh(v) => v,
            _ => front,
        };
        let params = &self.config.longitudinal;
        let accel = cacc(ego, &front, &leader, params);
        let gap_error = gap(ego, &front) - params.cacc_spacing;
        let settled = libm::fabsf(gap_error) <= self.config.gap_tolerance
            && libm::fabsf(ego.speed - front.speed) <= self.config.speed_tolerance;
        if self.state == JoinState::Platooning || settled {
            (JoinState::Platooning, accel, None, Reason::Platooning)
        } else {
            (JoinState::GapClosing, accel, None, Reason::GapClosing)
        }
    }

    /// True in the states after the lane change (a cancel no longer applies there).
    fn on_platoon_lane_phase(&self) -> bool {
        matches!(self.state, JoinState::GapClosing | JoinState::Platooning)
    }

    /// Ends the join; this tick is ACC, the next one Cruising.
    fn abandon(
        &mut self,
        now: Millis,
        ego: Option<&VehicleState>,
        cause: AbandonCause,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        self.join = None;
        let accel = self.fallback_acceleration(now, ego);
        (JoinState::Abandoned, accel, None, Reason::Abandoned(cause))
    }

    /// A fallback; during Joining or ChangingLane it abandons the join after more than
    /// `max_fallback_ticks` in a row.
    fn join_fallback(
        &mut self,
        now: Millis,
        ego: Option<&VehicleState>,
        fault: Fault,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        let joining = matches!(self.state, JoinState::Joining | JoinState::ChangingLane);
        if joining && self.join.is_some() && self.fallback_ticks >= self.config.max_fallback_ticks {
            return self.abandon(now, ego, AbandonCause::PersistentFault(fault));
        }
        self.fallback(now, ego.copied(), fault)
    }

    /// The safe fallback: no lane change, ACC (see the module docs). The state is kept,
    /// except that a lane change not yet under way is not started.
    fn fallback(
        &self,
        now: Millis,
        ego: Option<VehicleState>,
        fault: Fault,
    ) -> (JoinState, f32, Option<u8>, Reason) {
        let state = match self.state {
            JoinState::Abandoned => JoinState::Cruising,
            s => s,
        };
        let accel = self.fallback_acceleration(now, ego.as_ref());
        (state, accel, None, Reason::Fallback(fault))
    }

    fn fallback_acceleration(&self, now: Millis, ego: Option<&VehicleState>) -> f32 {
        let Some(ego) = ego else {
            return 0.0;
        };
        let params = &self.config.longitudinal;
        let desired = self.desired_speed(ego);
        match self.front_on_lane(now, ego) {
            Freshness::Fresh((_, front)) => acc(ego, front.as_ref(), desired, params),
            Freshness::Stale((time_ms, Some(front))) => {
                let age = now.saturating_sub(time_ms) as f32 / 1000.0;
                let mut reckoned = front;
                reckoned.position += front.speed * age;
                acc(ego, Some(&reckoned), desired, params).min(0.0)
            }
            Freshness::Stale((_, None)) | Freshness::Unknown => {
                cc(ego.speed, desired, params).min(0.0)
            }
        }
    }

    fn desired_speed(&self, ego: &VehicleState) -> f32 {
        if ego.lane == self.config.road.platoon_lane {
            self.config.road.platoon_speed_limit
        } else {
            self.config.cruise_speed
        }
    }

    fn front_role(&self, ego: &VehicleState) -> SensorRole {
        if ego.lane == self.config.road.platoon_lane {
            SensorRole::PredecessorPlatoon
        } else {
            SensorRole::PredecessorMixed
        }
    }

    /// The predecessor on the ego's lane, with the time it was measured when stale.
    fn front_on_lane(
        &self,
        now: Millis,
        ego: &VehicleState,
    ) -> Freshness<(Millis, Option<VehicleState>)> {
        match self.sensor_at(now, self.front_role(ego)) {
            Freshness::Fresh(s) => Freshness::Fresh((s.time_ms, s.value)),
            Freshness::Stale(s) => Freshness::Stale((s.time_ms, s.value)),
            Freshness::Unknown => Freshness::Unknown,
        }
    }

    fn ego_at(&self, now: Millis) -> Option<VehicleState> {
        let ego = self.ego?;
        let fresh = now.saturating_sub(ego.time_ms) <= Millis::from(self.config.sensor_timeout_ms);
        fresh.then_some(ego.value)
    }

    fn sensor_at(&self, now: Millis, role: SensorRole) -> Freshness<Stamped<Option<VehicleState>>> {
        match self.sensors.get(role.slot()).copied().flatten() {
            Some(s)
                if now.saturating_sub(s.time_ms) <= Millis::from(self.config.sensor_timeout_ms) =>
            {
                Freshness::Fresh(s)
            }
            Some(s) => Freshness::Stale(s),
            None => Freshness::Unknown,
        }
    }

    fn v2v_fresh(&self, now: Millis, entry: &V2vEntry) -> bool {
        now.saturating_sub(entry.time_ms) <= Millis::from(self.config.v2v_timeout_ms)
    }

    fn v2v_by_id(&self, now: Millis, id: u32) -> Freshness<VehicleState> {
        match self.v2v.iter().find(|e| e.vehicle_id == id) {
            Some(e) if self.v2v_fresh(now, e) => Freshness::Fresh(e.state),
            Some(e) => Freshness::Stale(e.state),
            None => Freshness::Unknown,
        }
    }

    /// The full perception for a decision. `Err(Some(fault))` when data is stale,
    /// `Err(None)` when the target platoon's tail is not known at all.
    fn perception(
        &self,
        now: Millis,
        ego: &VehicleState,
        platoon_id: u32,
    ) -> Result<DecisionInput, Option<Fault>> {
        let mut perception = Perception::alone(*ego);
        for role in SensorRole::ALL {
            match self.sensor_at(now, role) {
                Freshness::Fresh(s) => perception.set(role.role(), s.value),
                _ => return Err(Some(Fault::SensorStale(role.role()))),
            }
        }
        let in_platoon = |e: &&V2vEntry| e.platoon.platoon_id == platoon_id;
        let target = self
            .v2v
            .iter()
            .filter(in_platoon)
            .find(|e| e.platoon.index.saturating_add(1) == e.platoon.size)
            .ok_or(None)?;
        let leader = self
            .v2v
            .iter()
            .filter(in_platoon)
            .find(|e| e.platoon.index == 0);
        let platoon_lane = self.config.road.platoon_lane;
        let following_leader = self
            .v2v
            .iter()
            .filter(|e| {
                e.platoon.platoon_id != platoon_id
                    && e.platoon.index == 0
                    && e.state.lane == platoon_lane
                    && e.state.position < target.state.position
            })
            .max_by(|a, b| a.state.position.total_cmp(&b.state.position));
        for (role, entry) in [
            (Role::Target, Some(target)),
            (Role::TargetLeader, leader),
            (Role::FollowingLeader, following_leader),
        ] {
            if let Some(e) = entry {
                if !self.v2v_fresh(now, e) {
                    return Err(Some(Fault::V2vStale(role)));
                }
                perception.set(role, Some(e.state));
            }
        }
        Ok(DecisionInput {
            perception,
            target_id: target.vehicle_id,
            leader_id: leader.map_or(target.vehicle_id, |l| l.vehicle_id),
        })
    }
}

struct DecisionInput {
    perception: Perception,
    target_id: u32,
    leader_id: u32,
}

/// The timestamp of any message.
fn message_time(message: &Message) -> Millis {
    match *message {
        Message::EgoState { time_ms, .. }
        | Message::Sensor { time_ms, .. }
        | Message::V2v { time_ms, .. }
        | Message::JoinRequest { time_ms, .. }
        | Message::CancelJoin { time_ms } => time_ms,
    }
}

/// Keeps the newer of the held and the new datum.
fn store_latest<T>(
    slot: &mut Option<Stamped<T>>,
    time_ms: Millis,
    value: T,
) -> Result<(), MessageError> {
    if let Some(held) = slot {
        if time_ms < held.time_ms {
            return Err(MessageError::Outdated);
        }
    }
    *slot = Some(Stamped { time_ms, value });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::Baseline;
    use crate::policy::Decision;
    use crate::shield::{Rule, ShieldMode};
    use crate::Observation;

    /// A policy that always asks for the same action.
    #[derive(Debug, Clone, Copy)]
    struct Always(Action);

    impl Policy for Always {
        fn decide(&self, _: &Observation) -> Decision {
            Decision {
                action: self.0,
                outputs: [0.0; 6],
            }
        }
    }

    const PLATOON: u32 = 7;

    /// Joiner at 1000 m, 30 m/s on the mixed lane; a 3-car platoon whose tail (id 12)
    /// is 15 m ahead, leader (id 10) 35 m ahead; the next platoon's leader (id 20) at
    /// 960 m (gap 36 m to the joiner's rear), all at 30 m/s.
    struct Scene {
        ego: VehicleState,
        sensors: [Option<VehicleState>; 4],
        beacons: [(u32, VehicleState, PlatoonInfo); 4],
    }

    impl Scene {
        fn new() -> Self {
            let info = |platoon_id, index, size| PlatoonInfo {
                platoon_id,
                index,
                size,
            };
            Scene {
                ego: VehicleState::car(1000.0, 30.0, 0),
                sensors: [
                    None,
                    None,
                    Some(VehicleState::car(1015.0, 30.0, 1)),
                    Some(VehicleState::car(960.0, 30.0, 1)),
                ],
                beacons: [
                    (10, VehicleState::car(1035.0, 30.0, 1), info(PLATOON, 0, 3)),
                    (11, VehicleState::car(1025.0, 30.0, 1), info(PLATOON, 1, 3)),
                    (12, VehicleState::car(1015.0, 30.0, 1), info(PLATOON, 2, 3)),
                    (20, VehicleState::car(960.0, 30.0, 1), info(8, 0, 2)),
                ],
            }
        }

        /// Moves the next platoon's leader (id 20), which is also the sensed `fp`.
        fn set_following_leader(&mut self, state: VehicleState) {
            self.beacons[3].1 = state;
            self.sensors[3] = Some(state);
        }

        fn feed<P: Policy>(&self, c: &mut Controller<P>, t: Millis) {
            c.receive(Message::EgoState {
                time_ms: t,
                state: self.ego,
            })
            .unwrap();
            for (role, state) in SensorRole::ALL.into_iter().zip(self.sensors) {
                c.receive(Message::Sensor {
                    time_ms: t,
                    role,
                    state,
                })
                .unwrap();
            }
            for (vehicle_id, state, platoon) in self.beacons {
                c.receive(Message::V2v {
                    time_ms: t,
                    vehicle_id,
                    state,
                    platoon,
                })
                .unwrap();
            }
        }
    }

    fn request_join<P: Policy>(c: &mut Controller<P>, t: Millis) {
        c.receive(Message::JoinRequest {
            time_ms: t,
            platoon_id: PLATOON,
        })
        .unwrap();
    }

    fn close(a: f32, b: f32) {
        assert!((a - b).abs() < 1e-4, "{a} != {b}");
    }

    #[test]
    fn cruising_is_acc_behind_the_mixed_lane_predecessor() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let mut scene = Scene::new();
        scene.ego.speed = 25.0;
        scene.sensors[0] = Some(VehicleState::car(1044.0, 25.0, 0)); // gap 40 m
        scene.feed(&mut c, 0);
        let cmd = c.tick(0);
        // CC: min(1.5, 27.78 - 25) = 1.5; ACC: -(1/1.5)(0.1 (-40 + 37.5 + 2)) = 0.0333.
        close(cmd.acceleration, 0.05 / 1.5);
        assert_eq!(
            (cmd.state, cmd.reason, cmd.lane_change),
            (JoinState::Cruising, Reason::Cruise, None)
        );
    }

    #[test]
    fn well_placed_target_goes_all_the_way_to_platooning() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let mut scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        let cmd = c.tick(0);
        assert_eq!(cmd.state, JoinState::ChangingLane);
        assert_eq!(cmd.lane_change, Some(1));
        assert_eq!(cmd.reason, Reason::Decision(Action::ChangeLane));
        assert_eq!(cmd.acceleration, 0.0);
        // Still on lane 0: the lane change is commanded again.
        scene.feed(&mut c, 100);
        let cmd = c.tick(100);
        assert_eq!(
            (cmd.state, cmd.lane_change),
            (JoinState::ChangingLane, Some(1))
        );
        // On the platoon lane: CACC behind the tail (gap 11 m, spacing 5 m):
        // a5 (5 - 11) = -0.04 * -6 = 0.24, all speeds equal.
        scene.ego.lane = 1;
        scene.feed(&mut c, 200);
        let cmd = c.tick(200);
        assert_eq!(
            (cmd.state, cmd.reason, cmd.lane_change),
            (JoinState::GapClosing, Reason::GapClosing, None)
        );
        close(cmd.acceleration, 0.24);
        // The gap closes to 5.3 m: Platooning, and it stays there.
        scene.ego.position = 1005.7;
        scene.feed(&mut c, 300);
        assert_eq!(c.tick(300).state, JoinState::Platooning);
        scene.ego.position = 1003.0;
        scene.feed(&mut c, 400);
        assert_eq!(c.tick(400).state, JoinState::Platooning);
    }

    #[test]
    fn decisions_come_every_fifth_tick_and_actions_are_held() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Brake1));
        let scene = Scene::new();
        request_join(&mut c, 0);
        let mut reasons = [Reason::Cruise; 11];
        for (i, reason) in reasons.iter_mut().enumerate() {
            let t = i as Millis * 100;
            scene.feed(&mut c, t);
            let cmd = c.tick(t);
            assert_eq!(cmd.state, JoinState::Joining);
            close(cmd.acceleration, -1.0);
            *reason = cmd.reason;
        }
        let decided: [bool; 11] = reasons.map(|r| r == Reason::Decision(Action::Brake1));
        assert_eq!(
            decided,
            [true, false, false, false, false, true, false, false, false, false, true]
        );
        assert_eq!(reasons[1], Reason::Holding(Action::Brake1));
    }

    #[test]
    fn veto_abandons_and_substitute_replaces() {
        let mut scene = Scene::new();
        // Following leader 16 m behind the joiner's rear closing at 9 m/s: TTC 1.78 s.
        // It is also the joiner's landing follower fp, which the default rules check.
        scene.set_following_leader(VehicleState::car(980.0, 39.0, 1));
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        let cmd = c.tick(0);
        assert_eq!(cmd.state, JoinState::Abandoned);
        assert_eq!(cmd.lane_change, None);
        let Reason::Abandoned(AbandonCause::ShieldVeto(v)) = cmd.reason else {
            panic!("{:?}", cmd.reason)
        };
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::LaneChangeTtc, Some(Role::FollowerPlatoon))
        );
        scene.feed(&mut c, 100);
        assert_eq!(c.tick(100).state, JoinState::Cruising);

        let mut config = ControllerConfig::DEFAULT;
        config.shield.mode = ShieldMode::Substitute;
        let mut c = Controller::new(config, Always(Action::ChangeLane));
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        let cmd = c.tick(0);
        assert_eq!(cmd.state, JoinState::Joining);
        assert_eq!(cmd.lane_change, None);
        assert!(matches!(
            cmd.reason,
            Reason::Substituted {
                requested: Action::ChangeLane,
                applied: Action::Hold,
                ..
            }
        ));
    }

    /// A policy whose outputs overflowed: its argmax (ChangeLane) must not be obeyed.
    struct Overflowed;

    impl Policy for Overflowed {
        fn decide(&self, _: &Observation) -> Decision {
            Decision {
                action: Action::ChangeLane,
                outputs: [f32::NAN, f32::INFINITY, 0.0, 0.0, 0.0, 0.0],
            }
        }
    }

    #[test]
    fn non_finite_policy_output_falls_back_without_lane_change() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Overflowed);
        let scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        let cmd = c.tick(0);
        assert_eq!(cmd.lane_change, None);
        assert_eq!(cmd.reason, Reason::Fallback(Fault::PolicyOutput));
        assert_eq!(cmd.reason.code(), 25);
        assert!(cmd.acceleration.is_finite());
    }

    #[test]
    fn stale_sensor_falls_back_then_abandons() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
        let scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        // Only ego and V2V keep coming; the sensors last reported at t = 0.
        let mut last = None;
        for i in 4..=10 {
            let t = i * 100;
            c.receive(Message::EgoState {
                time_ms: t,
                state: scene.ego,
            })
            .unwrap();
            for (vehicle_id, state, platoon) in scene.beacons {
                c.receive(Message::V2v {
                    time_ms: t,
                    vehicle_id,
                    state,
                    platoon,
                })
                .unwrap();
            }
            let cmd = c.tick(t);
            assert_eq!(cmd.lane_change, None);
            last = Some(cmd);
            if i < 9 {
                assert_eq!(
                    cmd.reason,
                    Reason::Fallback(Fault::SensorStale(Role::PredecessorMixed))
                );
                assert_eq!(cmd.state, JoinState::Joining);
            }
        }
        // 5 fallbacks (t = 400..800) are tolerated; the 6th abandons.
        let cmd = last.unwrap();
        assert_eq!(
            cmd.state,
            JoinState::Cruising,
            "abandoned at t = 900, cruising at 1000"
        );
    }

    #[test]
    fn nan_message_is_rejected_and_the_next_tick_falls_back() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
        let scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        let mut bad = scene.ego;
        bad.speed = f32::NAN;
        let err = c
            .receive(Message::EgoState {
                time_ms: 0,
                state: bad,
            })
            .unwrap_err();
        assert_eq!(err, MessageError::NonFinite(crate::messages::Field::Speed));
        let cmd = c.tick(0);
        assert_eq!(cmd.reason, Reason::Fallback(Fault::Rejected(err)));
        assert_eq!(cmd.lane_change, None);
        // Out of range is caught too, and the data held is the last good one.
        bad.speed = 120.0;
        assert_eq!(
            c.receive(Message::EgoState {
                time_ms: 50,
                state: bad
            }),
            Err(MessageError::OutOfRange(crate::messages::Field::Speed))
        );
        let cmd = c.tick(100);
        assert!(matches!(cmd.reason, Reason::Fallback(Fault::Rejected(_))));
        // Then the decision goes through (the ego state of t = 0 is still fresh).
        let cmd = c.tick(200);
        assert_eq!(cmd.state, JoinState::ChangingLane);
    }

    #[test]
    fn stale_ego_holds_zero_acceleration_through_the_jerk_limit() {
        let mut config = ControllerConfig::DEFAULT;
        config.longitudinal.max_jerk = 10.0; // 1 m/s² per 100 ms tick
        let mut c = Controller::new(config, Always(Action::Accelerate2));
        let scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        close(c.tick(0).acceleration, 1.0);
        scene.feed(&mut c, 100);
        close(c.tick(100).acceleration, 2.0);
        let cmd = c.tick(500); // ego last seen at 100: 400 ms > 300 ms
        assert_eq!(cmd.reason, Reason::Fallback(Fault::EgoStale));
        close(cmd.acceleration, 1.0);
    }

    #[test]
    fn lost_target_decision_limit_timeout_and_cancel_abandon() {
        // Target lost: no beacon from the requested platoon's tail.
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Hold));
        let mut scene = Scene::new();
        scene.beacons[2].2.platoon_id = 99;
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        assert_eq!(
            c.tick(0).reason,
            Reason::Abandoned(AbandonCause::TargetLost)
        );

        // Decision limit.
        let config = ControllerConfig {
            max_decisions: 2,
            decision_every: 1,
            ..ControllerConfig::DEFAULT
        };
        let mut c = Controller::new(config, Always(Action::Hold));
        let scene = Scene::new();
        request_join(&mut c, 0);
        for t in [0, 100] {
            scene.feed(&mut c, t);
            assert_eq!(c.tick(t).reason, Reason::Decision(Action::Hold));
        }
        scene.feed(&mut c, 200);
        assert_eq!(
            c.tick(200).reason,
            Reason::Abandoned(AbandonCause::DecisionLimit)
        );

        // Lane change never completes.
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
        request_join(&mut c, 0);
        let mut t = 0;
        let mut cmd = None;
        while t <= 3100 {
            scene.feed(&mut c, t);
            let this = c.tick(t);
            if t <= 3000 {
                assert_eq!(this.state, JoinState::ChangingLane, "t = {t}");
            }
            cmd = Some(this);
            t += 100;
        }
        assert_eq!(
            cmd.unwrap().reason,
            Reason::Abandoned(AbandonCause::LaneChangeTimeout)
        );

        // Cancel while joining.
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::Hold));
        request_join(&mut c, 0);
        scene.feed(&mut c, 0);
        assert_eq!(c.tick(0).state, JoinState::Joining);
        assert_eq!(
            c.receive(Message::JoinRequest {
                time_ms: 0,
                platoon_id: 1
            }),
            Err(MessageError::JoinInProgress)
        );
        c.receive(Message::CancelJoin { time_ms: 50 }).unwrap();
        scene.feed(&mut c, 100);
        assert_eq!(
            c.tick(100).reason,
            Reason::Abandoned(AbandonCause::Cancelled)
        );
    }

    #[test]
    fn future_timestamps_cannot_keep_data_fresh() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let scene = Scene::new();
        // Before the first tick nothing can be checked on arrival...
        c.receive(Message::EgoState {
            time_ms: 1_000_000,
            state: scene.ego,
        })
        .unwrap();
        // ... but the first tick drops it, and data from now on is accepted again.
        assert_eq!(c.tick(0).reason, Reason::Fallback(Fault::EgoStale));
        scene.feed(&mut c, 100);
        assert_eq!(c.tick(100).reason, Reason::Cruise);
        // After a tick, a message beyond tick + period + skew (100 + 100 + 100) is refused.
        assert_eq!(
            c.receive(Message::EgoState {
                time_ms: 301,
                state: scene.ego
            }),
            Err(MessageError::FromTheFuture)
        );
        assert_eq!(
            c.tick(200).reason,
            Reason::Fallback(Fault::Rejected(MessageError::FromTheFuture))
        );
    }

    #[test]
    fn a_slow_lane_change_is_rechecked_and_aborted_when_it_turns_unsafe() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Always(Action::ChangeLane));
        let mut scene = Scene::new();
        scene.feed(&mut c, 0);
        request_join(&mut c, 0);
        assert_eq!(c.tick(0).state, JoinState::ChangingLane);
        scene.feed(&mut c, 100);
        assert_eq!(c.tick(100).lane_change, Some(1));
        // The ego is still on lane 0 when the next platoon's leader (fp) speeds up.
        scene.set_following_leader(VehicleState::car(980.0, 39.0, 1));
        scene.feed(&mut c, 200);
        let cmd = c.tick(200);
        assert_eq!((cmd.state, cmd.lane_change), (JoinState::Abandoned, None));
        assert!(matches!(
            cmd.reason,
            Reason::Abandoned(AbandonCause::ShieldVeto(v)) if v.vehicle == Some(Role::FollowerPlatoon)
        ));
    }

    #[test]
    fn v2v_table_is_bounded_and_outdated_messages_are_ignored() {
        let mut c = Controller::new(ControllerConfig::DEFAULT, Baseline::default());
        let info = PlatoonInfo {
            platoon_id: 1,
            index: 0,
            size: 1,
        };
        for id in 0..V2V_CAPACITY as u32 {
            c.receive(Message::V2v {
                time_ms: 0,
                vehicle_id: id,
                state: VehicleState::car(0.0, 1.0, 1),
                platoon: info,
            })
            .unwrap();
        }
        let extra = Message::V2v {
            time_ms: 100,
            vehicle_id: 999,
            state: VehicleState::car(0.0, 1.0, 1),
            platoon: info,
        };
        assert_eq!(c.receive(extra), Err(MessageError::V2vTableFull));
        // Once the oldest beacon is past the forget horizon it makes room.
        let later = Message::V2v {
            time_ms: 2500,
            vehicle_id: 999,
            state: VehicleState::car(0.0, 1.0, 1),
            platoon: info,
        };
        assert_eq!(c.receive(later), Ok(()));
        let older = Message::V2v {
            time_ms: 2000,
            vehicle_id: 999,
            state: VehicleState::car(0.0, 1.0, 1),
            platoon: info,
        };
        assert_eq!(c.receive(older), Err(MessageError::Outdated));
        let bad = PlatoonInfo { index: 3, ..info };
        assert_eq!(
            c.receive(Message::V2v {
                time_ms: 0,
                vehicle_id: 5,
                state: VehicleState::car(0.0, 1.0, 1),
                platoon: bad
            }),
            Err(MessageError::InvalidPlatoonInfo)
        );
    }
}
