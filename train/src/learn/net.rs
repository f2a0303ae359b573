//! The paper's MLP in libtorch (15-32-64-64-32-N, LeakyReLU 0.01, linear output) with the
//! fixed input normalisation in front, and the copy of its weights into the vehicle's
//! [`controller::Mlp`], which is what acts in the environments and what the car runs.
//!
//! Contract: for the same weights and normalisation, [`Net::forward`] and
//! `controller::Mlp::forward` agree to float rounding (a test checks 1e-5 on 10,000
//! random states, and the same greedy action).

use controller::mlp::{LAYER_SIZES, LEAKY_RELU_SLOPE};
use controller::{Mlp, Normalisation, OBSERVATION_LEN};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::config::ObservationNormalisation;

/// An MLP with `outputs` outputs (6 for Q-values or logits, 1 for the critic).
#[derive(Debug)]
pub struct Net {
    layers: Vec<nn::Linear>,
    mean: Tensor,
    std: Tensor,
    normalisation: Option<Normalisation>,
}

impl Net {
    /// A freshly initialised network (PyTorch's default `nn.Linear` init) under `path`.
    pub fn new(path: &nn::Path<'_>, outputs: i64, norm: &ObservationNormalisation) -> Net {
        let mut sizes: Vec<i64> = LAYER_SIZES.iter().map(|&s| s as i64).collect();
        if let Some(last) = sizes.last_mut() {
            *last = outputs;
        }
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| nn::linear(path / format!("l{i}"), w[0], w[1], Default::default()))
            .collect();
        let normalisation = if norm.enabled {
            let mut mean = [0.0; OBSERVATION_LEN];
            let mut std = [1.0; OBSERVATION_LEN];
            mean.copy_from_slice(&norm.mean);
            std.copy_from_slice(&norm.std);
            Normalisation::new(mean, std).ok()
        } else {
            None
        };
        let (mean, std) = match &normalisation {
            Some(n) => (
                Tensor::from_slice(n.mean().as_slice()),
                Tensor::from_slice(n.std().as_slice()),
            ),
            None => (
                Tensor::zeros([OBSERVATION_LEN as i64], (Kind::Float, tch::Device::Cpu)),
                Tensor::ones([OBSERVATION_LEN as i64], (Kind::Float, tch::Device::Cpu)),
            ),
        };
        Net {
            layers,
            mean,
            std,
            normalisation,
        }
    }

    /// Outputs for a batch of raw observations `[n, 15]`.
    pub fn forward(&self, observations: &Tensor) -> Tensor {
        let mut x = (observations - &self.mean) / &self.std;
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x);
            if i < last {
                x = x.leaky_relu();
            }
        }
        x
    }

    /// The vehicle's network with these weights (only for 6 outputs: Q-values or logits).
    pub fn to_mlp(&self) -> Mlp {
        let weights: Vec<Vec<f32>> = self
            .layers
            .iter()
            .map(|l| Vec::<f32>::try_from(l.ws.flatten(0, -1)).unwrap_or_default())
            .collect();
        let biases: Vec<Vec<f32>> = self
            .layers
            .iter()
            .map(|l| {
                l.bs.as_ref()
                    .and_then(|b| Vec::<f32>::try_from(b).ok())
                    .unwrap_or_default()
            })
            .collect();
        Mlp::from_fn(
            |layer, row, col| {
                let inputs = LAYER_SIZES.get(layer).copied().unwrap_or(0);
                weights
                    .get(layer)
                    .and_then(|w| w.get(row * inputs + col))
                    .copied()
                    .unwrap_or(0.0)
            },
            |layer, row| {
                biases
                    .get(layer)
                    .and_then(|b| b.get(row))
                    .copied()
                    .unwrap_or(0.0)
            },
        )
        .with_normalisation(self.normalisation)
    }

    /// The weights and biases by name (`l<i>.weight`, `l<i>.bias`), for export.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            out.push((format!("l{i}.weight"), l.ws.shallow_clone()));
            if let Some(b) = &l.bs {
                out.push((format!("l{i}.bias"), b.shallow_clone()));
            }
        }
        out.push(("input.mean".to_string(), self.mean.shallow_clone()));
        out.push(("input.std".to_string(), self.std.shallow_clone()));
        out
    }
}

/// LeakyReLU's slope in tch is PyTorch's default, the controller's constant.
const _: () = assert!(LEAKY_RELU_SLOPE == 0.01);

/// A VarStore's variables as named tensors under `prefix` (for checkpoints).
pub fn store_tensors(prefix: &str, vs: &nn::VarStore) -> Vec<(String, Tensor)> {
    vs.variables()
        .into_iter()
        .map(|(name, t)| (format!("{prefix}.{name}"), t))
        .collect()
}

/// Copies the tensors [`store_tensors`] wrote under `prefix` back into `vs`; an error
/// names a missing tensor or a wrong shape (then `vs` may be partly restored).
pub fn restore_store(
    prefix: &str,
    vs: &mut nn::VarStore,
    tensors: &[(String, Tensor)],
) -> Result<(), String> {
    let mut vars = vs.variables();
    for (name, t) in vars.iter_mut() {
        let key = format!("{prefix}.{name}");
        let Some((_, saved)) = tensors.iter().find(|(n, _)| *n == key) else {
            return Err(format!("{key} missing"));
        };
        if saved.size() != t.size() {
            return Err(format!(
                "{key} has shape {:?}, expected {:?}",
                saved.size(),
                t.size()
            ));
        }
        tch::no_grad(|| t.copy_(saved));
    }
    Ok(())
}

/// A batch tensor `[n, 15]` of observations.
pub fn observation_batch(observations: &[[f32; OBSERVATION_LEN]]) -> Tensor {
    let flat: Vec<f32> = observations.iter().flatten().copied().collect();
    Tensor::from_slice(&flat).view([observations.len() as i64, OBSERVATION_LEN as i64])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn torch_and_the_vehicles_forward_pass_agree() {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let net = Net::new(&vs.root(), 6, &ObservationNormalisation::default());
        let mlp = net.to_mlp();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let states: Vec<[f32; OBSERVATION_LEN]> = (0..10_000)
            .map(|_| {
                let mut s = [0.0; OBSERVATION_LEN];
                for (i, x) in s.iter_mut().enumerate() {
                    *x = match i {
                        0..=6 => rng.gen_range(0.0..40.0),
                        11 => rng.gen_range(-200.0..200.0),
                        7..=12 => rng.gen_range(0.0..200.0),
                        _ => rng.gen_range(0..2) as f32,
                    };
                }
                s
            })
            .collect();
        let out = tch::no_grad(|| net.forward(&observation_batch(&states)));
        let torch: Vec<f32> = Vec::<f32>::try_from(out.flatten(0, -1)).unwrap();
        let mut worst = 0.0_f32;
        for (i, s) in states.iter().enumerate() {
            let ours = mlp.forward(s);
            let theirs = &torch[i * 6..i * 6 + 6];
            for (a, b) in ours.iter().zip(theirs) {
                worst = worst.max((a - b).abs());
            }
            let argmax = |v: &[f32]| {
                v.iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map(|(i, _)| i)
            };
            assert_eq!(
                argmax(&ours),
                argmax(theirs),
                "state {i}: {ours:?} vs {theirs:?}"
            );
        }
        assert!(worst < 1e-5, "largest difference {worst}");
    }
}
