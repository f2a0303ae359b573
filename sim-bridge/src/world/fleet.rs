//! The world's bookkeeping, free of SUMO: every vehicle's last known state, the platoons
//! and the control changes that platoon maintenance implies.
//!
//! Vehicles live in slots (dense `u32` indices reused after a vehicle leaves), so the
//! per-step code works with integers and touches the id map only for departures, arrivals
//! and subscription results.
//!
//! Slot identity: a [`Control`] names vehicles by slot, so a slot must not change hands
//! while a control naming it may still be queued. A slot freed by [`Fleet::remove`] is
//! therefore only *released*; it becomes reusable when the owner of the control queue
//! calls [`Fleet::recycle_released`] after sending every queued control. Without this, a
//! departure in the same step (or coarse window) as an arrival took the freed slot, and
//! the controls queued for the vehicle that left (say `Control::Leader` for a member
//! promoted just before it left too) reached the newcomer, an HDV among them. Every operation that changes who follows whom returns the
//! [`Control`] changes the simulator must apply, in order; the SUMO side turns them into
//! CC parameters.

use std::collections::HashMap;

use controller::VehicleState;

/// A vehicle's slot index.
pub type Slot = u32;

/// A platoon's id, unique over the life of a world (never reused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PlatoonId(pub u32);

/// What kind of vehicle a slot holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleKind {
    /// Human-driven (IDM); never controlled by the world.
    Hdv,
    /// Connected automated vehicle (CC model).
    Cav,
}

/// One vehicle as the world knows it.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// SUMO id.
    pub id: String,
    /// HDV or CAV.
    pub kind: VehicleKind,
    /// Last state from the subscriptions (position = front bumper along the road).
    pub state: VehicleState,
    /// The platoon it belongs to (platoon-lane CAVs, and the joiner once it joined).
    pub platoon: Option<PlatoonId>,
    /// False once it left the network (the slot is free for reuse).
    pub alive: bool,
    /// Simulation step of the last state update; only vehicles updated in the fleet's
    /// current snapshot are visible to selection and perception.
    pub stamp: Option<u64>,
    /// Simulation step at which the world registered its departure (and queued its
    /// controller).
    pub departed: u64,
    /// Simulation step at which a join attempt of this vehicle last ended with it released
    /// back to cruising (the selection's cool-down counts from here).
    pub released_at: Option<u64>,
}

/// A platoon on the platoon lane: members front to back, `members[0]` is the leader.
#[derive(Debug, Clone, PartialEq)]
pub struct Platoon {
    /// Unique over the world's life.
    pub id: PlatoonId,
    /// Members, leader first, tail last; never empty while the platoon exists.
    pub members: Vec<Slot>,
    /// A join (or split) is under way: not available to another joiner.
    pub busy: bool,
    /// Members still to depart (platoons are inserted member by member).
    pub still_departing: u8,
    /// The scenario's platoon number `k` of `platoon<k>.<i>`, if inserted by the scenario.
    pub origin: Option<u32>,
}

impl Platoon {
    /// The first member (on cruise control); `None` once the last member left.
    pub fn leader(&self) -> Option<Slot> {
        self.members.first().copied()
    }

    /// The tail (last member).
    pub fn tail(&self) -> Option<Slot> {
        self.members.last().copied()
    }
}

/// A change of a CAV's controller that the simulator must apply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    /// Lead a platoon: ACC at the platoon speed, no auto-feed.
    Leader(Slot),
    /// Platoon member: CACC behind `front`, fed by `leader` and `front`.
    Member {
        /// The member's slot.
        vehicle: Slot,
        /// Its platoon leader.
        leader: Slot,
        /// The vehicle directly ahead of it in the platoon.
        front: Slot,
    },
    /// Mixed-lane cruising: ACC at the mixed-lane speed, fixed acceleration released.
    Cruise(Slot),
    /// The joiner under agent control: impose this acceleration, m/s².
    FixedAcceleration(Slot, f32),
    /// The joiner: change to the platoon lane now, SUMO's safety checks off.
    ChangeToPlatoonLane(Slot),
    /// A CAV that just departed: no lane changes of its own (lane-change mode 0).
    NoLaneChanges(Slot),
    /// A mixed-lane CAV that just departed: its `minGap` back to the driving value (it
    /// was inserted with the larger insertion gap, see `scenario`).
    DrivingMinGap(Slot),
    /// A mixed-lane CAV that just departed as the insertion stand-in type: the CC type
    /// it drives as (see `scenario` on insertion). Sent before its CC settings, which
    /// SUMO ignores on another model.
    CcType(Slot),
    /// A mixed-lane CAV under SUMO's ACC, with the floor on: watch the vehicle ahead of it
    /// (see `world::guard`). Queued where it has no context subscription (at departure,
    /// or right after the one it had was cancelled).
    WatchAhead(Slot),
}

/// Vehicles and platoons.
#[derive(Debug, Default)]
pub struct Fleet {
    vehicles: Vec<Vehicle>,
    free: Vec<Slot>,
    /// Slots of vehicles that left since the last [`Fleet::recycle_released`].
    released: Vec<Slot>,
    by_id: HashMap<String, Slot>,
    /// Ordered by id (creation order), so iteration is deterministic.
    platoons: Vec<Platoon>,
    next_platoon: u32,
    snapshot: u64,
}

impl Fleet {
    /// An empty fleet.
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Registers a departed vehicle and returns its slot (the existing one if known).
    pub(crate) fn insert(&mut self, id: &str, kind: VehicleKind, length: f32, step: u64) -> Slot {
        if let Some(&slot) = self.by_id.get(id) {
            return slot;
        }
        let vehicle = Vehicle {
            id: id.to_owned(),
            kind,
            state: VehicleState {
                length,
                ..VehicleState::default()
            },
            platoon: None,
            alive: true,
            stamp: None,
            departed: step,
            released_at: None,
        };
        let slot = match self.free.pop() {
            Some(slot) => {
                if let Some(v) = self.vehicles.get_mut(slot as usize) {
                    *v = vehicle;
                }
                slot
            }
            None => {
                self.vehicles.push(vehicle);
                (self.vehicles.len() - 1) as Slot
            }
        };
        self.by_id.insert(id.to_owned(), slot);
        slot
    }

    /// The slot of a live vehicle.
    pub fn slot(&self, id: &str) -> Option<Slot> {
        self.by_id.get(id).copied()
    }

    /// A vehicle by slot (live or not).
    pub fn vehicle(&self, slot: Slot) -> Option<&Vehicle> {
        self.vehicles.get(slot as usize)
    }

    /// Mutable access to a vehicle by slot.
    pub(crate) fn vehicle_mut(&mut self, slot: Slot) -> Option<&mut Vehicle> {
        self.vehicles.get_mut(slot as usize)
    }

    /// A live vehicle's state, when it is part of the current snapshot.
    pub fn state(&self, slot: Slot) -> Option<&VehicleState> {
        self.vehicle(slot)
            .filter(|v| v.alive && v.stamp == Some(self.snapshot))
            .map(|v| &v.state)
    }

    /// The step whose states are current (see [`Vehicle::stamp`]).
    pub fn snapshot(&self) -> u64 {
        self.snapshot
    }

    /// Makes the states stamped `stamp` the current ones.
    pub(crate) fn set_snapshot(&mut self, stamp: u64) {
        self.snapshot = stamp;
    }

    /// All live vehicles, whether or not their state is current, in slot order.
    pub fn alive(&self) -> impl Iterator<Item = (Slot, &Vehicle)> {
        self.vehicles
            .iter()
            .enumerate()
            .filter(|(_, v)| v.alive)
            .map(|(i, v)| (i as Slot, v))
    }

    /// Live vehicles in the current snapshot, with their slots, in slot order.
    pub fn in_snapshot(&self) -> impl Iterator<Item = (Slot, &Vehicle)> {
        let snapshot = self.snapshot;
        self.vehicles
            .iter()
            .enumerate()
            .filter(move |(_, v)| v.alive && v.stamp == Some(snapshot))
            .map(|(i, v)| (i as Slot, v))
    }

    /// Number of live vehicles.
    pub fn live_count(&self) -> usize {
        self.by_id.len()
    }

    /// The platoons, in creation order.
    pub fn platoons(&self) -> &[Platoon] {
        &self.platoons
    }

    /// A platoon by id.
    pub fn platoon(&self, id: PlatoonId) -> Option<&Platoon> {
        self.platoons
            .binary_search_by_key(&id, |p| p.id)
            .ok()
            .and_then(|i| self.platoons.get(i))
    }

    fn platoon_mut(&mut self, id: PlatoonId) -> Option<&mut Platoon> {
        match self.platoons.binary_search_by_key(&id, |p| p.id) {
            Ok(i) => self.platoons.get_mut(i),
            Err(_) => None,
        }
    }

    /// Marks a platoon as busy (a join under way) or free again.
    pub(crate) fn set_busy(&mut self, id: PlatoonId, busy: bool) {
        if let Some(p) = self.platoon_mut(id) {
            p.busy = busy;
        }
    }

    /// Starts a new platoon led by `leader`.
    pub(crate) fn new_platoon(
        &mut self,
        leader: Slot,
        origin: Option<u32>,
        still_departing: u8,
        controls: &mut Vec<Control>,
    ) -> PlatoonId {
        let id = PlatoonId(self.next_platoon);
        self.next_platoon += 1;
        self.platoons.push(Platoon {
            id,
            members: vec![leader],
            busy: false,
            still_departing,
            origin,
        });
        if let Some(v) = self.vehicle_mut(leader) {
            v.platoon = Some(id);
        }
        controls.push(Control::Leader(leader));
        id
    }

    /// The platoon inserted by the scenario as `platoon<origin>.*`.
    pub fn platoon_by_origin(&self, origin: u32) -> Option<PlatoonId> {
        self.platoons
            .iter()
            .find(|p| p.origin == Some(origin))
            .map(|p| p.id)
    }

    /// Appends `vehicle` as the new tail of `platoon` (CACC behind the old tail).
    /// Returns false (and changes nothing) when the platoon does not exist.
    pub(crate) fn append(
        &mut self,
        platoon: PlatoonId,
        vehicle: Slot,
        controls: &mut Vec<Control>,
    ) -> bool {
        let Some(p) = self.platoon_mut(platoon) else {
            return false;
        };
        let (Some(leader), Some(front)) = (p.leader(), p.tail()) else {
            return false;
        };
        p.members.push(vehicle);
        if let Some(v) = self.vehicle_mut(vehicle) {
            v.platoon = Some(platoon);
        }
        controls.push(Control::Member {
            vehicle,
            leader,
            front,
        });
        true
    }

    /// Records that one more scenario member of `platoon` has departed.
    pub(crate) fn member_departed(&mut self, platoon: PlatoonId) {
        if let Some(p) = self.platoon_mut(platoon) {
            p.still_departing = p.still_departing.saturating_sub(1);
        }
    }

    /// Takes `vehicle` out of its platoon, repairing the platoon: a new leader when the
    /// leader left, a new front for the member behind a member that left; the platoon
    /// disappears with its last member.
    pub(crate) fn leave_platoon(&mut self, vehicle: Slot, controls: &mut Vec<Control>) {
        let Some(pid) = self.vehicle(vehicle).and_then(|v| v.platoon) else {
            return;
        };
        if let Some(v) = self.vehicle_mut(vehicle) {
            v.platoon = None;
        }
        let Ok(index) = self.platoons.binary_search_by_key(&pid, |p| p.id) else {
            return;
        };
        let Some(p) = self.platoons.get_mut(index) else {
            return;
        };
        let Some(pos) = p.members.iter().position(|&m| m == vehicle) else {
            return;
        };
        p.members.remove(pos);
        if p.members.is_empty() {
            self.platoons.remove(index);
            return;
        }
        if pos == 0 {
            // New leader; every member's feed names the leader, so all are re-fed.
            push_platoon_controls(&p.members, controls);
        } else if let (Some(&behind), Some(&leader)) = (p.members.get(pos), p.members.first()) {
            if let Some(&front) = p.members.get(pos - 1) {
                controls.push(Control::Member {
                    vehicle: behind,
                    leader,
                    front,
                });
            }
        }
    }

    /// Splits `platoon` so that its members from index `at` on form a new platoon (led by
    /// the member at `at`). Returns the new platoon's id, `None` when `at` is 0 or past the
    /// tail.
    pub(crate) fn split(
        &mut self,
        platoon: PlatoonId,
        at: usize,
        controls: &mut Vec<Control>,
    ) -> Option<PlatoonId> {
        let p = self.platoon_mut(platoon)?;
        if at == 0 || at >= p.members.len() {
            return None;
        }
        let rear = p.members.split_off(at);
        let id = PlatoonId(self.next_platoon);
        self.next_platoon += 1;
        for &m in &rear {
            if let Some(v) = self.vehicle_mut(m) {
                v.platoon = Some(id);
            }
        }
        push_platoon_controls(&rear, controls);
        self.platoons.push(Platoon {
            id,
            members: rear,
            busy: false,
            still_departing: 0,
            origin: None,
        });
        Some(id)
    }

    /// Forgets a vehicle that left the network (arrival or collision removal): it leaves
    /// its platoon (see [`Fleet::leave_platoon`]) and its slot is released, reusable after
    /// the next [`Fleet::recycle_released`] (see the module docs on slot identity).
    pub(crate) fn remove(&mut self, id: &str, controls: &mut Vec<Control>) -> Option<Slot> {
        let slot = self.by_id.remove(id)?;
        self.leave_platoon(slot, controls);
        if let Some(v) = self.vehicle_mut(slot) {
            v.alive = false;
        }
        self.released.push(slot);
        Some(slot)
    }

    /// Makes the slots released since the last call reusable. Call it only when no queued
    /// control can name them any more (right after the control queue was sent).
    pub(crate) fn recycle_released(&mut self) {
        self.free.append(&mut self.released);
    }
}

/// Controls that make `members` a platoon: the first leads, the others follow in order.
fn push_platoon_controls(members: &[Slot], controls: &mut Vec<Control>) {
    let Some(&leader) = members.first() else {
        return;
    };
    controls.push(Control::Leader(leader));
    for pair in members.windows(2) {
        if let [front, vehicle] = *pair {
            controls.push(Control::Member {
                vehicle,
                leader,
                front,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fleet_with_platoon(n: usize) -> (Fleet, PlatoonId, Vec<Slot>) {
        let mut fleet = Fleet::new();
        let mut controls = Vec::new();
        let slots: Vec<Slot> = (0..n)
            .map(|i| fleet.insert(&format!("platoon0.{i}"), VehicleKind::Cav, 4.0, 0))
            .collect();
        let pid = fleet.new_platoon(slots[0], Some(0), 0, &mut controls);
        for &s in &slots[1..] {
            assert!(fleet.append(pid, s, &mut controls));
        }
        (fleet, pid, slots)
    }

    #[test]
    fn append_feeds_leader_and_old_tail() {
        let mut fleet = Fleet::new();
        let mut c = Vec::new();
        let a = fleet.insert("a", VehicleKind::Cav, 4.0, 0);
        let b = fleet.insert("b", VehicleKind::Cav, 4.0, 0);
        let j = fleet.insert("j", VehicleKind::Cav, 4.0, 0);
        let p = fleet.new_platoon(a, None, 0, &mut c);
        fleet.append(p, b, &mut c);
        fleet.append(p, j, &mut c);
        assert_eq!(
            c,
            vec![
                Control::Leader(a),
                Control::Member {
                    vehicle: b,
                    leader: a,
                    front: a
                },
                Control::Member {
                    vehicle: j,
                    leader: a,
                    front: b
                },
            ]
        );
        assert_eq!(fleet.platoon(p).unwrap().members, vec![a, b, j]);
        assert_eq!(fleet.vehicle(j).unwrap().platoon, Some(p));
    }

    #[test]
    fn leader_leaving_promotes_the_second_and_refeeds_all() {
        let (mut fleet, pid, s) = fleet_with_platoon(4);
        let mut c = Vec::new();
        assert_eq!(fleet.remove("platoon0.0", &mut c), Some(s[0]));
        assert_eq!(
            c,
            vec![
                Control::Leader(s[1]),
                Control::Member {
                    vehicle: s[2],
                    leader: s[1],
                    front: s[1]
                },
                Control::Member {
                    vehicle: s[3],
                    leader: s[1],
                    front: s[2]
                },
            ]
        );
        assert_eq!(fleet.platoon(pid).unwrap().members, vec![s[1], s[2], s[3]]);
        assert_eq!(fleet.slot("platoon0.0"), None);
        assert_eq!(fleet.live_count(), 3);
    }

    #[test]
    fn middle_member_leaving_refeeds_the_one_behind() {
        let (mut fleet, _, s) = fleet_with_platoon(4);
        let mut c = Vec::new();
        fleet.remove("platoon0.2", &mut c);
        assert_eq!(
            c,
            vec![Control::Member {
                vehicle: s[3],
                leader: s[0],
                front: s[1]
            }]
        );
        c.clear();
        fleet.remove("platoon0.3", &mut c);
        assert!(c.is_empty(), "the tail leaving changes nobody's controller");
    }

    #[test]
    fn last_member_leaving_dissolves_the_platoon_and_slots_are_reused() {
        let (mut fleet, pid, s) = fleet_with_platoon(1);
        let mut c = Vec::new();
        fleet.remove("platoon0.0", &mut c);
        assert!(fleet.platoon(pid).is_none());
        assert!(fleet.platoons().is_empty());
        fleet.recycle_released();
        let again = fleet.insert("x", VehicleKind::Hdv, 4.0, 0);
        assert_eq!(again, s[0]);
        assert!(fleet.vehicle(again).unwrap().alive);
        assert_eq!(fleet.vehicle(again).unwrap().platoon, None);
    }

    #[test]
    fn a_freed_slot_is_not_reused_before_the_controls_naming_it_are_sent() {
        // The leader and then the promoted second member leave in one window; an HDV
        // departs in the same window.
        let (mut fleet, _, s) = fleet_with_platoon(3);
        let mut c = Vec::new();
        fleet.remove("platoon0.0", &mut c);
        assert!(c.contains(&Control::Leader(s[1])));
        fleet.remove("platoon0.1", &mut c);
        let hdv = fleet.insert("hdv.7", VehicleKind::Hdv, 4.0, 1);
        assert!(
            !s.contains(&hdv),
            "the newcomer must not take a slot a queued control names: {c:?}"
        );
        // After the queue is sent the slots are reused.
        c.clear();
        fleet.recycle_released();
        let next = fleet.insert("hdv.8", VehicleKind::Hdv, 4.0, 2);
        assert!(next == s[0] || next == s[1]);
    }

    #[test]
    fn split_makes_the_rear_a_platoon() {
        let (mut fleet, pid, s) = fleet_with_platoon(5);
        let mut c = Vec::new();
        let rear = fleet.split(pid, 3, &mut c).unwrap();
        assert_eq!(fleet.platoon(pid).unwrap().members, vec![s[0], s[1], s[2]]);
        assert_eq!(fleet.platoon(rear).unwrap().members, vec![s[3], s[4]]);
        assert_eq!(fleet.vehicle(s[4]).unwrap().platoon, Some(rear));
        assert_eq!(
            c,
            vec![
                Control::Leader(s[3]),
                Control::Member {
                    vehicle: s[4],
                    leader: s[3],
                    front: s[3]
                },
            ]
        );
        assert_eq!(fleet.split(pid, 0, &mut c), None);
        assert_eq!(fleet.split(pid, 3, &mut c), None);
    }
}
