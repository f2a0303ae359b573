//! The link check's workload: observation, shield, controllers with the MLP, its int8
//! variant and the baseline, and the controller as a CAN node (`can::Ecu`), for a few hundred ticks.
//! Any use of `std` or of an allocator anywhere in the controller breaks this build;
//! with `--features deny-panic` any panic path left after optimisation does not link.
//!
//! Each loop the frames of a step (encoded by `can::Transmitter`, one bit flipped in one
//! frame chosen by the loop count) go through the receive checks and the generated
//! decoder, and a tick's command and status frames come out, so the DBC codec is in the
//! no-panic check too.

use core::hint::black_box;

use can::{Ecu, Frame, JoinAssignment, JoinRequest, Transmitter, ECU_RX};
use controller::quant::QuantMlp;
use controller::{
    observe, Action, Baseline, Controller, ControllerConfig, Message, Mlp, Perception, PlatoonInfo,
    RoadConfig, SensorRole, Shield, ShieldConfig, VehicleState,
};

/// One tick's worth of input: own state, four sensor roles, the target platoon's tail.
fn feed<P: controller::policy::Policy>(c: &mut Controller<P>, t: u64, ego: VehicleState) {
    let _ = c.receive(Message::EgoState {
        time_ms: t,
        state: ego,
    });
    for role in SensorRole::ALL {
        let _ = c.receive(Message::Sensor {
            time_ms: t,
            role,
            state: None,
        });
    }
    let platoon = PlatoonInfo {
        platoon_id: 1,
        index: 0,
        size: 1,
    };
    let tail = VehicleState::car(ego.position + 15.0, ego.speed, 1);
    let _ = c.receive(Message::V2v {
        time_ms: t,
        vehicle_id: 2,
        state: tail,
        platoon,
    });
}

/// Runs the workload with `model` and its int8 variant (black-boxed: the optimiser must
/// not fold them away).
pub fn run(model: &Mlp, int8: &QuantMlp) {
    let ego = VehicleState::car(black_box(1000.0), black_box(30.0), 0);
    let mut perception = Perception::alone(ego);
    perception.target = Some(VehicleState::car(1015.0, 30.0, 1));
    let observation = observe(&perception, &RoadConfig::DEFAULT);
    let outcome = Shield::new(
        ShieldConfig::DEFAULT,
        ControllerConfig::DEFAULT.decision_interval_s(),
    )
    .filter(&perception, Action::ChangeLane);
    let _ = black_box((observation, outcome));

    let model: &Mlp = black_box(model);
    let config: ControllerConfig = black_box(ControllerConfig::DEFAULT);
    let mut with_mlp = Controller::new(config, model);
    let mut with_baseline = Controller::new(config, black_box(Baseline::default()));
    let mut with_int8 = Controller::new(config, black_box(int8));
    let _ = with_mlp.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: 1,
    });
    let _ = with_baseline.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: 1,
    });
    let _ = with_int8.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: 1,
    });
    let mut node = Ecu::new(Controller::new(config, model));
    let mut bus = Transmitter::new(&ECU_RX);
    let assignment = JoinAssignment {
        request: JoinRequest::Join(1),
        number: 1,
    };
    let mut t = 0u64;
    for _ in 0..black_box(300u32) {
        let messages = [Message::EgoState {
            time_ms: t,
            state: black_box(ego),
        }];
        if let Ok(frames) = bus.cycle(&messages, &assignment, t as u32) {
            for (i, frame) in frames.iter().enumerate() {
                let frame = if i == (t / 100) as usize % 8 {
                    flip_a_bit(frame, t)
                } else {
                    *frame
                };
                black_box(node.receive(black_box(&frame)));
            }
        }
        let ego = black_box(ego);
        feed(&mut with_mlp, t, ego);
        feed(&mut with_baseline, t, ego);
        feed(&mut with_int8, t, ego);
        black_box(with_mlp.tick(t));
        black_box(with_baseline.tick(t));
        black_box(with_int8.tick(t));
        t = black_box(t.wrapping_add(100));
    }
}

/// The frame with one payload bit flipped (a corrupted frame on the bus).
fn flip_a_bit(frame: &Frame, t: u64) -> Frame {
    let mut data = [0u8; can::frame::MAX_LEN];
    let n = frame.data().len();
    if let (Some(dst), Some(byte)) = (data.get_mut(..n), (t as usize).checked_rem(n.max(1))) {
        dst.copy_from_slice(frame.data());
        if let Some(b) = dst.get_mut(byte) {
            *b ^= 1 << (t % 8);
        }
    }
    Frame::new(u32::from(frame.raw_id()), data.get(..n).unwrap_or(&[])).unwrap_or(*frame)
}
