//! A small kinematic scene that makes realistic bus traffic without a simulator (feature
//! `std`): the joiner on the mixed lane among three mixed-lane cars, a four-car platoon
//! on the platoon lane. The joiner follows its commands, everyone else holds their speed.
//! For checks and benchmarks of the bus (the frames of a step, the ECU's answers); the
//! real traffic comes from SUMO.

use std::vec;
use std::vec::Vec;

use controller::roles::neighbours;
use controller::{Message, PlatoonInfo, RoadConfig, VehicleState};

use crate::signals::CarCommand;

/// The platoon's id.
pub const PLATOON: u32 = 7;

/// The step, ms.
pub const STEP_MS: u64 = 100;

/// A small kinematic scene: the joiner on the mixed lane among three mixed-lane cars, a
/// 4-car platoon on the platoon lane; the joiner follows its commands, everyone else
/// holds their speed.
pub struct Scene {
    /// The joiner.
    pub ego: VehicleState,
    /// The mixed-lane cars.
    pub mixed: Vec<VehicleState>,
    /// The platoon members with their ids, leader first.
    pub platoon: Vec<(u32, VehicleState)>,
}

impl Default for Scene {
    fn default() -> Self {
        Self::new()
    }
}

impl Scene {
    /// The scene at time 0.
    pub fn new() -> Self {
        Scene {
            ego: VehicleState::car(1000.0, 27.0, 0),
            mixed: vec![
                VehicleState::car(1150.0, 27.0, 0),
                VehicleState::car(950.0, 26.0, 0),
                VehicleState::car(1200.0, 27.5, 0),
            ],
            platoon: (0..4)
                .map(|i| (10 + i, VehicleState::car(1080.0 - 9.0 * i as f32, 25.0, 1)))
                .collect(),
        }
    }

    /// The car's messages at `time_ms`: ego, the four sensor roles, the platoon's beacons.
    pub fn messages(&self, time_ms: u64) -> Vec<Message> {
        let mut out = vec![Message::EgoState {
            time_ms,
            state: self.ego,
        }];
        let others = self
            .mixed
            .iter()
            .copied()
            .chain(self.platoon.iter().map(|p| p.1));
        let seen = neighbours(&self.ego, others, &RoadConfig::DEFAULT, 200.0);
        out.extend(seen.sensor_messages(time_ms));
        let size = self.platoon.len() as u8;
        for (index, (id, state)) in self.platoon.iter().enumerate() {
            out.push(Message::V2v {
                time_ms,
                vehicle_id: *id,
                state: *state,
                platoon: PlatoonInfo {
                    platoon_id: PLATOON,
                    index: index as u8,
                    size,
                },
            });
        }
        out
    }

    /// One step on: the joiner carries `command` out.
    pub fn advance(&mut self, command: &CarCommand) {
        let dt = STEP_MS as f32 / 1000.0;
        if let Some(lane) = command.lane_change {
            self.ego.lane = lane;
        }
        self.ego.acceleration = command.acceleration;
        self.ego.speed = (self.ego.speed + command.acceleration * dt).max(0.0);
        self.ego.position += self.ego.speed * dt;
        for v in self
            .mixed
            .iter_mut()
            .chain(self.platoon.iter_mut().map(|p| &mut p.1))
        {
            v.position += v.speed * dt;
        }
    }
}
