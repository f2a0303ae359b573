//! Data the controller holds between ticks, with the time it was stamped, and how fresh
//! it is at a tick.

use crate::messages::{MessageError, Millis, PlatoonInfo};
use crate::perception::VehicleState;
use crate::roles::Beacon;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stamped<T> {
    pub(super) time_ms: Millis,
    pub(super) value: T,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct V2vEntry {
    pub(super) vehicle_id: u32,
    pub(super) time_ms: Millis,
    pub(super) state: VehicleState,
    pub(super) platoon: PlatoonInfo,
}

impl V2vEntry {
    /// What the beacon said, without when.
    pub(super) const fn beacon(&self) -> Beacon {
        Beacon {
            id: self.vehicle_id,
            state: self.state,
            platoon: self.platoon,
        }
    }
}

/// Freshness of one piece of data at a tick.
pub(super) enum Freshness<T> {
    Fresh(T),
    Stale(T),
    Unknown,
}

/// Keeps the newer of the held and the new datum.
pub(super) fn store_latest<T>(
    slot: &mut Option<Stamped<T>>,
    time_ms: Millis,
    value: T,
) -> Result<(), MessageError> {
    if let Some(held) = slot {
        if time_ms < held.time_ms {
            return Err(MessageError::Outdated);
        }
    }
    *slot = Some(Stamped { time_ms, value });
    Ok(())
}
