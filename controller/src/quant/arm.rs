//! The int8 layer's sums on a Cortex-M with the DSP extension (Cortex-M4, M7, M33), in
//! inline assembly: the crate's other `unsafe` block besides `mlp/arm.rs`, allowed on this
//! module alone.
//!
//! Per four inputs: one `ldr` for four weights, one `ldrd` for four 16-bit activations,
//! two `sxtb16` to widen the weights into 16-bit pairs, two `smlad` (two
//! multiply-adds each): about 1.75 instructions per multiply-add, where the portable loop
//! takes about 4.5.
//!
//! `sxtb16` takes bytes 0 and 2 of a word (and, rotated by 8, bytes 1 and 3), so the
//! activations are laid out to match: [`permute`] stores each group of four as
//! `x0, x2, x1, x3`. The sums are exact in `i32` whatever the order (module docs of
//! [`super`]: at most 2^28), so they are the portable loop's, bit for bit.

use core::arch::asm;

use super::QDense;

/// Inputs per kernel step.
pub(super) const GROUP: usize = 4;

/// Activations in the kernel's order, aligned for `ldrd`.
#[repr(C, align(8))]
pub(super) struct Permuted<const IN: usize>(pub(super) [i16; IN]);

/// Where input `i` goes in [`Permuted`]: within each group of four, `0, 2, 1, 3`.
#[inline(always)]
pub(super) const fn permute(i: usize) -> usize {
    let base = i - i % GROUP;
    match i % GROUP {
        1 => base + 2,
        2 => base + 1,
        r => base + r,
    }
}

/// `sum_i row[i] * x[i]` for `IN` a positive multiple of eight (two groups per loop
/// pass); `None` otherwise, for the portable loop.
#[inline(always)]
pub(super) fn dot<const IN: usize>(row: &[i8; IN], x: &Permuted<IN>) -> Option<i32> {
    // Constants: the compiler keeps one branch.
    if IN == 0 || !IN.is_multiple_of(2 * GROUP) {
        return None;
    }
    let mut acc: i32 = 0;
    // SAFETY: the loop runs IN / 8 times and each pass reads eight weights (two `ldr`)
    // from `row` and eight activations (two `ldrd`, 16 bytes) from `x`, so it reads
    // exactly `row` and `x.0`, both live for the call. `x` is 8-byte aligned
    // (`Permuted`), as `ldrd` needs; `ldr` of the weights may be unaligned, which the
    // Cortex-M4 allows. No stack, no other memory.
    unsafe {
        asm!(
            "2:",
            "ldr {w}, [{wp}], #4",
            "ldrd {a}, {b}, [{xp}], #8",
            "sxtb16 {t}, {w}",
            "smlad {acc}, {t}, {a}, {acc}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {acc}, {t}, {b}, {acc}",
            "ldr {w}, [{wp}], #4",
            "ldrd {a}, {b}, [{xp}], #8",
            "sxtb16 {t}, {w}",
            "smlad {acc}, {t}, {a}, {acc}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {acc}, {t}, {b}, {acc}",
            "subs {n}, {n}, #1",
            "bne 2b",
            acc = inout(reg) acc,
            wp = inout(reg) row.as_ptr() => _,
            xp = inout(reg) x.0.as_ptr() => _,
            n = inout(reg) IN / (2 * GROUP) => _,
            w = out(reg) _,
            a = out(reg) _,
            b = out(reg) _,
            t = out(reg) _,
            options(nostack, readonly),
        );
    }
    Some(acc)
}

/// The layer's forward pass with [`dot`] (module docs): `true` when done, `false` (and
/// `out` unspecified) when the layer's width does not suit the kernel.
#[inline(always)]
pub(super) fn forward<const IN: usize, const OUT: usize>(
    layer: &QDense<IN, OUT>,
    x: &[f32; IN],
    out: &mut [f32; OUT],
) -> bool {
    let mut q = Permuted([0i16; IN]);
    for (i, &v) in x.iter().enumerate() {
        if let Some(slot) = q.0.get_mut(permute(i)) {
            *slot = layer.quantise_input(v);
        }
    }
    for (((o, row), &s_w), &b) in out
        .iter_mut()
        .zip(layer.weights.iter())
        .zip(layer.weight_scale.iter())
        .zip(layer.bias.iter())
    {
        match dot(row, &q) {
            Some(acc) => *o = acc as f32 * (s_w * layer.input_scale) + b,
            None => return false,
        }
    }
    true
}
