//! The policy network: a fixed 15-32-64-64-32-6 MLP with LeakyReLU hidden layers and a
//! linear output, in static arrays (no heap, no panics).
//!
//! # Layout and numerics
//!
//! - Parameters are addressed the way PyTorch's `nn.Linear` stores them:
//!   `weight[layer][row][col]` with `row` the output and `col` the input neuron, and
//!   `bias[layer][row]`. [`Mlp::from_fn`], [`Mlp::weight`] and the flash blob
//!   ([`crate::blob`]) all use that order, so exporting from `tch`/PyTorch is a plain
//!   copy of each `weight` tensor (already row-major `[out][in]`) and each `bias`.
//! - Internally each layer keeps its weights transposed (`[in][out]`), so the forward
//!   pass is a run of `out += w_column * x[i]` updates over contiguous outputs, in
//!   register-resident blocks of 32 outputs. The compiler vectorises those without
//!   reordering any sum: each output is accumulated in the order
//!   `bias + w[0]x[0] + w[1]x[1] + ...` (no FMA contraction), the same on every target.
//! - On a Cortex-M with an FPU (`target_arch = "arm"`, `target_os = "none"`, hard-float
//!   ABI) the layers of a multiple of 16 outputs run an assembly kernel (`mlp/arm.rs`:
//!   multi-register loads and the non-fused `vmla`, about 1.4 instructions per
//!   multiply-add instead of 4) that computes exactly those sums, bit for bit.
//! - Hidden layers use LeakyReLU with slope [`LEAKY_RELU_SLOPE`] (PyTorch's default);
//!   the output layer is linear (Q-values or logits).
//! - Optional input [`Normalisation`] (`x' = (x - mean) / std` per feature) belongs to the
//!   model and travels with the weights in the blob.
//! - Nothing here checks the observation: NaN or infinite inputs propagate to the
//!   outputs, never panic, and [`crate::policy::argmax`] skips NaN outputs (all NaN gives
//!   action 0). Rejecting bad sensor data is the controller's job.
//!
//! # Memory
//!
//! An [`Mlp`] is [`MLP_BYTES`] (about 35.5 KiB) of `f32`s. On a microcontroller keep it
//! in a `static` built with [`Mlp::zeroed`] (a `const fn`) and fill it in place with
//! [`crate::blob::load_into`]; no second copy of the weights is ever made. The forward
//! pass itself needs under 1 KiB of stack for its activations. [`Mlp::from_fn`] and
//! [`Mlp::seeded`] return the network by value, a 35.5 KiB stack temporary: meant for
//! hosts, tests and benchmarks.

#[cfg(all(target_arch = "arm", target_os = "none", target_abi = "eabihf"))]
#[allow(unsafe_code)]
mod arm;

#[cfg(feature = "nalgebra")]
pub mod nalgebra;

use crate::action::{Action, ACTION_COUNT};
use crate::observation::{Observation, OBSERVATION_LEN};
use crate::policy::{argmax, Decision, Policy};

/// Neuron counts from input to output: 15-32-64-64-32-6.
pub const LAYER_SIZES: [usize; 6] = [OBSERVATION_LEN, 32, 64, 64, 32, ACTION_COUNT];
/// Number of weight layers (`nn.Linear` modules).
pub const LAYER_COUNT: usize = LAYER_SIZES.len() - 1;
/// Multiply-adds in one forward pass (the weight count): 8,864.
pub const MULTIPLY_ADDS: usize = 15 * 32 + 32 * 64 + 64 * 64 + 64 * 32 + 32 * 6;
/// Weights plus biases: 9,062.
pub const PARAMETER_COUNT: usize = MULTIPLY_ADDS + 32 + 64 + 64 + 32 + 6;
/// Negative slope of the hidden-layer LeakyReLU.
pub const LEAKY_RELU_SLOPE: f32 = 0.01;
/// Size of an [`Mlp`] in memory, in bytes.
pub const MLP_BYTES: usize = core::mem::size_of::<Mlp>();

/// One fully connected layer with `IN` inputs and `OUT` outputs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Dense<const IN: usize, const OUT: usize> {
    /// Transposed weights: `columns[col][row]` is PyTorch's `weight[row][col]`.
    pub(crate) columns: [[f32; OUT]; IN],
    pub(crate) bias: [f32; OUT],
}

impl<const IN: usize, const OUT: usize> Dense<IN, OUT> {
    const ZERO: Self = Dense {
        columns: [[0.0; OUT]; IN],
        bias: [0.0; OUT],
    };

    /// `out = W x + b`: the FPU kernel on a Cortex-M ([`arm`]), else the portable loop;
    /// the same numbers either way.
    #[inline(always)]
    fn forward(&self, x: &[f32; IN], out: &mut [f32; OUT]) {
        #[cfg(all(target_arch = "arm", target_os = "none", target_abi = "eabihf"))]
        if arm::dense(&self.columns, &self.bias, x, out) {
            return;
        }
        self.forward_portable(x, out);
    }

    /// `out = W x + b`, portable. Accumulating per input over contiguous outputs lets the
    /// compiler use SIMD without changing the summation order.
    #[inline(always)]
    fn forward_portable(&self, x: &[f32; IN], out: &mut [f32; OUT]) {
        // A block of 32 outputs (eight SSE registers) stays in registers while all inputs
        // stream past: the only memory traffic is the weights, and eight independent
        // add chains hide the FP-add latency. 16 was measurably slower, 64 spills.
        for (block, (out_block, bias_block)) in out
            .chunks_mut(BLOCK)
            .zip(self.bias.chunks(BLOCK))
            .enumerate()
        {
            let mut acc = [0.0f32; BLOCK];
            for (a, &b) in acc.iter_mut().zip(bias_block.iter()) {
                *a = b;
            }
            for (column, &xi) in self.columns.iter().zip(x.iter()) {
                if let Some(w_block) = column.chunks(BLOCK).nth(block) {
                    for (a, &w) in acc.iter_mut().zip(w_block.iter()) {
                        *a += w * xi;
                    }
                }
            }
            for (o, &a) in out_block.iter_mut().zip(acc.iter()) {
                *o = a;
            }
        }
    }

    fn fill(
        &mut self,
        layer: usize,
        weight: &mut impl FnMut(usize, usize, usize) -> f32,
        bias: &mut impl FnMut(usize, usize) -> f32,
    ) {
        for (col, column) in self.columns.iter_mut().enumerate() {
            for (row, w) in column.iter_mut().enumerate() {
                *w = weight(layer, row, col);
            }
        }
        for (row, b) in self.bias.iter_mut().enumerate() {
            *b = bias(layer, row);
        }
    }

    /// Index of the first NaN or infinite parameter in PyTorch order (`weight` row-major,
    /// then `bias`).
    pub(crate) fn first_non_finite(&self) -> Option<usize> {
        for row in 0..OUT {
            for (col, column) in self.columns.iter().enumerate() {
                if column.get(row).is_some_and(|w| !w.is_finite()) {
                    return Some(row * IN + col);
                }
            }
        }
        self.bias
            .iter()
            .position(|b| !b.is_finite())
            .map(|i| IN * OUT + i)
    }

    fn clear(&mut self) {
        for column in self.columns.iter_mut() {
            column.fill(0.0);
        }
        self.bias.fill(0.0);
    }

    fn weight(&self, row: usize, col: usize) -> Option<f32> {
        self.columns.get(col)?.get(row).copied()
    }
}

/// xorshift64* (Vigna 2016): tiny, no_std, good enough for test networks.
struct XorShift(u64);

impl XorShift {
    fn new(seed: u64) -> Self {
        // The state must be non-zero; mixing in an odd constant keeps every seed usable.
        let state = seed ^ 0x9E37_79B9_7F4A_7C15;
        XorShift(if state == 0 { 1 } else { state })
    }

    /// Uniform in (-1, 1) with 23-bit resolution (exact in `f32`), never 0 or +-1.
    fn next_symmetric_unit(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 41; // top 23 bits
        ((bits as f32) + 0.5) / ((1u32 << 23) as f32) * 2.0 - 1.0
    }
}

/// Outputs accumulated together in [`Dense::forward`].
const BLOCK: usize = 32;

#[inline(always)]
pub(crate) fn leaky_relu<const N: usize>(values: &mut [f32; N]) {
    for v in values.iter_mut() {
        // NaN stays NaN (the comparison is false), as in PyTorch.
        *v = if *v < 0.0 { *v * LEAKY_RELU_SLOPE } else { *v };
    }
}

/// Per-feature input normalisation, `x' = (x - mean) / std`. Every mean is finite and
/// every std finite and positive (checked by [`Normalisation::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalisation {
    mean: [f32; OBSERVATION_LEN],
    std: [f32; OBSERVATION_LEN],
}

/// A normalisation feature with a non-finite mean or a std that is not finite and > 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NormalisationError {
    /// Index of the first bad feature (0..15, observation order).
    pub feature: usize,
}

impl core::fmt::Display for NormalisationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "normalisation of feature {} needs a finite mean and a finite std > 0",
            self.feature
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for NormalisationError {}

impl Normalisation {
    /// Checks and builds a normalisation.
    pub fn new(
        mean: [f32; OBSERVATION_LEN],
        std: [f32; OBSERVATION_LEN],
    ) -> Result<Self, NormalisationError> {
        for (feature, (m, s)) in mean.iter().zip(std.iter()).enumerate() {
            if !m.is_finite() || !s.is_finite() || *s <= 0.0 {
                return Err(NormalisationError { feature });
            }
        }
        Ok(Normalisation { mean, std })
    }

    /// Per-feature means.
    pub fn mean(&self) -> &[f32; OBSERVATION_LEN] {
        &self.mean
    }

    /// Per-feature standard deviations.
    pub fn std(&self) -> &[f32; OBSERVATION_LEN] {
        &self.std
    }

    /// The normalised input.
    pub fn apply(&self, x: &[f32; OBSERVATION_LEN]) -> [f32; OBSERVATION_LEN] {
        let mut out = *x;
        for ((v, m), s) in out.iter_mut().zip(self.mean.iter()).zip(self.std.iter()) {
            *v = (*v - m) / s;
        }
        out
    }
}

/// The 15-32-64-64-32-6 policy network with its optional input normalisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    pub(crate) normalisation: Option<Normalisation>,
    pub(crate) l0: Dense<15, 32>,
    pub(crate) l1: Dense<32, 64>,
    pub(crate) l2: Dense<64, 64>,
    pub(crate) l3: Dense<64, 32>,
    pub(crate) l4: Dense<32, 6>,
}

impl Mlp {
    /// All weights and biases zero, no normalisation. A `const fn`, so a firmware can
    /// place the model in a `static` and load a blob into it in place.
    pub const fn zeroed() -> Self {
        Mlp {
            normalisation: None,
            l0: Dense::ZERO,
            l1: Dense::ZERO,
            l2: Dense::ZERO,
            l3: Dense::ZERO,
            l4: Dense::ZERO,
        }
    }

    /// Builds a network from functions of the PyTorch indices: `weight(layer, row, col)`
    /// is `layers[layer].weight[row][col]` (row = output neuron, col = input neuron) and
    /// `bias(layer, row)` is `layers[layer].bias[row]`, `layer` in `0..5`.
    pub fn from_fn(
        mut weight: impl FnMut(usize, usize, usize) -> f32,
        mut bias: impl FnMut(usize, usize) -> f32,
    ) -> Self {
        let mut mlp = Mlp::zeroed();
        mlp.l0.fill(0, &mut weight, &mut bias);
        mlp.l1.fill(1, &mut weight, &mut bias);
        mlp.l2.fill(2, &mut weight, &mut bias);
        mlp.l3.fill(3, &mut weight, &mut bias);
        mlp.l4.fill(4, &mut weight, &mut bias);
        mlp
    }

    /// A pseudo-random network for tests, benchmarks and examples: every parameter of a
    /// layer with `n` inputs is uniform in `[-1/sqrt(n), 1/sqrt(n)]` (PyTorch's default
    /// `nn.Linear` init range), from xorshift64* streams seeded with `seed`.
    pub fn seeded(seed: u64) -> Self {
        let bound = |layer: usize| {
            let fan_in = LAYER_SIZES.get(layer).copied().unwrap_or(1) as f32;
            1.0 / libm::sqrtf(fan_in)
        };
        // Separate streams for weights and biases, so the fill order does not matter.
        let mut weights = XorShift::new(seed);
        let mut biases = XorShift::new(!seed);
        Mlp::from_fn(
            |layer, _, _| weights.next_symmetric_unit() * bound(layer),
            |layer, _| biases.next_symmetric_unit() * bound(layer),
        )
    }

    /// Resets to [`Mlp::zeroed`] in place (no 35 KiB temporary on the stack).
    pub(crate) fn clear(&mut self) {
        self.normalisation = None;
        self.l0.clear();
        self.l1.clear();
        self.l2.clear();
        self.l3.clear();
        self.l4.clear();
    }

    /// The same network with this input normalisation (or none).
    pub fn with_normalisation(mut self, normalisation: Option<Normalisation>) -> Self {
        self.normalisation = normalisation;
        self
    }

    /// The input normalisation, if any.
    pub fn normalisation(&self) -> Option<&Normalisation> {
        self.normalisation.as_ref()
    }

    /// Sets or clears the input normalisation in place.
    pub fn set_normalisation(&mut self, normalisation: Option<Normalisation>) {
        self.normalisation = normalisation;
    }

    /// `layers[layer].weight[row][col]` in PyTorch order; `None` out of range.
    pub fn weight(&self, layer: usize, row: usize, col: usize) -> Option<f32> {
        match layer {
            0 => self.l0.weight(row, col),
            1 => self.l1.weight(row, col),
            2 => self.l2.weight(row, col),
            3 => self.l3.weight(row, col),
            4 => self.l4.weight(row, col),
            _ => None,
        }
    }

    /// `layers[layer].bias[row]`; `None` out of range.
    pub fn bias(&self, layer: usize, row: usize) -> Option<f32> {
        match layer {
            0 => self.l0.bias.get(row).copied(),
            1 => self.l1.bias.get(row).copied(),
            2 => self.l2.bias.get(row).copied(),
            3 => self.l3.bias.get(row).copied(),
            4 => self.l4.bias.get(row).copied(),
            _ => None,
        }
    }

    /// The six raw outputs (Q-values or logits) for one observation vector, after the
    /// model's normalisation.
    pub fn forward(&self, input: &[f32; OBSERVATION_LEN]) -> [f32; ACTION_COUNT] {
        self.forward_tapped(input, |_, _| {})
    }

    /// [`Mlp::forward`], showing `tap` each layer's input (`layer` 0..5, after the
    /// normalisation or the previous layer's LeakyReLU): what post-training
    /// quantisation ([`crate::quant`]) calibrates on.
    #[inline(always)]
    pub(crate) fn forward_tapped(
        &self,
        input: &[f32; OBSERVATION_LEN],
        tap: impl FnMut(usize, &[f32]),
    ) -> [f32; ACTION_COUNT] {
        chain(
            self.normalisation.as_ref(),
            (&self.l0, &self.l1, &self.l2, &self.l3, &self.l4),
            input,
            tap,
        )
    }
}

/// A layer of the chain with `IN` inputs and `OUT` outputs: the `f32` [`Dense`] and the
/// int8 one (`crate::quant`) alike.
pub(crate) trait Layer<const IN: usize, const OUT: usize> {
    /// `out = W x + b`.
    fn apply(&self, x: &[f32; IN], out: &mut [f32; OUT]);
}

impl<const IN: usize, const OUT: usize> Layer<IN, OUT> for Dense<IN, OUT> {
    #[inline(always)]
    fn apply(&self, x: &[f32; IN], out: &mut [f32; OUT]) {
        self.forward(x, out);
    }
}

/// The forward pass, written once for every kind of layer: the normalisation, four
/// hidden layers with LeakyReLU, a linear output; `tap` sees each layer's input (`layer`
/// 0..5).
#[inline(always)]
pub(crate) fn chain<L0, L1, L2, L3, L4>(
    normalisation: Option<&Normalisation>,
    (l0, l1, l2, l3, l4): (&L0, &L1, &L2, &L3, &L4),
    input: &[f32; OBSERVATION_LEN],
    mut tap: impl FnMut(usize, &[f32]),
) -> [f32; ACTION_COUNT]
where
    L0: Layer<OBSERVATION_LEN, 32>,
    L1: Layer<32, 64>,
    L2: Layer<64, 64>,
    L3: Layer<64, 32>,
    L4: Layer<32, ACTION_COUNT>,
{
    let x = match normalisation {
        Some(n) => n.apply(input),
        None => *input,
    };
    let mut h32 = [0.0f32; 32];
    let mut h64 = [0.0f32; 64];
    let mut h64b = [0.0f32; 64];
    let mut out = [0.0f32; ACTION_COUNT];
    tap(0, &x);
    l0.apply(&x, &mut h32);
    leaky_relu(&mut h32);
    tap(1, &h32);
    l1.apply(&h32, &mut h64);
    leaky_relu(&mut h64);
    tap(2, &h64);
    l2.apply(&h64, &mut h64b);
    leaky_relu(&mut h64b);
    tap(3, &h64b);
    l3.apply(&h64b, &mut h32);
    leaky_relu(&mut h32);
    tap(4, &h32);
    l4.apply(&h32, &mut out);
    out
}

impl Policy for Mlp {
    fn decide(&self, observation: &Observation) -> Decision {
        let outputs = self.forward(observation.as_array());
        // argmax always returns 0..6; the fallback only keeps this panic-free.
        let action = Action::from_index(argmax(&outputs)).unwrap_or(Action::Hold);
        Decision { action, outputs }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_the_architecture() {
        assert_eq!(LAYER_COUNT, 5);
        assert_eq!(MULTIPLY_ADDS, 8864);
        assert_eq!(PARAMETER_COUNT, 9062);
        assert_eq!(MLP_BYTES, PARAMETER_COUNT * 4 + 4 + 2 * 15 * 4);
    }

    /// Seeded networks: weights and biases from separate streams, within PyTorch's
    /// default init bound 1/sqrt(fan_in) and spread over it.
    #[test]
    fn seeded_networks_follow_the_init_bound() {
        let m = Mlp::seeded(7);
        for (layer, &fan_in) in LAYER_SIZES.iter().take(LAYER_COUNT).enumerate() {
            let bound = 1.0 / libm::sqrtf(fan_in as f32);
            let outputs = LAYER_SIZES[layer + 1];
            let mut largest = 0.0_f32;
            for row in 0..outputs {
                for col in 0..fan_in {
                    let w = m.weight(layer, row, col).unwrap();
                    assert!(w.abs() < bound, "layer {layer}: {w} outside {bound}");
                    largest = largest.max(w.abs());
                }
            }
            assert!(
                largest > 0.9 * bound,
                "layer {layer}: spread only to {largest}"
            );
            for row in 0..outputs {
                let b = m.bias(layer, row).unwrap();
                assert!(b.abs() < bound, "layer {layer}: bias {b} outside {bound}");
            }
        }
        // The bias stream is not the weight stream.
        assert_ne!(m.bias(0, 0), m.weight(0, 0, 0));
        assert_ne!(Mlp::seeded(7), Mlp::seeded(8));
    }

    /// The normalisation is what was set, and it changes the forward pass.
    #[test]
    fn normalisation_is_kept_and_used() {
        let norm = Normalisation::new([1.0; OBSERVATION_LEN], [2.0; OBSERVATION_LEN]).unwrap();
        let plain = Mlp::seeded(3);
        let mut m = plain.clone();
        assert!(m.normalisation().is_none());
        m.set_normalisation(Some(norm));
        assert_eq!(m.normalisation(), Some(&norm));
        let x = [5.0; OBSERVATION_LEN];
        // (5 - 1) / 2 = 2 everywhere: the same as the plain network on 2s.
        assert_eq!(m.forward(&x), plain.forward(&[2.0; OBSERVATION_LEN]));
        assert_ne!(m.forward(&x), plain.forward(&x));
        m.set_normalisation(None);
        assert_eq!(m.forward(&x), plain.forward(&x));
    }

    #[test]
    fn a_bad_normalisation_names_its_feature() {
        use core::fmt::Write as _;
        let mut std = [1.0; OBSERVATION_LEN];
        std[4] = 0.0;
        let err = Normalisation::new([0.0; OBSERVATION_LEN], std).unwrap_err();
        assert_eq!(err, NormalisationError { feature: 4 });
        let mut text = heapless::String::<96>::new();
        write!(text, "{err}").unwrap();
        assert_eq!(
            text,
            "normalisation of feature 4 needs a finite mean and a finite std > 0"
        );
    }

    /// xorshift64* from state 1 against the sequence computed from Vigna's definition in
    /// Python (states 0x2000001, 0x4004000802801, ...; top 23 bits of the product).
    #[test]
    fn xorshift_matches_the_reference_sequence() {
        let mut r = XorShift(1);
        let unit = |bits: u32| (bits as f32 + 0.5) / 8_388_608.0 * 2.0 - 1.0;
        assert_eq!(r.next_symmetric_unit(), unit(2_355_815));
        assert_eq!(r.0, 0x200_0001);
        assert_eq!(r.next_symmetric_unit(), unit(5_629_907));
        assert_eq!(r.0, 0x4_0040_0080_2801);
        assert_eq!(r.next_symmetric_unit(), unit(6_088_838));
    }

    #[test]
    fn dense_layer_by_hand() {
        // W = [[1, 2], [-3, 0.5], [0, 4]], b = [0.5, -1, 2], x = [2, -1]
        let layer = Dense::<2, 3> {
            columns: [[1.0, -3.0, 0.0], [2.0, 0.5, 4.0]],
            bias: [0.5, -1.0, 2.0],
        };
        let mut out = [0.0; 3];
        layer.forward(&[2.0, -1.0], &mut out);
        // 0.5 + 2 - 2 = 0.5; -1 - 6 - 0.5 = -7.5; 2 + 0 - 4 = -2
        assert_eq!(out, [0.5, -7.5, -2.0]);
        leaky_relu(&mut out);
        assert_eq!(out, [0.5, -7.5 * 0.01, -2.0 * 0.01]);
    }

    #[test]
    fn tiny_path_through_the_whole_network_by_hand() {
        // Only a few non-zero parameters: neuron 0 carries 2*x0 + 0.5, neuron 1 carries
        // -x1 and goes negative so every hidden LeakyReLU scales it by 0.01.
        let mlp = Mlp::from_fn(
            |layer, row, col| match (layer, row, col) {
                (0, 0, 0) => 2.0,
                (0, 1, 1) => -1.0,
                (1..=3, r, c) if r == c && r < 2 => 1.0,
                (4, 0, 0) => 1.0,
                (4, 0, 1) => 1000.0,
                (4, 5, 0) => -1.0,
                _ => 0.0,
            },
            |layer, row| match (layer, row) {
                (0, 0) => 0.5,
                (4, 3) => 3.0,
                _ => 0.0,
            },
        );
        let mut x = [0.0; OBSERVATION_LEN];
        x[0] = 3.0;
        x[1] = 4.0;
        let out = mlp.forward(&x);
        // neuron 0: 6.5 through all layers; neuron 1: -4 * 0.01^4 = -4e-8 after 4 layers.
        let n1 = -4.0e-8f32;
        let expected = [6.5 + 1000.0 * n1, 0.0, 0.0, 3.0, 0.0, -6.5];
        for (o, e) in out.iter().zip(expected.iter()) {
            assert!((o - e).abs() < 1e-6, "{out:?} vs {expected:?}");
        }
        let decision = mlp.decide(&Observation(x));
        assert_eq!(decision.action, Action::ChangeLane);
        assert_eq!(decision.outputs, out);
    }

    #[test]
    fn from_fn_uses_pytorch_indices() {
        let mlp = Mlp::from_fn(
            |layer, row, col| (layer * 10_000 + row * 100 + col) as f32,
            |layer, row| -((layer * 100 + row) as f32),
        );
        assert_eq!(mlp.weight(1, 63, 31), Some(16331.0));
        assert_eq!(mlp.weight(0, 31, 14), Some(3114.0));
        assert_eq!(mlp.weight(0, 14, 31), None);
        assert_eq!(mlp.weight(5, 0, 0), None);
        assert_eq!(mlp.bias(4, 5), Some(-405.0));
        assert_eq!(mlp.bias(4, 6), None);
    }

    #[test]
    fn normalisation_is_applied_and_checked() {
        let mut mean = [0.0; OBSERVATION_LEN];
        let mut std = [1.0; OBSERVATION_LEN];
        mean[0] = 10.0;
        std[0] = 4.0;
        let n = Normalisation::new(mean, std).unwrap();
        let mut x = [1.0; OBSERVATION_LEN];
        x[0] = 18.0;
        let y = n.apply(&x);
        assert_eq!(y[0], 2.0);
        assert_eq!(y[1], 1.0);

        std[3] = 0.0;
        assert_eq!(
            Normalisation::new(mean, std),
            Err(NormalisationError { feature: 3 })
        );
        std[3] = 1.0;
        mean[7] = f32::NAN;
        assert_eq!(
            Normalisation::new(mean, std),
            Err(NormalisationError { feature: 7 })
        );
        mean[7] = 0.0;
        std[14] = f32::INFINITY;
        assert_eq!(
            Normalisation::new(mean, std),
            Err(NormalisationError { feature: 14 })
        );
    }

    #[test]
    fn nan_observation_does_not_panic() {
        let mlp = Mlp::seeded(1);
        let d = mlp.decide(&Observation([f32::NAN; OBSERVATION_LEN]));
        assert!(d.outputs.iter().all(|v| v.is_nan()));
        assert_eq!(d.action, Action::ChangeLane);
    }

    #[test]
    fn seeded_is_deterministic_and_in_range() {
        let a = Mlp::seeded(42);
        assert_eq!(a, Mlp::seeded(42));
        assert_ne!(a, Mlp::seeded(43));
        let bound = 1.0 / (15.0f32).sqrt();
        for row in 0..32 {
            for col in 0..15 {
                let w = a.weight(0, row, col).unwrap();
                assert!(w.abs() <= bound && w != 0.0);
            }
        }
    }
}
