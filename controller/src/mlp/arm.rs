//! The dense layer on a Cortex-M FPU (FPv4-SP and later: Cortex-M4F, M7, M33), in
//! inline assembly: one of the crate's two `unsafe` blocks (the other is the int8 kernel,
//! `quant/arm.rs`).
//!
//! # Why assembly
//!
//! Rust never contracts `acc + w * x` into a fused multiply-add, and LLVM does not use the
//! FPU's multiply-accumulate or multi-register loads for the portable loop, which takes
//! about four instructions per multiply-add here. This kernel takes about 1.4: per
//! input, one `vldmia` for the input, two `vldmia` for sixteen weights, sixteen `vmla`
//! and the loop's three.
//!
//! # Same numbers as every other target
//!
//! `vmla.f32` is the *non-fused* multiply-accumulate: the Arm Architecture Reference
//! Manual defines it as the product rounded to `f32`, then the sum rounded (`FPMul`,
//! then `FPAdd`), exactly the portable `acc += w * x`. Each output is still summed
//! `bias + w[0]x[0] + w[1]x[1] + ...` in that order, so the outputs are bit for bit the
//! host's (held by the firmware's replay on QEMU). `vfma` would save no instruction and
//! round once, giving other numbers than the host and the trained network.
//!
//! # Memory
//!
//! Reads exactly the layer's weight columns, its bias and the input; writes exactly the
//! output block. Clobbers s0-s24, which the compiler saves as the AAPCS requires.

use core::arch::asm;

/// Outputs per assembly block: sixteen accumulators s0-s15, eight weights s16-s23 at a
/// time, the input in s24.
pub(super) const BLOCK: usize = 16;

/// `out = W x + b` when `OUT` is a multiple of [`BLOCK`] and `IN > 0` (then `true`;
/// otherwise `false` and `out` untouched). `columns[i][j]` is the weight from input `i`
/// to output `j` (the [`super::Dense`] layout).
#[inline(always)]
pub(super) fn dense<const IN: usize, const OUT: usize>(
    columns: &[[f32; OUT]; IN],
    bias: &[f32; OUT],
    x: &[f32; IN],
    out: &mut [f32; OUT],
) -> bool {
    // Constants: the compiler keeps one branch.
    if !OUT.is_multiple_of(BLOCK) || IN == 0 {
        return false;
    }
    // After the first eight weights of a column block, on to the next input's column.
    let step = (OUT - BLOCK / 2) * core::mem::size_of::<f32>();
    let weights = columns.as_ptr().cast::<f32>();
    for block in 0..OUT / BLOCK {
        let first = block * BLOCK;
        // SAFETY: `columns` is `IN` contiguous rows of `OUT` f32s; the loop reads, for
        // each of the `IN` inputs, the sixteen weights `first..first + 16` of that row
        // (in bounds: `first + 16 <= OUT`) and one input. `bias` and `out` are read and
        // written at `first..first + 16`. All pointers come from live references of
        // those sizes; `IN > 0` (checked above), so the countdown ends after `IN` passes.
        unsafe {
            asm!(
            "vldmia {bias}, {{s0-s15}}",
            "2:",
            "vldmia {x}!, {{s24}}",
            "vldmia {w}!, {{s16-s23}}",
            "vmla.f32 s0, s16, s24",
            "vmla.f32 s1, s17, s24",
            "vmla.f32 s2, s18, s24",
            "vmla.f32 s3, s19, s24",
            "vmla.f32 s4, s20, s24",
            "vmla.f32 s5, s21, s24",
            "vmla.f32 s6, s22, s24",
            "vmla.f32 s7, s23, s24",
            "vldmia {w}, {{s16-s23}}",
            "vmla.f32 s8, s16, s24",
            "vmla.f32 s9, s17, s24",
            "vmla.f32 s10, s18, s24",
            "vmla.f32 s11, s19, s24",
            "vmla.f32 s12, s20, s24",
            "vmla.f32 s13, s21, s24",
            "vmla.f32 s14, s22, s24",
            "vmla.f32 s15, s23, s24",
            "add {w}, {w}, {step}",
            "subs {n}, {n}, #1",
            "bne 2b",
            "vstmia {out}, {{s0-s15}}",
            bias = in(reg) bias.as_ptr().add(first),
            out = in(reg) out.as_mut_ptr().add(first),
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) weights.add(first) => _,
            step = in(reg) step,
            n = inout(reg) IN => _,
            out("s0") _,
            out("s1") _,
            out("s2") _,
            out("s3") _,
            out("s4") _,
            out("s5") _,
            out("s6") _,
            out("s7") _,
            out("s8") _,
            out("s9") _,
            out("s10") _,
            out("s11") _,
            out("s12") _,
            out("s13") _,
            out("s14") _,
            out("s15") _,
            out("s16") _,
            out("s17") _,
            out("s18") _,
            out("s19") _,
            out("s20") _,
            out("s21") _,
            out("s22") _,
            out("s23") _,
            out("s24") _,
            options(nostack),
            );
        }
    }
    true
}
