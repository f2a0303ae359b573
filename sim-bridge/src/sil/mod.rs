//! Software in the loop: the car's own `controller::Controller` drives the joiner in SUMO,
//! fed only with the messages a car would receive.
//!
//! Each tick (one 100 ms simulation step), [`car_inputs`] turns the world into:
//! - one `EgoState`: the joiner's state, from its own sensors;
//! - four `Sensor` messages: what radar and camera see in the roles `pm`, `fm`, `pp`, `fp`
//!   (`controller::roles::neighbours` within [`SilConfig::sensor_range_m`]), `None` where
//!   they see nothing;
//! - one `V2v` beacon from every platoon member within [`SilConfig::comm_radius_m`] (its
//!   fleet slot as id, its platoon and place), as the platoon's CAVs broadcast them;
//!
//! all stamped with the simulation time. [`join_request`] is the join assignment for the
//! world's current join; [`apply`] carries a command out: an acceleration as the CC
//! model's fixed acceleration (through the world's speed limiter), a lane change through
//! TraCI. The controller learns nothing else about the simulation.
//!
//! This is the world's side only. The car's runtime that uses it (`join-env`'s `car`
//! module) puts the CAN bus, a SocketCAN ECU program and message and frame faults
//! between the two when asked.
//!
//! Invariant: with both ranges at least the communication radius of the observation
//! (`RoadConfig::comm_radius`), the controller builds from these messages the same
//! perception the world hands the RL environment (`sim-bridge/tests/sil_sumo.rs`).

use can::CarCommand;
use controller::messages::Millis;
use controller::roles::neighbours;
use controller::Message;

use crate::world::World;

/// What the simulated car's sensors and radio reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilConfig {
    /// Radar/camera range for the four lane neighbours, m (head distance).
    pub sensor_range_m: f32,
    /// V2V range: beacons of platoon members farther than this are not received, m.
    pub comm_radius_m: f32,
}

impl SilConfig {
    /// Both ranges at the observation's communication radius (docs/MDP.md, Road and traffic,
    /// 200 m), so the car perceives what the RL environment does.
    pub const DEFAULT: SilConfig = SilConfig {
        sensor_range_m: 200.0,
        comm_radius_m: 200.0,
    };
}

impl Default for SilConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The simulation time as the car's clock, ms.
pub fn now_ms(world: &World) -> Millis {
    (world.time() * 1000.0).round() as Millis
}

/// The messages the joiner's controller receives now, appended to `out` (nothing without
/// a join).
pub fn car_inputs(world: &World, cfg: &SilConfig, out: &mut Vec<Message>) {
    let Some(join) = world.join() else {
        return;
    };
    let Some(ego) = world.fleet().state(join.joiner).copied() else {
        return;
    };
    let time_ms = now_ms(world);
    out.push(Message::EgoState {
        time_ms,
        state: ego,
    });
    let others = world
        .fleet()
        .in_snapshot()
        .filter(|&(slot, _)| slot != join.joiner)
        .map(|(_, v)| v.state);
    let seen = neighbours(&ego, others, &world.config().road, cfg.sensor_range_m);
    out.extend(seen.sensor_messages(time_ms));
    for b in world.beacons_for_joiner(cfg.comm_radius_m) {
        out.push(Message::V2v {
            time_ms,
            vehicle_id: b.id,
            state: b.state,
            platoon: b.platoon,
        });
    }
}

/// The join assignment for the world's current join (`None` without one).
pub fn join_request(world: &World) -> Option<Message> {
    let join = world.join()?;
    Some(Message::JoinRequest {
        time_ms: now_ms(world),
        platoon_id: join.platoon.0,
    })
}

/// Carries out `command` on the joiner: a lane change, or else its acceleration.
pub fn apply(world: &mut World, command: &CarCommand) {
    if command.lane_change.is_some() {
        world.change_lane_joiner();
    } else {
        world.accelerate_joiner(command.acceleration);
    }
}
