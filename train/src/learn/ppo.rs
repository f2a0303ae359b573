//! PPO (Schulman et al. 2017) with a separate actor and critic (the paper's appendix):
//! rollouts of `ppo.rollout` decision steps gathered from K environments in lockstep, GAE
//! advantages ([`super::gae`]), normalised per rollout, the clipped surrogate with an
//! entropy bonus for the actor, a squared-error value loss for the critic, each with its
//! own Adam, `epochs` passes in shuffled minibatches.
//!
//! Acting samples from the softmax of the logits of the vehicle's own network
//! (`controller::Mlp`, refreshed from the actor after every update); the probabilities
//! the update compares against are those. Transitions: a terminal step (the attempt
//! ended) does not bootstrap; a truncated one (the episode's step budget) bootstraps from
//! the state after its action; a simulator-fault step is dropped, and the step before it
//! bootstraps from the state the faulty step started in. The rollout's last step of each
//! environment bootstraps too.

use std::time::Instant;

use controller::action::ACTION_COUNT;
use controller::{Action, Mlp, Observation, OBSERVATION_LEN};
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

use super::adam::Adam;
use super::config::LearnConfig;
use super::envs::Rollout;
use super::error::LearnError;
use super::gae;
use super::metrics::LearnerStats;
use super::net::{observation_batch, restore_store, store_tensors, Net};

/// The actor, the critic and their optimisers.
pub struct Ppo {
    actor_vs: nn::VarStore,
    critic_vs: nn::VarStore,
    actor: Net,
    critic: Net,
    actor_opt: Adam,
    critic_opt: Adam,
    /// The acting copy of the actor.
    pub policy: Mlp,
}

/// One transition of a rollout.
#[derive(Debug, Clone, Copy)]
struct Transition {
    observation: [f32; OBSERVATION_LEN],
    action: i64,
    log_prob: f32,
    reward: f32,
    next_observation: [f32; OBSERVATION_LEN],
    terminal: bool,
    cut: bool,
}

/// What a PPO checkpoint's `state.json` adds to the networks and optimisers.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PpoState {
    /// Updates done.
    pub updates: u64,
}

/// The probabilities of the softmax of `logits` (stable: the largest logit is subtracted).
pub fn softmax(logits: &[f32; ACTION_COUNT]) -> [f32; ACTION_COUNT] {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut p = [0.0; ACTION_COUNT];
    let mut sum = 0.0;
    for (pi, &l) in p.iter_mut().zip(logits) {
        *pi = (l - max).exp();
        sum += *pi;
    }
    for pi in &mut p {
        *pi /= sum;
    }
    p
}

/// Samples an action from the policy's softmax; returns it and its log-probability.
pub fn sample(policy: &Mlp, observation: &Observation, rng: &mut impl Rng) -> (Action, f32) {
    let p = softmax(&policy.forward(observation.as_array()));
    let mut x: f32 = rng.gen();
    let mut chosen = ACTION_COUNT - 1;
    for (i, &pi) in p.iter().enumerate() {
        if x < pi {
            chosen = i;
            break;
        }
        x -= pi;
    }
    let prob = p.get(chosen).copied().unwrap_or(1.0).max(1e-12);
    (
        Action::from_index(chosen).unwrap_or(Action::Hold),
        prob.ln(),
    )
}

impl Ppo {
    /// Fresh networks (initialised from `seed`).
    pub fn new(cfg: &LearnConfig, seed: u64) -> Ppo {
        tch::manual_seed(seed as i64);
        let actor_vs = nn::VarStore::new(tch::Device::Cpu);
        let critic_vs = nn::VarStore::new(tch::Device::Cpu);
        let actor = Net::new(&actor_vs.root(), ACTION_COUNT as i64, &cfg.observation);
        let critic = Net::new(&critic_vs.root(), 1, &cfg.observation);
        let actor_opt = Adam::new(actor_vs.trainable_variables(), cfg.ppo.actor_lr);
        let critic_opt = Adam::new(critic_vs.trainable_variables(), cfg.ppo.critic_lr);
        let policy = actor.to_mlp();
        Ppo {
            actor_vs,
            critic_vs,
            actor,
            critic,
            actor_opt,
            critic_opt,
            policy,
        }
    }

    /// Networks and optimiser moments as named tensors (a checkpoint's `tensors.ot`).
    pub fn tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = store_tensors("actor", &self.actor_vs);
        out.extend(store_tensors("critic", &self.critic_vs));
        out.extend(self.actor_opt.state("actor_opt"));
        out.extend(self.critic_opt.state("critic_opt"));
        out
    }

    /// Restores what [`Ppo::tensors`] wrote.
    pub fn restore(&mut self, tensors: &[(String, Tensor)]) -> Result<(), String> {
        restore_store("actor", &mut self.actor_vs, tensors)?;
        restore_store("critic", &mut self.critic_vs, tensors)?;
        if !self.actor_opt.restore("actor_opt", tensors)
            || !self.critic_opt.restore("critic_opt", tensors)
        {
            return Err("optimiser state missing or of the wrong shape".into());
        }
        self.policy = self.actor.to_mlp();
        Ok(())
    }

    /// The actor as named tensors (export).
    pub fn actor_tensors(&self) -> Vec<(String, Tensor)> {
        self.actor.named_tensors()
    }

    /// Gathers one rollout from the environments (starting at their observations, which it
    /// advances) and learns from it at the learning rates of `progress` (the share of the
    /// budget done).
    pub fn iteration(
        &mut self,
        cfg: &LearnConfig,
        progress: f64,
        rollout: &mut Rollout<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<LearnerStats, LearnError> {
        let Rollout {
            envs,
            observations,
            on_step,
            timing,
        } = rollout;
        let k = envs.len().max(1);
        let per_env = (cfg.ppo.rollout / k).max(1);
        let mut buffers: Vec<Vec<Transition>> = vec![Vec::with_capacity(per_env); k];
        for _ in 0..per_env {
            let chosen: Vec<(Action, f32)> = observations
                .iter()
                .map(|o| sample(&self.policy, o, rng))
                .collect();
            let actions: Vec<Action> = chosen.iter().map(|c| c.0).collect();
            let started = Instant::now();
            let results = envs.step(&actions)?;
            timing.env += started.elapsed();
            timing.steps += results.len() as u64;
            for (i, result) in results.iter().enumerate() {
                on_step(i, result);
                let s = &result.step;
                let (Some(buffer), Some(obs), Some(&(action, log_prob))) =
                    (buffers.get_mut(i), observations.get_mut(i), chosen.get(i))
                else {
                    continue;
                };
                if s.fault {
                    if let Some(last) = buffer.last_mut() {
                        last.cut = true;
                    }
                } else {
                    buffer.push(Transition {
                        observation: *obs.as_array(),
                        action: action.index() as i64,
                        log_prob,
                        reward: s.reward * cfg.reward_scale,
                        next_observation: *s.observation.as_array(),
                        terminal: s.terminated,
                        cut: s.truncated,
                    });
                }
                *obs = result.reset_observation.unwrap_or(s.observation);
            }
        }
        for b in &mut buffers {
            if let Some(last) = b.last_mut() {
                last.cut = true;
            }
        }
        let started = Instant::now();
        let factor = cfg.ppo.lr_factor(progress);
        self.actor_opt.set_lr(cfg.ppo.actor_lr * factor);
        self.critic_opt.set_lr(cfg.ppo.critic_lr * factor);
        let stats = self.update(cfg, &buffers, rng);
        let copy_started = Instant::now();
        self.policy = self.actor.to_mlp();
        timing.copy += copy_started.elapsed();
        timing.learn += started.elapsed();
        Ok(stats)
    }

    fn update(
        &mut self,
        cfg: &LearnConfig,
        buffers: &[Vec<Transition>],
        rng: &mut ChaCha8Rng,
    ) -> LearnerStats {
        let p = &cfg.ppo;
        let all: Vec<Transition> = buffers.iter().flatten().copied().collect();
        let n = all.len();
        if n == 0 {
            return LearnerStats::default();
        }
        let obs = observation_batch(&all.iter().map(|t| t.observation).collect::<Vec<_>>());
        let next = observation_batch(&all.iter().map(|t| t.next_observation).collect::<Vec<_>>());
        let (values, next_values) = tch::no_grad(|| {
            let v = self.critic.forward(&obs).squeeze_dim(1);
            let nv = self.critic.forward(&next).squeeze_dim(1);
            (
                Vec::<f32>::try_from(v).unwrap_or_default(),
                Vec::<f32>::try_from(nv).unwrap_or_default(),
            )
        });
        let mut advantages = Vec::with_capacity(n);
        let mut returns = Vec::with_capacity(n);
        let mut at = 0;
        for b in buffers {
            let range = at..at + b.len();
            at += b.len();
            let r: Vec<f32> = b.iter().map(|t| t.reward).collect();
            let term: Vec<bool> = b.iter().map(|t| t.terminal).collect();
            let cut: Vec<bool> = b.iter().map(|t| t.cut).collect();
            let (a, g) = gae::advantages(
                &r,
                values.get(range.clone()).unwrap_or_default(),
                next_values.get(range).unwrap_or_default(),
                &term,
                &cut,
                p.gamma,
                p.gae_lambda,
            );
            advantages.extend(a);
            returns.extend(g);
        }
        let mean = advantages.iter().sum::<f32>() / n as f32;
        let var = advantages.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / n as f32;
        let std = var.sqrt().max(1e-8);
        let advantages: Vec<f32> = advantages.iter().map(|a| (a - mean) / std).collect();

        let actions = Tensor::from_slice(&all.iter().map(|t| t.action).collect::<Vec<_>>());
        let old_log_probs = Tensor::from_slice(&all.iter().map(|t| t.log_prob).collect::<Vec<_>>());
        let adv = Tensor::from_slice(&advantages);
        let ret = Tensor::from_slice(&returns);
        let mut order: Vec<i64> = (0..n as i64).collect();
        let (mut policy_loss, mut value_loss, mut entropy, mut batches) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..p.epochs {
            order.shuffle(rng);
            for chunk in order.chunks(p.minibatch) {
                let idx = Tensor::from_slice(chunk);
                let o = obs.index_select(0, &idx);
                let a = actions.index_select(0, &idx);
                let lp_old = old_log_probs.index_select(0, &idx);
                let adv_b = adv.index_select(0, &idx);
                let ret_b = ret.index_select(0, &idx);

                let log_all = self.actor.forward(&o).log_softmax(-1, Kind::Float);
                let lp = log_all.gather(1, &a.unsqueeze(1), false).squeeze_dim(1);
                let ratio = (&lp - &lp_old).exp();
                let surrogate =
                    (&ratio * &adv_b).minimum(&(ratio.clamp(1.0 - p.clip, 1.0 + p.clip) * &adv_b));
                let pl = -surrogate.mean(Kind::Float);
                let ent = -(log_all.exp() * &log_all)
                    .sum_dim_intlist(-1, false, Kind::Float)
                    .mean(Kind::Float);
                let actor_loss = &pl - &ent * p.entropy_coef;
                self.actor_opt.zero_grad();
                actor_loss.backward();
                self.actor_opt.step_clipped(p.max_grad_norm);

                let v = self.critic.forward(&o).squeeze_dim(1);
                let vl = (&v - &ret_b).pow_tensor_scalar(2).mean(Kind::Float) * p.value_coef;
                self.critic_opt.zero_grad();
                vl.backward();
                self.critic_opt.step_clipped(p.max_grad_norm);

                policy_loss += pl.double_value(&[]);
                value_loss += vl.double_value(&[]);
                entropy += ent.double_value(&[]);
                batches += 1.0;
            }
        }
        LearnerStats {
            policy_loss: Some(policy_loss / batches),
            value_loss: Some(value_loss / batches),
            entropy: Some(entropy / batches),
            epsilon: None,
        }
    }
}
