//! The same forward pass written with `nalgebra`'s static matrices, kept only to compare
//! against ours (feature `nalgebra`; the figures and the choice are in hil/README.md and
//! docs/PERFORMANCE.md). Not used by the controller.
//!
//! `nalgebra` forms `W x` column by column (`y = x_0 W[:,0]`, then `y += x_i W[:,i]`)
//! and the bias is added last, so each output is summed
//! `((w_0 x_0 + w_1 x_1) + ...) + b` rather than our `((b + w_0 x_0) + w_1 x_1) + ...`:
//! the outputs can differ from [`Mlp::forward`] in the last bits.

use nalgebra::{SMatrix, SVector};

use super::{Dense, Mlp, LEAKY_RELU_SLOPE};
use crate::action::ACTION_COUNT;
use crate::observation::OBSERVATION_LEN;

/// One layer as a static matrix and bias vector.
#[derive(Debug, Clone)]
struct Layer<const IN: usize, const OUT: usize> {
    weight: SMatrix<f32, OUT, IN>,
    bias: SVector<f32, OUT>,
}

impl<const IN: usize, const OUT: usize> Layer<IN, OUT> {
    fn of(dense: &Dense<IN, OUT>) -> Self {
        Layer {
            weight: SMatrix::from_fn(|row, col| {
                dense
                    .columns
                    .get(col)
                    .and_then(|c| c.get(row))
                    .copied()
                    .unwrap_or(0.0)
            }),
            bias: SVector::from_fn(|row, _| dense.bias.get(row).copied().unwrap_or(0.0)),
        }
    }

    #[inline(always)]
    fn forward(&self, x: &SVector<f32, IN>) -> SVector<f32, OUT> {
        self.weight * x + self.bias
    }
}

fn leaky<const N: usize>(v: SVector<f32, N>) -> SVector<f32, N> {
    v.map(|x| if x < 0.0 { x * LEAKY_RELU_SLOPE } else { x })
}

/// The network of an [`Mlp`] in `nalgebra` matrices.
#[derive(Debug, Clone)]
pub struct NalgebraMlp {
    normalisation: Option<super::Normalisation>,
    l0: Layer<15, 32>,
    l1: Layer<32, 64>,
    l2: Layer<64, 64>,
    l3: Layer<64, 32>,
    l4: Layer<32, 6>,
}

impl NalgebraMlp {
    /// The same weights, biases and normalisation as `mlp`.
    pub fn of(mlp: &Mlp) -> Self {
        NalgebraMlp {
            normalisation: mlp.normalisation,
            l0: Layer::of(&mlp.l0),
            l1: Layer::of(&mlp.l1),
            l2: Layer::of(&mlp.l2),
            l3: Layer::of(&mlp.l3),
            l4: Layer::of(&mlp.l4),
        }
    }

    /// The six raw outputs, as [`Mlp::forward`] computes them but with `nalgebra`.
    pub fn forward(&self, input: &[f32; OBSERVATION_LEN]) -> [f32; ACTION_COUNT] {
        let x = match &self.normalisation {
            Some(n) => n.apply(input),
            None => *input,
        };
        let x = SVector::<f32, 15>::from(x);
        let h = leaky(self.l0.forward(&x));
        let h = leaky(self.l1.forward(&h));
        let h = leaky(self.l2.forward(&h));
        let h = leaky(self.l3.forward(&h));
        self.l4.forward(&h).into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Close to ours, not necessarily bit for bit (module docs).
    #[test]
    fn it_computes_the_same_network() {
        let mlp = Mlp::seeded(5);
        let other = NalgebraMlp::of(&mlp);
        let mut x = [0.0f32; OBSERVATION_LEN];
        for (i, v) in x.iter_mut().enumerate() {
            *v = i as f32 * 0.37 - 2.0;
        }
        let (a, b) = (mlp.forward(&x), other.forward(&x));
        for (p, q) in a.iter().zip(b.iter()) {
            assert!((p - q).abs() <= 1e-5 * (1.0 + p.abs()), "{a:?} vs {b:?}");
        }
    }
}
