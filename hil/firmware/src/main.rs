//! The controller on a Cortex-M4F (thumbv7em-none-eabihf), run by QEMU's mps2-an386
//! (`run-qemu.sh`, with `-icount shift=0`): it loads the shipped model from its flash
//! blob, replays a recorded trace tick by tick, prints every tick's decision and command
//! with the instructions it took, its stack high-water mark, and exits through
//! semihosting with 0 when every command is the host's bit for bit (hil/README.md).
//!
//! # Output
//!
//! One `key=value` line per fact, so a test reads it (`tests/tests/firmware_qemu.rs`):
//!
//! - `calibration instructions=200000 counts=N`: SysTick counts over a known loop.
//! - `model name=...`
//! - `tick index=I now_ms=T decided=A state=S reason=R lane=L acceleration=0xBITS
//!   counts=C match=M`: one per tick; `decided` is the action index the policy asked for
//!   or `-` on a tick without a decision, `lane` the lane change or `-`, `counts` the
//!   SysTick counts of the `tick()` call.
//! - `decision index=I observation=H,... outputs=H,...`: after each tick that ran the
//!   policy, its 15 inputs and the network's 6 outputs as f32 bit patterns in hex.
//! - `policy forward_counts=F decide_counts=D`: one forward pass and one decision alone.
//! - `replay controllers=C ticks=T messages=M first_difference=I|-`
//! - `stack replay_bytes=B workload_bytes=W`: high-water marks of the replay and of the
//!   link check's workload.
//! - The same `tick`, `decision`, `policy` and `replay` lines prefixed `int8-` for a
//!   second replay with the int8 variant of the model (`models::PPO_TTC_VETO_INT8`).
//!
//! Integers only: core's float formatting has panic paths of its own, and the deny-panic
//! link check (`workload`) refuses them.

#![no_std]
#![no_main]

mod measure;
mod workload;

use core::hint::black_box;
use core::panic::PanicInfo;

use controller::action::ACTION_COUNT;
use controller::quant::{self, QuantMlp};
use controller::trace::{ReplayedTick, Replayer};
use controller::{blob, Mlp, Observation, Policy};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};

/// The model in RAM, filled from the flash blob in place (no 35 KiB stack temporary).
static mut MODEL: Mlp = Mlp::zeroed();
/// Its int8 variant, likewise.
static mut INT8_MODEL: QuantMlp = QuantMlp::zeroed();

/// A trace of the software-in-the-loop run (`train eval --runtime controller --trace`):
/// the shipped PPO model through one join at (2000, 2000), every message the controller
/// received and every command it returned on the host (hil/README.md).
static TRACE: &[u8] = include_bytes!("../traces/ppo-ttc-veto-2000-2000.pjt");

#[entry]
fn main() -> ! {
    // SAFETY: the only use of the core peripherals; nothing else touches SysTick.
    let mut core = unsafe { cortex_m::Peripherals::steal() };
    measure::start(&mut core.SYST);
    hprintln!(
        "calibration instructions={} counts={}",
        measure::CALIBRATION_INSTRUCTIONS,
        measure::calibrate()
    );
    // SAFETY: `main` runs once and is the only code that names MODEL; this is the one
    // reference to it for the rest of the program.
    let model: &mut Mlp = unsafe { &mut *core::ptr::addr_of_mut!(MODEL) };
    // SAFETY: as for MODEL.
    let int8: &mut QuantMlp = unsafe { &mut *core::ptr::addr_of_mut!(INT8_MODEL) };
    let loaded = blob::load_into(models::PPO_TTC_VETO.blob, model)
        .and_then(|f| quant::load_into(models::PPO_TTC_VETO_INT8.blob, int8).map(|q| (f, q)));
    let code = match loaded {
        Err(e) => {
            hprintln!("error a shipped blob does not load: {}", e);
            2
        }
        Ok((info, int8_info)) => {
            hprintln!("model name={} int8={}", info.name, int8_info.name);
            measure::paint_stack();
            let code = replay_the_trace(&*model, "");
            let replay_bytes = measure::stack_high_water();
            // The int8 policy through the same trace: its commands may differ where it
            // decides otherwise (the host's int8 replay is the reference then).
            let _ = replay_the_trace(&*int8, "int8-");
            measure::paint_stack();
            workload::run(model, int8);
            hprintln!(
                "stack replay_bytes={} workload_bytes={}",
                replay_bytes,
                measure::stack_high_water()
            );
            code
        }
    };
    debug::exit(if code == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        core::hint::spin_loop();
    }
}

/// Replays [`TRACE`] with `model`, timing and printing each tick (lines of kind
/// `{prefix}tick` and `{prefix}decision`); the exit code.
/// Through a trait object, so that both models share one copy of the controller's code.
fn replay_the_trace(model: &dyn Network, prefix: &str) -> u32 {
    let mut replayer = match Replayer::new(black_box(TRACE), &model) {
        Ok(r) => r,
        Err(e) => {
            hprintln!("error the trace does not read: {}", e);
            return 2;
        }
    };
    let mut last_observation = None;
    loop {
        match replayer.next_tick() {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                hprintln!("error the trace does not read: {}", e);
                return 2;
            }
        }
        let start = measure::now();
        let tick = replayer.tick();
        let counts = measure::counts_between(start, measure::now());
        if let Some(tick) = tick {
            print_tick(prefix, &tick, counts);
            if let (Some(_), Some(d)) = (tick.decided, replayer.last_decision()) {
                print_decision(prefix, tick.index, model, &d.observation);
                last_observation = Some(d.observation);
            }
        }
    }
    if let Some(observation) = last_observation {
        let start = measure::now();
        black_box(black_box(model).outputs(black_box(&observation)));
        let forward = measure::counts_between(start, measure::now());
        let start = measure::now();
        black_box(black_box(model).decide(black_box(&observation)));
        let decide = measure::counts_between(start, measure::now());
        hprintln!(
            "{}policy forward_counts={} decide_counts={}",
            prefix,
            forward,
            decide
        );
        #[cfg(feature = "nalgebra")]
        if let Some(mlp) = model.as_mlp() {
            compare_nalgebra(mlp, &observation);
        }
    }
    let r = replayer.replayed();
    match r.first_difference {
        None => {
            hprintln!(
                "{}replay controllers={} ticks={} messages={} first_difference=-",
                prefix,
                r.controllers,
                r.ticks,
                r.messages
            );
            0
        }
        Some(d) => {
            hprintln!(
                "{}replay controllers={} ticks={} messages={} first_difference={}",
                prefix,
                r.controllers,
                r.ticks,
                r.messages,
                d.tick
            );
            1
        }
    }
}

/// A policy network whose raw outputs the image prints.
trait Network: Policy {
    fn outputs(&self, observation: &Observation) -> [f32; ACTION_COUNT];

    #[cfg(feature = "nalgebra")]
    fn as_mlp(&self) -> Option<&Mlp> {
        None
    }
}

impl Network for Mlp {
    fn outputs(&self, observation: &Observation) -> [f32; ACTION_COUNT] {
        self.forward(observation.as_array())
    }

    #[cfg(feature = "nalgebra")]
    fn as_mlp(&self) -> Option<&Mlp> {
        Some(self)
    }
}

/// The comparison of hil/README.md: the same forward pass in nalgebra's static matrices, its
/// instructions and its outputs (`nalgebra observation=... outputs=... counts=C`).
#[cfg(feature = "nalgebra")]
fn compare_nalgebra(mlp: &Mlp, observation: &Observation) {
    let other = controller::mlp::nalgebra::NalgebraMlp::of(mlp);
    let start = measure::now();
    let outputs = black_box(&other).forward(black_box(observation.as_array()));
    let counts = measure::counts_between(start, measure::now());
    hprintln!(
        "nalgebra observation={} outputs={} ours={} counts={}",
        Bits(observation.as_array()),
        Bits(&outputs),
        Bits(&mlp.forward(observation.as_array())),
        counts
    );
}

impl Network for QuantMlp {
    fn outputs(&self, observation: &Observation) -> [f32; ACTION_COUNT] {
        self.forward(observation.as_array())
    }
}

/// One `tick` line (module docs).
fn print_tick(prefix: &str, tick: &ReplayedTick, counts: u32) {
    let c = &tick.replayed;
    let mut decided = [b'-'; 1];
    if let Some(a) = tick.decided {
        decided = [b'0' + a.index() as u8];
    }
    let mut lane = [b'-'; 1];
    if let Some(l) = c.lane_change {
        lane = [b'0'.saturating_add(l)];
    }
    hprintln!(
        "{}tick index={} now_ms={} decided={} state={} reason={} lane={} acceleration={:#010x} counts={} match={}",
        prefix,
        tick.index,
        tick.now_ms,
        core::str::from_utf8(&decided).unwrap_or("?"),
        c.state.name(),
        c.reason.code(),
        core::str::from_utf8(&lane).unwrap_or("?"),
        c.acceleration.to_bits(),
        counts,
        u8::from(tick.matches())
    );
}

/// One `decision` line: the observation the policy saw and the network's six outputs,
/// as f32 bit patterns (module docs).
fn print_decision(prefix: &str, index: u64, model: &dyn Network, observation: &Observation) {
    let outputs = model.outputs(observation);
    hprintln!(
        "{}decision index={} observation={} outputs={}",
        prefix,
        index,
        Bits(observation.as_array()),
        Bits(&outputs)
    );
}

/// f32s printed as comma-separated hexadecimal bit patterns.
struct Bits<'a>(&'a [f32]);

impl core::fmt::Display for Bits<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{:08x}", v.to_bits())?;
        }
        Ok(())
    }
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
