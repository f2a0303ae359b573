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
//! - **Cruising**: ACC with its collision-avoidance floor
//!   ([`crate::longitudinal::guarded_acc`]) towards the cruise speed behind the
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
//! - **Target lost**: a join whose platoon's tail is not heard is abandoned, except before
//!   its first decision: a request may come before the car has heard the platoon the
//!   planner saw, so for `target_grace_ms` after the request the join waits (a
//!   [`Fault::V2vStale`] fallback tick for the target, not counted towards
//!   `max_fallback_ticks`).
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
//! Every commanded acceleration passes the jerk limit and SUMO's limits before the engine
//! lag ([`crate::longitudinal::limit_command`]: at most the vType's acceleration, the next
//! speed in `[0, cap]`, the cap being the CC desired speed: a platoon member's after the
//! lane change, the lane's before); the default jerk limit is off, so that the actions
//! mean what they meant in training. The CACC gap is the radar's when it sees the vehicle
//! ahead on the lane, as in SUMO, else the target beacon's.
//!
//! Files: `status` (what a tick reports: state, reason, command), `config` (the
//! settings), `inputs` (held data and its freshness), this file (the state machine).

mod config;
mod inputs;
mod status;
#[cfg(test)]
mod tests;

pub use config::ControllerConfig;
pub use status::{AbandonCause, Command, Fault, JoinState, LastDecision, Reason};

use inputs::{store_latest, Freshness, Stamped, V2vEntry};

use heapless::Vec;

use crate::action::Action;
use crate::longitudinal::{cacc, cc, guarded_acc, limit_command, LongitudinalParams};
use crate::messages::{Message, MessageError, Millis, SensorRole};
use crate::observation::observe;
use crate::perception::{Perception, Role, VehicleState};
use crate::policy::Policy;
use crate::roles::platoon_roles;
use crate::shield::{Shield, ShieldMode, ShieldOutcome};
use crate::ttc::gap;

/// How many V2V senders the controller tracks at once.
pub const V2V_CAPACITY: usize = 24;

/// Where a join attempt stands.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Join {
    platoon_id: u32,
    requested_ms: Millis,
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
    /// This tick waits for the target's first beacon (within the grace period).
    awaiting_target: bool,
    last_acceleration: f32,
    last_tick_ms: Option<Millis>,
    last_decision: Option<LastDecision>,
}

impl<P: Policy> Controller<P> {
    /// A controller in Cruising with no data yet.
    pub fn new(config: ControllerConfig, policy: P) -> Self {
        Controller {
            config,
            shield: Shield::new(config.shield, config.decision_interval_s()),
            policy,
            state: JoinState::Cruising,
            ego: None,
            sensors: [None; 4],
            v2v: Vec::new(),
            join: None,
            pending_fault: None,
            fallback_ticks: 0,
            awaiting_target: false,
            last_acceleration: 0.0,
            last_tick_ms: None,
            last_decision: None,
        }
    }

    /// The last policy decision: when, on what observation, and what the policy asked
    /// for (before the shield). For traces, and for checking the car against the
    /// simulator's environment.
    pub fn last_decision(&self) -> Option<&LastDecision> {
        self.last_decision.as_ref()
    }

    /// The current state.
    pub fn state(&self) -> JoinState {
        self.state
    }

    /// The configuration it was built with (fixed for its life).
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The policy that picks the action at each decision.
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
            if message.time_ms() > latest {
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
                match self.sensors.get_mut(role.index()) {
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
            Message::JoinRequest {
                time_ms,
                platoon_id,
            } => match self.state {
                JoinState::Cruising | JoinState::Abandoned => {
                    self.join = Some(Join {
                        platoon_id,
                        requested_ms: time_ms,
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

        self.awaiting_target = false;
        let Command {
            state,
            acceleration: wanted,
            lane_change,
            reason,
        } = self.step(now_ms);
        // The speed limits need the speed now: with a stale ego state, none but the
        // acceleration limit (the fallback holds 0 then).
        let ego = self.ego_at(now_ms);
        let acceleration = limit_command(
            self.last_acceleration,
            wanted,
            ego.map(|e| e.speed),
            self.speed_cap(state, ego.as_ref()),
            &self.tick_params(),
        );
        // A NaN command (impossible with valid data, but never sent) becomes 0.
        let acceleration = if acceleration.is_finite() {
            acceleration
        } else {
            0.0
        };
        self.last_acceleration = acceleration;
        self.state = state;
        if matches!(reason, Reason::Fallback(_)) && !self.awaiting_target {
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

    /// The speed the command may not take the vehicle past (SUMO's CC desired speed): a
    /// platoon member's after the lane change, the lane's desired speed before.
    fn speed_cap(&self, state: JoinState, ego: Option<&VehicleState>) -> f32 {
        match (state, ego) {
            (JoinState::GapClosing | JoinState::Platooning, _) => {
                self.config.member_desired_speed()
            }
            (_, Some(ego)) => self.desired_speed(ego),
            (_, None) => self.config.cruise_speed,
        }
    }

    fn tick_params(&self) -> LongitudinalParams {
        LongitudinalParams {
            step: self.config.tick_ms as f32 / 1000.0,
            ..self.config.longitudinal
        }
    }

    /// The state machine: next state, wanted acceleration (before the jerk and vType
    /// limits of [`Controller::tick`]), lane change, reason.
    fn step(&mut self, now: Millis) -> Command {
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

    fn cruise(&self, now: Millis, ego: &VehicleState) -> Command {
        match self.front_on_lane(now, ego) {
            Freshness::Fresh((_, front)) => Command::keep_lane(
                JoinState::Cruising,
                guarded_acc(
                    ego,
                    front.as_ref(),
                    self.desired_speed(ego),
                    &self.config.longitudinal,
                ),
                Reason::Cruise,
            ),
            Freshness::Stale(_) | Freshness::Unknown => {
                let role = self.front_role(ego).role();
                let fallback = self.fallback(now, Some(*ego), Fault::SensorStale(role));
                Command::keep_lane(JoinState::Cruising, fallback.acceleration, fallback.reason)
            }
        }
    }

    fn joining(&mut self, now: Millis, ego: &VehicleState, join: &mut Join) -> Command {
        if join.ticks_to_decision > 0 {
            join.ticks_to_decision -= 1;
            let accel = join.action.acceleration().unwrap_or(0.0);
            return Command::keep_lane(JoinState::Joining, accel, Reason::Holding(join.action));
        }
        // A decision tick: every input must be fresh.
        let perception = match self.perception(now, ego, join.platoon_id) {
            Ok(p) => p,
            Err(Some(fault)) => return self.join_fallback(now, Some(ego), fault),
            // Not heard yet: before the first decision, within the grace period, the join
            // waits for its platoon's beacons (a fallback tick that does not count
            // towards giving up).
            Err(None)
                if join.decisions == 0
                    && now.saturating_sub(join.requested_ms)
                        <= Millis::from(self.config.target_grace_ms) =>
            {
                self.awaiting_target = true;
                return self.fallback(now, Some(*ego), Fault::V2vStale(Role::Target));
            }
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
        self.last_decision = Some(LastDecision {
            time_ms: now,
            observation,
            requested: decision.action,
        });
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
            Some(accel) => Command::keep_lane(JoinState::Joining, accel, reason),
            None => {
                join.lane_change_started_ms = now;
                join.target_id = perception.target_id;
                join.leader_id = perception.leader_id;
                self.change_lane(reason)
            }
        }
    }

    fn changing_lane(&mut self, now: Millis, ego: &VehicleState, join: &Join) -> Command {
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
        self.change_lane(Reason::ChangingLane)
    }

    /// The lane change, at constant speed.
    fn change_lane(&self, reason: Reason) -> Command {
        Command {
            state: JoinState::ChangingLane,
            acceleration: 0.0,
            lane_change: Some(self.config.road.platoon_lane),
            reason,
        }
    }

    fn platooning(&mut self, now: Millis, ego: &VehicleState, join: &Join) -> Command {
        let front = match self.v2v_by_id(now, join.target_id) {
            Freshness::Fresh(v) => v,
            Freshness::Stale(_) | Freshness::Unknown => {
                let fallback = self.fallback(now, Some(*ego), Fault::V2vStale(Role::Target));
                let state = if self.state == JoinState::Platooning {
                    JoinState::Platooning
                } else {
                    JoinState::GapClosing
                };
                return Command::keep_lane(state, fallback.acceleration, fallback.reason);
            }
        };
        // A one-vehicle target platoon is its own leader.
        let leader = match self.v2v_by_id(now, join.leader_id) {
            Freshness::Fresh(v) => v,
            _ => front,
        };
        let params = &self.config.longitudinal;
        // The gap from the radar when it sees the vehicle ahead on the lane (as SUMO's
        // CACC), from the target's beacon otherwise.
        let gap_to_front = match self.front_on_lane(now, ego) {
            Freshness::Fresh((_, Some(ahead))) => gap(ego, &ahead),
            _ => gap(ego, &front),
        };
        let accel = cacc(ego, gap_to_front, &front, &leader, params);
        let gap_error = gap_to_front - params.cacc_spacing;
        let settled = libm::fabsf(gap_error) <= self.config.gap_tolerance
            && libm::fabsf(ego.speed - front.speed) <= self.config.speed_tolerance;
        if self.state == JoinState::Platooning || settled {
            Command::keep_lane(JoinState::Platooning, accel, Reason::Platooning)
        } else {
            Command::keep_lane(JoinState::GapClosing, accel, Reason::GapClosing)
        }
    }

    /// True in the states after the lane change (a cancel no longer applies there).
    fn on_platoon_lane_phase(&self) -> bool {
        matches!(self.state, JoinState::GapClosing | JoinState::Platooning)
    }

    /// Ends the join; this tick is ACC, the next one Cruising.
    fn abandon(&mut self, now: Millis, ego: Option<&VehicleState>, cause: AbandonCause) -> Command {
        self.join = None;
        let accel = self.fallback_acceleration(now, ego);
        Command::keep_lane(JoinState::Abandoned, accel, Reason::Abandoned(cause))
    }

    /// A fallback; during Joining or ChangingLane it abandons the join after more than
    /// `max_fallback_ticks` in a row.
    fn join_fallback(&mut self, now: Millis, ego: Option<&VehicleState>, fault: Fault) -> Command {
        let joining = matches!(self.state, JoinState::Joining | JoinState::ChangingLane);
        if joining && self.join.is_some() && self.fallback_ticks >= self.config.max_fallback_ticks {
            return self.abandon(now, ego, AbandonCause::PersistentFault(fault));
        }
        self.fallback(now, ego.copied(), fault)
    }

    /// The safe fallback: no lane change, ACC (see the module docs). The state is kept,
    /// except that a lane change not yet under way is not started.
    fn fallback(&self, now: Millis, ego: Option<VehicleState>, fault: Fault) -> Command {
        let state = match self.state {
            JoinState::Abandoned => JoinState::Cruising,
            s => s,
        };
        let accel = self.fallback_acceleration(now, ego.as_ref());
        Command::keep_lane(state, accel, Reason::Fallback(fault))
    }

    fn fallback_acceleration(&self, now: Millis, ego: Option<&VehicleState>) -> f32 {
        let Some(ego) = ego else {
            return 0.0;
        };
        let params = &self.config.longitudinal;
        let desired = self.desired_speed(ego);
        match self.front_on_lane(now, ego) {
            Freshness::Fresh((_, front)) => guarded_acc(ego, front.as_ref(), desired, params),
            Freshness::Stale((time_ms, Some(front))) => {
                let age = now.saturating_sub(time_ms) as f32 / 1000.0;
                let mut reckoned = front;
                reckoned.position += front.speed * age;
                guarded_acc(ego, Some(&reckoned), desired, params).min(0.0)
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
        match self.sensors.get(role.index()).copied().flatten() {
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
        let roles = platoon_roles(
            platoon_id,
            self.v2v.iter().map(V2vEntry::beacon),
            self.config.road.platoon_lane,
        );
        let target = roles.target.ok_or(None)?;
        let radius = self.config.road.comm_radius;
        for (role, beacon) in [
            (Role::Target, Some(target)),
            (Role::TargetLeader, roles.target_leader),
            (Role::FollowingLeader, roles.following_leader),
        ] {
            let Some(b) = beacon else {
                continue;
            };
            let entry = self.v2v.iter().find(|e| e.vehicle_id == b.id);
            match entry {
                Some(e) if self.v2v_fresh(now, e) => perception.set(role, Some(b.state)),
                // `lt` is not observed (CACC needs it only after the join).
                _ if role == Role::TargetLeader => {}
                Some(e) => {
                    // A silent sender that would by now be out of radio range is out of
                    // the observation's range too: missing, as in training. Within
                    // range, its silence is a fault.
                    let age = now.saturating_sub(e.time_ms) as f32 / 1000.0;
                    let reckoned = e.state.position + e.state.speed * age;
                    if libm::fabsf(reckoned - ego.position) <= radius {
                        return Err(Some(Fault::V2vStale(role)));
                    }
                }
                None => {}
            }
        }
        Ok(DecisionInput {
            perception,
            target_id: target.id,
            leader_id: roles.target_leader.map_or(target.id, |l| l.id),
        })
    }
}
struct DecisionInput {
    perception: Perception,
    target_id: u32,
    leader_id: u32,
}
