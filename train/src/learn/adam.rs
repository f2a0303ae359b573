//! Adam (Kingma and Ba 2015) over a list of libtorch parameters, with its moment estimates
//! and step count as plain tensors, so a checkpoint can hold the optimiser's whole state
//! (tch's own optimisers cannot be saved) and a resumed run continues exactly.

use tch::Tensor;

/// Adam with bias correction, PyTorch's defaults for the betas and epsilon.
#[derive(Debug)]
pub struct Adam {
    params: Vec<Tensor>,
    first: Vec<Tensor>,
    second: Vec<Tensor>,
    steps: i64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Adam over `params` (shallow clones of a VarStore's trainable variables).
    pub fn new(params: Vec<Tensor>, lr: f64) -> Adam {
        let first = params.iter().map(Tensor::zeros_like).collect();
        let second = params.iter().map(Tensor::zeros_like).collect();
        Adam {
            params,
            first,
            second,
            steps: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// Sets the learning rate (a schedule's value for the next steps).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// Scales the gradients so their global L2 norm is at most `max_norm` (0: no clip);
    /// returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let mut total = 0.0;
        for p in &self.params {
            let g = p.grad();
            if g.defined() {
                total += g
                    .pow_tensor_scalar(2)
                    .sum(tch::Kind::Double)
                    .double_value(&[]);
            }
        }
        let norm = total.sqrt();
        if max_norm > 0.0 && norm > max_norm {
            let scale = max_norm / (norm + 1e-6);
            tch::no_grad(|| {
                for p in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(scale);
                    }
                }
            });
        }
        norm
    }

    /// One update from the current gradients.
    pub fn step(&mut self) {
        self.steps += 1;
        let t = self.steps as f64;
        let correction1 = 1.0 - self.beta1.powf(t);
        let correction2 = 1.0 - self.beta2.powf(t);
        tch::no_grad(|| {
            for ((p, m), v) in self
                .params
                .iter_mut()
                .zip(&mut self.first)
                .zip(&mut self.second)
            {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let new_m = &*m * self.beta1 + &g * (1.0 - self.beta1);
                let new_v = &*v * self.beta2 + (&g * &g) * (1.0 - self.beta2);
                m.copy_(&new_m);
                v.copy_(&new_v);
                let update = (&new_m / correction1) / ((&new_v / correction2).sqrt() + self.eps);
                let _ = p.g_sub_(&(update * self.lr));
            }
        });
    }

    /// The state as named tensors under `prefix` (for a checkpoint).
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = vec![(format!("{prefix}.steps"), Tensor::from(self.steps))];
        for (i, (m, v)) in self.first.iter().zip(&self.second).enumerate() {
            out.push((format!("{prefix}.m{i}"), m.shallow_clone()));
            out.push((format!("{prefix}.v{i}"), v.shallow_clone()));
        }
        out
    }

    /// Restores the state written by [`Adam::state`]; `false` when something is missing or
    /// has the wrong shape (nothing is changed then).
    pub fn restore(&mut self, prefix: &str, tensors: &[(String, Tensor)]) -> bool {
        let find = |name: String| tensors.iter().find(|(n, _)| *n == name).map(|(_, t)| t);
        let Some(steps) = find(format!("{prefix}.steps")) else {
            return false;
        };
        let mut pairs = Vec::new();
        for (i, (m, v)) in self.first.iter().zip(&self.second).enumerate() {
            match (
                find(format!("{prefix}.m{i}")),
                find(format!("{prefix}.v{i}")),
            ) {
                (Some(a), Some(b)) if a.size() == m.size() && b.size() == v.size() => {
                    pairs.push((a, b));
                }
                _ => return false,
            }
        }
        tch::no_grad(|| {
            for ((m, v), (a, b)) in self.first.iter_mut().zip(&mut self.second).zip(pairs) {
                m.copy_(a);
                v.copy_(b);
            }
        });
        self.steps = steps.int64_value(&[]);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_each_parameter_by_the_learning_rate_against_its_gradient() {
        // Bias-corrected Adam's first step is lr * sign(g) (up to eps).
        let x = Tensor::from_slice(&[1.0_f32, -2.0, 3.0]).set_requires_grad(true);
        let mut adam = Adam::new(vec![x.shallow_clone()], 0.1);
        adam.zero_grad();
        let loss = (&x * &x).sum(tch::Kind::Float); // grad 2x
        loss.backward();
        adam.step();
        let after = Vec::<f32>::try_from(&x).unwrap();
        for (a, b) in after.iter().zip([0.9_f32, -1.9, 2.9]) {
            assert!((a - b).abs() < 1e-6, "{after:?}");
        }
    }

    #[test]
    fn minimises_a_quadratic_and_its_state_restores() {
        let x = Tensor::from_slice(&[5.0_f32, -3.0]).set_requires_grad(true);
        let mut adam = Adam::new(vec![x.shallow_clone()], 0.1);
        for _ in 0..500 {
            adam.zero_grad();
            ((&x - 1.0) * (&x - 1.0)).sum(tch::Kind::Float).backward();
            adam.step();
        }
        let v = Vec::<f32>::try_from(&x).unwrap();
        assert!(v.iter().all(|x| (x - 1.0).abs() < 1e-2), "{v:?}");
        let state = adam.state("opt");
        let y = Tensor::from_slice(&[0.0_f32, 0.0]).set_requires_grad(true);
        let mut other = Adam::new(vec![y.shallow_clone()], 0.1);
        assert!(other.restore("opt", &state));
        assert_eq!(other.steps, 500);
        assert!(!other.restore("missing", &state));
    }
}
