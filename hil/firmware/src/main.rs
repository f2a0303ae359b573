//! The controller on a Cortex-M4F (thumbv7em-none-eabihf), run by QEMU's mps2-an386
//! (`run-qemu.sh`): it replays a recorded trace with the shipped model and exits, through
//! semihosting, with 0 when every command is the host's bit for bit (hil/README.md).
//!
//! Then, as a link check, it builds the observation, runs the shield and ticks a `Controller` driven by the
//! MLP (a zeroed network in a `static`, as a firmware would hold a model loaded from a
//! flash blob) and by the rule-based baseline. Any use of `std` or of an allocator
//! anywhere in the controller breaks this build. With `--features deny-panic`, the panic
//! handler calls a symbol that does not exist, so any panic path left after
//! optimisation becomes a link error.
//!
//! The controller also runs as a bus node (`can::Ecu`): each loop the frames of a step
//! (encoded by `can::Transmitter`, one bit flipped in one frame chosen by the loop
//! count) go through the receive checks and the generated decoder, and a tick's command
//! and status frames come out, so the DBC codec is in the no-panic check too.

#![no_std]
#![no_main]

use core::hint::black_box;
use core::panic::PanicInfo;

use can::{Ecu, Frame, JoinAssignment, JoinRequest, Transmitter, ECU_RX};
use controller::{blob, trace};
use controller::{
    observe, Action, Baseline, Controller, ControllerConfig, Message, Mlp, Perception, PlatoonInfo,
    RoadConfig, SensorRole, Shield, ShieldConfig, VehicleState,
};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};

/// The policy network lives in flash-backed static memory, not on the stack.
static MODEL: Mlp = Mlp::zeroed();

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

/// A trace of the software-in-the-loop run (`train eval --runtime controller --trace`):
/// the shipped PPO model through one join at (2000, 2000), every message the controller
/// received and every command it returned on the host (hil/README.md).
static TRACE: &[u8] = include_bytes!("../traces/ppo-ttc-veto-2000-2000.pjt");

/// Replays [`TRACE`] through fresh controllers running the shipped model, loaded from its
/// flash blob; every command must equal the host's, bit for bit. Prints what it found and
/// returns the exit code.
fn replay_the_trace() -> u32 {
    let Ok((mlp, info)) = blob::load(models::PPO_TTC_VETO.blob) else {
        hprintln!("firmware: the shipped blob does not load");
        return 2;
    };
    hprintln!("firmware: model {}", info.name);
    match trace::replay(black_box(TRACE), &mlp) {
        Err(e) => {
            hprintln!("firmware: the trace does not read: {}", e);
            2
        }
        Ok(r) => match r.first_difference {
            None => {
                hprintln!(
                    "firmware: {} controllers, {} ticks, {} messages: every command bit for bit the host's",
                    r.controllers, r.ticks, r.messages
                );
                0
            }
            Some(d) => {
                // Integers only: core's float formatting has panic paths of its own.
                hprintln!(
                    "firmware: tick {} at {} ms differs: host state {} reason {} lane {:?} acceleration bits {:#010x}, here state {} reason {} lane {:?} acceleration bits {:#010x}",
                    d.tick,
                    d.now_ms,
                    d.recorded.state.name(),
                    d.recorded.reason.code(),
                    d.recorded.lane_change,
                    d.recorded.acceleration.to_bits(),
                    d.replayed.state.name(),
                    d.replayed.reason.code(),
                    d.replayed.lane_change,
                    d.replayed.acceleration.to_bits()
                );
                1
            }
        },
    }
}

#[entry]
fn main() -> ! {
    let code = replay_the_trace();
    link_check_workload();
    debug::exit(if code == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        core::hint::spin_loop();
    }
}

/// The link check's workload: observation, shield, controllers with the zeroed MLP and the
/// baseline, and the CAN node, for a few hundred ticks.
fn link_check_workload() {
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

    // black_box: the optimiser must not see the (zero) weights and fold the network away.
    let model: &Mlp = black_box(&MODEL);
    let config: ControllerConfig = black_box(ControllerConfig::DEFAULT);
    let mut with_mlp = Controller::new(config, model);
    let mut with_baseline = Controller::new(config, black_box(Baseline::default()));
    let _ = with_mlp.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: 1,
    });
    let _ = with_baseline.receive(Message::JoinRequest {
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
        if let Ok(frames) = bus.step(&messages, &assignment, t as u32) {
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
        black_box(with_mlp.tick(t));
        black_box(with_baseline.tick(t));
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

#[cfg(not(feature = "deny-panic"))]
#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {
        core::hint::spin_loop();
    }
}

#[cfg(feature = "deny-panic")]
#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    extern "Rust" {
        /// Deliberately undefined: referenced only if a panic path is linked in.
        fn controller_has_a_reachable_panic_path() -> !;
    }
    // SAFETY: never defined; the program does not link if this call is reachable.
    unsafe { controller_has_a_reachable_panic_path() }
}
