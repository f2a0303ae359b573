//! What the world sets up for a vehicle: its controller when it enters the road, and
//! each queued [`Control`] as the TraCI commands (CC settings, lane-change mode, min gap,
//! lane change) SUMO needs.

use std::collections::HashMap;

use super::cc::{ActiveController, CcSetting};
use super::{watch_ahead, Control, Fleet, Slot, VehicleKind, WorldConfig};
use crate::scenario::{PlatoonMemberId, HDV_FLOW_ID, MIXED_CAV_TYPE};
use crate::traci::Batch;

/// Registers a vehicle that entered the network and queues its controller (see the
/// module docs on platoons).
pub(super) fn on_departure(
    fleet: &mut Fleet,
    controls: &mut Vec<Control>,
    planned_sizes: &HashMap<u32, u8>,
    cfg: &WorldConfig,
    id: &str,
    step: u64,
) {
    let is_hdv = id
        .strip_prefix(HDV_FLOW_ID)
        .is_some_and(|rest| rest.starts_with('.'));
    let kind = if is_hdv {
        VehicleKind::Hdv
    } else {
        VehicleKind::Cav
    };
    let length = match kind {
        VehicleKind::Hdv => cfg.hdv_length,
        VehicleKind::Cav => cfg.cav_length,
    };
    let slot = fleet.insert(id, kind, length, step);
    if kind == VehicleKind::Hdv {
        return;
    }
    controls.push(Control::NoLaneChanges(slot));
    match PlatoonMemberId::from_vehicle_id(id) {
        Some(ps) => {
            let existing = fleet
                .platoon_by_origin(ps.platoon)
                .filter(|&p| fleet.platoon(p).is_some_and(|p| p.still_departing > 0));
            match existing {
                Some(p) => {
                    fleet.append(p, slot, controls);
                    fleet.member_departed(p);
                }
                None => {
                    let size = planned_sizes.get(&ps.platoon).copied().unwrap_or(1);
                    let rest = size.saturating_sub(ps.position).saturating_sub(1);
                    fleet.new_platoon(slot, Some(ps.platoon), rest, controls);
                }
            }
        }
        None => {
            controls.push(if cfg.mixed_cav_stand_in {
                Control::CcType(slot)
            } else {
                Control::DrivingMinGap(slot)
            });
            controls.push(Control::Cruise(slot));
            if cfg.mixed_cav_floor {
                controls.push(Control::WatchAhead(slot));
            }
        }
    }
}

pub(super) fn queue_control(batch: &mut Batch, fleet: &Fleet, cfg: &WorldConfig, control: Control) {
    let id = |slot: Slot| {
        fleet
            .vehicle(slot)
            .filter(|v| v.alive)
            .map(|v| v.id.as_str())
    };
    match control {
        Control::Leader(s) => {
            if let Some(v) = id(s) {
                for setting in [
                    CcSetting::AutoFeed(None),
                    CcSetting::FixedAcceleration(None),
                    CcSetting::DesiredSpeed(cfg.platoon_speed),
                    CcSetting::Controller(ActiveController::Acc),
                ] {
                    setting.queue(batch, v);
                }
            }
        }
        Control::Member {
            vehicle,
            leader,
            front,
        } => {
            if let (Some(v), Some(l), Some(f)) = (id(vehicle), id(leader), id(front)) {
                for setting in [
                    CcSetting::FixedAcceleration(None),
                    CcSetting::AutoFeed(Some((l, f))),
                    CcSetting::CaccSpacing(cfg.cacc_spacing),
                    CcSetting::DesiredSpeed(cfg.member_desired_speed),
                    CcSetting::Controller(ActiveController::Cacc),
                ] {
                    setting.queue(batch, v);
                }
            }
        }
        Control::Cruise(s) => {
            if let Some(v) = id(s) {
                for setting in [
                    CcSetting::FixedAcceleration(None),
                    CcSetting::DesiredSpeed(cfg.mixed_cav_speed),
                    CcSetting::Controller(ActiveController::Acc),
                ] {
                    setting.queue(batch, v);
                }
            }
        }
        Control::FixedAcceleration(s, a) => {
            if let Some(v) = id(s) {
                CcSetting::FixedAcceleration(Some(a)).queue(batch, v);
            }
        }
        Control::NoLaneChanges(s) => {
            if let Some(v) = id(s) {
                batch.set_lane_change_mode(v, 0);
            }
        }
        Control::DrivingMinGap(s) => {
            if let Some(v) = id(s) {
                batch.set_min_gap(v, cfg.cav_min_gap);
            }
        }
        Control::CcType(s) => {
            if let Some(v) = id(s) {
                batch.set_type(v, MIXED_CAV_TYPE);
            }
        }
        Control::WatchAhead(s) => {
            if let Some(v) = id(s) {
                watch_ahead(batch, v);
            }
        }
        Control::ChangeToPlatoonLane(s) => {
            if let Some(v) = id(s) {
                // u8 -> i8: lane indices are tiny; an absurd index simply fails in SUMO.
                let lane = i8::try_from(cfg.road.platoon_lane).unwrap_or(i8::MAX);
                batch.change_lane(v, lane, cfg.lane_change_duration);
            }
        }
    }
}
