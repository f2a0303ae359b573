//! The car's controller in the loop: `controller::Controller` drives every
//! join through `sim_bridge::sil` (the car's messages in, its commands out, one tick per
//! 100 ms simulation step), and [`CarRun`] judges how each event ended by the rules of the
//! RL environment (docs/MDP.md, Events).
//!
//! What comes from where:
//! - the scenario, its seeds and the episodes are the environment's ([`EnvConfig`]): the
//!   same seed gives the same SUMO runs and the same joiner choices as [`crate::Env`];
//! - the join lifecycle is the controller's alone: its decisions every
//!   `decision_every` ticks, the shield, the decision limit, holding, fallbacks, the lane
//!   change and, after a landing behind the target, gap closing with its own CACC; SUMO's
//!   CACC takes the new member over only when the event has ended in a completed join;
//! - the outcome is the environment's [`Judge`], fed the world's report after every step
//!   exactly as the environment feeds it: a collision, the joiner or target leaving, the
//!   landing (behind the target, or a failure), and then the gap closing until the joiner
//!   drives in the platoon (a success) or the gap-closing limit passes. An abandonment by
//!   the controller is a shield veto (abandoned), its decision limit or a lane change
//!   that never completed (timeout), a lost target (target-lost), or a persistent data
//!   fault (fault).
//! - Episodes end after `episode_decision_steps` decisions, as the environment's; an event
//!   running then is interrupted.
//!
//! Choice: the world steps one simulation step per round trip here (no coarse windows),
//! because the car ticks every step.

use controller::policy::Policy;
use controller::state_machine::{AbandonCause, Fault};
use std::collections::BTreeMap;

use bus::BusLink;
use can::rx::DropReason;
use can::{CarCommand, CycleError, Ecu};
use controller::state_machine::LastDecision;
use controller::trace::Record;
use controller::{Action, Command, Controller, ControllerConfig, Message, Observation, Reason};
use faults::{FaultCounts, FaultInjector, FaultSpec};
use frame_faults::{FrameFaultCounts, FrameFaultInjector, FrameFaultSpec};
use sim_bridge::sil::{apply, car_inputs, join_request, now_ms, SilConfig};
use sim_bridge::world::{JoinEnd, World};
#[cfg(target_os = "linux")]
use socket::{SocketBridge, SocketCounts, SocketSettings};
use std::sync::atomic::AtomicBool;

use crate::episode::{find_joiner, Episodes, NoEvent};
use crate::seed::{derive, Stream};
use crate::{
    prepare_world, start_failed, EnvConfig, EnvError, EventCounts, FailureReason, Judge, Judgement,
    ManeuverFacts, Outcome, WorldCounts, WorldLedger,
};
use trace_file::TraceBuffer;

pub mod bus;
pub mod faults;
pub mod frame_faults;
#[cfg(target_os = "linux")]
pub mod socket;
pub mod spec;
pub mod trace_file;

/// One decision of the car's controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarDecision {
    /// When, ms of simulation time.
    pub time_ms: u64,
    /// What the controller observed.
    pub observation: Observation,
    /// What the policy asked for.
    pub requested: Action,
    /// What the shield let through (`None`: vetoed).
    pub applied: Option<Action>,
}

/// How one event went.
#[derive(Debug, Clone, PartialEq)]
pub struct CarEvent {
    /// Its outcome; `None` when the episode ended first (interrupted).
    pub outcome: Option<Outcome>,
    /// The controller's decisions, in order.
    pub decisions: Vec<CarDecision>,
    /// The shield's verdict when it refused the action that ended or changed the event.
    pub veto: Option<controller::shield::Verdict>,
    /// What the whole maneuver looked like (the judge's facts).
    pub maneuver: ManeuverFacts,
    /// The joiner's SUMO id.
    pub joiner: String,
    /// When it ended (or was cut off), s of simulation time.
    pub ended_at_s: f64,
}

/// Events of one environment's worth of scenarios, driven by the car's controller.
pub struct CarRun<P: Policy> {
    cfg: EnvConfig,
    sil: SilConfig,
    policy: P,
    /// Where the run is in its episodes (as the environment keeps it).
    episodes: Episodes,
    world: Option<World>,
    /// Search the next joiner right away (false after an abandonment without simulated
    /// time, as the environment does).
    look_now: bool,
    counts: EventCounts,
    /// The counters of the worlds already closed.
    ledger: WorldLedger,
    /// Every message in and command out, when recording.
    trace: Option<TraceBuffer>,
    /// The message faults between the world and the controller.
    faults: FaultSpec,
    /// What the faults did in the events before the current one.
    fault_counts: FaultCounts,
    /// The current event's faults.
    injector: Option<FaultInjector>,
    /// Ticks with a fallback, by the fault it named (a handful of distinct faults: a
    /// list, and no text made on the tick).
    fallback_ticks: Vec<(Fault, u64)>,
    /// The controller behind the CAN bus (in process) instead of fed directly.
    bus: bool,
    /// Frames the bus carried, both ways, and ticks whose command frame did not arrive.
    bus_counts: BusCounts,
    /// The frame faults on the bus.
    frame_faults: FrameFaultSpec,
    /// The controller as an ECU program on a SocketCAN bus, when set.
    socket: Option<SocketSettings>,
    /// What that bus did.
    socket_counts: SocketCounts,
}

/// What the CAN bus carried in a run behind it.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct BusCounts {
    /// Frames to the ECU.
    pub frames_to_ecu: u64,
    /// Frames from the ECU.
    pub frames_from_ecu: u64,
    /// Frames the ECU's receive checks dropped.
    pub dropped_by_ecu: u64,
    /// Ticks without a command frame (the last command was held).
    pub missing_commands: u64,
    /// Ticks whose acceleration request went out saturated at the signal's range.
    pub saturated_commands: u64,
    /// What the frame faults did.
    pub injected: FrameFaultCounts,
    /// Frames the ECU's receive checks dropped, by reason.
    pub dropped_by_reason: BTreeMap<String, u64>,
}

impl BusCounts {
    /// Adds another run's counts.
    pub fn add(&mut self, other: &BusCounts) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let BusCounts {
            frames_to_ecu,
            frames_from_ecu,
            dropped_by_ecu,
            missing_commands,
            saturated_commands,
            injected,
            dropped_by_reason,
        } = other;
        self.frames_to_ecu += frames_to_ecu;
        self.frames_from_ecu += frames_from_ecu;
        self.dropped_by_ecu += dropped_by_ecu;
        self.missing_commands += missing_commands;
        self.saturated_commands += saturated_commands;
        self.injected.add(injected);
        for (reason, n) in dropped_by_reason {
            *self.dropped_by_reason.entry(reason.clone()).or_default() += n;
        }
    }
}

/// The car in the loop: its controller fed the messages directly, or the controller as a
/// CAN node (`can::Ecu`) fed the frames the bridge makes of them (`bus`).
enum Car<'p, P: Policy> {
    Direct(Box<Controller<&'p P>>),
    Bus(Box<BusCar<'p, P>>),
    Socket {
        bridge: Box<SocketBridge>,
        last_decision: Option<LastDecision>,
    },
}

/// The controller as a CAN node and the bridge's end of the bus.
struct BusCar<'p, P: Policy> {
    ecu: Ecu<&'p P>,
    link: BusLink,
    pending: Vec<Message>,
    held: CarCommand,
    faults: FrameFaultInjector,
    step: u64,
    start_ms: Option<u64>,
    /// The node's drops by reason as last reported.
    dropped: [u32; DropReason::ALL.len()],
}

impl<'p, P: Policy> Car<'p, P> {
    fn new(config: ControllerConfig, policy: &'p P, bus: Option<FrameFaultInjector>) -> Self {
        let controller = Controller::new(config, policy);
        if let Some(faults) = bus {
            Car::Bus(Box::new(BusCar {
                ecu: Ecu::new(controller),
                link: BusLink::new(),
                pending: Vec::new(),
                held: CarCommand {
                    acceleration: 0.0,
                    lane_change: None,
                },
                faults,
                step: 0,
                start_ms: None,
                dropped: [0; DropReason::ALL.len()],
            }))
        } else {
            Car::Direct(Box::new(controller))
        }
    }

    fn receive(&mut self, message: Message) {
        match self {
            // Rejected messages make the next tick a fallback: the controller's business.
            Car::Direct(c) => {
                let _ = c.receive(message);
            }
            Car::Bus(b) => b.pending.push(message),
            Car::Socket { bridge, .. } => bridge.receive(message),
        }
    }

    /// One tick at `now`: the controller's command, and what reaches the actuators.
    fn tick(
        &mut self,
        now: u64,
        counts: &mut BusCounts,
        socket_counts: &mut SocketCounts,
    ) -> Result<(Command, CarCommand), String> {
        match self {
            Car::Socket {
                bridge,
                last_decision,
            } => {
                let step = bridge.tick(now, socket_counts).map_err(|e| e.to_string())?;
                counts.frames_to_ecu += step.frames_sent;
                counts.frames_from_ecu += step.frames_received;
                counts.dropped_by_ecu += step.ecu_dropped;
                counts.missing_commands += u64::from(step.missed);
                counts.injected.add(&step.injected);
                *last_decision = step.decision;
                let command = step
                    .command
                    .ok_or_else(|| "the ECU measured no command".to_owned())?;
                Ok((command, step.actuated))
            }
            Car::Direct(c) => {
                let command = c.tick(now);
                Ok((command, CarCommand::from(&command)))
            }
            Car::Bus(b) => {
                let BusCar {
                    ecu,
                    link,
                    pending,
                    held,
                    faults,
                    step,
                    start_ms,
                    dropped,
                } = &mut **b;
                let made = link.step_frames(pending, now).map_err(|e| e.to_string())?;
                pending.clear();
                let event_ms = now - *start_ms.get_or_insert(now);
                let frames = faults.pass(*step, event_ms, &made);
                *step += 1;
                counts.frames_to_ecu += frames.len() as u64;
                let dropped_before = ecu.rx().dropped().total();
                let saturated_before = ecu.counts().saturated;
                let mut tick = None;
                for f in &frames {
                    if let Some(out) = ecu.receive(f) {
                        tick = Some(out);
                    }
                }
                counts.dropped_by_ecu += u64::from(ecu.rx().dropped().total() - dropped_before);
                if ecu.rx().dropped().total() != dropped_before {
                    for (reason, seen) in DropReason::ALL.iter().zip(dropped.iter_mut()) {
                        let now_dropped = ecu.dropped(*reason);
                        if now_dropped > *seen {
                            *counts
                                .dropped_by_reason
                                .entry(reason.name().to_owned())
                                .or_default() += u64::from(now_dropped - *seen);
                            *seen = now_dropped;
                        }
                    }
                }
                counts.injected.add(&faults.take_counts());
                counts.saturated_commands += u64::from(ecu.counts().saturated - saturated_before);
                // The clock frame passes every fault: a tick.
                let tick = tick.ok_or_else(|| CycleError::TooManyFrames.to_string())?;
                let from_ecu: Vec<_> = tick.frames.iter().flat_map(|&(c, s)| [c, s]).collect();
                counts.frames_from_ecu += from_ecu.len() as u64;
                match link.receive(&from_ecu, now).0 {
                    Some(c) => *held = c,
                    None => counts.missing_commands += 1,
                }
                Ok((tick.command, *held))
            }
        }
    }

    fn last_decision(&self) -> Option<&LastDecision> {
        match self {
            Car::Direct(c) => c.last_decision(),
            Car::Bus(b) => b.ecu.controller().last_decision(),
            Car::Socket { last_decision, .. } => last_decision.as_ref(),
        }
    }
}

impl<P: Policy> CarRun<P> {
    /// A run of `cfg`'s scenarios (its seed, loads and episodes) with the controller of
    /// `cfg.controller` running `policy`.
    pub fn new(cfg: EnvConfig, sil: SilConfig, policy: P) -> Self {
        CarRun {
            cfg,
            sil,
            policy,
            episodes: Episodes::default(),
            world: None,
            look_now: true,
            counts: EventCounts::default(),
            ledger: WorldLedger::default(),
            trace: None,
            faults: FaultSpec::NONE,
            fault_counts: FaultCounts::default(),
            injector: None,
            fallback_ticks: Vec::new(),
            bus: false,
            bus_counts: BusCounts::default(),
            frame_faults: FrameFaultSpec::NONE,
            socket: None,
            socket_counts: SocketCounts::default(),
        }
    }

    /// Runs the car's controller as an ECU program on a SocketCAN bus from the next event
    /// on (one `pj-ecu` per event; see `socket`).
    pub fn set_socket(&mut self, settings: Option<SocketSettings>) {
        self.socket = settings;
    }

    /// What the SocketCAN bus did so far.
    pub fn socket_counts(&self) -> SocketCounts {
        self.socket_counts
    }

    /// Puts frame faults on the bus from the next event on (with [`CarRun::set_bus`];
    /// each event's faults come from the run's seed and the event's number).
    pub fn set_frame_faults(&mut self, faults: FrameFaultSpec) {
        self.frame_faults = faults;
    }

    /// Puts the controller behind the CAN bus (in process) from the next event on: the
    /// messages go as frames to the controller's CAN node, its command comes back as
    /// frames. Message timestamps do not cross the bus (the ECU stamps inputs with the
    /// step's clock), so message faults and traces are for the direct controller.
    pub fn set_bus(&mut self, bus: bool) {
        self.bus = bus;
    }

    /// What the bus carried so far (zero without it).
    pub fn bus_counts(&self) -> BusCounts {
        self.bus_counts.clone()
    }

    /// Puts message faults between the world and the controller from the next event on
    /// (each event's faults come from the run's seed and the event's number).
    pub fn set_faults(&mut self, faults: FaultSpec) {
        self.faults = faults;
    }

    /// What the message faults did so far.
    pub fn fault_counts(&self) -> FaultCounts {
        let mut counts = self.fault_counts;
        if let Some(current) = &self.injector {
            counts.add(&current.counts());
        }
        counts
    }

    /// Ticks on which the controller fell back, by the fault it named.
    pub fn fallback_ticks(&self) -> BTreeMap<String, u64> {
        let mut by_text = BTreeMap::new();
        for (fault, n) in &self.fallback_ticks {
            *by_text.entry(fault.to_string()).or_default() += n;
        }
        by_text
    }

    /// Records a trace from now on (`controller::trace`'s format; `policy` names the
    /// policy in it): each event's controller configuration, every message it received
    /// and every command it returned.
    pub fn record_trace(&mut self, policy: &str) {
        self.trace = Some(TraceBuffer::new(policy));
    }

    /// The trace recorded since the last call (or since recording began), as a file's
    /// bytes; `None` when not recording.
    pub fn take_trace(&mut self) -> Option<Vec<u8>> {
        self.trace.as_mut().map(TraceBuffer::take)
    }

    /// The counts so far, as the environment keeps them.
    pub fn counters(&self) -> &EventCounts {
        &self.counts
    }

    /// SUMO's own record of the collisions in the worlds closed so far, each placed among
    /// its world's events ([`crate::place_collision`]); the running world's join them when
    /// it closes (after [`Self::close`], every world's are here).
    pub fn sumo_collisions(&self) -> &[crate::PlacedCollision] {
        self.ledger.collisions()
    }

    /// The world of the current episode, if one runs.
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    fn start_episode(&mut self) -> Result<(), EnvError> {
        let episode = self.episodes.begin();
        let mut cfg = self.cfg.clone();
        cfg.max_coarse_steps = Some(1);
        // As the environment does: a SUMO that fails to start (a slow start on a loaded or
        // emulated machine) is counted and tried again, a permanent error is not.
        let mut attempt = 0;
        let world = loop {
            attempt += 1;
            match prepare_world(&cfg, episode, cfg.loads, &AtomicBool::new(false)) {
                Ok(world) => break world,
                Err(e) => {
                    if let Some(failed) = start_failed(&mut self.counts, attempt, e) {
                        return Err(failed);
                    }
                }
            }
        };
        self.world = Some(world);
        self.look_now = true;
        self.counts.episodes += 1;
        Ok(())
    }

    /// Runs the simulation until the next event ends and returns it; starts episodes as
    /// needed. A SUMO that fails between events is counted (`sumo_failures`) and replaced
    /// by the next episode's.
    pub fn next_event(&mut self) -> Result<CarEvent, EnvError> {
        loop {
            if self.world.is_none() {
                self.start_episode()?;
            }
            let look_now = std::mem::replace(&mut self.look_now, true);
            let found = match self.world.as_mut() {
                // The car ticks every simulation step: no coarse windows.
                Some(world) => find_joiner(
                    world,
                    self.cfg.decision_interval(),
                    self.cfg.max_idle_steps,
                    look_now,
                    false,
                    |_| Some(()),
                ),
                None => Err(NoEvent::NoJoiner(0)),
            };
            match found {
                Ok(()) => break,
                // As the environment does: an episode whose traffic ran out of candidates
                // after its events ends; a fresh one without any is an error.
                Err(NoEvent::NoJoiner(_)) if self.episodes.had_events() => self.close_world(),
                Err(NoEvent::NoJoiner(n)) => return Err(EnvError::NoJoiner(n)),
                Err(NoEvent::World(e)) => {
                    tracing::warn!(error = %e, "simulation failed between events");
                    self.counts.sumo_failures += 1;
                    self.close_world();
                }
            }
        }
        self.counts.started += 1;
        self.episodes.event_started();
        let event = self.drive_join()?;
        match event.outcome {
            Some(o) => {
                self.counts.record(&o);
                self.look_now = o != Outcome::Abandoned;
            }
            None => self.counts.interrupted += 1,
        }
        self.sync_world_counts();
        if self.episodes.over(self.cfg.episode_decision_steps)
            || event.outcome == Some(Outcome::Fault)
        {
            self.close_world();
        }
        Ok(event)
    }

    /// Brings the live world's counters into [`CarRun::counters`].
    fn sync_world_counts(&mut self) {
        let live = self.world.as_ref().map(WorldCounts::of);
        self.ledger.sync(live, &mut self.counts);
    }

    /// Ends the episode's SUMO; its counters stay in [`CarRun::counters`].
    fn close_world(&mut self) {
        if let Some(world) = self.world.take() {
            self.ledger.close(world);
        }
        self.sync_world_counts();
    }

    /// Ends the run: the last SUMO is closed and its counters kept.
    pub fn close(&mut self) {
        self.close_world();
    }

    /// The seed of the running event's faults, message and frame faults alike: the run's
    /// seed and the event's number, so an event's faults do not depend on what ran before.
    fn event_fault_seed(&self) -> u64 {
        derive(self.cfg.seed, Stream::Faults, self.counts.started)
    }

    /// The controller drives the world's current join until it ends.
    fn drive_join(&mut self) -> Result<CarEvent, EnvError> {
        let fault_seed = self.event_fault_seed();
        let world = self.world.as_mut().ok_or(EnvError::NeedsReset)?;
        let config = ControllerConfig {
            road: world.config().road,
            ..self.cfg.controller
        };
        let bus = (self.bus || self.socket.is_some())
            .then(|| FrameFaultInjector::new(self.frame_faults, fault_seed));
        let mut car = match (&self.socket, bus) {
            (Some(settings), Some(faults)) => {
                match SocketBridge::start(settings, &config, faults, &mut self.socket_counts) {
                    Ok(s) => Car::Socket {
                        bridge: Box::new(s),
                        last_decision: None,
                    },
                    Err(e) => return Err(EnvError::Car(e.to_string())),
                }
            }
            (_, bus) => Car::new(config, &self.policy, bus),
        };
        if let Some(done) = self.injector.take() {
            self.fault_counts.add(&done.counts());
        }
        let faults = self
            .injector
            .insert(FaultInjector::new(self.faults, fault_seed));
        let mut delivered = Vec::new();
        if let Some(t) = &mut self.trace {
            t.push(&Record::Start(config));
        }
        let mut messages = Vec::new();
        let mut event = CarEvent {
            outcome: None,
            decisions: Vec::new(),
            veto: None,
            maneuver: ManeuverFacts::default(),
            joiner: String::new(),
            ended_at_s: 0.0,
        };
        let mut judge = Judge::new(self.cfg.maneuver, &config, world);
        let mut requested = false;
        loop {
            messages.clear();
            car_inputs(world, &self.sil, &mut messages);
            if !requested {
                messages.extend(join_request(world));
                requested = true;
            }
            let now = now_ms(world);
            delivered.clear();
            faults.pass(now, &messages, &mut delivered);
            for m in &delivered {
                car.receive(*m);
            }
            let (command, actuated) =
                match car.tick(now, &mut self.bus_counts, &mut self.socket_counts) {
                    Ok(c) => c,
                    Err(e) => {
                        tracing::warn!(error = %e, "the bus failed the car");
                        world.finish_join(JoinEnd::Released);
                        event.outcome = Some(Outcome::Fault);
                        return Ok(self.finish(event, judge));
                    }
                };
            if let Reason::Fallback(fault) = command.reason {
                match self.fallback_ticks.iter_mut().find(|(f, _)| *f == fault) {
                    Some((_, n)) => *n += 1,
                    None => self.fallback_ticks.push((fault, 1)),
                }
            }
            if let Some(t) = &mut self.trace {
                for m in &delivered {
                    t.push(&Record::Message(*m));
                }
                t.push(&Record::Tick {
                    now_ms: now,
                    command,
                });
            }
            // A decision made this tick: the policy's request and what the shield let through.
            let applied = match command.reason {
                Reason::Decision(a) => Some(Some(a)),
                Reason::Substituted { applied, .. } => Some(Some(applied)),
                Reason::Abandoned(AbandonCause::ShieldVeto(v)) => {
                    event.veto = Some(v);
                    Some(None)
                }
                _ => None,
            };
            if let (Some(applied), Some(last)) = (applied, car.last_decision()) {
                if last.time_ms == now {
                    if matches!(command.reason, Reason::Substituted { .. }) {
                        judge.note_substitution(last.requested);
                    }
                    event.decisions.push(CarDecision {
                        time_ms: now,
                        observation: last.observation,
                        requested: last.requested,
                        applied,
                    });
                    self.counts.decision_steps += 1;
                    self.episodes.decided();
                }
            }
            if let Reason::Abandoned(cause) = command.reason {
                if let AbandonCause::PersistentFault(fault) = cause {
                    tracing::warn!(%fault, time_ms = now, "the car gave the join up on bad data");
                }
                world.finish_join(JoinEnd::Released);
                event.outcome = Some(match cause {
                    AbandonCause::ShieldVeto(_) => Outcome::Abandoned,
                    AbandonCause::DecisionLimit | AbandonCause::LaneChangeTimeout => {
                        Outcome::Failure(FailureReason::Timeout)
                    }
                    AbandonCause::TargetLost | AbandonCause::Cancelled => {
                        Outcome::Failure(FailureReason::TargetLost)
                    }
                    AbandonCause::PersistentFault(_) => Outcome::Fault,
                });
                return Ok(self.finish(event, judge));
            }
            if !judge.landed() && self.episodes.over(self.cfg.episode_decision_steps) {
                // The episode is over with the event still running: interrupted.
                world.finish_join(JoinEnd::Released);
                return Ok(self.finish(event, judge));
            }
            apply(world, &actuated);
            let report = match world.step() {
                Ok(r) => r,
                Err(e) => {
                    tracing::warn!(error = %e, "simulation failed during an event");
                    event.outcome = Some(Outcome::Fault);
                    return Ok(self.finish(event, judge));
                }
            };
            if let Judgement::Ended(outcome) = judge.after(world, &report) {
                world.finish_join(match outcome {
                    Outcome::Success { .. } => JoinEnd::Joined,
                    _ => JoinEnd::Released,
                });
                event.outcome = Some(outcome);
                return Ok(self.finish(event, judge));
            }
        }
    }

    /// Books the end of `event`: the judge's facts, and the joiner's track for reading
    /// SUMO's collision output.
    fn finish(&mut self, mut event: CarEvent, judge: Judge) -> CarEvent {
        event.maneuver =
            self.ledger
                .end_event(judge, event.outcome, self.world.as_ref(), &mut self.counts);
        event.joiner = self.ledger.last_joiner().unwrap_or_default().to_owned();
        event.ended_at_s = self.world.as_ref().map_or(0.0, World::time);
        event
    }
}
