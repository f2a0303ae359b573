//! The platoon world on the real SUMO: platoons on the platoon lane, cruising CAVs and HDVs
//! on the mixed lane, and one joiner at a time under outside control.
//!
//! One [`World::step`] is one simulation step and one TraCI round trip: the control
//! changes of the step (CC parameters, lane-change and speed modes) travel in the same
//! message as the step, and the reply brings the departed and arrived ids and the collision
//! list (a simulation subscription) and, during a join, the joiner's surroundings.
//!
//! Coarse steps ([`World::advance`]): a TraCI round trip can cost as much as SUMO
//! computing a step (docs/PERFORMANCE.md), so when nothing in between needs us the world
//! asks SUMO for up
//! to [`WorldConfig::max_coarse_steps`] steps in one `simulationStep(target time)`
//! command. SUMO accumulates the departed and arrived ids over those steps (checked on
//! 1.28.0) but reports collisions and subscriptions of the last step only, so a window is
//! coarse only when that loses nothing the join depends on:
//! - collisions remove vehicles ([`CollisionAction::Remove`](crate::scenario::CollisionAction::Remove)), so a joiner that collided
//!   mid-window shows up among the arrivals;
//! - the joiner (if any) is on the mixed lane and has not been ordered to change lanes, or
//!   a step already reported it on the platoon lane (the landing is judged on the step it
//!   gets there, so that step is always single), and it cannot reach the end of the road
//!   within the window, so its arrival can only be a collision;
//! - no guard drives a vehicle and the floor for mixed-lane CAVs is off (`world::guard`):
//!   both need every step's answers.
//!
//! Collisions away from the joiner are counted from SUMO's running count (simulation
//! parameter [`COLLISION_COUNT_KEY`](crate::traci::ids::simulation::COLLISION_COUNT_KEY),
//! subscribed), which covers every step of a window. The cost, a documented choice:
//! vehicles that depart inside a window get their controllers at its end (at most 0.4 s
//! late with the default 5 steps). `max_coarse_steps = 1` restores exact single stepping.
//!
//! What the world sees, and why: SUMO's cost of variable subscriptions grows with every
//! subscribed vehicle and variable (subscribing all of them made SUMO several times
//! slower, see docs/DESIGN.md). So no vehicle is subscribed on its own, unless the floor
//! for mixed-lane CAVs is on ([`WorldConfig::mixed_cav_floor`]: each of them, see
//! `world::guard`):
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
//! Platoons (docs/MDP.md, Road and traffic; Joiner and target selection):
//! - The scenario inserts whole platoons as `platoon<k>.<i>`; at departure `.0` leads (ACC,
//!   `ccac` 1, `ccds` the platoon-lane speed) and every later member runs CACC (`ccac` 2,
//!   `ccsp` 5 m) fed automatically by SUMO (`ccaf = "1:<leader>:<front>"`), so no V2V data
//!   passes through TraCI.
//! - Members get a CC desired speed above the platoon speed
//!   ([`WorldConfig::member_desired_speed`]): SUMO 1.28 runs the pure CACC law but caps a
//!   CC vehicle's next speed at its desired speed (through its speed factor), so at the
//!   platoon speed CACC could never close a gap. Under a fixed acceleration (the joiner)
//!   that cap does not apply, only the lane's limit times the speed factor (1 for CAVs).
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
//!
//! Watching it: with [`WorldConfig::gui`] the world runs in sumo-gui at a pace a person
//! can follow, the view on the joiner and the join's roles in colour ([`Highlight`]); the
//! simulation is the one without the window.

mod cc;
mod config;
mod controls;
mod fleet;
mod guard;
mod gui;
mod join;
mod select;
mod stepping;
#[cfg(test)]
mod test_scene;

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use config::WorldConfig;
pub use fleet::{Control, Fleet, Platoon, PlatoonId, Slot, Vehicle, VehicleKind};
pub use guard::CALM_S as RELEASE_GUARD_CALM_S;
pub use gui::{GuiConfig, Highlight, Screenshot};
pub use join::{GapReading, Join, JoinEnd, JoinReport, Landing};
pub use select::SelectionRules;
pub use stepping::Advance;

use crate::collision_log::{self, LoggedCollision, COLLISION_OUTPUT_FILE};
use crate::scenario::Scenario;
use crate::ssm_log::{self, SsmConflict, SSM_OUTPUT_FILE};
use crate::sumo::FindError;
use crate::sumo_output::OutputError;
use crate::traci::ids::{cmd, simulation as sim, vehicle as var};
use crate::traci::{self, Answer, Batch, Client};

/// The variables of the vehicles around the joiner (its context subscription).
const CONTEXT_VARS: [(u8, Option<traci::Arg<'static>>); 4] = [
    (var::SPEED, None),
    (var::LANE_POSITION, None),
    (var::LANE_INDEX, None),
    (var::ACCELERATION, None),
];
/// Queues the context subscription around vehicle `id` ([`CONTEXT_VARS`] within `range`
/// m), or its cancellation (`on` false).
fn watch_surroundings(batch: &mut Batch, id: &str, range: f64, on: bool) {
    let vars: &[(u8, Option<traci::Arg<'static>>)] = if on { &CONTEXT_VARS } else { &[] };
    batch.subscribe_context(
        cmd::SUBSCRIBE_VEHICLE_CONTEXT,
        id,
        cmd::GET_VEHICLE_VARIABLE,
        range,
        vars,
    );
}

/// How far ahead a mixed-lane CAV watches for the floor ([`WorldConfig::mixed_cav_floor`]),
/// m. Farther ahead SUMO's ACC needs no floor: a stopped car that far ahead makes its law's
/// closing-speed term ask for full braking, which stops it from the mixed lane's speed
/// within about 110 m.
pub const FLOOR_WATCH_M: f64 = 150.0;

/// Queues the floor's subscriptions on mixed-lane CAV `id`: a context subscription of
/// [`CONTEXT_VARS`] of the vehicles right ahead of it on its lane within [`FLOOR_WATCH_M`]
/// and right behind it (SUMO's lead/follow filter keeps the follower too, and leaves the
/// ego vehicle out), and a variable subscription of the same variables of its own (which
/// stays while it is on the mixed lane, as the joiner too: renewing it changes nothing;
/// a join that ends on the platoon lane cancels both).
fn watch_ahead(batch: &mut Batch, id: &str) {
    let own: [u8; 4] = CONTEXT_VARS.map(|(var, _)| var);
    batch.subscribe_vehicle(id, &own);
    batch.subscribe_context(
        cmd::SUBSCRIBE_VEHICLE_CONTEXT,
        id,
        cmd::GET_VEHICLE_VARIABLE,
        FLOOR_WATCH_M,
        &CONTEXT_VARS,
    );
    for filter in [
        traci::ContextFilter::Lanes(&[0]),
        traci::ContextFilter::Downstream(FLOOR_WATCH_M),
        traci::ContextFilter::LeadFollow,
    ] {
        batch.add_context_filter(filter);
    }
}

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
    /// One of SUMO's outputs (collisions, SSM) could not be read.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// sumo-gui, asked for by [`WorldConfig::gui`], is not installed.
    #[error("the world's window: {0}")]
    Gui(FindError),
}

impl WorldError {
    /// Whether trying again cannot help: the scenario's configuration is invalid or a tool
    /// is missing. SUMO failing, files and netconvert runs may be passing trouble.
    pub fn is_permanent(&self) -> bool {
        matches!(
            self,
            WorldError::Scenario(
                crate::scenario::ScenarioError::Config(_) | crate::scenario::ScenarioError::Find(_)
            ) | WorldError::Gui(_)
        )
    }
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

/// The timing of several worlds together (an environment's closed and live ones).
impl std::ops::AddAssign for WorldTiming {
    fn add_assign(&mut self, other: WorldTiming) {
        self.traci += other.traci;
        self.world += other.world;
        self.steps += other.steps;
        self.step_round_trips += other.step_round_trips;
    }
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
    /// Reused by [`World::start_join`]: the vehicles the guards drive.
    scratch_driven: Vec<Slot>,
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
    /// SUMO's `--collision-output` file.
    collision_log: PathBuf,
    /// What sumo-gui shows, when the world runs in it ([`WorldConfig::gui`]).
    gui: Option<gui::GuiView>,
    /// The vehicles the car's cruise law drives now: released joiners
    /// ([`WorldConfig::release_guard_s`]) and CAVs under the floor
    /// ([`WorldConfig::mixed_cav_floor`]).
    guards: Vec<guard::Guard>,
    /// The step the current join started at.
    join_started_step: u64,
    /// Guards the floor began ([`World::floor_takeovers`]).
    floor_takeovers: u64,
}

/// What SUMO itself recorded of a world ([`World::close_reading_records`]).
#[derive(Debug)]
pub struct SumoRecords {
    /// Every collision (`--collision-output`).
    pub collisions: Vec<LoggedCollision>,
    /// The SSM device's conflicts, or why its output could not be read (the collisions
    /// are kept either way); `None` when the world ran without the device.
    pub conflicts: Option<Result<Vec<SsmConflict>, OutputError>>,
}

impl World {
    /// Starts SUMO on `scenario` as the scenario configures it (its sumocfg: seed, step
    /// length, collision handling), in sumo-gui with [`WorldConfig::gui`]; joiner selection
    /// draws from an RNG seeded with `selection_seed`.
    pub fn start(
        scenario: Scenario,
        cfg: WorldConfig,
        selection_seed: u64,
    ) -> Result<World, WorldError> {
        let mut sumo = scenario.sumo_config();
        // The warnings (collisions, emergency braking) cost time to write; the world
        // counts collisions from SUMO's own statistics.
        sumo.no_warnings = true;
        // SUMO's own record of every collision, the check on the world's counts.
        let collision_log = scenario.files().dir.join(COLLISION_OUTPUT_FILE);
        sumo.extra_args.push("--collision-output".into());
        sumo.extra_args.push(collision_log.clone().into());
        if cfg.ssm {
            let file = scenario.files().dir.join(SSM_OUTPUT_FILE);
            sumo.extra_args.extend(ssm_log::sumo_args(&file));
        }
        let step_length_s = scenario.config().step_length_s;
        if let Some(gui) = &cfg.gui {
            sumo.binary = Some(crate::sumo::find_sumo_gui().map_err(WorldError::Gui)?);
            sumo.extra_args.extend(gui.args(step_length_s));
        }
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
            scratch_driven: Vec::new(),
            scratch_platoons: Vec::new(),
            scratch_ids: Vec::new(),
            scratch_polled: Vec::new(),
            scratch_joiner_id: String::new(),
            other_collisions_total: 0,
            collisions_counted: 0,
            joiner_order: None,
            joiner_sent: None,
            refused_commands: 0,
            floor_takeovers: 0,
            joiner_overspeed_max: 0.0,
            collision_log,
            gui: None,
            guards: Vec::new(),
            join_started_step: 0,
        };
        if let Some(gui) = world.cfg.gui.clone() {
            let view = gui::GuiView::new(gui);
            view.queue_setup(&mut world.batch, world.scenario.config().road_length_m);
            world.gui = Some(view);
        }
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

    /// How often the floor ([`WorldConfig::mixed_cav_floor`]) took a mixed-lane CAV over
    /// from SUMO's ACC: each time staying behind the vehicle ahead needed more than CC's
    /// comfortable deceleration (0 with the floor off).
    pub fn floor_takeovers(&self) -> u64 {
        self.floor_takeovers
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

    /// Closes SUMO (it is also killed when the world is dropped).
    pub fn close(self) -> Result<(), WorldError> {
        Ok(self.client.close()?)
    }

    /// Closes SUMO politely, so that it completes its output files, and reads what SUMO
    /// itself recorded: the collisions (`--collision-output`, see
    /// [`crate::collision_log`]) and, with [`WorldConfig::ssm`], the SSM device's
    /// conflicts ([`crate::ssm_log`]).
    pub fn close_reading_records(self) -> Result<SumoRecords, WorldError> {
        let path = self.collision_log.clone();
        let ssm = self
            .cfg
            .ssm
            .then(|| self.scenario.files().dir.join(SSM_OUTPUT_FILE));
        let scenario = self.scenario;
        self.client.close()?;
        let collisions = collision_log::read(&path)?;
        let conflicts = ssm.map(|file| ssm_log::read(&file));
        // The scenario folder (and the files) go only now.
        drop(scenario);
        Ok(SumoRecords {
            collisions,
            conflicts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::WorldTiming;
    use std::time::Duration;

    /// Adding timings adds every field, each to its own.
    #[test]
    fn timings_add_field_by_field() {
        let mut sum = WorldTiming {
            traci: Duration::from_millis(1),
            world: Duration::from_millis(20),
            steps: 300,
            step_round_trips: 4_000,
        };
        sum += WorldTiming {
            traci: Duration::from_millis(5),
            world: Duration::from_millis(60),
            steps: 700,
            step_round_trips: 9_000,
        };
        assert_eq!(
            sum,
            WorldTiming {
                traci: Duration::from_millis(6),
                world: Duration::from_millis(80),
                steps: 1_000,
                step_round_trips: 13_000,
            }
        );
    }
}
