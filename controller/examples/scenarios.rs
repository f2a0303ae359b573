//! Runs the controller over a few constructed traffic situations and prints what it
//! decided and why. Run: `cargo run -p controller --example scenarios`.
//!
//! A tiny kinematic world stands in for SUMO: every other vehicle drives at constant
//! speed, the joiner follows the commanded acceleration, and a commanded lane change
//! completes on the next tick. Sensors and V2V report every 100 ms unless a scenario
//! cuts them.

use controller::policy::{Decision, Policy};
use controller::shield::{ShieldConfig, ShieldMode};
use controller::{
    Action, Baseline, Command, Controller, ControllerConfig, JoinState, Message, Observation,
    PlatoonInfo, Reason, SensorRole, VehicleState,
};

const TARGET_PLATOON: u32 = 7;

/// One vehicle of the world: id, lane, position of the front bumper, speed, platoon.
#[derive(Clone, Copy)]
struct Car {
    id: u32,
    lane: u8,
    position: f32,
    speed: f32,
    platoon: Option<PlatoonInfo>,
}

impl Car {
    fn state(&self) -> VehicleState {
        VehicleState {
            position: self.position,
            speed: self.speed,
            acceleration: 0.0,
            length: 4.0,
            lane: self.lane,
        }
    }
}

struct World {
    ego: Car,
    others: Vec<Car>,
    /// From this time on the sensors stop reporting (a scenario's fault injection).
    sensors_fail_at_ms: Option<u64>,
    /// At this time the ego state arrives with a NaN speed.
    nan_at_ms: Option<u64>,
}

impl World {
    fn platoon(
        first_id: u32,
        platoon_id: u32,
        tail_position: f32,
        speed: f32,
        size: u8,
    ) -> Vec<Car> {
        (0..size)
            .map(|i| Car {
                id: first_id + u32::from(i),
                lane: 1,
                // Members 5 m apart bumper to bumper: 9 m head to head.
                position: tail_position + f32::from(size - 1 - i) * 9.0,
                speed,
                platoon: Some(PlatoonInfo {
                    platoon_id,
                    index: i,
                    size,
                }),
            })
            .collect()
    }

    fn nearest(&self, lane: u8, ahead: bool) -> Option<VehicleState> {
        let x = self.ego.position;
        self.others
            .iter()
            .filter(|c| c.lane == lane && (c.position > x) == ahead && c.position != x)
            .min_by(|a, b| (a.position - x).abs().total_cmp(&(b.position - x).abs()))
            .map(Car::state)
    }

    fn send<P: Policy>(&self, c: &mut Controller<P>, t: u64) {
        let mut ego = self.ego.state();
        if self.nan_at_ms == Some(t) {
            ego.speed = f32::NAN;
        }
        if let Err(e) = c.receive(Message::EgoState {
            time_ms: t,
            state: ego,
        }) {
            println!("    t={:>5} ms  message rejected: {e}", t);
        }
        if self.sensors_fail_at_ms.is_none_or(|f| t < f) {
            let readings = [
                (SensorRole::PredecessorMixed, self.nearest(0, true)),
                (SensorRole::FollowerMixed, self.nearest(0, false)),
                (SensorRole::PredecessorPlatoon, self.nearest(1, true)),
                (SensorRole::FollowerPlatoon, self.nearest(1, false)),
            ];
            for (role, state) in readings {
                let _ = c.receive(Message::Sensor {
                    time_ms: t,
                    role,
                    state,
                });
            }
        }
        for car in &self.others {
            if let Some(platoon) = car.platoon {
                let _ = c.receive(Message::V2v {
                    time_ms: t,
                    vehicle_id: car.id,
                    state: car.state(),
                    platoon,
                });
            }
        }
    }

    fn advance(&mut self, command: &Command, dt: f32) {
        if let Some(lane) = command.lane_change {
            self.ego.lane = lane;
        }
        self.ego.speed = (self.ego.speed + command.acceleration * dt).max(0.0);
        self.ego.position += self.ego.speed * dt;
        for car in &mut self.others {
            car.position += car.speed * dt;
        }
    }

    fn head_distance_to(&self, id: u32) -> Option<f32> {
        self.others
            .iter()
            .find(|c| c.id == id)
            .map(|c| c.position - self.ego.position)
    }
}

/// A policy that always asks for a lane change, to show what the shield does.
#[derive(Clone, Copy)]
struct EagerChanger;

impl Policy for EagerChanger {
    fn decide(&self, _: &Observation) -> Decision {
        Decision {
            action: Action::ChangeLane,
            outputs: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }
}

/// Runs a scenario for `seconds`, printing every tick whose state or kind of reason
/// changes (and every decision), then a one-line summary.
fn run<P: Policy>(
    title: &str,
    mut world: World,
    policy: P,
    config: ControllerConfig,
    seconds: u32,
    tail_id: u32,
) {
    println!("\n== {title}");
    let mut c = Controller::new(config, policy);
    world.send(&mut c, 0);
    let _ = c.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: TARGET_PLATOON,
    });
    // Print a tick when the state, the kind of reason or the applied action changes;
    // ticks that only hold the last action are not printed.
    let mut last: Option<(JoinState, u8, Option<Action>)> = None;
    for tick in 0..=seconds * 10 {
        let t = u64::from(tick) * 100;
        if tick > 0 {
            world.send(&mut c, t);
        }
        let command = c.tick(t);
        let applied = match command.reason {
            Reason::Decision(a) | Reason::Substituted { applied: a, .. } => Some(a),
            _ => None,
        };
        let key = (command.state, command.reason.code(), applied);
        let holding = matches!(command.reason, Reason::Holding(_));
        if !holding && last != Some(key) {
            let d = world
                .head_distance_to(tail_id)
                .map_or(String::from("-"), |d| format!("{d:+.1} m"));
            println!(
                "    t={t:>5} ms  {:<12} a={:+.2} m/s²  v={:>5.2} m/s  lane change={:<4} d_target={:<8} {}",
                command.state.name(),
                command.acceleration,
                world.ego.speed,
                command
                    .lane_change
                    .map_or(String::from("no"), |l| format!("to {l}")),
                d,
                command.reason
            );
            last = Some(key);
        }
        world.advance(&command, 0.1);
    }
    println!(
        "    -> final state {} on lane {}, {}",
        c.state().name(),
        world.ego.lane,
        world
            .head_distance_to(tail_id)
            .map_or(String::from("target gone"), |d| format!(
                "head distance to target {d:.1} m"
            ))
    );
}

fn joiner(position: f32, speed: f32) -> Car {
    Car {
        id: 1,
        lane: 0,
        position,
        speed,
        platoon: None,
    }
}

fn main() {
    let config = ControllerConfig::DEFAULT;
    let substitute = ControllerConfig {
        shield: ShieldConfig {
            mode: ShieldMode::Substitute,
            ..ShieldConfig::DEFAULT
        },
        ..config
    };

    // 1. The tail of a 3-car platoon 15 m ahead at the joiner's speed, the next
    //    platoon's leader 50 m behind: the baseline changes lane at once, CACC closes
    //    the gap to 5 m.
    let mut others = World::platoon(10, TARGET_PLATOON, 1015.0, 30.0, 3);
    others.extend(World::platoon(20, 8, 950.0, 30.0, 2));
    run(
        "Target just ahead with a safe gap: lane change, gap closing, platooning",
        World {
            ego: joiner(1000.0, 30.0),
            others,
            sensors_fail_at_ms: None,
            nan_at_ms: None,
        },
        Baseline::default(),
        config,
        40,
        12,
    );

    // 2. The platoon 40 m behind and 3 m/s faster: the baseline slows down to let it
    //    pass, then joins when the tail is in the 11..19 m window.
    let mut others = World::platoon(10, TARGET_PLATOON, 960.0, 31.0, 3);
    others.extend(World::platoon(20, 8, 880.0, 31.0, 2));
    others.push(Car {
        id: 90,
        lane: 0,
        position: 1080.0,
        speed: 28.0,
        platoon: None,
    });
    run(
        "Target behind: wait for it to pass, match speed, then join",
        World {
            ego: joiner(1000.0, 28.0),
            others,
            sensors_fail_at_ms: None,
            nan_at_ms: None,
        },
        Baseline::default(),
        config,
        40,
        12,
    );

    // 3. A policy that insists on changing lane while the next platoon's leader closes
    //    fast on the platoon lane (16 m behind the joiner's rear, 9 m/s faster: TTC
    //    1.8 s < 2 s; it is the joiner's landing follower fp, which the default rules
    //    check). Veto mode abandons the join; substitute mode holds instead.
    let fast_follower = |mode_title: &str, cfg: ControllerConfig| {
        let mut others = World::platoon(10, TARGET_PLATOON, 1015.0, 30.0, 3);
        others.push(Car {
            id: 20,
            lane: 1,
            position: 980.0,
            speed: 39.0,
            platoon: Some(PlatoonInfo {
                platoon_id: 8,
                index: 0,
                size: 1,
            }),
        });
        run(
            mode_title,
            World {
                ego: joiner(1000.0, 30.0),
                others,
                sensors_fail_at_ms: None,
                nan_at_ms: None,
            },
            EagerChanger,
            cfg,
            1,
            12,
        );
    };
    fast_follower(
        "Fast follower on the platoon lane, shield in veto mode",
        config,
    );
    fast_follower(
        "Fast follower on the platoon lane, shield in substitute mode",
        substitute,
    );

    // 4. The sensors stop reporting after 0.2 s: the decision at 0.5 s finds stale data,
    //    falls back to ACC without a lane change, and gives up after 5 fallbacks.
    let mut others = World::platoon(10, TARGET_PLATOON, 940.0, 31.0, 3);
    others.push(Car {
        id: 90,
        lane: 0,
        position: 1040.0,
        speed: 28.0,
        platoon: None,
    });
    run(
        "Stale sensor data: safe fallback, then the join is abandoned",
        World {
            ego: joiner(1000.0, 28.0),
            others,
            sensors_fail_at_ms: Some(200),
            nan_at_ms: None,
        },
        Baseline::default(),
        config,
        2,
        12,
    );

    // 5. One ego-state message carries a NaN speed: it is rejected, the next tick is a
    //    fallback, and the join goes on.
    let others = World::platoon(10, TARGET_PLATOON, 940.0, 31.0, 3);
    run(
        "A NaN in the ego state: message rejected, one fallback tick",
        World {
            ego: joiner(1000.0, 28.0),
            others,
            sensors_fail_at_ms: None,
            nan_at_ms: Some(300),
        },
        Baseline::default(),
        config,
        1,
        12,
    );
}
