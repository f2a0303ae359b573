//! The release guard ([`WorldConfig::release_guard_s`]): a joiner released on the mixed
//! lane is driven by the car's own cruise law, SUMO's ACC with a collision-avoidance floor
//! ([`controller::longitudinal::guarded_acc`]), until SUMO's ACC alone can be trusted with
//! it, and only then handed back to SUMO's ACC.
//!
//! Why: SUMO's ACC (Plexe's) has no collision avoidance. A join given up close behind a
//! vehicle braking into a queue leaves the ex-joiner in a state from which that ACC brakes
//! far less than it takes to stop, and SUMO's collision output shows it running into the
//! queue seconds later. The car itself would go on under its own controller, whose cruise
//! law has the floor; the guard makes the simulated ex-joiner do the same.
//!
//! Contract:
//! - One vehicle at a time: a new release ends the guard of the previous one (SUMO's ACC
//!   takes it back at once).
//! - Each simulation step the guard reads the vehicle's context subscription (the one it
//!   had as the joiner, kept on), takes the nearest vehicle ahead on its lane, and sends
//!   the law's command as a fixed acceleration; no coarse windows while it runs.
//! - It ends, and SUMO's ACC takes over, once staying behind the vehicle ahead has not
//!   needed more than CC's comfortable deceleration (the floor's onset) for
//!   [`CALM_S`], or after [`WorldConfig::release_guard_s`] at most (never beyond the
//!   release cooldown, so a guarded vehicle is never chosen as a joiner); it simply ends
//!   when the vehicle leaves the road.
//! - The guard's context results are read on their own and never enter the fleet's
//!   snapshot, so the next joiner's perception is what it would be without the guard.

use controller::longitudinal::{decel_to_keep_behind, guarded_acc};
use controller::perception::VehicleState;

use super::cc::CcSetting;
use super::select::nearest_on_lane;
use super::{watch_surroundings, Control, Slot, World};
use crate::traci::ids::vehicle as var;
use crate::traci::VarValues;

/// How long the floor must have stayed off before SUMO's ACC takes the vehicle back, s.
pub const CALM_S: f64 = 1.0;

/// A released joiner under the guard.
#[derive(Debug, Clone)]
pub(super) struct ReleaseGuard {
    slot: Slot,
    id: String,
    /// The step the guard began.
    since: u64,
    /// The first step of the current run of steps without the floor's need.
    calm_since: Option<u64>,
    /// The fixed acceleration last sent.
    sent: Option<f32>,
}

impl World {
    /// Whether a release guard runs (no coarse windows then).
    pub(super) fn release_guard_active(&self) -> bool {
        self.guard.is_some()
    }

    /// The released joiner the guard drives now, if any.
    pub fn guarded(&self) -> Option<Slot> {
        self.guard.as_ref().map(|g| g.slot)
    }

    /// Puts the just released `slot` under the guard (when the configuration asks for
    /// one) and returns true, or returns false: the caller hands it to SUMO's ACC.
    pub(super) fn start_release_guard(&mut self, slot: Slot) -> bool {
        if self.cfg.release_guard_s <= 0.0 {
            return false;
        }
        self.end_release_guard();
        let Some(v) = self.fleet.vehicle(slot).filter(|v| v.alive) else {
            return false;
        };
        // The joiner's context subscription stays on: the caller does not cancel it.
        let id = v.id.clone();
        self.guard = Some(ReleaseGuard {
            slot,
            id,
            since: self.time_steps,
            calm_since: None,
            sent: None,
        });
        // The fleet's snapshot is the joiner's surroundings at the last step: the first
        // command goes with the next step, not one step late.
        if let Some(ego) = self.fleet.state(slot).copied() {
            let front = nearest_on_lane(&self.fleet, ego.lane, ego.position, true, &[slot]);
            tracing::debug!(?ego, front = ?front.map(|(_, f)| f), "release guard starts");
            self.send_guarded_command(&ego, front.map(|(_, f)| f).as_ref());
        }
        true
    }

    /// Ends the guard: SUMO's ACC takes the vehicle (if still on the road) and its context
    /// subscription is cancelled.
    pub(super) fn end_release_guard(&mut self) {
        let Some(g) = self.guard.take() else {
            return;
        };
        let alive = self
            .fleet
            .vehicle(g.slot)
            .is_some_and(|v| v.alive && v.id == g.id);
        if !alive {
            return;
        }
        watch_surroundings(&mut self.batch, &g.id, self.cfg.context_range, false);
        self.controls.push(Control::Cruise(g.slot));
    }

    /// After a step: the guarded vehicle's next command, or the end of the guard.
    pub(super) fn drive_release_guard(&mut self) {
        let Some(g) = self.guard.as_ref() else {
            return;
        };
        let step_s = self.scenario.config().step_length_s;
        let limit_s = self
            .cfg
            .release_guard_s
            .min(self.cfg.selection.release_cooldown_steps as f64 * step_s);
        let elapsed_s = self.time_steps.saturating_sub(g.since) as f64 * step_s;
        let Some((ego, front)) = self.guarded_pair(&g.id) else {
            tracing::debug!(id = %g.id, elapsed_s, "release guard: the vehicle is not reported");
            // Gone (arrived, removed after a collision): nothing to drive; not reported
            // (no step yet): SUMO's ACC rather than an acceleration held unwatched.
            self.end_release_guard();
            return;
        };
        let params = &self.cfg.cav_longitudinal;
        let needed = front.map_or(0.0, |f| decel_to_keep_behind(&ego, &f, params));
        let calm_since = if needed > params.cc_decel {
            None
        } else {
            Some(g.calm_since.unwrap_or(self.time_steps))
        };
        let calm_s =
            calm_since.map_or(0.0, |at| self.time_steps.saturating_sub(at) as f64 * step_s);
        if calm_s >= CALM_S || elapsed_s >= limit_s {
            tracing::debug!(id = %g.id, elapsed_s, calm_s, "release guard hands over to SUMO's ACC");
            self.end_release_guard();
            return;
        }
        tracing::trace!(id = %g.id, elapsed_s, needed, speed = ego.speed, front = ?front, "release guard");
        if let Some(g) = self.guard.as_mut() {
            g.calm_since = calm_since;
        }
        self.send_guarded_command(&ego, front.as_ref());
    }

    /// Queues the car's cruise law for the guarded vehicle at `ego` behind `front`.
    fn send_guarded_command(&mut self, ego: &VehicleState, front: Option<&VehicleState>) {
        let params = &self.cfg.cav_longitudinal;
        let command = guarded_acc(ego, front, self.cfg.mixed_cav_speed as f32, params);
        let Some(g) = self.guard.as_mut() else {
            return;
        };
        if g.sent != Some(command) && command.is_finite() {
            g.sent = Some(command);
            CcSetting::FixedAcceleration(Some(command)).queue(&mut self.batch, &g.id);
        }
    }

    /// The guarded vehicle and the nearest vehicle ahead of it on its lane, from its
    /// context subscription's last answer.
    fn guarded_pair(&self, id: &str) -> Option<(VehicleState, Option<VehicleState>)> {
        let ctx = self.client.step_results().vehicle_context(id)?;
        let state = |id: &str, values: &VarValues| {
            let length = self
                .fleet
                .slot(id)
                .and_then(|s| self.fleet.vehicle(s))?
                .state
                .length;
            Some(VehicleState {
                position: values.f64(var::LANE_POSITION)? as f32,
                speed: values.f64(var::SPEED)? as f32,
                acceleration: values.f64(var::ACCELERATION)? as f32,
                length,
                lane: u8::try_from(values.i32(var::LANE_INDEX)?).ok()?,
            })
        };
        let ego = ctx
            .objects
            .iter()
            .find(|(other, _)| other == id)
            .and_then(|(other, values)| state(other, values))?;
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
