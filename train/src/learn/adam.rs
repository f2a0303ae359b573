//! Adam (Kingma and Ba 2015) over a list of libtorch parameters, with its moment estimates
//! and step count as plain tensors, so a checkpoint can hold the optimiser's whole state
//! (tch's own optimisers cannot be saved) and a resumed run continues exactly.
//!
//! The moments are kept as one flat tensor over all parameters, and a step (with its
//! gradient clipping) works on the gradients concatenated: the same element-wise
//! arithmetic as one parameter at a time, in a handful of libtorch calls instead of a
//! dozen per parameter, which is most of an update's cost for networks this small. A
//! checkpoint still holds one moment tensor per parameter, in its shape.

use tch::{Kind, Tensor};

/// Adam with bias correction, PyTorch's defaults for the betas and epsilon.
#[derive(Debug)]
pub struct Adam {
    params: Vec<Tensor>,
    /// Each parameter's element count, in order (the flat tensors' segments).
    sizes: Vec<i64>,
    first: Tensor,
    second: Tensor,
    steps: i64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Adam over `params` (shallow clones of a VarStore's trainable variables).
    pub fn new(params: Vec<Tensor>, lr: f64) -> Adam {
        let sizes: Vec<i64> = params.iter().map(|p| p.numel() as i64).collect();
        let total: i64 = sizes.iter().sum();
        let zeros = || Tensor::zeros([total], (Kind::Float, tch::Device::Cpu));
        Adam {
            params,
            sizes,
            first: zeros(),
            second: zeros(),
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

    /// All gradients as one flat tensor; a parameter without one contributes zeros.
    fn flat_grad(&self) -> Tensor {
        let grads: Vec<Tensor> = self
            .params
            .iter()
            .map(|p| {
                let g = p.grad();
                if g.defined() {
                    g.flatten(0, -1)
                } else {
                    Tensor::zeros([p.numel() as i64], (Kind::Float, tch::Device::Cpu))
                }
            })
            .collect();
        Tensor::cat(&grads, 0)
    }

    /// One update from the current gradients, scaled first so that their global L2 norm
    /// is at most `max_norm` (0: no clipping); returns the norm before clipping.
    pub fn step_clipped(&mut self, max_norm: f64) -> f64 {
        tch::no_grad(|| {
            let mut g = self.flat_grad();
            let norm = g
                .pow_tensor_scalar(2)
                .sum(Kind::Double)
                .double_value(&[])
                .sqrt();
            if max_norm > 0.0 && norm > max_norm {
                let _ = g.g_mul_scalar_(max_norm / (norm + 1e-6));
            }
            self.steps += 1;
            let t = self.steps as f64;
            let correction1 = 1.0 - self.beta1.powf(t);
            let correction2 = 1.0 - self.beta2.powf(t);
            let new_m = &self.first * self.beta1 + &g * (1.0 - self.beta1);
            let new_v = &self.second * self.beta2 + (&g * &g) * (1.0 - self.beta2);
            self.first.copy_(&new_m);
            self.second.copy_(&new_v);
            let update = (&new_m / correction1) / ((&new_v / correction2).sqrt() + self.eps);
            let update = update * self.lr;
            for (p, u) in self
                .params
                .iter_mut()
                .zip(update.split_with_sizes(&self.sizes, 0))
            {
                let _ = p.g_sub_(&u.view_as(p));
            }
            norm
        })
    }

    /// One update from the current gradients, unclipped.
    pub fn step(&mut self) {
        self.step_clipped(0.0);
    }

    /// The state as named tensors under `prefix` (for a checkpoint): the step count and
    /// each parameter's moments in its shape (`m<i>`, `v<i>`).
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = vec![(format!("{prefix}.steps"), Tensor::from(self.steps))];
        let firsts = self.first.split_with_sizes(&self.sizes, 0);
        let seconds = self.second.split_with_sizes(&self.sizes, 0);
        for (i, ((m, v), p)) in firsts.iter().zip(&seconds).zip(&self.params).enumerate() {
            out.push((format!("{prefix}.m{i}"), m.view_as(p).copy()));
            out.push((format!("{prefix}.v{i}"), v.view_as(p).copy()));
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
        let (mut firsts, mut seconds) = (Vec::new(), Vec::new());
        for (i, p) in self.params.iter().enumerate() {
            match (
                find(format!("{prefix}.m{i}")),
                find(format!("{prefix}.v{i}")),
            ) {
                (Some(a), Some(b)) if a.size() == p.size() && b.size() == p.size() => {
                    firsts.push(a.flatten(0, -1));
                    seconds.push(b.flatten(0, -1));
                }
                _ => return false,
            }
        }
        tch::no_grad(|| {
            self.first.copy_(&Tensor::cat(&firsts, 0));
            self.second.copy_(&Tensor::cat(&seconds, 0));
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

    /// The per-parameter Adam with global-norm clipping, written out one tensor at a time
    /// (PyTorch's `clip_grad_norm_` then `Adam.step`), against the flat one.
    #[test]
    fn the_flat_step_is_the_per_parameter_step() {
        tch::manual_seed(3);
        let shapes: [&[i64]; 3] = [&[4, 3], &[4], &[2, 4]];
        let params: Vec<Tensor> = shapes
            .iter()
            .map(|s| Tensor::randn(*s, (Kind::Float, tch::Device::Cpu)).set_requires_grad(true))
            .collect();
        let reference: Vec<Tensor> = params.iter().map(|p| p.detach().copy()).collect();
        let mut ref_m: Vec<Tensor> = reference.iter().map(Tensor::zeros_like).collect();
        let mut ref_v: Vec<Tensor> = reference.iter().map(Tensor::zeros_like).collect();
        let mut adam = Adam::new(params.iter().map(Tensor::shallow_clone).collect(), 0.01);
        let (b1, b2, eps, lr, max_norm) = (0.9, 0.999, 1e-8, 0.01, 0.5);
        for step in 1..=5 {
            let grads: Vec<Tensor> = shapes
                .iter()
                .map(|s| Tensor::randn(*s, (Kind::Float, tch::Device::Cpu)) * 3.0)
                .collect();
            adam.zero_grad();
            let loss: Tensor = params
                .iter()
                .zip(&grads)
                .map(|(p, g)| (p * g).sum(Kind::Float))
                .fold(Tensor::from(0.0_f32), |a, b| a + b);
            loss.backward();
            let norm = adam.step_clipped(max_norm);
            let total: f64 = grads
                .iter()
                .map(|g| g.pow_tensor_scalar(2).sum(Kind::Double).double_value(&[]))
                .sum::<f64>()
                .sqrt();
            assert!((norm - total).abs() < 1e-9 * total.max(1.0));
            let scale = if total > max_norm {
                max_norm / (total + 1e-6)
            } else {
                1.0
            };
            let t = f64::from(step);
            for i in 0..shapes.len() {
                let g = &grads[i] * scale;
                ref_m[i] = &ref_m[i] * b1 + &g * (1.0 - b1);
                ref_v[i] = &ref_v[i] * b2 + (&g * &g) * (1.0 - b2);
                let update = (&ref_m[i] / (1.0 - b1.powf(t)))
                    / ((&ref_v[i] / (1.0 - b2.powf(t))).sqrt() + eps);
                let next = &reference[i] - update * lr;
                reference[i].detach().copy_(&next);
            }
            for (p, r) in params.iter().zip(&reference) {
                let diff = (p - r).abs().max().double_value(&[]);
                assert!(diff < 1e-6, "step {step}: {diff}");
            }
        }
        let state = adam.state("opt");
        for (i, s) in shapes.iter().enumerate() {
            let m = &state
                .iter()
                .find(|(n, _)| *n == format!("opt.m{i}"))
                .unwrap()
                .1;
            assert_eq!(m.size(), s.to_vec(), "moments keep the parameter's shape");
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
