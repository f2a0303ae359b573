//! The join: choosing a joiner and its target, driving the joiner, judging its landing,
//! and handing it to its platoon (or back to cruising) at the end.

use std::time::Instant;

use controller::longitudinal::speed_limited_command;
use controller::roles::Beacon;
use controller::Perception;

use super::cc::CcSetting;
use super::controls::queue_control;
use super::fleet::{Control, Fleet, PlatoonId, Slot, VehicleKind};
use super::select::{available, beacons, choose_join, nearest_on_lane, perceive};
use super::stepping::update_states;
use super::{watch_surroundings, World, WorldError, DEFAULT_SPEED_MODE};
use crate::traci::ids::vehicle as var;
use crate::traci::Answer;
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

/// The joiner behind its front vehicle on the platoon lane, during gap closing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapReading {
    /// Bumper-to-bumper gap to the vehicle directly ahead on the platoon lane, m (what
    /// SUMO's CACC takes from its radar).
    pub gap_m: f32,
    /// The joiner's speed, m/s.
    pub speed: f32,
    /// The speed of the vehicle ahead, m/s.
    pub front_speed: f32,
    /// The vehicle ahead is the target.
    pub front_is_target: bool,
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
    /// Of those, the ones within the communication radius of the joiner ("near the
    /// maneuver"). In a single step the collision list gives their positions; in a
    /// coarse window, where the list covers only the last step, the vehicles removed
    /// near the joiner tell (two to a collision).
    pub near_collisions: u32,
}

impl JoinReport {
    /// True when the step(s) brought something about the current join.
    pub fn concerns_join(&self) -> bool {
        self.joiner_collided || self.joiner_left || self.target_lost || self.joiner_on_platoon_lane
    }
}

impl World {
    /// The joiner's speed limit on `lane`, m/s, at most its top speed: the mixed lane's
    /// limit there; on the platoon lane, where it closes the gap as a platoon member, a
    /// member's CC desired speed ([`crate::world::WorldConfig::member_desired_speed`]), the cap SUMO's
    /// CACC and the car's controller both apply (at the lane's limit it could never catch
    /// up with a platoon driving at it).
    pub(super) fn joiner_speed_limit(&self, lane: u8) -> f32 {
        let road = &self.cfg.road;
        let lane_limit = if lane == road.platoon_lane {
            self.cfg.member_desired_speed as f32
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
    pub(super) fn queue_joiner_command(&mut self, steps: u32) {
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

    /// Picks a joiner and a target platoon (docs/MDP.md, Joiner and target selection) and
    /// takes control of the joiner; `None` when there is no candidate or a join is already
    /// under way.
    ///
    /// Costs one or two round trips without a simulation step: the positions of the
    /// mixed-lane CAVs and of the available platoons' tails, then (when a joiner is chosen)
    /// the context subscription around the joiner, whose first answer is the perception.
    pub fn start_join(&mut self) -> Result<Option<Join>, WorldError> {
        if self.join.is_some() {
            return Ok(None);
        }
        self.poll_selection()?;
        let mut driven = std::mem::take(&mut self.scratch_driven);
        driven.clear();
        driven.extend(self.guarded());
        let chosen = choose_join(
            &self.fleet,
            &self.cfg.selection,
            &driven,
            &mut self.rng,
            &mut self.scratch_candidates,
            &mut self.scratch_platoons,
        );
        self.scratch_driven = driven;
        let Some((joiner, platoon, target)) = chosen else {
            return Ok(None);
        };
        self.fleet.set_busy(platoon, true);
        let join = Join {
            joiner,
            platoon,
            target,
        };
        self.join = Some(join);
        self.join_started_step = self.time_steps;
        let Some(id) = self.fleet.vehicle(joiner).map(|v| v.id.clone()) else {
            return Ok(None);
        };
        if tracing::enabled!(tracing::Level::DEBUG) {
            let name = |slot: Slot| self.fleet.vehicle(slot).map_or("?", |v| v.id.as_str());
            // Positions only: the selection's poll reads no speeds.
            let at = |slot: Slot| self.fleet.state(slot).map(|s| s.position);
            let tails: Vec<_> = self
                .fleet
                .platoons()
                .iter()
                .filter_map(|p| p.tail().map(|t| (name(t), at(t), p.busy)))
                .collect();
            tracing::debug!(
                joiner = id,
                joiner_at = ?at(joiner),
                target = name(target),
                target_at = ?at(target),
                ?tails,
                "a join starts"
            );
        }
        // Queued controls (e.g. of this step's departures) go along.
        self.queue_controls();
        self.batch.set_speed_mode(&id, 0);
        // ACC off: hold the speed until the first action (the limiter takes it from here).
        CcSetting::FixedAcceleration(Some(0.0)).queue(&mut self.batch, &id);
        self.joiner_order = Some(0.0);
        self.joiner_sent = Some(0.0);
        if self.cfg.mixed_cav_floor {
            // Its floor's subscription goes first: the joiner's is a fresh one, without the
            // floor's filters.
            watch_surroundings(&mut self.batch, &id, self.cfg.context_range, false);
        }
        watch_surroundings(&mut self.batch, &id, self.cfg.context_range, true);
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
        if let Some(gui) = self.gui.as_mut() {
            gui.join_started(&mut self.batch, &id, stamp);
        }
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

    /// The joiner's perception (for `controller::observe`).
    pub fn perception(&self) -> Option<Perception> {
        let j = self.join?;
        perceive(&self.fleet, &self.cfg.selection, j.joiner, j.platoon)
    }

    /// The V2V beacons the joiner receives now: one from every platoon member of the
    /// current snapshot within `radius` m (head distance) of it, its fleet slot as id.
    /// Empty without a join.
    pub fn beacons_for_joiner(&self, radius: f32) -> Vec<Beacon> {
        let Some((joiner, ego)) = self
            .join
            .and_then(|j| Some((j.joiner, *self.fleet.state(j.joiner)?)))
        else {
            return Vec::new();
        };
        beacons(&self.fleet, joiner)
            .filter(|b| (b.state.position - ego.position).abs() <= radius)
            .collect()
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
        judge_landing(&self.fleet, &self.join?, self.cfg.road.platoon_lane)
    }

    /// The joiner's gap to the vehicle ahead of it on the platoon lane now; `None` without
    /// a join, off the platoon lane or with nobody ahead.
    pub fn gap_reading(&self) -> Option<GapReading> {
        let j = self.join?;
        let ego = self.fleet.state(j.joiner)?;
        let lane = self.cfg.road.platoon_lane;
        if ego.lane != lane {
            return None;
        }
        let (slot, front) = nearest_on_lane(&self.fleet, lane, ego.position, true, &[j.joiner])?;
        Some(GapReading {
            gap_m: controller::ttc::gap(ego, &front),
            speed: ego.speed,
            front_speed: front.speed,
            front_is_target: slot == j.target,
        })
    }

    /// Hands the joiner, landed behind its target, to the platoon now: it becomes the
    /// target platoon's tail and SUMO's CACC closes the gap, while the join stays open
    /// (its surroundings still watched, the platoon still busy) until
    /// [`World::finish_join`]. Does nothing without a join or a platoon.
    pub fn join_platoon(&mut self) {
        let Some(j) = self.join else {
            return;
        };
        if self.fleet.vehicle(j.joiner).and_then(|v| v.platoon) == Some(j.platoon) {
            return;
        }
        self.end_outside_control(j.joiner);
        if self.fleet.platoon(j.platoon).is_some() {
            self.fleet.append(j.platoon, j.joiner, &mut self.controls);
        }
    }

    /// The agent no longer drives `joiner`: no fixed acceleration from the limiter, no
    /// lane change pending, SUMO's speed checks back on (when it is still on the road).
    fn end_outside_control(&mut self, joiner: Slot) {
        self.joiner_order = None;
        self.joiner_sent = None;
        self.lane_change_pending = false;
        if self.fleet.state(joiner).is_none() {
            return;
        }
        if let Some(v) = self.fleet.vehicle(joiner) {
            self.batch.set_speed_mode(&v.id, DEFAULT_SPEED_MODE);
        }
    }

    /// Ends the join: the joiner joins the target platoon or is released (see [`JoinEnd`]);
    /// a joiner that is gone (collision, left the network) is simply forgotten. A joiner
    /// already handed to the platoon ([`World::join_platoon`]) stays in it when joined, and
    /// leaves it when released.
    pub fn finish_join(&mut self, end: JoinEnd) {
        let Some(j) = self.join.take() else {
            return;
        };
        self.end_outside_control(j.joiner);
        self.fleet.set_busy(j.platoon, false);
        let Some(state) = self.fleet.state(j.joiner).copied() else {
            return;
        };
        let on_platoon_lane = state.lane == self.cfg.road.platoon_lane;
        let member = self.fleet.vehicle(j.joiner).and_then(|v| v.platoon) == Some(j.platoon);
        if member && end == JoinEnd::Released {
            self.fleet.leave_platoon(j.joiner, &mut self.controls);
        }
        let guarded = match end {
            JoinEnd::Joined if member => false,
            JoinEnd::Joined if self.fleet.platoon(j.platoon).is_some() => {
                self.fleet.append(j.platoon, j.joiner, &mut self.controls);
                false
            }
            _ if on_platoon_lane => {
                let lane = self.cfg.road.platoon_lane;
                release_on_platoon_lane(&mut self.fleet, j.joiner, lane, &mut self.controls);
                false
            }
            _ => {
                if let Some(v) = self.fleet.vehicle_mut(j.joiner) {
                    v.released_at = Some(self.time_steps);
                }
                // It goes on cruising: under the guard (which keeps its context
                // subscription) or SUMO's ACC.
                let driven = self.time_steps > self.join_started_step;
                let guarded = self.start_release_guard(j.joiner, driven);
                if !guarded {
                    self.controls.push(Control::Cruise(j.joiner));
                    if self.cfg.mixed_cav_floor {
                        // After the cancellation below: the controls go with the next step.
                        self.controls.push(Control::WatchAhead(j.joiner));
                    }
                }
                guarded
            }
        };
        if !guarded {
            if let Some(v) = self.fleet.vehicle(j.joiner) {
                watch_surroundings(&mut self.batch, &v.id, self.cfg.context_range, false);
                // On the platoon lane it is no longer the floor's: its own variable
                // subscription would only cost SUMO time for the rest of its trip.
                if self.cfg.mixed_cav_floor && on_platoon_lane {
                    self.batch.unsubscribe_vehicle(&v.id);
                }
            }
        }
    }
}

/// Where the joiner of `join` is on `platoon_lane`: right behind its target (with the head
/// distance), ahead of it, or behind some other vehicle.
fn judge_landing(fleet: &Fleet, join: &Join, platoon_lane: u8) -> Option<Landing> {
    let ego = fleet.state(join.joiner)?;
    let target = fleet.state(join.target);
    let leader = nearest_on_lane(fleet, platoon_lane, ego.position, true, &[join.joiner]);
    let landing = match (leader, target) {
        (Some((slot, t)), _) if slot == join.target => {
            Landing::BehindTarget(t.position - ego.position)
        }
        (_, Some(t)) if ego.position > t.position => Landing::AheadOfTarget,
        _ => Landing::BehindOther,
    };
    if !matches!(landing, Landing::BehindTarget(_)) {
        let id = |slot: Slot| fleet.vehicle(slot).map(|v| v.id.as_str());
        tracing::debug!(
            ?landing,
            joiner = ?id(join.joiner),
            at = ego.position,
            target = ?id(join.target),
            target_at = ?target.map(|t| t.position),
            ahead = ?leader.map(|(slot, v)| (id(slot), v.position, v.speed)),
            "the joiner landed elsewhere than behind its target"
        );
    }
    Some(landing)
}

/// A released joiner on the platoon lane leads a platoon of its own; a platoon it cut
/// into is split behind it, so nobody is fed "through" it.
fn release_on_platoon_lane(
    fleet: &mut Fleet,
    joiner: Slot,
    platoon_lane: u8,
    controls: &mut Vec<Control>,
) {
    if let Some(position) = fleet.state(joiner).map(|s| s.position) {
        let ahead = nearest_on_lane(fleet, platoon_lane, position, true, &[joiner]);
        let behind = nearest_on_lane(fleet, platoon_lane, position, false, &[joiner]);
        if let (Some((a, _)), Some((b, _))) = (ahead, behind) {
            let pa = fleet.vehicle(a).and_then(|v| v.platoon);
            let pb = fleet.vehicle(b).and_then(|v| v.platoon);
            if let (Some(pa), true) = (pa, pa == pb) {
                let at = fleet
                    .platoon(pa)
                    .and_then(|p| p.members.iter().position(|&m| m == b));
                if let Some(at) = at {
                    fleet.split(pa, at, controls);
                }
            }
        }
    }
    fleet.new_platoon(joiner, None, 0, controls);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared two platoons, the joiner on lane 0 at 985.
    fn scene() -> (Fleet, Join, [Slot; 5]) {
        crate::world::test_scene::two_platoons(985.0)
    }

    fn land_at(f: &mut Fleet, join: &Join, x: f32) {
        let s = &mut f.vehicle_mut(join.joiner).unwrap().state;
        s.lane = 1;
        s.position = x;
    }

    #[test]
    fn a_landing_is_behind_the_target_ahead_of_it_or_behind_another_vehicle() {
        let (mut f, join, _) = scene();
        land_at(&mut f, &join, 985.0);
        assert_eq!(
            judge_landing(&f, &join, 1),
            Some(Landing::BehindTarget(15.0))
        );
        // Between two members of the target platoon: ahead of the target.
        land_at(&mut f, &join, 1004.0);
        assert_eq!(judge_landing(&f, &join, 1), Some(Landing::AheadOfTarget));
        // Behind the next platoon's leader: behind another vehicle.
        land_at(&mut f, &join, 955.0);
        assert_eq!(judge_landing(&f, &join, 1), Some(Landing::BehindOther));
        // A target that is gone: whatever is ahead is another vehicle.
        let target_id = f.vehicle(join.target).unwrap().id.clone();
        land_at(&mut f, &join, 985.0);
        f.remove(&target_id, &mut Vec::new());
        assert_eq!(judge_landing(&f, &join, 1), Some(Landing::BehindOther));
    }

    #[test]
    fn a_released_joiner_that_cut_into_a_platoon_splits_it_and_leads_its_own() {
        let (mut f, join, [a0, a1, a2, _, _]) = scene();
        land_at(&mut f, &join, 1004.0); // between a1 (1009) and a2 (1000)
        let mut controls = Vec::new();
        release_on_platoon_lane(&mut f, join.joiner, 1, &mut controls);
        let of = |s: Slot| f.vehicle(s).unwrap().platoon.unwrap();
        assert_eq!(f.platoon(of(a0)).unwrap().members, vec![a0, a1]);
        assert_eq!(f.platoon(of(a2)).unwrap().members, vec![a2]);
        assert_eq!(
            f.platoon(of(join.joiner)).unwrap().members,
            vec![join.joiner]
        );
        assert_ne!(of(a2), of(a0));
        assert!(controls.contains(&Control::Leader(a2)));
        assert!(controls.contains(&Control::Leader(join.joiner)));
    }

    #[test]
    fn a_released_joiner_between_platoons_splits_nothing() {
        let (mut f, join, [a0, a1, a2, b0, b1]) = scene();
        land_at(&mut f, &join, 985.0); // behind the target platoon, ahead of the next
        release_on_platoon_lane(&mut f, join.joiner, 1, &mut Vec::new());
        let of = |s: Slot| f.vehicle(s).unwrap().platoon.unwrap();
        assert_eq!(f.platoon(of(a0)).unwrap().members, vec![a0, a1, a2]);
        assert_eq!(f.platoon(of(b0)).unwrap().members, vec![b0, b1]);
        assert_eq!(
            f.platoon(of(join.joiner)).unwrap().members,
            vec![join.joiner]
        );
    }

    #[test]
    fn level_with_the_target_is_not_ahead_of_it() {
        let (mut f, join, _) = scene();
        land_at(&mut f, &join, 1000.0);
        assert_eq!(judge_landing(&f, &join, 1), Some(Landing::BehindOther));
    }

    #[test]
    fn a_report_concerns_the_join_when_any_of_its_flags_is_set() {
        assert!(!JoinReport::default().concerns_join());
        let flags: [fn(&mut JoinReport); 4] = [
            |r| r.joiner_collided = true,
            |r| r.joiner_left = true,
            |r| r.target_lost = true,
            |r| r.joiner_on_platoon_lane = true,
        ];
        for set in flags {
            let mut r = JoinReport::default();
            set(&mut r);
            assert!(r.concerns_join(), "{r:?}");
        }
        let others = JoinReport {
            other_collisions: 3,
            ..JoinReport::default()
        };
        assert!(
            !others.concerns_join(),
            "others' collisions are not the join's"
        );
    }
}
