//! The counters and costs a run keeps across its worlds. Each episode has its own SUMO,
//! closed when the episode ends; what that world counted (other vehicles' collisions,
//! refused commands, the joiner's overspeed, SUMO's error lines) and what it cost (round
//! trips, steps, SUMO's CPU time) must outlive it. The environment and the car-in-the-loop
//! run keep them through one [`WorldLedger`].
//!
//! Invariant: after [`WorldLedger::sync`], the world counters of the [`EventCounts`] are
//! the sums (the maximum, for the overspeed) over every closed world and the live one;
//! the event counters are not touched.

use std::time::Duration;

use sim_bridge::world::{World, WorldTiming};

use super::{
    attribute_conflicts, count_collisions, place_collisions, ConflictCounts, EventCounts,
    EventTrack, Judge, LoggedCounts, ManeuverFacts, Outcome, PlacedCollision,
};

/// A world's own running counters; cheap to read (they are read after every step).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct WorldCounts {
    /// Collisions between vehicles other than the joiner.
    pub(crate) other_collisions: u64,
    /// Commands SUMO refused.
    pub(crate) refused_commands: u64,
    /// The joiner's largest speed above its lane's limit, m/s.
    pub(crate) joiner_overspeed_max_mps: f32,
    /// Times the floor took a mixed-lane CAV over from SUMO's ACC.
    pub(crate) floor_takeovers: u64,
}

impl WorldCounts {
    /// The counters of `world` so far.
    pub(crate) fn of(world: &World) -> WorldCounts {
        WorldCounts {
            other_collisions: world.other_collisions(),
            refused_commands: world.refused_commands(),
            joiner_overspeed_max_mps: world.joiner_overspeed_max(),
            floor_takeovers: world.floor_takeovers(),
        }
    }
}

/// What worlds cost: their round trips and steps, and SUMO's CPU time (a `/proc` read,
/// so taken only when asked for).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct WorldCost {
    /// Round trips, world bookkeeping, steps.
    pub(crate) timing: WorldTiming,
    /// CPU time of the SUMO processes (zero where `/proc` cannot tell).
    pub(crate) sumo_cpu: Duration,
}

impl WorldCost {
    /// The cost of `world` so far.
    pub(crate) fn of(world: &mut World) -> WorldCost {
        WorldCost {
            timing: world.timing(),
            sumo_cpu: world.sumo_cpu_time().unwrap_or_default(),
        }
    }

    fn add(&mut self, other: WorldCost) {
        self.timing += other.timing;
        self.sumo_cpu += other.sumo_cpu;
    }
}

/// The totals of the worlds already closed.
#[derive(Debug, Default)]
pub(crate) struct WorldLedger {
    closed: WorldCounts,
    closed_cost: WorldCost,
    sumo_error_lines: u64,
    /// Where the live world's events' joiners were, to read SUMO's collision output
    /// against when it closes.
    tracks: Vec<EventTrack>,
    /// What SUMO's collision outputs of the closed worlds said.
    logged: LoggedCounts,
    /// Those collisions one by one, each with its place among its world's events, in the
    /// order the worlds closed.
    collisions: Vec<PlacedCollision>,
    /// What SUMO's SSM outputs of the closed worlds said (worlds with the device).
    conflicts: ConflictCounts,
    /// The SUMO id of the joiner of the event booked last (ended or cut off).
    last_joiner: String,
}

impl WorldLedger {
    /// Books the end of a finished event of the live world: its landing and the
    /// collisions near it into `counts`, its track (with its `outcome`) for SUMO's
    /// collision output (`None`: interrupted); returns its facts.
    pub(crate) fn end_event(
        &mut self,
        judge: Judge,
        outcome: Option<Outcome>,
        world: Option<&World>,
        counts: &mut EventCounts,
    ) -> ManeuverFacts {
        let (facts, mut track) = judge.finish(world);
        track.outcome = outcome;
        if facts.landing.is_some() {
            counts.landed += 1;
        }
        counts.near_collisions += u64::from(facts.near_collisions);
        self.track(track);
        facts
    }

    /// Keeps where an event of the live world had its joiner.
    pub(crate) fn track(&mut self, track: EventTrack) {
        self.last_joiner.clone_from(&track.joiner_id);
        if !track.samples.is_empty() {
            self.tracks.push(track);
        }
    }

    /// The SUMO id of the joiner of the event booked last (ended or cut off), if any.
    pub(crate) fn last_joiner(&self) -> Option<&str> {
        Some(self.last_joiner.as_str()).filter(|id| !id.is_empty())
    }

    /// Takes `world`'s counters, cost and log's error lines, then closes it politely (SUMO
    /// completes its collision output) and reads SUMO's collisions against the world's
    /// events. A SUMO that cannot close or a collision output that cannot be read is
    /// logged and counted as an error line.
    pub(crate) fn close(&mut self, mut world: World) {
        let counts = WorldCounts::of(&world);
        let cost = WorldCost::of(&mut world);
        let mut error_lines = world.sumo_error_lines().unwrap_or_else(|| {
            tracing::debug!("SUMO's log could not be read");
            0
        });
        let radius = world.config().road.comm_radius;
        let step_s = world.scenario().config().step_length_s;
        let tracks = std::mem::take(&mut self.tracks);
        match world.close_reading_records() {
            Ok(records) => {
                let placed = place_collisions(&records.collisions, &tracks, radius, step_s);
                let logged = count_collisions(&placed);
                for c in &placed {
                    tracing::debug!(?c, "SUMO's collision");
                }
                self.collisions.extend(placed);
                self.logged.joiner += logged.joiner;
                self.logged.near += logged.near;
                self.logged.after += logged.after;
                self.logged.total += logged.total;
                match records.conflicts {
                    Some(Ok(conflicts)) => self
                        .conflicts
                        .add(&attribute_conflicts(&conflicts, &tracks, step_s)),
                    Some(Err(error)) => {
                        tracing::warn!(%error, "SUMO's SSM output could not be read");
                        error_lines += 1;
                    }
                    None => {}
                }
            }
            Err(error) => {
                tracing::warn!(%error, "SUMO's collision output could not be read");
                error_lines += 1;
            }
        }
        self.add_closed(counts, cost, error_lines);
    }

    fn add_closed(&mut self, counts: WorldCounts, cost: WorldCost, error_lines: u64) {
        self.closed.other_collisions += counts.other_collisions;
        self.closed.refused_commands += counts.refused_commands;
        self.closed.floor_takeovers += counts.floor_takeovers;
        self.closed.joiner_overspeed_max_mps = self
            .closed
            .joiner_overspeed_max_mps
            .max(counts.joiner_overspeed_max_mps);
        self.closed_cost.add(cost);
        self.sumo_error_lines += error_lines;
    }

    /// Writes the world counters of `counts`: the closed worlds' and the `live` one's.
    pub(crate) fn sync(&self, live: Option<WorldCounts>, counts: &mut EventCounts) {
        let live = live.unwrap_or_default();
        counts.other_collisions = self.closed.other_collisions + live.other_collisions;
        counts.refused_commands = self.closed.refused_commands + live.refused_commands;
        counts.floor_takeovers = self.closed.floor_takeovers + live.floor_takeovers;
        counts.joiner_overspeed_max_mps = self
            .closed
            .joiner_overspeed_max_mps
            .max(live.joiner_overspeed_max_mps);
        counts.sumo_error_lines = self.sumo_error_lines;
        counts.sumo_joiner_collisions = self.logged.joiner;
        counts.sumo_near_collisions = self.logged.near;
        counts.sumo_after_collisions = self.logged.after;
        counts.sumo_collisions = self.logged.total;
        counts.ssm = self.conflicts;
    }

    /// SUMO's collisions in the closed worlds, each placed among its world's events (the
    /// live world's are known only when it closes).
    pub(crate) fn collisions(&self) -> &[PlacedCollision] {
        &self.collisions
    }

    /// The cost of the closed worlds and the `live` one.
    pub(crate) fn cost(&self, live: Option<WorldCost>) -> WorldCost {
        let mut total = self.closed_cost;
        if let Some(live) = live {
            total.add(live);
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(other: u64, refused: u64, overspeed: f32) -> WorldCounts {
        WorldCounts {
            other_collisions: other,
            refused_commands: refused,
            joiner_overspeed_max_mps: overspeed,
            floor_takeovers: refused + 1,
        }
    }

    fn cost(traci_ms: u64, world_ms: u64, steps: u64, trips: u64, cpu_ms: u64) -> WorldCost {
        WorldCost {
            timing: WorldTiming {
                traci: Duration::from_millis(traci_ms),
                world: Duration::from_millis(world_ms),
                steps,
                step_round_trips: trips,
            },
            sumo_cpu: Duration::from_millis(cpu_ms),
        }
    }

    /// The last joiner is that of the event booked last, ended or cut off before its first
    /// step (no samples, not kept for SUMO's collision output).
    #[test]
    fn the_last_joiner_is_the_last_booked_events() {
        let mut ledger = WorldLedger::default();
        assert_eq!(ledger.last_joiner(), None);
        let track = |id: &str, samples: Vec<(f64, f32)>| EventTrack {
            joiner_id: id.into(),
            samples,
            outcome: None,
        };
        ledger.track(track("cav.3", vec![(1.0, 10.0)]));
        assert_eq!(ledger.last_joiner(), Some("cav.3"));
        ledger.track(track("cav.12", Vec::new()));
        assert_eq!(ledger.last_joiner(), Some("cav.12"));
        assert_eq!(ledger.tracks.len(), 1);
    }

    /// Closed worlds add up, the live one is added on top without being kept, and the
    /// overspeed is the largest of any world, not a sum.
    #[test]
    fn counters_are_the_closed_worlds_and_the_live_one() {
        let mut ledger = WorldLedger::default();
        ledger.add_closed(counts(2, 3, 0.25), cost(0, 0, 0, 0, 0), 5);
        ledger.add_closed(counts(7, 11, 0.125), cost(0, 0, 0, 0, 0), 13);
        let mut c = EventCounts {
            started: 17,
            other_collisions: 1_000,
            ..EventCounts::default()
        };
        ledger.sync(Some(counts(19, 23, 0.5)), &mut c);
        assert_eq!(c.other_collisions, 2 + 7 + 19);
        assert_eq!(c.refused_commands, 3 + 11 + 23);
        assert_eq!(c.floor_takeovers, 4 + 12 + 24);
        assert_eq!(c.joiner_overspeed_max_mps, 0.5);
        assert_eq!(c.sumo_error_lines, 5 + 13);
        assert_eq!(c.started, 17, "event counters are not the ledger's");

        // The live world closed in the meantime: the same totals without a live one.
        ledger.add_closed(counts(19, 23, 0.5), cost(0, 0, 0, 0, 0), 0);
        let mut again = c;
        ledger.sync(None, &mut again);
        assert_eq!(again, c);

        // A smaller overspeed later does not lower the maximum.
        ledger.sync(Some(counts(0, 0, 0.0625)), &mut again);
        assert_eq!(again.joiner_overspeed_max_mps, 0.5);
    }

    /// The cost sums every field of every world; asking with a live world does not add
    /// it to the closed ones.
    #[test]
    fn cost_sums_the_closed_worlds_and_the_live_one() {
        let mut ledger = WorldLedger::default();
        assert_eq!(ledger.cost(None), WorldCost::default());
        ledger.add_closed(counts(0, 0, 0.0), cost(1, 2, 3, 4, 5), 0);
        ledger.add_closed(counts(0, 0, 0.0), cost(10, 20, 30, 40, 50), 0);
        let live = cost(100, 200, 300, 400, 500);
        assert_eq!(ledger.cost(Some(live)), cost(111, 222, 333, 444, 555));
        assert_eq!(ledger.cost(None), cost(11, 22, 33, 44, 55));
    }
}
