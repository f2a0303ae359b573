//! The platoon world on the real SUMO: platoons on the platoon lane, cruising CAVs and HDVs
//! on the mixed lane, and one joiner at a time under outside control.
//!
//! One [`World::step`] is one simulation step and one TraCI round trip: the control
//! changes of the step (CC parameters, lane-change and speed modes) travel in the same
//! message as the step, and the reply brings the departed and arrived ids and the collision
//! list (a simulation subscription) and, during a join, the joiner's surroundings.
//!
//! Coarse steps ([`World::advance`]): a TraCI round trip can cost as much as SUMO
//! computing a step (README, Performance), so when nothing in between needs us the world
//! asks SUMO for up
//! to [`WorldConfig::max_coarse_steps`] steps in one `simulationStep(target time)`
//! command. SUMO accumulates the departed and arrived ids over those steps (checked on
//! 1.28.0) but reports collisions and subscriptions of the last step only, so a window is
//! coarse only when that loses nothing the join depends on:
//! - collisions remove vehicles ([`CollisionAction::Remove`]), so a joiner that collided
//!   mid-window shows up among the arrivals;
//! - the joiner (if any) is on the mixed lane and has not been ordered to change lanes, or
//!   a step already reported it on the platoon lane (the landing is judged on the step it
//!   gets there, so that step is always single), and it cannot reach the end of the road
//!   within the window, so its arrival can only be a collision.
//!
//! Collisions away from the joiner are counted from SUMO's running count (simulation
//! parameter [`COLLISION_COUNT_KEY`](crate::traci::ids::simulation::COLLISION_COUNT_KEY),
//! subscribed), which covers every step of a window. The cost, a documented choice:
//! vehicles that depart inside a window get their controllers at its end (at most 0.4 s
//! late with the default 5 steps). `max_coarse_steps = 1` restores exact single stepping.
//!
//! What the world sees, and why: SUMO's cost of variable subscriptions grows with every
//! subscribed vehicle and variable (subscribing all of them made SUMO several times
//! slower, see docs/DESIGN.md). So no vehicle is subscribed on its own:
//! - during a join, a context subscription around the joiner
//!   ([`WorldConfig::context_range`], more than the communication radius) delivers speed,
//!   lane position, lane index and acceleration of every vehicle near it, every step;
//! - to choose a joiner, one round trip without a step reads the positions of the CAVs
//!   outside platoons and of the available platoons' tails ([`World::start_join`]);
//! - [`World::refresh_all`] reads everybody, for tests and tools.
//!
//! The fleet keeps the last state of every vehicle with the step it was read; selection
//! and perception only use the current snapshot, so nothing stale leaks in.
//!
//! Platoons (docs/MDP.md sections 1 and 2):
//! - The scenario inserts whole platoons as `platoon<k>.<i>`; at departure `.0` leads (ACC,
//!   `ccac` 1, `ccds` the platoon-lane speed) and every later member runs CACC (`ccac` 2,
//!   `ccsp` 5 m) fed automatically by SUMO (`ccaf = "1:<leader>:<front>"`), so no V2V data
//!   passes through TraCI.
//! - Members get a CC desired speed above the platoon speed
//!   ([`WorldConfig::member_desired_speed`]), otherwise CACC (which takes the smaller of
//!   its CC and CACC accelerations while the gap is over 20 m) could never close a gap.
//! - A member that leaves (arrival at the end, removal after a collision) is taken out and
//!   its platoon repaired: the next member leads, or the one behind it is fed by its new
//!   front. A platoon is available to a joiner only once all its members departed.
//! - Mixed-lane CAVs cruise with ACC at the mixed-lane speed. Choice: no CAV changes lanes
//!   on its own (lane-change mode 0 for every CAV); only the joiner does, on command.
//!   The paper's optional "CAV with no platoon in range may change lanes and become a
//!   one-vehicle platoon" is therefore not used: the platoon lane stays fully managed.
//!
//! Candidates must have been on the road for [`SelectionRules::min_cruise_steps`] (5 s):
//! taking over a CAV straight after SUMO inserted it, still tight behind its predecessor,
//! can make a collision certain before the first decision.
//!
//! The joiner ([`World::start_join`]): speed mode 0 (no SUMO safety speed), acceleration
//! imposed with `ccfa` for the lane-keeping actions; the lane change is a TraCI
//! `changeLane` with lane-change mode 0, which SUMO carries out in one step without looking
//! at the platoon lane, so a bad decision can really collide. What happens after the change
//! is decided by the caller through [`World::finish_join`].

mod cc;
mod config;
mod controls;
mod fleet;
mod select;

pub use config::WorldConfig;
use controls::{on_departure, queue_control};

pub use fleet::{Control, Fleet, Platoon, PlatoonId, Slot, Vehicle, VehicleKind};
pub use select::SelectionRules;
use select::{available, choose_join, nearest_on_lane, perceive};

use std::collections::HashMap;

use cc::CcSetting;
use std::time::{Duration, Instant};

use controller::longitudinal::speed_limited_command;
use controller::Perception;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::scenario::{CollisionAction, Scenario};
use crate::traci::ids::{cmd, simulation as sim, vehicle as var};
use crate::traci::{self, Answer, Batch, Client, Value};

/// The variables of the vehicles around the joiner (its context subscription).
const CONTEXT_VARS: [(u8, Option<traci::Arg<'static>>); 4] = [
    (var::SPEED, None),
    (var::LANE_POSITION, None),
    (var::LANE_INDEX, None),
    (var::ACCELERATION, None),
];
/// SUMO's default speed mode (all checks on).
const DEFAULT_SPEED_MODE: i32 = 31;

/// The world failed; after any of these the world is unusable (restart it).
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// Generating the scenario failed.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// Talking to SUMO failed (it died, timed out or sent garbage).
    #[error(transparent)]
    Traci(#[from] traci::Error),
}

impl WorldError {
    /// Whether trying again cannot help: the scenario's configuration is invalid or a tool
    /// is missing. SUMO failing, files and netconvert runs may be passing trouble.
    pub fn is_permanent(&self) -> bool {
        matches!(
            self,
            WorldError::Scenario(
                crate::scenario::ScenarioError::Config(_) | crate::scenario::ScenarioError::Find(_)
            )
        )
    }
}

/// What the current join is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Join {
    /// The CAV making the attempt.
    pub joiner: Slot,
    /// The target platoon.
    pub platoon: PlatoonId,
    /// The target: the platoon's tail when the join started.
    pub target: Slot,
}

/// Where the joiner ended up after its lane change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Landing {
    /// Right behind the target: head distance joiner to target, m.
    BehindTarget(f32),
    /// Ahead of the target.
    AheadOfTarget,
    /// Behind some other vehicle.
    BehindOther,
}

/// How a join ends, as far as the world's vehicles are concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JoinEnd {
    /// The joiner becomes the target platoon's tail (CACC behind the old tail).
    Joined,
    /// The joiner goes back to cruising: ACC on the mixed lane, or, when it is on the
    /// platoon lane, a one-vehicle platoon (a platoon it cut into is split behind it).
    Released,
}

/// What the simulation steps of one [`World::advance`] brought that concerns the join,
/// and the collisions of others.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JoinReport {
    /// The joiner was in a collision this step (it is gone).
    pub joiner_collided: bool,
    /// The joiner left the network without a collision.
    pub joiner_left: bool,
    /// The target left the network or was removed after a collision.
    pub target_lost: bool,
    /// The joiner is on the platoon lane (its lane change is done).
    pub joiner_on_platoon_lane: bool,
    /// Collisions this step that did not involve the joiner.
    pub other_collisions: u32,
}

impl JoinReport {
    /// True when the step(s) brought something about the current join.
    pub fn concerns_join(&self) -> bool {
        self.joiner_collided || self.joiner_left || self.target_lost || self.joiner_on_platoon_lane
    }
}

/// What one [`World::advance`] ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Advance {
    /// What the steps reported, together.
    pub report: JoinReport,
    /// Simulation steps run (at least 1).
    pub steps: u32,
}

/// Where the wall-clock time of the world went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WorldTiming {
    /// Inside TraCI round trips: encoding, SUMO computing the step, the socket, decoding.
    pub traci: Duration,
    /// In the world's own code around the round trips.
    pub world: Duration,
    /// Simulation steps run.
    pub steps: u64,
    /// TraCI round trips that ran a step (fewer than `steps` with coarse steps).
    pub step_round_trips: u64,
}

/// The running world: one SUMO, its vehicles and platoons, and at most one join.
pub struct World {
    client: Client,
    scenario: Scenario,
    cfg: WorldConfig,
    fleet: Fleet,
    rng: ChaCha8Rng,
    batch: Batch,
    controls: Vec<Control>,
    /// Planned size of each scenario platoon `k`.
    planned_sizes: HashMap<u32, u8>,
    join: Option<Join>,
    /// The current joiner was ordered to change lanes and no step has reported it on the
    /// platoon lane yet: single steps, so the landing is judged on the step it happens.
    lane_change_pending: bool,
    report: JoinReport,
    time_steps: u64,
    timing: WorldTiming,
    scratch_candidates: Vec<Slot>,
    scratch_platoons: Vec<PlatoonId>,
    /// Ids that departed in the last round trip.
    scratch_ids: Vec<String>,
    scratch_polled: Vec<(usize, Slot, u8)>,
    scratch_joiner_id: String,
    other_collisions_total: u64,
    /// SUMO's running collision count at the last step.
    collisions_counted: u64,
    /// The acceleration the joiner's current action asks for (before the speed limiter).
    joiner_order: Option<f32>,
    /// The fixed acceleration last sent to the joiner (after the limiter).
    joiner_sent: Option<f32>,
    /// Commands SUMO answered with an error (see [`World::refused_commands`]).
    refused_commands: u64,
    /// The most the joiner's speed was seen above its limit, m/s.
    joiner_overspeed_max: f32,
}

impl World {
    /// Starts SUMO on `scenario` as the scenario configures it (its sumocfg: seed, step
    /// length, collision handling); joiner selection draws from an RNG seeded with
    /// `selection_seed`.
    pub fn start(
        scenario: Scenario,
        cfg: WorldConfig,
        selection_seed: u64,
    ) -> Result<World, WorldError> {
        let mut sumo = scenario.sumo_config();
        // The warnings (collisions, emergency braking) cost time to write; the world
        // counts collisions from SUMO's own statistics.
        sumo.no_warnings = true;
        let client = Client::spawn(&sumo)?;
        let planned_sizes = scenario
            .files()
            .platoons
            .iter()
            .map(|p| (p.index, p.size))
            .collect();
        let mut world = World {
            client,
            scenario,
            cfg,
            fleet: Fleet::new(),
            rng: ChaCha8Rng::seed_from_u64(selection_seed),
            batch: Batch::new(),
            controls: Vec::new(),
            planned_sizes,
            join: None,
            lane_change_pending: false,
            report: JoinReport::default(),
            time_steps: 0,
            timing: WorldTiming::default(),
            scratch_candidates: Vec::new(),
            scratch_platoons: Vec::new(),
            scratch_ids: Vec::new(),
            scratch_polled: Vec::new(),
            scratch_joiner_id: String::new(),
            other_collisions_total: 0,
            collisions_counted: 0,
            joiner_order: None,
            joiner_sent: None,
            refused_commands: 0,
            joiner_overspeed_max: 0.0,
        };
        world.batch.subscribe(
            cmd::SUBSCRIBE_SIM_VARIABLE,
            "",
            &[
                (sim::DEPARTED_IDS, None),
                (sim::ARRIVED_IDS, None),
                (sim::COLLISIONS, None),
                (
                    sim::PARAMETER,
                    Some(traci::Arg::String(sim::COLLISION_COUNT_KEY)),
                ),
            ],
        );
        Ok(world)
    }

    /// The configuration it runs with (fixed at start).
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// The scenario it runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Vehicles and platoons.
    pub fn fleet(&self) -> &Fleet {
        &self.fleet
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.time_steps as f64 * self.scenario.config().step_length_s
    }

    /// Simulation steps run.
    pub fn steps(&self) -> u64 {
        self.time_steps
    }

    /// Collisions not involving a joiner, since the start.
    pub fn other_collisions(&self) -> u64 {
        self.other_collisions_total
    }

    /// Where the time went.
    pub fn timing(&self) -> WorldTiming {
        self.timing
    }

    /// Commands SUMO refused (answered with an error) since the start, among those whose
    /// answers it sends; each is also logged as a warning. SUMO does not answer the
    /// commands of a multi-step window, so their refusals only show in its log
    /// ([`World::sumo_error_lines`]).
    pub fn refused_commands(&self) -> u64 {
        self.refused_commands
    }

    /// The lines of SUMO's log (stdout and stderr) so far that report an error (they start
    /// with `Error:`), e.g. a command for a vehicle SUMO does not know; `None` when the
    /// log cannot be read.
    pub fn sumo_error_lines(&self) -> Option<u64> {
        let text = std::fs::read(self.client.log_path()?).ok()?;
        let count = text
            .split(|&b| b == b'\n')
            .filter(|line| line.starts_with(b"Error:"))
            .count();
        Some(count as u64)
    }

    /// The most the joiner's speed was seen above its limit (the lower of its lane's speed
    /// limit and its top speed) since the start, m/s; 0 when never above. Read on every
    /// step the joiner's state arrives (every round trip during a join).
    pub fn joiner_overspeed_max(&self) -> f32 {
        self.joiner_overspeed_max
    }

    /// CPU time the SUMO process used so far (user + system, from `/proc`); `None` where
    /// that is not available. It separates SUMO's own work from the exchange inside
    /// [`WorldTiming::traci`].
    #[cfg(target_os = "linux")]
    pub fn sumo_cpu_time(&mut self) -> Option<Duration> {
        let pid = i32::try_from(self.client.sumo_pid()?).ok()?;
        let stat = procfs::process::Process::new(pid).ok()?.stat().ok()?;
        let ticks = procfs::ticks_per_second();
        if ticks == 0 {
            return None;
        }
        let cpu_ticks = stat.utime.saturating_add(stat.stime);
        Some(Duration::from_secs_f64(cpu_ticks as f64 / ticks as f64))
    }

    /// Not available off Linux.
    #[cfg(not(target_os = "linux"))]
    pub fn sumo_cpu_time(&mut self) -> Option<Duration> {
        None
    }

    /// The SUMO process's id, while it runs.
    pub fn sumo_pid(&self) -> Option<u32> {
        self.client.sumo_pid()
    }

    /// The join under way.
    pub fn join(&self) -> Option<Join> {
        self.join
    }

    /// The TraCI client, for checks and tests (reading a CC parameter, say). Commands sent
    /// through it bypass the world's bookkeeping.
    pub fn client(&mut self) -> &mut Client {
        &mut self.client
    }

    /// Runs one simulation step: sends the pending control changes with the step, then
    /// takes in departures, arrivals, collisions and the new vehicle states.
    pub fn step(&mut self) -> Result<JoinReport, WorldError> {
        Ok(self.step_window(1)?.report)
    }

    /// Runs up to `steps` simulation steps (at least one): all of them in one round trip
    /// when that loses nothing (see the module docs on coarse steps), otherwise exactly
    /// one, so the caller sees every step that may matter to the join.
    pub fn advance(&mut self, steps: u32) -> Result<Advance, WorldError> {
        let window = steps.min(self.cfg.max_coarse_steps).max(1);
        let window = if window > 1 && self.can_coarsen(window) {
            window
        } else {
            1
        };
        self.step_window(window)
    }

    /// True when `window` steps in one round trip lose nothing the join depends on.
    fn can_coarsen(&self, window: u32) -> bool {
        let scenario = self.scenario.config();
        if scenario.collision_action != CollisionAction::Remove || self.lane_change_pending {
            return false;
        }
        let Some(join) = self.join else {
            return true;
        };
        let Some(joiner) = self.fleet.state(join.joiner) else {
            return false;
        };
        // Generous bound on the distance the joiner can cover in the window.
        const SPEED_MARGIN_MPS: f64 = 15.0;
        const DISTANCE_MARGIN_M: f64 = 20.0;
        let horizon = f64::from(window) * scenario.step_length_s;
        let reach = f64::from(joiner.position)
            + (f64::from(joiner.speed.max(0.0)) + SPEED_MARGIN_MPS) * horizon
            + DISTANCE_MARGIN_M;
        reach < scenario.road_length_m
    }

    /// Runs `window` steps (`window` > 1 only when [`Self::can_coarsen`]) in one round
    /// trip. SUMO 1.28 carries out the commands sent with a step of several simulation
    /// steps but answers only the step ([`Batch::simulation_steps_unanswered`]); the
    /// world's pending commands are sets whose refusals (a vehicle that just left) it
    /// ignores anyway. Should a command with a value be queued, it goes with a single
    /// first step instead, and a first step that concerns the join ends the window early.
    fn step_window(&mut self, window: u32) -> Result<Advance, WorldError> {
        let started = Instant::now();
        self.report = JoinReport::default();
        let mut traci_time = Duration::ZERO;
        self.queue_controls();
        let mut ran = 0;
        while ran < window && !self.report.concerns_join() {
            // Controls queued by this window's replies wait for the next window.
            let steps = if self.batch.only_status_commands() {
                window - ran
            } else {
                1
            };
            traci_time += self.round_trip_step(steps)?;
            ran += steps;
        }
        self.timing.traci += traci_time;
        self.timing.world += started.elapsed().saturating_sub(traci_time);
        Ok(Advance {
            report: self.report,
            steps: ran,
        })
    }

    /// One round trip with the queued commands and a step of `steps` simulation steps
    /// (more than one only inside a coarse window, with status-only commands); adds what
    /// it brought to `self.report`. Returns the time spent in the exchange.
    fn round_trip_step(&mut self, steps: u32) -> Result<Duration, WorldError> {
        // The collision list covers the last step only; in a coarse window the joiner
        // cannot reach the exit, so its removal means a collision.
        let coarse = steps > 1;
        self.queue_joiner_command(steps);
        if coarse {
            // SUMO rounds the target to whole milliseconds.
            let target_time =
                (self.time_steps + u64::from(steps)) as f64 * self.scenario.config().step_length_s;
            self.batch.simulation_steps_unanswered(target_time);
        } else {
            self.batch.simulation_step(0.0);
        }
        let traci_started = Instant::now();
        let replies = self.client.execute(&self.batch);
        let traci_time = traci_started.elapsed();
        let replies = replies?;
        self.batch.clear();
        self.time_steps += u64::from(steps);

        // Answers to commands about vehicles that left in the same step are refusals;
        // everything else must have worked.
        for answer in replies.answers() {
            if let Answer::Failed(failed) = answer {
                self.refused_commands += 1;
                tracing::warn!(?failed, "SUMO refused a command");
            }
        }
        let simulation = replies.step().simulation();
        let ids = |var| simulation.and_then(|s| s.string_list(var)).unwrap_or(&[]);
        self.scratch_ids.clear();
        self.scratch_ids
            .extend(ids(sim::DEPARTED_IDS).iter().cloned());
        let joiner_id = self
            .join
            .and_then(|j| self.fleet.vehicle(j.joiner))
            .map(|v| v.id.as_str());
        let listed = simulation
            .and_then(|s| s.get(sim::COLLISIONS))
            .and_then(Value::as_collisions)
            .map_or(ListedCollisions::default(), |list| {
                ListedCollisions::of(list, joiner_id)
            });
        // SUMO's running count covers every step of a window; the list only its last.
        let collisions_total = simulation
            .and_then(|s| s.get(sim::PARAMETER))
            .and_then(Value::as_str)
            .and_then(|s| s.trim().parse::<u64>().ok());

        let joiner_collided_before = self.report.joiner_collided;
        self.report.joiner_collided |= listed.joiner;
        // Arrivals (collision removals included) first: a slot may be reused by a departure.
        let joiner = self.join.map(|j| j.joiner);
        account_arrivals(
            &mut self.fleet,
            &mut self.controls,
            &mut self.report,
            self.join,
            ids(sim::ARRIVED_IDS),
            coarse,
        );
        let joiner_collisions = u64::from(self.report.joiner_collided && !joiner_collided_before);
        self.account_other_collisions(collisions_total, listed.others, joiner_collisions);

        // Departures before the snapshot, so a vehicle that entered the joiner's
        // surroundings in this step is part of it. The joiner's id is taken first: a
        // departure may reuse the slot of a joiner that just left.
        let mut joiner_id = std::mem::take(&mut self.scratch_joiner_id);
        joiner_id.clear();
        if let Some(v) = joiner
            .and_then(|j| self.fleet.vehicle(j))
            .filter(|v| v.alive)
        {
            joiner_id.push_str(&v.id);
        }
        self.register_departures();

        // The joiner's surroundings (its context subscription) are the step's snapshot.
        if !joiner_id.is_empty() {
            if let Some(ctx) = self.client.step_results().vehicle_context(&joiner_id) {
                let stamp = self.time_steps;
                update_states(
                    &mut self.fleet,
                    ctx.objects.iter().map(|(id, v)| (id.as_str(), v)),
                    stamp,
                );
                self.fleet.set_snapshot(stamp);
            }
        }
        self.scratch_joiner_id = joiner_id;
        self.update_joiner_flags();
        self.timing.steps += u64::from(steps);
        self.timing.step_round_trips += 1;
        Ok(traci_time)
    }

    /// Counts the collisions of others in this round trip: from SUMO's running count when
    /// it came (it covers every step of a coarse window), else from the last step's list.
    fn account_other_collisions(&mut self, total: Option<u64>, listed: u64, joiner: u64) {
        let others = match total {
            Some(total) => {
                let new = total.saturating_sub(self.collisions_counted);
                self.collisions_counted = total;
                new.saturating_sub(joiner)
            }
            None => listed,
        };
        self.report.other_collisions = self
            .report
            .other_collisions
            .saturating_add(u32::try_from(others).unwrap_or(u32::MAX));
        self.other_collisions_total += others;
    }

    /// Registers the vehicles of `scratch_ids` that entered the road and queues their
    /// controllers.
    fn register_departures(&mut self) {
        for id in &self.scratch_ids {
            on_departure(
                &mut self.fleet,
                &mut self.controls,
                &self.planned_sizes,
                &self.cfg,
                id,
                self.time_steps,
            );
        }
    }

    /// The joiner's lane flags and speed watch after a step.
    fn update_joiner_flags(&mut self) {
        let Some(j) = self.join else {
            return;
        };
        let Some(state) = self.fleet.state(j.joiner).copied() else {
            return;
        };
        self.report.joiner_on_platoon_lane = state.lane == self.cfg.road.platoon_lane;
        if self.report.joiner_on_platoon_lane {
            self.lane_change_pending = false;
        }
        let over = state.speed - self.joiner_speed_limit(state.lane);
        self.joiner_overspeed_max = self.joiner_overspeed_max.max(over);
    }

    /// Runs `n` simulation steps, coarse where possible, ignoring what they report (a
    /// warm-up, say).
    pub fn run_steps(&mut self, n: u32) -> Result<(), WorldError> {
        self.run_steps_while(n, || true).map(|_| ())
    }

    /// [`World::run_steps`] that stops early once `go_on` says no (checked before each
    /// round trip); returns the steps run.
    pub fn run_steps_while(
        &mut self,
        n: u32,
        mut go_on: impl FnMut() -> bool,
    ) -> Result<u32, WorldError> {
        let mut left = n;
        while left > 0 && go_on() {
            left = left.saturating_sub(self.advance(left)?.steps);
        }
        Ok(n - left)
    }

    fn queue_controls(&mut self) {
        for control in self.controls.drain(..) {
            queue_control(&mut self.batch, &self.fleet, &self.cfg, control);
        }
        // Nothing queued names a released slot any more (see `fleet` on slot identity).
        self.fleet.recycle_released();
    }

    /// The joiner's speed limit on `lane`: the lane's limit, at most its top speed, m/s.
    fn joiner_speed_limit(&self, lane: u8) -> f32 {
        let road = &self.cfg.road;
        let lane_limit = if lane == road.platoon_lane {
            road.platoon_speed_limit
        } else {
            road.mixed_speed_limit
        };
        lane_limit.min(self.cfg.cav_max_speed)
    }

    /// The joiner's speed limiter, before each round trip of `steps` steps: the ordered
    /// acceleration, capped so the speed stays under the limit through the engine lag
    /// (`controller::longitudinal::speed_limited_command`), sent when it changed. SUMO's
    /// own speed checks are off for the joiner (speed mode 0), and without this a held
    /// +2 m/s² took it to 39 m/s on the 27.8 m/s lane.
    fn queue_joiner_command(&mut self, steps: u32) {
        let (Some(join), Some(order)) = (self.join, self.joiner_order) else {
            return;
        };
        let Some(state) = self.fleet.state(join.joiner).copied() else {
            return;
        };
        let horizon = steps as f32 * self.cfg.cav_longitudinal.step;
        let command = speed_limited_command(
            state.speed,
            state.acceleration,
            order,
            self.joiner_speed_limit(state.lane),
            horizon,
            &self.cfg.cav_longitudinal,
        );
        if self.joiner_sent != Some(command) {
            self.joiner_sent = Some(command);
            queue_control(
                &mut self.batch,
                &self.fleet,
                &self.cfg,
                Control::FixedAcceleration(join.joiner, command),
            );
        }
    }

    /// Picks a joiner and a target platoon (docs/MDP.md section 2) and takes control of the
    /// joiner; `None` when there is no candidate or a join is already under way.
    ///
    /// Costs one or two round trips without a simulation step: the positions of the
    /// mixed-lane CAVs and of the available platoons' tails, then (when a joiner is chosen)
    /// the context subscription around the joiner, whose first answer is the perception.
    pub fn start_join(&mut self) -> Result<Option<Join>, WorldError> {
        if self.join.is_some() {
            return Ok(None);
        }
        self.poll_selection()?;
        let Some((joiner, platoon, target)) = choose_join(
            &self.fleet,
            &self.cfg.selection,
            &mut self.rng,
            &mut self.scratch_candidates,
            &mut self.scratch_platoons,
        ) else {
            return Ok(None);
        };
        self.fleet.set_busy(platoon, true);
        let join = Join {
            joiner,
            platoon,
            target,
        };
        self.join = Some(join);
        let Some(id) = self.fleet.vehicle(joiner).map(|v| v.id.clone()) else {
            return Ok(None);
        };
        // Queued controls (e.g. of this step's departures) go along.
        self.queue_controls();
        self.batch.set_speed_mode(&id, 0);
        // ACC off: hold the speed until the first action (the limiter takes it from here).
        CcSetting::FixedAcceleration(Some(0.0)).queue(&mut self.batch, &id);
        self.joiner_order = Some(0.0);
        self.joiner_sent = Some(0.0);
        self.batch.subscribe_context(
            cmd::SUBSCRIBE_VEHICLE_CONTEXT,
            &id,
            cmd::GET_VEHICLE_VARIABLE,
            self.cfg.context_range,
            &CONTEXT_VARS,
        );
        let started = Instant::now();
        let replies = self.client.execute(&self.batch);
        self.timing.traci += started.elapsed();
        let replies = replies?;
        self.batch.clear();
        let stamp = self.time_steps;
        for answer in replies.answers() {
            if let Answer::Subscribed(resp) = answer {
                if let Some(ctx) = &resp.context {
                    update_states(
                        &mut self.fleet,
                        ctx.objects.iter().map(|(id, v)| (id.as_str(), v)),
                        stamp,
                    );
                }
            }
        }
        self.fleet.set_snapshot(stamp);
        Ok(Some(join))
    }

    /// Reads the positions selection needs (one round trip, no step): every CAV outside
    /// platoons (on the mixed lane by construction: CAVs change lanes only as joiners) and
    /// the tail of every available platoon (on the platoon lane).
    fn poll_selection(&mut self) -> Result<(), WorldError> {
        let rules = self.cfg.selection;
        self.scratch_polled.clear();
        // Commands already queued (e.g. releasing the last joiner) travel along.
        self.queue_controls();
        for (slot, v) in self.fleet.alive() {
            if v.kind == VehicleKind::Cav && v.platoon.is_none() {
                let answer = self.batch.get_vehicle(var::LANE_POSITION, &v.id);
                self.scratch_polled.push((answer, slot, rules.mixed_lane));
            }
        }
        for p in self.fleet.platoons() {
            if !available(p, &rules) {
                continue;
            }
            if let Some(v) = p.tail().and_then(|t| self.fleet.vehicle(t)) {
                let answer = self.batch.get_vehicle(var::LANE_POSITION, &v.id);
                if let Some(t) = p.tail() {
                    self.scratch_polled.push((answer, t, rules.platoon_lane));
                }
            }
        }
        let stamp = self.time_steps;
        if !self.batch.is_empty() {
            let started = Instant::now();
            let replies = self.client.execute(&self.batch);
            self.timing.traci += started.elapsed();
            let replies = replies?;
            for &(answer, slot, lane) in &self.scratch_polled {
                let Some(Answer::Value(value)) = replies.get(answer) else {
                    continue;
                };
                if let (Some(x), Some(v)) = (value.as_f64(), self.fleet.vehicle_mut(slot)) {
                    v.state.position = x as f32;
                    v.state.lane = lane;
                    v.stamp = Some(stamp);
                }
            }
        }
        self.batch.clear();
        self.fleet.set_snapshot(stamp);
        Ok(())
    }

    /// Reads speed, position, lane and acceleration of every vehicle (one round trip, no
    /// step) and makes them the snapshot: for tests and tools, not for the step loop.
    pub fn refresh_all(&mut self) -> Result<(), WorldError> {
        self.queue_controls();
        self.scratch_polled.clear();
        for (slot, v) in self.fleet.alive() {
            let first = self.batch.get_vehicle(var::SPEED, &v.id);
            for &var_id in &CONTEXT_VARS[1..] {
                self.batch.get_vehicle(var_id.0, &v.id);
            }
            self.scratch_polled.push((first, slot, 0));
        }
        let replies = self.client.execute(&self.batch)?;
        let stamp = self.time_steps;
        for &(first, slot, _) in &self.scratch_polled {
            let f = |i: usize| match replies.get(first + i) {
                Some(Answer::Value(v)) => v.as_f64().or_else(|| v.as_i32().map(f64::from)),
                _ => None,
            };
            if let (Some(speed), Some(pos), Some(lane), Some(acc), Some(v)) =
                (f(0), f(1), f(2), f(3), self.fleet.vehicle_mut(slot))
            {
                v.state.speed = speed as f32;
                v.state.position = pos as f32;
                v.state.lane = u8::try_from(lane as i64).unwrap_or(u8::MAX);
                v.state.acceleration = acc as f32;
                v.stamp = Some(stamp);
            }
        }
        self.batch.clear();
        self.fleet.set_snapshot(stamp);
        Ok(())
    }

    /// The joiner's perception (for `controller::observe`).
    pub fn perception(&self) -> Option<Perception> {
        let j = self.join?;
        perceive(
            &self.fleet,
            &self.cfg.selection,
            j.joiner,
            j.platoon,
            j.target,
        )
    }

    /// Imposes an acceleration on the joiner for the coming steps (actions 1-5), through
    /// the speed limiter: the joiner stays at or below the lower of its lane's limit and
    /// its top speed (SUMO's checks are off for it), the way a vehicle's speed limiter
    /// would hold it.
    pub fn accelerate_joiner(&mut self, acceleration: f32) {
        if self.join.is_some() {
            self.joiner_order = Some(acceleration);
        }
    }

    /// Sends the joiner to the platoon lane now, keeping its speed (action 0).
    pub fn change_lane_joiner(&mut self) {
        if let Some(j) = self.join {
            self.joiner_order = Some(0.0);
            self.controls.push(Control::ChangeToPlatoonLane(j.joiner));
            self.lane_change_pending = true;
        }
    }

    /// Where the joiner is after its lane change, judged by its leader on the platoon lane.
    pub fn landing(&self) -> Option<Landing> {
        let j = self.join?;
        let ego = self.fleet.state(j.joiner)?;
        let target = self.fleet.state(j.target);
        let leader = nearest_on_lane(
            &self.fleet,
            self.cfg.road.platoon_lane,
            ego.position,
            true,
            &[j.joiner],
        );
        Some(match (leader, target) {
            (Some((slot, t)), _) if slot == j.target => BehindTarget(t.position - ego.position),
            (_, Some(t)) if ego.position > t.position => Landing::AheadOfTarget,
            _ => Landing::BehindOther,
        })
    }

    /// Ends the join: the joiner joins the target platoon or is released (see [`JoinEnd`]);
    /// a joiner that is gone (collision, left the network) is simply forgotten.
    pub fn finish_join(&mut self, end: JoinEnd) {
        let Some(j) = self.join.take() else {
            return;
        };
        self.lane_change_pending = false;
        self.joiner_order = None;
        self.joiner_sent = None;
        self.fleet.set_busy(j.platoon, false);
        let Some(state) = self.fleet.state(j.joiner).copied() else {
            return;
        };
        if let Some(v) = self.fleet.vehicle(j.joiner) {
            self.batch.set_speed_mode(&v.id, DEFAULT_SPEED_MODE);
            self.batch.subscribe_context(
                cmd::SUBSCRIBE_VEHICLE_CONTEXT,
                &v.id,
                cmd::GET_VEHICLE_VARIABLE,
                self.cfg.context_range,
                &[],
            );
        }
        let on_platoon_lane = state.lane == self.cfg.road.platoon_lane;
        match end {
            JoinEnd::Joined if self.fleet.platoon(j.platoon).is_some() => {
                self.fleet.append(j.platoon, j.joiner, &mut self.controls);
            }
            _ if on_platoon_lane => {
                // Split a platoon the joiner cut into, so nobody is fed "through" it.
                let lane = self.cfg.road.platoon_lane;
                let ahead = nearest_on_lane(&self.fleet, lane, state.position, true, &[j.joiner]);
                let behind = nearest_on_lane(&self.fleet, lane, state.position, false, &[j.joiner]);
                if let (Some((a, _)), Some((b, _))) = (ahead, behind) {
                    let pa = self.fleet.vehicle(a).and_then(|v| v.platoon);
                    let pb = self.fleet.vehicle(b).and_then(|v| v.platoon);
                    if let (Some(pa), true) = (pa, pa == pb) {
                        let at = self
                            .fleet
                            .platoon(pa)
                            .and_then(|p| p.members.iter().position(|&m| m == b));
                        if let Some(at) = at {
                            self.fleet.split(pa, at, &mut self.controls);
                        }
                    }
                }
                self.fleet
                    .new_platoon(j.joiner, None, 0, &mut self.controls);
            }
            _ => {
                if let Some(v) = self.fleet.vehicle_mut(j.joiner) {
                    v.released_at = Some(self.time_steps);
                }
                self.controls.push(Control::Cruise(j.joiner));
            }
        }
    }

    /// Closes SUMO (it is also killed when the world is dropped).
    pub fn close(self) -> Result<(), WorldError> {
        Ok(self.client.close()?)
    }
}

use Landing::BehindTarget;

/// Takes the vehicles that `arrived` (collision removals included) out of the fleet and
/// notes what their going means for `join`. A free function so the ids can be read
/// straight from the reply while the fleet changes.
fn account_arrivals(
    fleet: &mut Fleet,
    controls: &mut Vec<Control>,
    report: &mut JoinReport,
    join: Option<Join>,
    arrived: &[String],
    coarse: bool,
) {
    let (joiner, target) = match join {
        Some(j) => (Some(j.joiner), Some(j.target)),
        None => (None, None),
    };
    for id in arrived {
        let Some(slot) = fleet.remove(id, controls) else {
            continue;
        };
        if Some(slot) == joiner && !report.joiner_collided {
            // In a coarse window the joiner could not reach the exit: its removal was a
            // collision on an earlier step of the window.
            if coarse {
                report.joiner_collided = true;
            } else {
                report.joiner_left = true;
            }
        }
        if Some(slot) == target {
            report.target_lost = true;
        }
    }
}

/// The collision list of a step, split by whether the joiner is in it.
#[derive(Debug, Default, Clone, Copy)]
struct ListedCollisions {
    /// The joiner collided.
    joiner: bool,
    /// Collisions without the joiner.
    others: u64,
}

impl ListedCollisions {
    fn of(list: &[traci::Collision], joiner_id: Option<&str>) -> Self {
        let mut listed = ListedCollisions::default();
        for c in list {
            if joiner_id.is_some_and(|j| c.collider == j || c.victim == j) {
                listed.joiner = true;
            } else {
                listed.others += 1;
            }
        }
        listed
    }
}

/// Copies subscription values into the fleet, stamping the vehicles.
fn update_states<'a>(
    fleet: &mut Fleet,
    objects: impl Iterator<Item = (&'a str, &'a traci::VarValues)>,
    stamp: u64,
) {
    for (id, values) in objects {
        let Some(slot) = fleet.slot(id) else {
            continue;
        };
        let Some(v) = fleet.vehicle_mut(slot) else {
            continue;
        };
        let st = &mut v.state;
        if let Some(x) = values.f64(var::SPEED) {
            st.speed = x as f32;
        }
        if let Some(x) = values.f64(var::LANE_POSITION) {
            st.position = x as f32;
        }
        if let Some(x) = values.i32(var::LANE_INDEX) {
            st.lane = u8::try_from(x).unwrap_or(u8::MAX);
        }
        if let Some(x) = values.f64(var::ACCELERATION) {
            st.acceleration = x as f32;
        }
        v.stamp = Some(stamp);
    }
}
