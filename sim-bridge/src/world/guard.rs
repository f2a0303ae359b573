//! The world's guards: a vehicle under SUMO's ACC is driven by the car's own cruise law,
//! SUMO's ACC with a collision-avoidance floor ([`controller::longitudinal::guarded_acc`]),
//! until it is in a state SUMO's ACC copes with, and only then handed back to SUMO's ACC.
//! Two kinds:
//! - the release guard ([`WorldConfig::release_guard_s`]): a joiner released on the mixed
//!   lane, from its release on;
//! - the floor ([`WorldConfig::mixed_cav_floor`]): any mixed-lane CAV under SUMO's ACC,
//!   from the step staying behind the vehicle ahead of it needs more than the floor's onset.
//!
//! Why: SUMO's ACC (Plexe's) has no collision avoidance. A join given up close behind a
//! vehicle braking into a queue leaves the ex-joiner in a state from which that ACC brakes
//! far less than it takes to stop, and SUMO's collision output shows it running into the
//! queue seconds later; mixed-lane CAVs that never joined run into the stop-and-go queues
//! that slow joiners leave on a busy mixed lane the same way. The car itself would go on
//! under its own controller, whose cruise law has the floor; the guards make the simulated
//! CAVs do the same.
//!
//! Contract of the release guard:
//! - Every vehicle released on the mixed lane after simulated time under the agent is
//!   guarded, several at once if need be; a joiner released in the instant it was chosen
//!   (refused before any step) is still in SUMO's ACC's own state and goes straight back.
//! - Each simulation step the guard reads each guarded vehicle's context subscription (the
//!   one it had as the joiner, kept on), takes the nearest vehicle ahead on its lane, and
//!   sends the law's command as a fixed acceleration; no coarse windows while one runs.
//! - A step is calm when staying behind the vehicle ahead needs no more than CC's
//!   comfortable deceleration (the floor's onset) and that vehicle is not braking (or has
//!   stopped, or there is none): below the onset SUMO's ACC may still run into a car that
//!   keeps braking. After [`CALM_S`] of calm steps SUMO's ACC takes the vehicle back; after
//!   [`WorldConfig::release_guard_s`] it does in any case (never beyond the release
//!   cooldown, so a guarded vehicle is never chosen as a joiner). A guard simply ends when
//!   its vehicle leaves the road.
//! - The guard's context results are read on their own and never enter the fleet's
//!   snapshot, so the next joiner's perception is what it would be without the guard.
//!
//! Contract of the floor:
//! - Every mixed-lane CAV under SUMO's ACC keeps a context subscription of its own and of
//!   the vehicle right ahead of it on its lane (within [`super::FLOOR_WATCH_M`]), from its
//!   departure on, except while it is the joiner or under the release guard (which use
//!   the joiner's subscription) and once a join put it on the platoon lane (both
//!   cancelled); that is why no window may be coarse with the floor on.
//! - After each step, a CAV whose staying behind that vehicle needs more than CC's
//!   comfortable deceleration gets a guard, which ends by the release guard's calm rule
//!   alone (no time limit) and leaves the subscription on.
//! - A vehicle a guard drives is never chosen as a joiner.

use controller::longitudinal::{decel_to_keep_behind, guarded_acc};
use controller::perception::VehicleState;

use super::cc::CcSetting;
use super::select::nearest_on_lane;
use super::stepping::apply_values;
use super::{watch_surroundings, Control, Slot, VehicleKind, World, WorldConfig};
use crate::traci::VarValues;

/// How long the guarded vehicle's steps must have been calm before SUMO's ACC takes it
/// back, s.
pub const CALM_S: f64 = 1.0;

/// The vehicle ahead counts as braking below this acceleration, m/s².
const BRAKING_MPS2: f32 = -0.1;

/// Why a guard drives its vehicle (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GuardKind {
    /// A released joiner, on the joiner's context subscription.
    Release,
    /// A mixed-lane CAV whose ACC needed the floor, on the floor's subscription.
    Floor,
}

/// A vehicle under a guard.
#[derive(Debug, Clone)]
pub(super) struct Guard {
    slot: Slot,
    id: String,
    kind: GuardKind,
    /// The step the guard began.
    since: u64,
    /// The first step of the current run of calm steps.
    calm_since: Option<u64>,
    /// The fixed acceleration last sent.
    sent: Option<f32>,
}

impl World {
    /// Whether a guard runs (no coarse windows then).
    pub(super) fn guard_active(&self) -> bool {
        !self.guards.is_empty()
    }

    /// The vehicles the guards drive now (released joiners, CAVs under the floor).
    pub fn guarded(&self) -> impl Iterator<Item = Slot> + '_ {
        self.guards.iter().map(|g| g.slot)
    }

    /// Puts the just released `slot` under the guard (when the configuration asks for
    /// one and the agent drove it for at least a step) and returns true, or returns false:
    /// the caller hands it to SUMO's ACC.
    pub(super) fn start_release_guard(&mut self, slot: Slot, driven: bool) -> bool {
        if self.cfg.release_guard_s <= 0.0 || !driven {
            return false;
        }
        let Some(v) = self.fleet.vehicle(slot).filter(|v| v.alive) else {
            return false;
        };
        // The joiner's context subscription stays on: the caller does not cancel it.
        let mut guard = Guard {
            slot,
            id: v.id.clone(),
            kind: GuardKind::Release,
            since: self.time_steps,
            calm_since: None,
            sent: None,
        };
        // The fleet's snapshot is the joiner's surroundings at the last step: the first
        // command goes with the next step, not one step late.
        if let Some(ego) = self.fleet.state(slot).copied() {
            let front = nearest_on_lane(&self.fleet, ego.lane, ego.position, true, &[slot]);
            let front = front.map(|(_, f)| f);
            tracing::debug!(id = %guard.id, ?ego, ?front, "release guard starts");
            let command = self.cruise_command(&ego, front.as_ref());
            send(&mut self.batch, &mut guard, command);
        }
        self.guards.push(guard);
        true
    }

    /// After a step: each guarded vehicle's next command, or the end of its guard.
    pub(super) fn drive_guards(&mut self) {
        let mut guards = std::mem::take(&mut self.guards);
        guards.retain_mut(|g| match self.next_for(g) {
            Some((command, calm_since)) => {
                g.calm_since = calm_since;
                send(&mut self.batch, g, command);
                true
            }
            None => {
                self.hand_over(g);
                false
            }
        });
        self.guards = guards;
    }

    /// Guard `g`'s next command and the start of its run of calm steps (if calm), or
    /// `None`: SUMO's ACC takes the vehicle back. That includes a vehicle not reported
    /// while still on the road: SUMO's ACC rather than an acceleration held unwatched.
    fn next_for(&self, g: &Guard) -> Option<(f32, Option<u64>)> {
        let step_s = self.scenario.config().step_length_s;
        let limit_s = guard_limit_s(&self.cfg, step_s);
        let elapsed_s = self.time_steps.saturating_sub(g.since) as f64 * step_s;
        let Some((ego, front)) = self.guarded_pair(&g.id) else {
            tracing::debug!(id = %g.id, elapsed_s, "release guard: the vehicle is not reported");
            return None;
        };
        let params = &self.cfg.cav_longitudinal;
        let needed = front.map_or(0.0, |f| decel_to_keep_behind(&ego, &f, params));
        let calm = calm(needed, front.as_ref(), params.cc_decel);
        let calm_since = calm.then(|| g.calm_since.unwrap_or(self.time_steps));
        let calm_s =
            calm_since.map_or(0.0, |at| self.time_steps.saturating_sub(at) as f64 * step_s);
        let timed_out = g.kind == GuardKind::Release && elapsed_s >= limit_s;
        if calm_s >= CALM_S || timed_out {
            tracing::debug!(id = %g.id, elapsed_s, calm_s, needed, "release guard hands over to SUMO's ACC");
            return None;
        }
        tracing::trace!(id = %g.id, elapsed_s, needed, speed = ego.speed, ?front, "release guard");
        Some((self.cruise_command(&ego, front.as_ref()), calm_since))
    }

    /// The car's cruise law for a guarded vehicle at `ego` behind `front`.
    fn cruise_command(&self, ego: &VehicleState, front: Option<&VehicleState>) -> f32 {
        guarded_acc(
            ego,
            front,
            self.cfg.mixed_cav_speed as f32,
            &self.cfg.cav_longitudinal,
        )
    }

    /// SUMO's ACC takes `g`'s vehicle back (if still on the road, the same vehicle); a
    /// released joiner's context subscription is cancelled (and, with the floor on,
    /// replaced by the floor's), the floor's stays.
    fn hand_over(&mut self, g: &Guard) {
        let same = self
            .fleet
            .vehicle(g.slot)
            .is_some_and(|v| v.alive && v.id == g.id);
        if !same {
            return;
        }
        if g.kind == GuardKind::Release {
            watch_surroundings(&mut self.batch, &g.id, self.cfg.context_range, false);
        }
        self.controls.push(Control::Cruise(g.slot));
        if g.kind == GuardKind::Release && self.cfg.mixed_cav_floor {
            self.controls.push(Control::WatchAhead(g.slot));
        }
    }

    /// With the floor on, after a step and before [`World::drive_guards`] (which sends
    /// the first command): a guard for each mixed-lane CAV under SUMO's ACC whose staying
    /// behind the vehicle ahead of it needs more than the floor's onset. A guard that
    /// `drive_guards` then ends hands its vehicle back with a queued `Cruise`, so that
    /// vehicle is looked at again only after the next step, once SUMO's ACC has it.
    pub(super) fn start_floor_guards(&mut self) {
        if !self.cfg.mixed_cav_floor {
            return;
        }
        let joiner = self.join.map(|j| j.joiner);
        let params = &self.cfg.cav_longitudinal;
        let mut taken = Vec::new();
        for (slot, v) in self.fleet.alive() {
            if v.kind != VehicleKind::Cav
                || v.platoon.is_some()
                || Some(slot) == joiner
                || self.guards.iter().any(|g| g.slot == slot)
            {
                continue;
            }
            let Some((ego, Some(front))) = self.guarded_pair(&v.id) else {
                continue;
            };
            if ego.lane != self.cfg.road.mixed_lane {
                continue;
            }
            let needed = decel_to_keep_behind(&ego, &front, params);
            if needed > params.cc_decel {
                tracing::debug!(id = %v.id, ?ego, ?front, needed, "the floor takes over from SUMO's ACC");
                taken.push((slot, v.id.clone()));
            }
        }
        self.floor_takeovers += taken.len() as u64;
        self.guards
            .extend(taken.into_iter().map(|(slot, id)| Guard {
                slot,
                id,
                kind: GuardKind::Floor,
                since: self.time_steps,
                calm_since: None,
                sent: None,
            }));
    }

    /// The guarded vehicle and the nearest vehicle ahead of it on its lane, from its
    /// context subscription's last answer (and, for the floor's, which leaves the ego out,
    /// its own variable subscription's).
    fn guarded_pair(&self, id: &str) -> Option<(VehicleState, Option<VehicleState>)> {
        let results = self.client.step_results();
        let ctx = results.vehicle_context(id)?;
        let state = |id: &str, values: &VarValues| {
            let length = self
                .fleet
                .slot(id)
                .and_then(|s| self.fleet.vehicle(s))?
                .state
                .length;
            let mut st = VehicleState {
                length,
                ..VehicleState::default()
            };
            apply_values(&mut st, values);
            Some(st)
        };
        let ego = ctx
            .objects
            .iter()
            .find(|(other, _)| other == id)
            .map(|(_, values)| values)
            .or_else(|| results.vehicle(id))
            .and_then(|values| state(id, values))?;
        let front = ctx
            .objects
            .iter()
            .filter(|(other, _)| other != id)
            .filter_map(|(other, values)| state(other, values))
            .filter(|s| s.lane == ego.lane && s.position > ego.position)
            .min_by(|a, b| a.position.total_cmp(&b.position));
        Some((ego, front))
    }
}

/// The longest a guard runs, s: the configured time, but never past the release cooldown.
fn guard_limit_s(cfg: &WorldConfig, step_s: f64) -> f64 {
    cfg.release_guard_s
        .min(cfg.selection.release_cooldown_steps as f64 * step_s)
}

/// Whether a guarded step is calm (see the module docs): staying behind `front` needs at
/// most `onset` and `front` is not braking, has stopped, or is not there.
fn calm(needed: f32, front: Option<&VehicleState>, onset: f32) -> bool {
    needed <= onset && front.is_none_or(|f| f.acceleration >= BRAKING_MPS2 || f.speed <= 0.0)
}

/// Queues `command` as the guarded vehicle's fixed acceleration, unless it was sent last.
fn send(batch: &mut crate::traci::Batch, g: &mut Guard, command: f32) {
    if g.sent != Some(command) && command.is_finite() {
        g.sent = Some(command);
        CcSetting::FixedAcceleration(Some(command)).queue(batch, &g.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(speed: f32, acceleration: f32) -> VehicleState {
        VehicleState {
            acceleration,
            ..VehicleState::car(100.0, speed, 0)
        }
    }

    #[test]
    fn a_step_is_calm_only_below_the_onset_behind_a_car_that_does_not_brake() {
        assert!(calm(0.0, None, 1.5));
        assert!(calm(1.5, Some(&car(20.0, 0.0)), 1.5));
        assert!(!calm(1.6, Some(&car(20.0, 0.0)), 1.5));
        // Below the onset, but the car ahead brakes: SUMO's ACC may not cope.
        assert!(!calm(0.5, Some(&car(20.0, -1.0)), 1.5));
        assert!(calm(0.5, Some(&car(20.0, -0.1)), 1.5));
        // A car that has stopped brakes no more.
        assert!(calm(0.5, Some(&car(0.0, -1.0)), 1.5));
        assert!(!calm(f32::NAN, None, 1.5));
    }

    #[test]
    fn a_guard_never_outlasts_the_release_cooldown() {
        let mut cfg = WorldConfig::from_scenario(&crate::scenario::ScenarioConfig::default());
        cfg.release_guard_s = 30.0;
        let cooldown = cfg.selection.release_cooldown_steps as f64 * 0.1;
        assert!((guard_limit_s(&cfg, 0.1) - cooldown).abs() < 1e-9);
        cfg.release_guard_s = 3.0;
        assert_eq!(guard_limit_s(&cfg, 0.1), 3.0);
    }
}
