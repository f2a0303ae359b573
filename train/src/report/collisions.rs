//! SUMO's own record of the collisions of an evaluation, one row per collision
//! (`collisions.csv`): what SUMO's `--collision-output` wrote, with the load pair and
//! environment whose worlds it came from and its place among their events
//! ([`join_env::place_collision`]). The counts in the summaries are these rows counted;
//! the rows are for tracing one back to its scene (same seed, same load pairs, `--envs`).

use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use join_env::PlacedCollision;

use super::OutcomeKind;

/// One collision of SUMO's record in an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionRecord {
    /// The load pair it ran under.
    pub load: LoadPair,
    /// The environment of that pair (its i-th environment seed).
    pub env: usize,
    /// The collision and its place among the events.
    pub placed: PlacedCollision,
}

impl CollisionRecord {
    /// The records of one environment's collisions.
    pub fn of_env(load: LoadPair, env: usize, placed: &[PlacedCollision]) -> Vec<Self> {
        placed
            .iter()
            .map(|p| CollisionRecord {
                load,
                env,
                placed: p.clone(),
            })
            .collect()
    }
}

/// Where a collision stands to the events, as one word: `joiner` (an event's joiner in
/// it, during the event), `near` (other vehicles near a running event's joiner), `after`
/// (an event's joiner within the aftermath), `near+after`, or `away` (none of these).
pub fn place_name(p: &join_env::CollisionPlace) -> &'static str {
    match (p.joiner, p.near, p.after) {
        (true, _, _) => "joiner",
        (false, true, true) => "near+after",
        (false, true, false) => "near",
        (false, false, true) => "after",
        (false, false, false) => "away",
    }
}

/// One flat CSV row of a [`CollisionRecord`].
#[derive(Debug, Serialize)]
pub(super) struct CollisionRow<'a> {
    load_mixed_veh_per_h: u32,
    load_platoon_veh_per_h: u32,
    env: usize,
    time_s: f64,
    collider: &'a str,
    victim: &'a str,
    collider_speed_mps: f64,
    victim_speed_mps: f64,
    lane: &'a str,
    pos_m: f64,
    place: &'static str,
    /// The joiner of the event it is placed by.
    event_joiner: Option<&'a str>,
    /// How that event ended (empty: cut off by its episode's end, or no event).
    event_outcome: Option<&'static str>,
}

impl<'a> From<&'a CollisionRecord> for CollisionRow<'a> {
    fn from(r: &'a CollisionRecord) -> Self {
        let c = &r.placed.collision;
        let p = &r.placed.place;
        CollisionRow {
            load_mixed_veh_per_h: r.load.mixed_veh_per_h,
            load_platoon_veh_per_h: r.load.platoon_veh_per_h,
            env: r.env,
            time_s: c.time_s,
            collider: &c.collider,
            victim: &c.victim,
            collider_speed_mps: c.collider_speed,
            victim_speed_mps: c.victim_speed,
            lane: &c.lane,
            pos_m: c.pos,
            place: place_name(p),
            event_joiner: p.event_joiner.as_deref(),
            event_outcome: p.event_outcome.as_ref().map(|o| OutcomeKind::of(o).name()),
        }
    }
}
