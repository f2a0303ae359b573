//! What the image measures about itself on QEMU: instructions (SysTick under `-icount
//! shift=0`) and the stack's high-water mark (stack painting).
//!
//! # Instructions
//!
//! With `-icount shift=0` QEMU advances virtual time by exactly 1 ns per guest
//! instruction, and mps2-an386's SysTick counts at 25 MHz of that time: one count per 40
//! instructions. [`calibrate`] checks the ratio on a loop of a known 200,000 instructions
//! instead of assuming it; a reading is exact to one count (40 instructions) and
//! includes the two reads of the counter (a few instructions, below one count).
//!
//! # Stack
//!
//! [`paint_stack`] fills the free RAM between the end of the statics and a little below
//! the current stack pointer with [`PAINT`]; after a workload, [`stack_high_water`] finds
//! the lowest word that changed. The stack grows down from the top of RAM, so that is
//! the deepest the workload went (plus the frames already live when painting started).

use cortex_m::peripheral::{syst::SystClkSource, SYST};

/// SysTick's reload: the full 24 bits.
const RELOAD: u32 = 0x00FF_FFFF;

/// Instructions in the calibration loop: 100,000 iterations of `subs` and `bne`.
pub const CALIBRATION_INSTRUCTIONS: u32 = 200_000;

/// Starts SysTick free-running from the core clock.
pub fn start(syst: &mut SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_counter();
}

/// The counter now (it counts down).
#[inline(always)]
pub fn now() -> u32 {
    SYST::get_current()
}

/// Counts between two readings of [`now`] (less than 2^24 apart).
#[inline(always)]
pub fn counts_between(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & RELOAD
}

/// SysTick counts over exactly [`CALIBRATION_INSTRUCTIONS`] instructions.
pub fn calibrate() -> u32 {
    let start = now();
    // SAFETY: a register-only countdown loop; touches no memory and no stack.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, #1",
            "bne 2b",
            n = inout(reg) CALIBRATION_INSTRUCTIONS / 2 => _,
            options(nomem, nostack),
        );
    }
    counts_between(start, now())
}

/// The word painted over free stack.
pub const PAINT: u32 = 0xC0FF_EE42;

/// Bytes left unpainted below the stack pointer (the painter's own frame).
const GUARD: usize = 256;

extern "C" {
    /// End of the statics (cortex-m-rt's link.x): the lowest address the stack may reach.
    static __sheap: u32;
    /// Top of the stack (cortex-m-rt's link.x: the end of RAM).
    static _stack_start: u32;
}

fn stack_bottom() -> usize {
    // Only the address of a linker symbol is taken, never its value.
    core::ptr::addr_of!(__sheap) as usize
}

fn stack_top() -> usize {
    core::ptr::addr_of!(_stack_start) as usize
}

/// Paints the free stack with [`PAINT`].
pub fn paint_stack() {
    let end = (cortex_m::register::msp::read() as usize).saturating_sub(GUARD) & !3;
    let mut at = stack_bottom();
    while at < end {
        // SAFETY: between the end of the statics and below the live stack nothing is in
        // use; the addresses are word-aligned RAM of this board.
        unsafe { core::ptr::write_volatile(at as *mut u32, PAINT) };
        at += 4;
    }
}

/// Bytes of stack used since [`paint_stack`]: from the top of RAM down to the lowest
/// word no longer painted.
pub fn stack_high_water() -> usize {
    let mut at = stack_bottom();
    let top = stack_top();
    // SAFETY: reads of word-aligned RAM between the statics and the top of the stack.
    while at < top && unsafe { core::ptr::read_volatile(at as *const u32) } == PAINT {
        at += 4;
    }
    top - at
}
