//! Role assignment (docs/MDP.md, Roles and the observation): which of the vehicles a joiner
//! knows is its `pm`, `fm`, `pp`, `fp`, `target`, `lt` and `lf`. The one definition: the controller
//! assigns the platoon roles from its V2V table with it, the simulator's world its whole
//! perception, and the software-in-the-loop driver decides with it which objects the
//! car's sensors report.
//!
//! Contract:
//! - `pm`/`pp`: the nearest vehicle strictly ahead of the joiner's front bumper on the
//!   mixed/platoon lane; `fm`/`fp`: the nearest at or behind it (a vehicle level with the
//!   joiner is behind). Only vehicles within `range` (head distance) count, so a sensor
//!   range or the communication radius is a parameter, not a second algorithm.
//! - `target`: the member of the target platoon whose beacon says it is last
//!   (`index + 1 == size`); `lt`: the member with `index` 0.
//! - `lf`: the nearest leader (`index` 0) of another platoon on the platoon lane strictly
//!   behind the target.
//! - Ties (two vehicles at the same position) go to the one met first.
//!
//! Pure, allocation-free and panic-free: it runs in the car.

use crate::messages::{Message, Millis, PlatoonInfo, SensorRole};
use crate::perception::{RoadConfig, VehicleState};

/// The joiner's four lane neighbours.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Neighbours {
    /// `pm`: ahead on the mixed lane.
    pub predecessor_mixed: Option<VehicleState>,
    /// `fm`: at or behind on the mixed lane.
    pub follower_mixed: Option<VehicleState>,
    /// `pp`: ahead on the platoon lane.
    pub predecessor_platoon: Option<VehicleState>,
    /// `fp`: at or behind on the platoon lane.
    pub follower_platoon: Option<VehicleState>,
}

impl Neighbours {
    /// What the car's sensors report of them at `time_ms`: one `Sensor` message per role,
    /// in [`SensorRole::ALL`] order (`None` where a sensor sees nothing).
    pub fn sensor_messages(&self, time_ms: Millis) -> [Message; 4] {
        SensorRole::ALL.map(|role| Message::Sensor {
            time_ms,
            role,
            state: match role {
                SensorRole::PredecessorMixed => self.predecessor_mixed,
                SensorRole::FollowerMixed => self.follower_mixed,
                SensorRole::PredecessorPlatoon => self.predecessor_platoon,
                SensorRole::FollowerPlatoon => self.follower_platoon,
            },
        })
    }
}

/// The nearest vehicles around `ego` on both lanes among `others` (which must not hold
/// the joiner itself), within `range` m head distance (`f32::INFINITY`: no limit).
pub fn neighbours<I>(ego: &VehicleState, others: I, road: &RoadConfig, range: f32) -> Neighbours
where
    I: IntoIterator<Item = VehicleState>,
{
    let mut n = Neighbours::default();
    let x = ego.position;
    for v in others {
        let d = v.position - x;
        // A NaN distance is out of every range.
        let within = libm::fabsf(d) <= range;
        if !within {
            continue;
        }
        let slot = match (
            v.lane == road.mixed_lane,
            v.lane == road.platoon_lane,
            d > 0.0,
        ) {
            (true, _, true) => &mut n.predecessor_mixed,
            (true, _, false) => &mut n.follower_mixed,
            (_, true, true) => &mut n.predecessor_platoon,
            (_, true, false) => &mut n.follower_platoon,
            _ => continue,
        };
        let closer = slot.is_none_or(|b| libm::fabsf(v.position - x) < libm::fabsf(b.position - x));
        if closer {
            *slot = Some(v);
        }
    }
    n
}

/// What one V2V beacon says: who, where, and its place in its platoon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beacon {
    /// The sender's id.
    pub id: u32,
    /// Its state.
    pub state: VehicleState,
    /// Its platoon and place there.
    pub platoon: PlatoonInfo,
}

/// The beacons that hold the platoon roles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlatoonRoles {
    /// `target`: the target platoon's last member.
    pub target: Option<Beacon>,
    /// `lt`: the target platoon's leader.
    pub target_leader: Option<Beacon>,
    /// `lf`: the leader of the platoon behind the target.
    pub following_leader: Option<Beacon>,
}

/// The platoon roles among `beacons` for a join of platoon `target_platoon`. `lf` needs
/// the target; without one it is `None` too.
pub fn platoon_roles<I>(target_platoon: u32, beacons: I, platoon_lane: u8) -> PlatoonRoles
where
    I: IntoIterator<Item = Beacon> + Clone,
{
    let mut roles = PlatoonRoles::default();
    for b in beacons.clone() {
        if b.platoon.platoon_id != target_platoon {
            continue;
        }
        if roles.target.is_none() && b.platoon.index.saturating_add(1) == b.platoon.size {
            roles.target = Some(b);
        }
        if roles.target_leader.is_none() && b.platoon.index == 0 {
            roles.target_leader = Some(b);
        }
    }
    let Some(target) = roles.target else {
        return roles;
    };
    for b in beacons {
        let candidate = b.platoon.platoon_id != target_platoon
            && b.platoon.index == 0
            && b.state.lane == platoon_lane
            && b.state.position < target.state.position;
        let nearer = roles
            .following_leader
            .is_none_or(|f| b.state.position > f.state.position);
        if candidate && nearer {
            roles.following_leader = Some(b);
        }
    }
    roles
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_sensor_message_carries_its_roles_neighbour() {
        let at = |x| Some(VehicleState::car(x, 20.0, 0));
        let n = Neighbours {
            predecessor_mixed: at(1.0),
            follower_mixed: at(2.0),
            predecessor_platoon: at(3.0),
            follower_platoon: None,
        };
        let got = n.sensor_messages(700);
        let want = [
            (SensorRole::PredecessorMixed, at(1.0)),
            (SensorRole::FollowerMixed, at(2.0)),
            (SensorRole::PredecessorPlatoon, at(3.0)),
            (SensorRole::FollowerPlatoon, None),
        ];
        for (m, (role, state)) in got.iter().zip(want) {
            assert_eq!(
                *m,
                Message::Sensor {
                    time_ms: 700,
                    role,
                    state
                }
            );
        }
    }

    const ROAD: RoadConfig = RoadConfig::DEFAULT;

    fn beacon(id: u32, x: f32, platoon_id: u32, index: u8, size: u8) -> Beacon {
        Beacon {
            id,
            state: VehicleState::car(x, 30.0, 1),
            platoon: PlatoonInfo {
                platoon_id,
                index,
                size,
            },
        }
    }

    #[test]
    fn neighbours_are_the_nearest_ahead_and_at_or_behind_on_each_lane() {
        let ego = VehicleState::car(1000.0, 30.0, 0);
        let others = [
            VehicleState::car(1040.0, 30.0, 0),
            VehicleState::car(1020.0, 30.0, 0), // pm
            VehicleState::car(1000.0, 30.0, 0), // level: fm
            VehicleState::car(990.0, 30.0, 0),
            VehicleState::car(1005.0, 30.0, 1), // pp
            VehicleState::car(1030.0, 30.0, 1),
            VehicleState::car(970.0, 30.0, 1), // fp
            VehicleState::car(900.0, 30.0, 1),
            VehicleState::car(1001.0, 30.0, 2), // another lane: nobody
        ];
        let n = neighbours(&ego, others, &ROAD, f32::INFINITY);
        let at = |v: Option<VehicleState>| v.map(|v| v.position);
        assert_eq!(at(n.predecessor_mixed), Some(1020.0));
        assert_eq!(at(n.follower_mixed), Some(1000.0));
        assert_eq!(at(n.predecessor_platoon), Some(1005.0));
        assert_eq!(at(n.follower_platoon), Some(970.0));
    }

    #[test]
    fn the_range_leaves_out_far_vehicles_and_non_finite_ones() {
        let ego = VehicleState::car(1000.0, 30.0, 0);
        let others = [
            VehicleState::car(1200.0, 30.0, 0),
            VehicleState::car(800.0, 30.0, 0),
            VehicleState::car(1201.0, 30.0, 1),
            VehicleState::car(f32::NAN, 30.0, 1),
        ];
        let n = neighbours(&ego, others, &ROAD, 200.0);
        assert_eq!(n.predecessor_mixed.map(|v| v.position), Some(1200.0));
        assert_eq!(n.follower_mixed.map(|v| v.position), Some(800.0));
        assert_eq!(n.predecessor_platoon, None);
        assert_eq!(n.follower_platoon, None);
        assert_eq!(
            neighbours(&ego, others, &ROAD, 199.0),
            Neighbours::default()
        );
    }

    #[test]
    fn target_leader_and_the_nearest_following_leader() {
        let beacons = [
            beacon(10, 1035.0, 7, 0, 3),
            beacon(11, 1025.0, 7, 1, 3),
            beacon(12, 1015.0, 7, 2, 3),
            beacon(30, 1100.0, 9, 0, 2), // a leader ahead of the target: not lf
            beacon(20, 960.0, 8, 0, 2),  // lf
            beacon(21, 951.0, 8, 1, 2),  // a member, not a leader
            beacon(40, 900.0, 10, 0, 1), // a farther leader
        ];
        let r = platoon_roles(7, beacons, 1);
        assert_eq!(r.target.map(|b| b.id), Some(12));
        assert_eq!(r.target_leader.map(|b| b.id), Some(10));
        assert_eq!(r.following_leader.map(|b| b.id), Some(20));
    }

    #[test]
    fn a_lone_vehicle_platoon_is_its_own_target_and_leader() {
        let beacons = [beacon(5, 1015.0, 3, 0, 1), beacon(6, 1000.0, 4, 0, 1)];
        let r = platoon_roles(3, beacons, 1);
        assert_eq!(r.target.map(|b| b.id), Some(5));
        assert_eq!(r.target_leader.map(|b| b.id), Some(5));
        assert_eq!(r.following_leader.map(|b| b.id), Some(6));
    }

    #[test]
    fn without_a_target_there_is_no_following_leader() {
        let mut lost = beacon(12, 1015.0, 7, 1, 3); // the tail's beacon is missing
        lost.platoon.index = 1;
        let r = platoon_roles(7, [lost, beacon(20, 960.0, 8, 0, 1)], 1);
        assert_eq!(r.target, None);
        assert_eq!(r.following_leader, None);
        assert_eq!(r.target_leader, None);
        // A leader on the mixed lane is no platoon's leader behind the target.
        let mut off_lane = beacon(20, 960.0, 8, 0, 1);
        off_lane.state.lane = 0;
        let r = platoon_roles(7, [beacon(12, 1015.0, 7, 2, 3), off_lane], 1);
        assert_eq!(r.following_leader, None);
    }
}
