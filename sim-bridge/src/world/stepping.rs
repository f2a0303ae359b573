//! Stepping: one TraCI round trip per window of simulation steps, and the bookkeeping of
//! what the reply brought (departures, arrivals, collisions, vehicle states). The module
//! docs of [`crate::world`] say when a window may hold more than one step.

use std::time::{Duration, Instant};

use super::controls::{on_departure, queue_control};
use super::fleet::{Control, Fleet};
use super::join::{Join, JoinReport};
use super::{World, WorldError};
use crate::scenario::CollisionAction;
use crate::traci::ids::{simulation as sim, vehicle as var};
use crate::traci::{self, Answer, Value};
use controller::perception::VehicleState;
/// What one [`World::advance`] ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Advance {
    /// What the steps reported, together.
    pub report: JoinReport,
    /// Simulation steps run (at least 1).
    pub steps: u32,
}

impl World {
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
        if scenario.collision_action != CollisionAction::Remove
            || self.lane_change_pending
            || self.guard_active()
            || self.cfg.mixed_cav_floor
        {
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
        self.queue_gui();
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
        // Where the joiner was before this round trip: "near the maneuver" is within the
        // communication radius of it.
        let joiner_before = self
            .join
            .and_then(|j| self.fleet.state(j.joiner))
            .map(|s| s.position);
        let near = joiner_before.map(|x| (x, self.cfg.road.comm_radius));
        let listed = simulation
            .and_then(|s| s.get(sim::COLLISIONS))
            .and_then(Value::as_collisions)
            .map_or(ListedCollisions::default(), |list| {
                ListedCollisions::of(list, joiner_id, near)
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
        let removed_near = account_arrivals(
            &mut self.fleet,
            &mut self.controls,
            &mut self.report,
            self.join,
            ids(sim::ARRIVED_IDS),
            coarse,
            near.map(|(x, r)| (x, r, self.scenario.config().road_length_m as f32)),
        );
        let joiner_collisions = u64::from(self.report.joiner_collided && !joiner_collided_before);
        let others =
            self.account_other_collisions(collisions_total, listed.others, joiner_collisions);
        self.report.near_collisions = self.report.near_collisions.saturating_add(near_collisions(
            others,
            &listed,
            removed_near,
            coarse,
        ));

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
        self.start_floor_guards();
        self.drive_guards();
        self.timing.steps += u64::from(steps);
        self.timing.step_round_trips += 1;
        Ok(traci_time)
    }

    /// Counts the collisions of others in this round trip: from SUMO's running count when
    /// it came (it covers every step of a coarse window), else from the last step's list.
    /// Returns how many there were.
    fn account_other_collisions(&mut self, total: Option<u64>, listed: u64, joiner: u64) -> u64 {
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
        others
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
        // Only until the landing, while the agent's actions drive the joiner: after it the
        // joiner closes the gap as a platoon member, whose CACC may run above the lane's
        // limit (up to the member desired speed) to do so.
        if !self.report.joiner_on_platoon_lane {
            let over = state.speed - self.joiner_speed_limit(state.lane);
            self.joiner_overspeed_max = self.joiner_overspeed_max.max(over);
        }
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

    /// What sumo-gui shows changed since the last round trip (nothing without a window).
    fn queue_gui(&mut self) {
        if let Some(gui) = self.gui.as_mut() {
            gui.queue_update(
                &mut self.batch,
                &self.fleet,
                self.join.as_ref(),
                self.cfg.selection.platoon_lane,
                (self.time_steps, self.scenario.config().step_length_s),
            );
        }
    }

    pub(super) fn queue_controls(&mut self) {
        for control in self.controls.drain(..) {
            queue_control(&mut self.batch, &self.fleet, &self.cfg, control);
        }
        // Nothing queued names a released slot any more (see `fleet` on slot identity).
        self.fleet.recycle_released();
    }
}

/// Takes the vehicles that `arrived` (collision removals included) out of the fleet and
/// notes what their going means for `join`. A free function so the ids can be read
/// straight from the reply while the fleet changes.
///
/// `near`: the joiner's position, the radius and the road's length; returns how many of
/// the other vehicles that left were last seen within the radius of the joiner and away
/// from the road's end (so removed after a collision, not arrived).
fn account_arrivals(
    fleet: &mut Fleet,
    controls: &mut Vec<Control>,
    report: &mut JoinReport,
    join: Option<Join>,
    arrived: &[String],
    coarse: bool,
    near: Option<(f32, f32, f32)>,
) -> u32 {
    let (joiner, target) = match join {
        Some(j) => (Some(j.joiner), Some(j.target)),
        None => (None, None),
    };
    let snapshot = fleet.snapshot();
    let mut removed_near = 0;
    for id in arrived {
        if let (Some((x, radius, road_end)), Some(slot)) = (near, fleet.slot(id)) {
            let seen = fleet
                .vehicle(slot)
                .filter(|v| Some(slot) != joiner && v.stamp == Some(snapshot))
                .map(|v| v.state.position);
            if seen.is_some_and(|p| (p - x).abs() <= radius && p < road_end - EXIT_ZONE_M) {
                removed_near += 1;
            }
        }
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
    removed_near
}

/// A vehicle last seen this close to the road's end may simply have arrived, m (a window
/// covers at most a second at under 40 m/s).
const EXIT_ZONE_M: f32 = 40.0;

/// Collisions of others near the joiner in one round trip: the listed ones (the last step
/// of the window, with their positions), and, in a coarse window, for the `others` the list
/// does not cover, the vehicles removed near the joiner, two to a collision.
fn near_collisions(others: u64, listed: &ListedCollisions, removed_near: u32, coarse: bool) -> u32 {
    let unlisted = others.saturating_sub(listed.others);
    let unlisted_near = if coarse && unlisted > 0 {
        let removed_unlisted = u64::from(removed_near).saturating_sub(2 * listed.near);
        removed_unlisted.div_ceil(2).min(unlisted)
    } else {
        0
    };
    u32::try_from(listed.near + unlisted_near).unwrap_or(u32::MAX)
}

/// The collision list of a step, split by whether the joiner is in it.
#[derive(Debug, Default, Clone, Copy)]
struct ListedCollisions {
    /// The joiner collided.
    joiner: bool,
    /// Collisions without the joiner.
    others: u64,
    /// Of those, the ones within the radius of the joiner (`near`: its position and the
    /// radius; the road is one edge, so lane positions compare).
    near: u64,
}

impl ListedCollisions {
    fn of(list: &[traci::Collision], joiner_id: Option<&str>, near: Option<(f32, f32)>) -> Self {
        let mut listed = ListedCollisions::default();
        for c in list {
            if joiner_id.is_some_and(|j| c.collider == j || c.victim == j) {
                listed.joiner = true;
            } else {
                listed.others += 1;
                if near.is_some_and(|(x, r)| (c.pos as f32 - x).abs() <= r) {
                    listed.near += 1;
                }
            }
        }
        listed
    }
}

/// Copies subscription values into the fleet, stamping the vehicles.
pub(super) fn update_states<'a>(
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
        apply_values(&mut v.state, values);
        v.stamp = Some(stamp);
    }
}

/// Copies what `values` holds of the context variables (`CONTEXT_VARS`) onto `st`.
pub(super) fn apply_values(st: &mut VehicleState, values: &traci::VarValues) {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collision(collider: &str, victim: &str) -> traci::Collision {
        traci::Collision {
            collider: collider.into(),
            victim: victim.into(),
            collider_type: "t".into(),
            victim_type: "t".into(),
            collider_speed: 1.0,
            victim_speed: 0.0,
            kind: "collision".into(),
            lane: "e_0".into(),
            pos: 10.0,
        }
    }

    /// A command SUMO refuses is counted, once per refusal (real SUMO; the world sends
    /// nothing it refuses, and queues no value-answering command before a window, so the
    /// commands are slipped in). Inside a coarse window SUMO
    /// does not answer the commands, so a refusal there goes uncounted.
    #[test]
    fn refused_commands_are_counted_and_a_window_can_start_single() {
        use crate::scenario::{LoadPair, Scenario, ScenarioConfig};
        use crate::world::WorldConfig;
        let cfg = ScenarioConfig {
            load: LoadPair::new(500, 500),
            seed: 3,
            ..ScenarioConfig::default()
        };
        let scenario = Scenario::generate(&cfg).expect("scenario");
        let mut w = World::start(scenario, WorldConfig::from_scenario(&cfg), 3).expect("SUMO");
        w.step().unwrap();
        assert_eq!(w.refused_commands(), 0);
        w.batch.set_vehicle_speed("no-such-vehicle", 1.0);
        w.batch.set_vehicle_speed("nor-this-one", 1.0);
        w.step().unwrap();
        assert_eq!(w.refused_commands(), 2);
        w.step().unwrap();
        assert_eq!(w.refused_commands(), 2, "counted once");

        // A command that answers with a value goes with a single first step; the rest of
        // the window follows in one more round trip: five steps in all, not more.
        w.run_steps(1200).unwrap();
        w.batch.get_simulation(sim::TIME);
        assert!(!w.batch.only_status_commands());
        let before = w.steps();
        assert_eq!(w.advance(5).unwrap().steps, 5);
        assert_eq!(w.steps() - before, 5);
    }

    /// Collisions of others within the radius of the joiner are near; the list's positions
    /// decide for the last step, removed vehicles (two to a collision) for the rest of a
    /// coarse window, never more than the window's collisions.
    #[test]
    fn near_collisions_come_from_positions_and_removals() {
        let mut far = collision("a", "b");
        far.pos = 1500.0;
        let mut close = collision("c", "d");
        close.pos = 1150.0;
        let list = [far, close];
        let l = ListedCollisions::of(&list, Some("x"), Some((1000.0, 200.0)));
        assert_eq!((l.others, l.near), (2, 1));
        // Exactly at the radius is near (1500 from 1350), beyond it is not (1150).
        let at_edge = ListedCollisions::of(&list, Some("x"), Some((1350.0, 150.0)));
        assert_eq!(at_edge.near, 1);
        // A single step: the list is all there is.
        assert_eq!(near_collisions(2, &l, 6, false), 1);
        // A coarse window with 2 more collisions than listed: 2 removed near beyond the
        // listed pair are one more collision near the joiner.
        assert_eq!(near_collisions(4, &l, 4, true), 2);
        assert_eq!(near_collisions(4, &l, 5, true), 3);
        // Never more than the unlisted collisions.
        assert_eq!(near_collisions(3, &l, 9, true), 2);
        assert_eq!(near_collisions(2, &l, 9, true), 1);
    }

    #[test]
    fn the_joiner_in_a_collision_either_way_round_is_the_joiners() {
        let list = [
            collision("a", "b"),
            collision("c", "d"),
            collision("e", "f"),
        ];
        let none = ListedCollisions::of(&list, Some("x"), None);
        assert_eq!((none.joiner, none.others), (false, 3));
        for (i, j) in ["a", "b", "d"].into_iter().enumerate() {
            let l = ListedCollisions::of(&list, Some(j), None);
            assert_eq!((l.joiner, l.others), (true, 2), "case {i}: {j}");
        }
        let no_join = ListedCollisions::of(&list, None, None);
        assert_eq!((no_join.joiner, no_join.others), (false, 3));
    }
}
