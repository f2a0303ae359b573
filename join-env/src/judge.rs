//! The one judge of how an event ends (docs/MDP.md, Events), for the RL environment and
//! the car's runtime alike: both feed it what the world reported after each round trip
//! and act on its [`Judgement`].
//!
//! An event is the whole maneuver. It ends:
//! - in a **collision** when the joiner is in one, at any time, on either lane;
//! - in a **failure** when the joiner leaves the road, when it reaches the platoon lane
//!   anywhere but right behind the target (ahead of it, or behind another vehicle), when
//!   the target leaves before the join is complete, or when the gap is not closed within
//!   [`ManeuverSettings::gap_closing_limit_s`] of the landing;
//! - in a **success** only when the joiner drives in the platoon: after landing behind
//!   the target, its bumper-to-bumper gap to the target is within the controller's
//!   `gap_tolerance` of the CACC spacing and its speed within `speed_tolerance` of the
//!   target's (the `Controller`'s own test for Platooning), held for
//!   [`ManeuverSettings::settle_s`].
//!
//! The landing itself (the paper's success: "a lane change completed before the gap
//! closing") is reported as [`Judgement::Landed`] and kept in [`ManeuverFacts`], so
//! tables can show it next to the completed joins.
//!
//! Along the way the judge keeps what a traffic engineer asks of a maneuver: collisions of
//! others near it (within the communication radius of the joiner), the largest DRAC of
//! the vehicle behind the joiner on the platoon lane after the landing, the landing speed
//! against the platoon lane's traffic, and the time from selection to platooning.

use controller::ttc::drac;
use controller::{Action, ControllerConfig};
use sim_bridge::collision_log::LoggedCollision;
use sim_bridge::ssm_log::SsmConflict;
use sim_bridge::world::{JoinReport, Landing, World};

use super::{FailureReason, Outcome};

/// How long gap closing may take and how long "in the platoon" must hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManeuverSettings {
    /// The gap and speed must stay within the controller's tolerances this long, s.
    pub settle_s: f32,
    /// The gap must be closed this long after the landing at the latest, s.
    pub gap_closing_limit_s: f32,
    /// A landing in the wrong place (ahead of the target, behind another vehicle) is
    /// watched this long before it is a failure: a collision of the joiner in it (cut in
    /// too close, rear-ended) makes the event a collision, s.
    pub aftermath_s: f32,
}

impl ManeuverSettings {
    /// 2 s settled (four decision intervals: not a passing moment), 60 s to close: SUMO's
    /// CACC (critically damped, wn 0.2 rad/s) closes a 15 m gap error to 0.5 m in about
    /// 27 s, a 50 m one in about 33 s; the rule-based policy's joins took 35-60 s from
    /// selection to platooning in all. A wrong landing is watched for one decision
    /// interval (0.5 s), as long as the rest of the lane-change decision used to run.
    pub const DEFAULT: ManeuverSettings = ManeuverSettings {
        settle_s: 2.0,
        gap_closing_limit_s: 60.0,
        aftermath_s: 0.5,
    };

    /// Errors name the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0) {
            return Err(format!("settle_s must be >= 0 s, got {}", self.settle_s));
        }
        if !(self.aftermath_s.is_finite() && self.aftermath_s >= 0.0) {
            return Err(format!(
                "aftermath_s must be >= 0 s, got {}",
                self.aftermath_s
            ));
        }
        if !(self.gap_closing_limit_s.is_finite() && self.gap_closing_limit_s > 0.0) {
            return Err(format!(
                "gap_closing_limit_s must be > 0 s, got {}",
                self.gap_closing_limit_s
            ));
        }
        Ok(())
    }
}

impl Default for ManeuverSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What the judge says after a round trip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Judgement {
    /// The event goes on.
    Running,
    /// The joiner has just landed behind the target (the paper's success); gap closing
    /// begins and the event goes on.
    Landed,
    /// The event ended.
    Ended(Outcome),
}

/// The landing, as it was.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LandingFacts {
    /// Head distance from the joiner to the target right after the lane change, m (the
    /// reward's `d`).
    pub join_distance_m: f32,
    /// The joiner's speed then, m/s.
    pub speed_mps: f32,
    /// The mean speed of the other platoon-lane vehicles within the communication radius
    /// then, m/s (`None`: nobody there).
    pub platoon_lane_speed_mps: Option<f32>,
    /// Simulation time of the landing, s.
    pub time_s: f64,
}

/// What one event looked like, for the tables and the event CSV.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ManeuverFacts {
    /// Simulation time the joiner was chosen, s.
    pub started_s: f64,
    /// Simulation time the event ended, s.
    pub ended_s: f64,
    /// The landing behind the target, when there was one.
    pub landing: Option<LandingFacts>,
    /// The largest DRAC of the vehicle behind the joiner on the platoon lane from the
    /// landing on, m/s² (SUMO's SSM definition; 0 when it never had to brake).
    pub follower_drac_max: f32,
    /// Collisions of other vehicles within the communication radius of the joiner during
    /// the event.
    pub near_collisions: u32,
    /// What the maneuver cost the traffic around it: the time the other vehicles within
    /// the communication radius of the joiner lost against their lane's speed limit
    /// during the event, summed over them, vehicle-seconds (SUMO's `timeLoss` measure,
    /// `dt (1 - v / v_limit)`, taken at every round trip for the window before it).
    /// Traffic is slow for other reasons too: it means something next to another policy's
    /// on the same seeds.
    pub traffic_time_loss_s: f64,
    /// Decisions of the event whose action the shield replaced by a safe one.
    pub shield_substitutions: u32,
    /// Of those, the ones that asked for the lane change.
    pub lane_changes_refused: u32,
}

impl ManeuverFacts {
    /// Time from selection to the end of the event, s (to platooning, for a success).
    pub fn duration_s(&self) -> f64 {
        self.ended_s - self.started_s
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Before the lane change is complete.
    Approach,
    /// Landed in the wrong place at `since`: a failure for `reason`, unless the joiner
    /// collides within [`ManeuverSettings::aftermath_s`] (then a collision).
    Misplaced { reason: FailureReason, since: f64 },
    /// Landed behind the target; `in_band_since` is when gap and speed last entered the
    /// tolerances.
    Closing { in_band_since: Option<f64> },
}

/// Where an event's joiner was, for reading SUMO's collision output against the event.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventTrack {
    /// The joiner's SUMO id.
    pub joiner_id: String,
    /// `(simulation time s, lane position m)` after every round trip of the event, in
    /// time order, the first when it began.
    pub samples: Vec<(f64, f32)>,
    /// How the event ended (`None` while it runs, and for an event cut off by the end of
    /// its episode).
    pub outcome: Option<Outcome>,
}

impl EventTrack {
    /// When the event began and ended, s.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.samples.first()?.0, self.samples.last()?.0))
    }

    /// Makes the track last until `time_s` (where the joiner was last seen), when it
    /// ends earlier.
    pub fn extend_to(&mut self, time_s: f64) {
        if let Some(&(t, x)) = self.samples.last() {
            if time_s > t {
                self.samples.push((time_s, x));
            }
        }
    }

    /// The joiner's position at `time_s`: the last sample at or before it (the first
    /// before the first).
    pub fn position_at(&self, time_s: f64) -> Option<f32> {
        let after = self.samples.partition_point(|&(t, _)| t <= time_s);
        self.samples.get(after.saturating_sub(1)).map(|&(_, x)| x)
    }
}

/// Judges one event from the round trips of the world.
#[derive(Debug, Clone)]
pub struct Judge {
    settings: ManeuverSettings,
    spacing_m: f32,
    gap_tolerance_m: f32,
    speed_tolerance_mps: f32,
    radius_m: f32,
    phase: Phase,
    facts: ManeuverFacts,
    track: EventTrack,
}

impl Judge {
    /// A judge for an event starting now in `world`, with the controller's spacing and
    /// tolerances.
    pub fn new(settings: ManeuverSettings, controller: &ControllerConfig, world: &World) -> Judge {
        let mut track = EventTrack::default();
        if let Some((id, x)) = world.join().and_then(|j| {
            let v = world.fleet().vehicle(j.joiner)?;
            Some((v.id.clone(), v.state.position))
        }) {
            track.joiner_id = id;
            track.samples.push((world.time(), x));
        }
        Judge {
            track,
            settings,
            spacing_m: controller.longitudinal.cacc_spacing,
            gap_tolerance_m: controller.gap_tolerance,
            speed_tolerance_mps: controller.speed_tolerance,
            radius_m: world.config().road.comm_radius,
            phase: Phase::Approach,
            facts: ManeuverFacts {
                started_s: world.time(),
                ended_s: world.time(),
                ..ManeuverFacts::default()
            },
        }
    }

    /// What the event looked like so far (the end time is the last round trip's).
    pub fn facts(&self) -> ManeuverFacts {
        self.facts
    }

    /// Records that the shield replaced the `requested` action of a decision.
    pub fn note_substitution(&mut self, requested: Action) {
        self.facts.shield_substitutions += 1;
        if requested == Action::ChangeLane {
            self.facts.lane_changes_refused += 1;
        }
    }

    /// Whether the joiner has landed behind the target.
    pub fn landed(&self) -> bool {
        matches!(self.phase, Phase::Closing { .. })
    }

    /// How many simulation steps of `step_s` the next round trip may run at most after
    /// the decision interval, `steps` the caller's own window: the aftermath of a wrong
    /// landing ends on its step.
    pub fn window(&self, now: f64, step_s: f64, steps: u32) -> u32 {
        match self.phase {
            Phase::Misplaced { since, .. } => {
                let left = since + f64::from(self.settings.aftermath_s) - now;
                ((left / step_s - 1e-6).ceil().max(1.0) as u32).min(steps)
            }
            _ => steps,
        }
    }

    /// Whether the lane change is done and the event runs on without decisions (gap
    /// closing, or the aftermath of a wrong landing) until the judge ends it.
    pub fn after_lane_change(&self) -> bool {
        !matches!(self.phase, Phase::Approach)
    }

    /// Ends the event (after the judge's own verdict, or from outside: a veto, the
    /// decision limit, a fault): its facts, with the end time, and where its joiner was.
    pub fn finish(mut self, world: Option<&World>) -> (ManeuverFacts, EventTrack) {
        if let Some(w) = world {
            self.facts.ended_s = w.time();
        }
        self.track.extend_to(self.facts.ended_s);
        (self.facts, self.track)
    }

    /// Judges the round trip that brought `report`, with the world as it is after it.
    pub fn after(&mut self, world: &World, report: &JoinReport) -> Judgement {
        let now = world.time();
        self.facts.ended_s = now;
        let window_s = self.track.samples.last().map_or(0.0, |&(t, _)| now - t);
        match world.join().and_then(|j| {
            world
                .fleet()
                .state(j.joiner)
                .map(|s| (s.position, j.joiner))
        }) {
            Some((x, joiner)) => {
                self.track.samples.push((now, x));
                self.facts.traffic_time_loss_s +=
                    window_s * time_loss_rate(world, joiner, x, self.radius_m);
            }
            // Gone (a collision removed it): the event still lasted until now, where it
            // was last seen.
            None => self.track.extend_to(now),
        }
        self.facts.near_collisions = self
            .facts
            .near_collisions
            .saturating_add(report.near_collisions);
        if report.joiner_collided {
            return Judgement::Ended(Outcome::Collision);
        }
        if report.joiner_left {
            return Judgement::Ended(Outcome::Failure(FailureReason::JoinerLeft));
        }
        match self.phase {
            Phase::Approach => {
                if report.joiner_on_platoon_lane {
                    return match world.landing() {
                        Some(Landing::BehindTarget(d)) => {
                            self.facts.landing = Some(self.landing_facts(world, d, now));
                            self.phase = Phase::Closing {
                                in_band_since: None,
                            };
                            self.watch_follower(world);
                            Judgement::Landed
                        }
                        other => {
                            let reason = if other == Some(Landing::AheadOfTarget) {
                                FailureReason::AheadOfTarget
                            } else {
                                FailureReason::BehindOtherVehicle
                            };
                            self.phase = Phase::Misplaced { reason, since: now };
                            self.misplaced(reason, now, now)
                        }
                    };
                }
                if report.target_lost {
                    return Judgement::Ended(Outcome::Failure(FailureReason::TargetLost));
                }
                Judgement::Running
            }
            Phase::Misplaced { reason, since } => self.misplaced(reason, since, now),
            Phase::Closing { in_band_since } => {
                self.watch_follower(world);
                if report.target_lost {
                    tracing::debug!(track = ?self.track.samples.first(), now, "the target left during gap closing");
                    return Judgement::Ended(Outcome::Failure(FailureReason::TargetLost));
                }
                let Some(reading) = world.gap_reading().filter(|r| r.front_is_target) else {
                    // Nobody ahead, or someone else: the target is not the joiner's front.
                    tracing::debug!(reading = ?world.gap_reading(), time = now, "the target is not ahead of the joiner");
                    return Judgement::Ended(Outcome::Failure(FailureReason::TargetLost));
                };
                let in_band = (reading.gap_m - self.spacing_m).abs() <= self.gap_tolerance_m
                    && (reading.speed - reading.front_speed).abs() <= self.speed_tolerance_mps;
                let since = if in_band {
                    Some(in_band_since.unwrap_or(now))
                } else {
                    None
                };
                self.phase = Phase::Closing {
                    in_band_since: since,
                };
                if since.is_some_and(|t| now - t >= f64::from(self.settings.settle_s) - 1e-9) {
                    let join_distance = self.facts.landing.map_or(0.0, |l| l.join_distance_m);
                    return Judgement::Ended(Outcome::Success { join_distance });
                }
                let landed_at = self.facts.landing.map_or(now, |l| l.time_s);
                if now - landed_at >= f64::from(self.settings.gap_closing_limit_s) {
                    return Judgement::Ended(Outcome::Failure(FailureReason::GapNotClosed));
                }
                Judgement::Running
            }
        }
    }

    /// The aftermath of a wrong landing at `since` (the joiner's collision is judged
    /// before this).
    fn misplaced(&self, reason: FailureReason, since: f64, now: f64) -> Judgement {
        if now - since >= f64::from(self.settings.aftermath_s) - 1e-9 {
            Judgement::Ended(Outcome::Failure(reason))
        } else {
            Judgement::Running
        }
    }

    fn landing_facts(&self, world: &World, join_distance_m: f32, now: f64) -> LandingFacts {
        let (speed, position, joiner) = world
            .join()
            .and_then(|j| {
                world
                    .fleet()
                    .state(j.joiner)
                    .map(|s| (s.speed, s.position, j.joiner))
            })
            .map_or((0.0, 0.0, None), |(v, x, j)| (v, x, Some(j)));
        let lane = world.config().road.platoon_lane;
        let (sum, n) = world
            .fleet()
            .in_snapshot()
            .filter(|(slot, v)| {
                Some(*slot) != joiner
                    && v.state.lane == lane
                    && (v.state.position - position).abs() <= self.radius_m
            })
            .fold((0.0f32, 0u32), |(s, n), (_, v)| (s + v.state.speed, n + 1));
        LandingFacts {
            join_distance_m,
            speed_mps: speed,
            platoon_lane_speed_mps: (n > 0).then(|| sum / n as f32),
            time_s: now,
        }
    }

    /// The DRAC of the vehicle right behind the joiner on the platoon lane, now.
    fn watch_follower(&mut self, world: &World) {
        let Some(p) = world.perception() else {
            return;
        };
        if let Some(behind) = p.follower_platoon {
            let d = drac(&behind, &p.ego);
            if d.is_finite() && d > self.facts.follower_drac_max {
                self.facts.follower_drac_max = d;
            }
        }
    }
}

/// The other vehicles' time loss per second around `x` now: the sum over the vehicles
/// within `radius` of `1 - v / v_limit`, each against its lane's limit (never negative).
fn time_loss_rate(world: &World, joiner: sim_bridge::world::Slot, x: f32, radius: f32) -> f64 {
    let road = world.config().road;
    world
        .fleet()
        .in_snapshot()
        .filter(|&(slot, v)| slot != joiner && (v.state.position - x).abs() <= radius)
        .map(|(_, v)| {
            let limit = if v.state.lane == road.platoon_lane {
                road.platoon_speed_limit
            } else {
                road.mixed_speed_limit
            };
            f64::from((1.0 - v.state.speed / limit).max(0.0))
        })
        .sum()
}

/// What SUMO's own collision output says about a world's events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoggedCounts {
    /// Collisions the joiner of an event was in during it.
    pub joiner: u64,
    /// Other collisions within `radius_m` of an event's joiner during the event.
    pub near: u64,
    /// Collisions an event's joiner was in within [`AFTERMATH_S`] after its event ended
    /// (and not during another event of its own): the joiner released into traffic it
    /// left no room in, or hit by traffic its maneuver disturbed.
    pub after: u64,
    /// Every collision of the world.
    pub total: u64,
}

/// How long after its event a joiner's collisions still count as the event's aftermath
/// ([`LoggedCounts::after`]), s: long enough for the released joiner's ACC, or the
/// traffic behind it, to have settled.
pub const AFTERMATH_S: f64 = 10.0;

/// Where one collision of SUMO's record stands to the events of its world (see
/// [`place_collision`]): at most one of `joiner` and `near`, and `after` with either.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CollisionPlace {
    /// An event's joiner was in it, during the event.
    pub joiner: bool,
    /// Other vehicles, during an event within the radius of where its joiner was.
    pub near: bool,
    /// An event's joiner was in it within [`AFTERMATH_S`] after the event ended (and not
    /// during another event of its own).
    pub after: bool,
    /// The joiner of the event it is placed by (during, near, after: the first that
    /// applies), `None` for a collision away from every event.
    pub event_joiner: Option<String>,
    /// How that event ended (`None` also for an event cut off by its episode's end).
    pub event_outcome: Option<Outcome>,
}

/// One collision of SUMO's record with its place among the world's events.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedCollision {
    /// The collision as SUMO wrote it.
    pub collision: LoggedCollision,
    /// Where it stands to the events.
    pub place: CollisionPlace,
}

/// Places a collision among the events of its world: it belongs to an event when it
/// happened during it (to within `step_s`, SUMO's time stamp being the step's) and
/// involved its joiner; it is near the event when it happened during it within
/// `radius_m` of where the joiner was; it is an event's aftermath when it involved the
/// event's joiner within [`AFTERMATH_S`] after the event ended.
pub fn place_collision(
    c: &LoggedCollision,
    tracks: &[EventTrack],
    radius_m: f32,
    step_s: f64,
) -> CollisionPlace {
    let during = |t: &&EventTrack| {
        t.span()
            .is_some_and(|(a, b)| c.time_s >= a - step_s && c.time_s <= b + step_s)
    };
    let event = |t: &EventTrack| (Some(t.joiner_id.clone()), t.outcome);
    let own = tracks
        .iter()
        .filter(during)
        .find(|t| c.involves(&t.joiner_id));
    if let Some(t) = own {
        let (event_joiner, event_outcome) = event(t);
        return CollisionPlace {
            joiner: true,
            event_joiner,
            event_outcome,
            ..CollisionPlace::default()
        };
    }
    let near = tracks.iter().filter(during).find(|t| {
        t.position_at(c.time_s)
            .is_some_and(|x| (c.pos as f32 - x).abs() <= radius_m)
    });
    let after = tracks.iter().find(|t| {
        c.involves(&t.joiner_id)
            && t.span()
                .is_some_and(|(_, end)| c.time_s > end && c.time_s <= end + AFTERMATH_S)
    });
    let (event_joiner, event_outcome) = near.or(after).map_or((None, None), event);
    CollisionPlace {
        joiner: false,
        near: near.is_some(),
        after: after.is_some(),
        event_joiner,
        event_outcome,
    }
}

/// Reads SUMO's collision output against the events of its world ([`place_collision`]):
/// every collision with its place.
pub fn place_collisions(
    collisions: &[LoggedCollision],
    tracks: &[EventTrack],
    radius_m: f32,
    step_s: f64,
) -> Vec<PlacedCollision> {
    collisions
        .iter()
        .map(|c| PlacedCollision {
            collision: c.clone(),
            place: place_collision(c, tracks, radius_m, step_s),
        })
        .collect()
}

/// Counts placed collisions by their place; every one counts in the total.
pub fn count_collisions(placed: &[PlacedCollision]) -> LoggedCounts {
    let mut counts = LoggedCounts {
        total: placed.len() as u64,
        ..LoggedCounts::default()
    };
    for p in placed {
        counts.joiner += u64::from(p.place.joiner);
        counts.near += u64::from(p.place.near);
        counts.after += u64::from(p.place.after);
    }
    counts
}

/// What SUMO's SSM device says about a world's events' joiners.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ConflictCounts {
    /// Conflicts of an event's joiner whose worst moment (its smallest TTC or largest
    /// DRAC) came during its event.
    pub joiner: u64,
    /// Conflicts of an event's joiner whose worst moment came within [`AFTERMATH_S`]
    /// after its event ended (and none during one of its events).
    pub after: u64,
    /// The smallest TTC at those moments, s (`None`: none had one).
    pub min_ttc_s: Option<f64>,
    /// The largest DRAC at those moments, m/s² (0: none had one).
    pub max_drac_mps2: f64,
}

impl ConflictCounts {
    /// Adds another world's counts (counts add up, the extremes are the extremes).
    pub fn add(&mut self, other: &ConflictCounts) {
        self.joiner += other.joiner;
        self.after += other.after;
        self.min_ttc_s = match (self.min_ttc_s, other.min_ttc_s) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self.max_drac_mps2 = self.max_drac_mps2.max(other.max_drac_mps2);
    }
}

/// Reads SUMO's SSM conflicts against the events of its world. SSM writes an encounter
/// from when the other vehicle comes into range until it leaves, so a conflict is placed
/// by its worst moments, the times of its smallest TTC and largest DRAC: it is the
/// event's when one of them falls within the event (to within `step_s`), its aftermath
/// when one falls within [`AFTERMATH_S`] after it and none within an event of that
/// joiner. Every vehicle carries the device, so each pair is written twice, once by each;
/// the joiner's own record (the joiner as `ego`) is the one counted. The extremes are
/// taken at the moments that placed the conflict.
pub fn attribute_conflicts(
    conflicts: &[SsmConflict],
    tracks: &[EventTrack],
    step_s: f64,
) -> ConflictCounts {
    let mut counts = ConflictCounts::default();
    for c in conflicts {
        let spans = || {
            tracks
                .iter()
                .filter(|t| t.joiner_id == c.ego)
                .filter_map(EventTrack::span)
        };
        let during = |time: f64| spans().any(|(a, b)| time >= a - step_s && time <= b + step_s);
        let after = |time: f64| spans().any(|(_, b)| time > b && time <= b + AFTERMATH_S);
        let moments = [c.min_ttc.map(|(t, _)| t), c.max_drac.map(|(t, _)| t)];
        let is_during = moments.into_iter().flatten().any(during);
        if is_during {
            counts.joiner += 1;
        } else if moments.into_iter().flatten().any(after) {
            counts.after += 1;
        } else {
            continue;
        }
        let placed = |time: f64| if is_during { during(time) } else { after(time) };
        if let Some((_, ttc)) = c.min_ttc.filter(|&(t, _)| placed(t)) {
            counts.min_ttc_s = Some(counts.min_ttc_s.map_or(ttc, |m| m.min(ttc)));
        }
        if let Some((_, drac)) = c.max_drac.filter(|&(t, _)| placed(t)) {
            counts.max_drac_mps2 = counts.max_drac_mps2.max(drac);
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    fn logged(time_s: f64, collider: &str, victim: &str, pos: f64) -> LoggedCollision {
        LoggedCollision {
            time_s,
            collider: collider.into(),
            victim: victim.into(),
            collider_speed: 20.0,
            victim_speed: 5.0,
            lane: "e_1".into(),
            pos,
        }
    }

    fn track(id: &str, samples: &[(f64, f32)]) -> EventTrack {
        EventTrack {
            joiner_id: id.into(),
            samples: samples.to_vec(),
            outcome: None,
        }
    }

    #[test]
    fn a_track_knows_its_span_and_where_the_joiner_was() {
        let t = track("cav.3", &[(100.0, 500.0), (100.5, 512.0), (101.0, 524.0)]);
        assert_eq!(t.span(), Some((100.0, 101.0)));
        assert_eq!(t.position_at(99.0), Some(500.0));
        assert_eq!(t.position_at(100.7), Some(512.0));
        assert_eq!(t.position_at(101.0), Some(524.0));
        assert_eq!(t.position_at(200.0), Some(524.0));
        assert_eq!(EventTrack::default().span(), None);
        // A joiner removed by a collision is last seen where it was: the event lasts on.
        let mut gone = t.clone();
        gone.extend_to(101.5);
        gone.extend_to(100.2);
        assert_eq!(gone.span(), Some((100.0, 101.5)));
        assert_eq!(gone.position_at(101.4), Some(524.0));
        let mut empty = EventTrack::default();
        empty.extend_to(5.0);
        assert_eq!(empty.span(), None);
    }

    /// The joiner's collisions during its event are its own, either way round; others
    /// during an event within the radius are near it; the rest only count in the total.
    #[test]
    fn sumo_collisions_are_read_against_the_events() {
        let tracks = [
            track("cav.3", &[(100.0, 500.0), (130.0, 1100.0)]),
            EventTrack {
                outcome: Some(Outcome::Collision),
                ..track("cav.9", &[(200.0, 800.0), (205.0, 900.0), (210.0, 1000.0)])
            },
        ];
        let list = [
            logged(120.0, "platoon4.0", "cav.3", 1000.0), // the joiner, as victim
            logged(205.1, "cav.9", "hdv.2", 900.0),       // the joiner, as collider
            logged(209.0, "cav.20", "hdv.5", 1050.0),     // near cav.9 (at 900 m then)
            logged(110.0, "hdv.1", "hdv.0", 600.0),       // near cav.3 (at 500 m then)
            logged(209.5, "cav.21", "hdv.6", 1300.0),     // 400 m away: not near
            logged(150.0, "cav.3", "hdv.7", 1200.0),      // cav.3, 20 s after: past the aftermath
            logged(300.0, "cav.9", "hdv.8", 1200.0),      // cav.9, long after its event
            logged(214.0, "hdv.9", "cav.9", 1100.0),      // cav.9 hit 4 s after its event
        ];
        let placed = place_collisions(&list, &tracks, 200.0, 0.1);
        assert_eq!(
            count_collisions(&placed),
            LoggedCounts {
                joiner: 2,
                near: 2,
                after: 1,
                total: 8
            }
        );
        // Each is placed by the event it belongs to, with that event's outcome.
        let places: Vec<_> = placed
            .iter()
            .map(|p| {
                let q = &p.place;
                (q.joiner, q.near, q.after, q.event_joiner.as_deref())
            })
            .collect();
        assert_eq!(
            places,
            [
                (true, false, false, Some("cav.3")),
                (true, false, false, Some("cav.9")),
                (false, true, false, Some("cav.9")),
                (false, true, false, Some("cav.3")),
                (false, false, false, None),
                (false, false, false, None),
                (false, false, false, None),
                (false, false, true, Some("cav.9")),
            ]
        );
        assert_eq!(placed[1].place.event_outcome, Some(Outcome::Collision));
        assert_eq!(placed[0].place.event_outcome, None);
        assert_eq!(placed[7].collision, list[7]);
        assert_eq!(placed[7].place.event_outcome, Some(Outcome::Collision));
        let away = count_collisions(&place_collisions(&list, &[], 200.0, 0.1));
        assert_eq!(
            away,
            LoggedCounts {
                total: 8,
                ..LoggedCounts::default()
            }
        );
    }

    /// A conflict of `ego` with `foe`, its smallest TTC `ttc` at `at` and its largest
    /// DRAC `drac` at the same moment.
    fn conflict(at: f64, ego: &str, foe: &str, ttc: f64, drac: f64) -> SsmConflict {
        SsmConflict {
            begin_s: at - 20.0,
            end_s: at + 20.0,
            ego: ego.into(),
            foe: foe.into(),
            min_ttc: Some((at, ttc)),
            max_drac: Some((at, drac)),
        }
    }

    /// A joiner's conflict is placed by its worst moment: during its event it is the
    /// event's, within the aftermath its aftermath; before the event, later, someone
    /// else's, or the other vehicle's copy of the pair, it is neither and does not count
    /// towards the extremes.
    #[test]
    fn ssm_conflicts_are_placed_by_their_worst_moment() {
        let tracks = [track("cav.1", &[(100.0, 0.0), (160.0, 900.0)])];
        let conflicts = [
            // During the event, though the encounter began before it.
            conflict(101.0, "cav.1", "hdv.3", 2.1, 1.0),
            // The same pair as the foe's device wrote it: not counted again.
            conflict(101.0, "hdv.3", "cav.1", 2.1, 1.0),
            // After it, within 10 s.
            conflict(165.0, "cav.1", "hdv.4", 0.8, 4.5),
            // Before the event, and long after it.
            conflict(60.0, "cav.1", "hdv.5", 0.1, 9.0),
            conflict(171.0, "cav.1", "hdv.5", 0.2, 8.0),
            // Someone else's during the event.
            conflict(120.0, "hdv.6", "hdv.7", 0.3, 7.0),
        ];
        let counts = attribute_conflicts(&conflicts, &tracks, 0.1);
        assert_eq!((counts.joiner, counts.after), (1, 1));
        assert_eq!(counts.min_ttc_s, Some(0.8));
        assert_eq!(counts.max_drac_mps2, 4.5);
        // A worst TTC before the event with a worst DRAC in it: the event's, and only the
        // DRAC counts towards its extremes.
        let mut split = conflict(130.0, "cav.1", "hdv.8", 0.05, 3.5);
        split.min_ttc = Some((90.0, 0.05));
        let counts = attribute_conflicts(&[split], &tracks, 0.1);
        assert_eq!(
            (counts.joiner, counts.min_ttc_s, counts.max_drac_mps2),
            (1, None, 3.5)
        );
        // Without measured extremes a conflict cannot be placed.
        let mut bare = conflict(130.0, "cav.1", "hdv.8", 0.0, 0.0);
        (bare.min_ttc, bare.max_drac) = (None, None);
        assert_eq!(
            attribute_conflicts(&[bare], &tracks, 0.1),
            ConflictCounts::default()
        );
        // Within a step of the event's end counts as during it.
        let edge = conflict(160.05, "cav.1", "hdv.9", 2.0, 1.0);
        assert_eq!(attribute_conflicts(&[edge], &tracks, 0.1).joiner, 1);
    }
}
