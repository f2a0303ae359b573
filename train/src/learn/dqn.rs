//! DQN (Mnih et al. 2015) and Double DQN (van Hasselt et al. 2016), the paper's appendix:
//! experience replay, an epsilon-greedy policy with exponentially decaying epsilon, the
//! SmoothL1 loss, Adam, and a target network that follows the online one by soft updates
//! (`tau`, every `target_update_every` decision steps).
//!
//! Targets: `y = r + γ (1 - terminal) Q_target(s', a')` with `a' = argmax Q_target(s')`
//! (DQN) or `a' = argmax Q_online(s')` (Double DQN: the online network picks, the target
//! network rates). A terminal transition (the attempt ended) does not bootstrap; a
//! truncated one does, from the state after its action; a simulator-fault step never
//! enters the replay buffer.
//!
//! Acting is greedy on the vehicle's own network (`controller::Mlp`, refreshed from the
//! online network after every update), random with probability epsilon.

use std::time::{Duration, Instant};

use controller::action::ACTION_COUNT;
use controller::{Action, Mlp, Observation, Policy as _};
use join_env::VecStep;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use tch::nn;
use tch::{Kind, Tensor};

use super::adam::Adam;
use super::config::LearnConfig;
use super::envs::Rollout;
use super::error::LearnError;
use super::metrics::LearnerStats;
use super::net::{observation_batch, restore_store, store_tensors, Net};
use super::replay::{Replay, Transition};

/// What one counted decision step owes the learner.
#[derive(Debug, Clone, Copy)]
struct Owed {
    update: bool,
    soft_update: bool,
}

/// The online and target networks, the optimiser and the replay buffer.
pub struct Dqn {
    double: bool,
    online_vs: nn::VarStore,
    target_vs: nn::VarStore,
    online: Net,
    target: Net,
    /// (target, online) parameter pairs by name, shallow clones of both stores' tensors
    /// (the soft update mixes them in place; a restore copies into the same tensors).
    soft_pairs: Vec<(Tensor, Tensor)>,
    opt: Adam,
    /// The replay buffer.
    pub replay: Replay,
    /// The acting copy of the online network.
    pub policy: Mlp,
    /// Decision steps seen (drives epsilon and the update schedule).
    pub steps: u64,
}

impl Dqn {
    /// Fresh networks (the target a copy of the online one); `double` for Double DQN.
    pub fn new(cfg: &LearnConfig, seed: u64, double: bool) -> Dqn {
        tch::manual_seed(seed as i64);
        let online_vs = nn::VarStore::new(tch::Device::Cpu);
        let mut target_vs = nn::VarStore::new(tch::Device::Cpu);
        let online = Net::new(&online_vs.root(), ACTION_COUNT as i64, &cfg.observation);
        let target = Net::new(&target_vs.root(), ACTION_COUNT as i64, &cfg.observation);
        let _ = target_vs.copy(&online_vs);
        let online_vars = online_vs.variables();
        let soft_pairs = target_vs
            .variables()
            .into_iter()
            .filter_map(|(name, t)| online_vars.get(&name).map(|o| (t, o.shallow_clone())))
            .collect();
        let opt = Adam::new(online_vs.trainable_variables(), cfg.dqn.lr);
        let policy = online.to_mlp();
        Dqn {
            double,
            online_vs,
            target_vs,
            online,
            target,
            soft_pairs,
            opt,
            replay: Replay::new(cfg.dqn.replay),
            policy,
            steps: 0,
        }
    }

    /// The TD targets of a batch (no gradient).
    pub fn targets(
        &self,
        rewards: &Tensor,
        next: &Tensor,
        terminal: &Tensor,
        gamma: f64,
    ) -> Tensor {
        tch::no_grad(|| {
            let q_target = self.target.forward(next);
            let best = if self.double {
                self.online.forward(next).argmax(1, true)
            } else {
                q_target.argmax(1, true)
            };
            let q_next = q_target.gather(1, &best, false).squeeze_dim(1);
            rewards + q_next * (1.0 - terminal) * gamma
        })
    }

    fn update(&mut self, cfg: &LearnConfig, rng: &mut ChaCha8Rng) -> f64 {
        let d = &cfg.dqn;
        let batch = self.replay.sample(d.batch, rng);
        let obs = observation_batch(&batch.iter().map(|t| t.observation).collect::<Vec<_>>());
        let next = observation_batch(&batch.iter().map(|t| t.next_observation).collect::<Vec<_>>());
        let actions = Tensor::from_slice(
            &batch
                .iter()
                .map(|t| i64::from(t.action))
                .collect::<Vec<_>>(),
        );
        let rewards = Tensor::from_slice(&batch.iter().map(|t| t.reward).collect::<Vec<_>>());
        let terminal = Tensor::from_slice(
            &batch
                .iter()
                .map(|t| f32::from(u8::from(t.terminal)))
                .collect::<Vec<_>>(),
        );
        let y = self.targets(&rewards, &next, &terminal, f64::from(d.gamma));
        let q = self
            .online
            .forward(&obs)
            .gather(1, &actions.unsqueeze(1), false)
            .squeeze_dim(1);
        let loss = q.smooth_l1_loss(&y, tch::Reduction::Mean, d.huber_beta);
        self.opt.zero_grad();
        loss.backward();
        self.opt.step_clipped(d.max_grad_norm);
        loss.double_value(&[])
    }

    /// `target = tau * online + (1 - tau) * target`, one call per tensor (`t + tau (o - t)`).
    pub fn soft_update(&mut self, tau: f64) {
        tch::no_grad(|| {
            for (t, o) in &mut self.soft_pairs {
                let _ = t.lerp_(o, tau);
            }
        });
    }

    /// Epsilon-greedy on the acting network.
    pub fn act(&self, observation: &Observation, epsilon: f64, rng: &mut impl Rng) -> Action {
        if rng.gen::<f64>() < epsilon {
            Action::from_index(rng.gen_range(0..ACTION_COUNT)).unwrap_or(Action::Hold)
        } else {
            self.policy.decide(observation).action
        }
    }

    /// Runs `vec_steps` steps of all environments, learning as it goes.
    ///
    /// Actor and learner overlap, as in actor-learner systems: the updates owed for one
    /// step's transitions run while the environments carry out the next step, whose
    /// actions were therefore chosen by the acting network from before those updates (one
    /// step behind). The order of everything (actions, random draws, updates) is fixed,
    /// so a run is as reproducible as before.
    pub fn iteration(
        &mut self,
        cfg: &LearnConfig,
        rollout: &mut Rollout<'_>,
        rng: &mut ChaCha8Rng,
        vec_steps: usize,
    ) -> Result<LearnerStats, LearnError> {
        let Rollout {
            envs,
            observations,
            on_step,
            timing,
        } = rollout;
        let d = &cfg.dqn;
        let (mut loss_sum, mut losses) = (0.0, 0u64);
        let mut epsilon = d.epsilon(self.steps);
        let mut actions = self.act_all(observations, epsilon, rng);
        let started = Instant::now();
        let mut results = envs.step(&actions)?;
        timing.env += started.elapsed();
        for k in 0..vec_steps {
            timing.steps += results.len() as u64;
            let record_started = Instant::now();
            let owed = self.record(cfg, &actions, &results, observations, on_step);
            timing.learn += record_started.elapsed();
            let last = k + 1 == vec_steps;
            if !last {
                epsilon = d.epsilon(self.steps);
                actions = self.act_all(observations, epsilon, rng);
            }
            // The next step on its own thread while this one's updates run here.
            let overlap_started = Instant::now();
            let (next, env_time, learned) = std::thread::scope(|scope| {
                let stepping = (!last).then(|| {
                    let (envs, actions) = (&mut **envs, &actions);
                    scope.spawn(move || {
                        let started = Instant::now();
                        let r = envs.step(actions);
                        (r, started.elapsed())
                    })
                });
                let learned = self.learn_owed(cfg, &owed, rng, &mut timing.copy);
                match stepping.map(|h| h.join()) {
                    Some(Ok((r, t))) => (Some(r), t, learned),
                    // A panic in the environments' step is theirs: it goes on up.
                    Some(Err(panic)) => std::panic::resume_unwind(panic),
                    None => (None, Duration::ZERO, learned),
                }
            });
            // What the updates added to the wall time beyond the environments' step.
            timing.env += env_time;
            timing.learn += overlap_started.elapsed().saturating_sub(env_time);
            loss_sum += learned.0;
            losses += learned.1;
            match next {
                Some(r) => results = r?,
                None => break,
            }
        }
        Ok(LearnerStats {
            policy_loss: None,
            value_loss: (losses > 0).then(|| loss_sum / losses as f64),
            entropy: None,
            epsilon: Some(epsilon),
        })
    }

    /// Epsilon-greedy actions for every environment.
    fn act_all(
        &self,
        observations: &[Observation],
        epsilon: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Action> {
        observations
            .iter()
            .map(|o| self.act(o, epsilon, rng))
            .collect()
    }

    /// Takes one step's results: the transitions into the replay buffer, the next
    /// observations, the step count; returns, in order, what each counted step owes
    /// (an update, a soft update of the target network).
    fn record(
        &mut self,
        cfg: &LearnConfig,
        actions: &[Action],
        results: &[VecStep],
        observations: &mut [Observation],
        on_step: &mut dyn FnMut(usize, &VecStep),
    ) -> Vec<Owed> {
        let d = &cfg.dqn;
        let mut owed = Vec::with_capacity(results.len());
        for (i, result) in results.iter().enumerate() {
            on_step(i, result);
            let s = &result.step;
            let (Some(obs), Some(action)) = (observations.get_mut(i), actions.get(i)) else {
                continue;
            };
            if !s.fault {
                self.replay.push(Transition {
                    observation: *obs.as_array(),
                    action: action.index() as u8,
                    reward: s.reward * cfg.reward_scale,
                    next_observation: *s.observation.as_array(),
                    terminal: s.terminated,
                });
            }
            *obs = result.reset_observation.unwrap_or(s.observation);
            self.steps += 1;
            owed.push(Owed {
                update: self.replay.len() >= d.warmup && self.steps.is_multiple_of(d.train_every),
                soft_update: self.steps.is_multiple_of(d.target_update_every),
            });
        }
        owed
    }

    /// Carries out what the recorded steps owe, in order; the loss sum and the updates.
    fn learn_owed(
        &mut self,
        cfg: &LearnConfig,
        owed: &[Owed],
        rng: &mut ChaCha8Rng,
        copy_time: &mut Duration,
    ) -> (f64, u64) {
        let (mut loss_sum, mut losses) = (0.0, 0u64);
        for o in owed {
            if o.update {
                loss_sum += self.update(cfg, rng);
                losses += 1;
                let copy_started = Instant::now();
                self.policy = self.online.to_mlp();
                *copy_time += copy_started.elapsed();
            }
            if o.soft_update {
                self.soft_update(cfg.dqn.tau);
            }
        }
        (loss_sum, losses)
    }

    /// Networks, optimiser moments and the replay buffer as named tensors.
    pub fn tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = store_tensors("online", &self.online_vs);
        out.extend(store_tensors("target", &self.target_vs));
        out.extend(self.opt.state("opt"));
        let (items, next) = self.replay.parts();
        let n = items.len() as i64;
        let obs: Vec<f32> = items.iter().flat_map(|t| t.observation).collect();
        let next_obs: Vec<f32> = items.iter().flat_map(|t| t.next_observation).collect();
        let width = controller::OBSERVATION_LEN as i64;
        out.push((
            "replay.observation".into(),
            Tensor::from_slice(&obs).view([n, width]),
        ));
        out.push((
            "replay.next_observation".into(),
            Tensor::from_slice(&next_obs).view([n, width]),
        ));
        out.push((
            "replay.action".into(),
            Tensor::from_slice(
                &items
                    .iter()
                    .map(|t| i64::from(t.action))
                    .collect::<Vec<_>>(),
            ),
        ));
        out.push((
            "replay.reward".into(),
            Tensor::from_slice(&items.iter().map(|t| t.reward).collect::<Vec<_>>()),
        ));
        out.push((
            "replay.terminal".into(),
            Tensor::from_slice(
                &items
                    .iter()
                    .map(|t| i64::from(t.terminal))
                    .collect::<Vec<_>>(),
            ),
        ));
        out.push(("replay.next".into(), Tensor::from(next as i64)));
        out.push(("steps".into(), Tensor::from(self.steps as i64)));
        out
    }

    /// Restores what [`Dqn::tensors`] wrote.
    pub fn restore(&mut self, tensors: &[(String, Tensor)]) -> Result<(), String> {
        let find = |name: &str| tensors.iter().find(|(n, _)| n == name).map(|(_, t)| t);
        restore_store("online", &mut self.online_vs, tensors)?;
        restore_store("target", &mut self.target_vs, tensors)?;
        if !self.opt.restore("opt", tensors) {
            return Err("optimiser state missing or of the wrong shape".into());
        }
        let get = |name: &str| find(name).ok_or(format!("{name} missing"));
        let obs = Vec::<f32>::try_from(get("replay.observation")?.flatten(0, -1))
            .map_err(|e| e.to_string())?;
        let next_obs = Vec::<f32>::try_from(get("replay.next_observation")?.flatten(0, -1))
            .map_err(|e| e.to_string())?;
        let actions = Vec::<i64>::try_from(get("replay.action")?).map_err(|e| e.to_string())?;
        let rewards = Vec::<f32>::try_from(get("replay.reward")?).map_err(|e| e.to_string())?;
        let terminal = Vec::<i64>::try_from(get("replay.terminal")?).map_err(|e| e.to_string())?;
        let width = controller::OBSERVATION_LEN;
        let mut items = Vec::with_capacity(actions.len());
        for (i, ((&a, &r), &t)) in actions.iter().zip(&rewards).zip(&terminal).enumerate() {
            let mut o = [0.0; controller::OBSERVATION_LEN];
            let mut n = [0.0; controller::OBSERVATION_LEN];
            o.copy_from_slice(
                obs.get(i * width..(i + 1) * width)
                    .ok_or("replay observations short")?,
            );
            n.copy_from_slice(
                next_obs
                    .get(i * width..(i + 1) * width)
                    .ok_or("replay next observations short")?,
            );
            items.push(Transition {
                observation: o,
                action: u8::try_from(a).unwrap_or(0),
                reward: r,
                next_observation: n,
                terminal: t != 0,
            });
        }
        let next = get("replay.next")?.int64_value(&[]) as usize;
        self.replay = Replay::from_parts(self.replay.capacity(), items, next);
        self.steps = get("steps")?.int64_value(&[]) as u64;
        self.policy = self.online.to_mlp();
        Ok(())
    }

    /// The online network as named tensors (export).
    pub fn online_tensors(&self) -> Vec<(String, Tensor)> {
        self.online.named_tensors()
    }
}

/// Kind of the targets' dtype (f32 throughout).
const _: Kind = Kind::Float;

#[cfg(test)]
mod tests {
    use super::*;

    /// The soft update moves every target tensor by `tau` towards the online one, also
    /// after a checkpoint was restored into the stores.
    #[test]
    fn the_soft_update_mixes_every_target_tensor() {
        let cfg = LearnConfig::default();
        let mut d = Dqn::new(&cfg, 1, false);
        tch::manual_seed(7);
        let other = nn::VarStore::new(tch::Device::Cpu);
        let _ = Net::new(&other.root(), ACTION_COUNT as i64, &cfg.observation);
        let _ = d.target_vs.copy(&other);
        let restored = d.tensors();
        d.restore(&restored).unwrap();
        let before: Vec<(String, Tensor)> = d
            .target_vs
            .variables()
            .into_iter()
            .map(|(n, t)| (n, t.copy()))
            .collect();
        d.soft_update(0.25);
        let online = d.online_vs.variables();
        let after = d.target_vs.variables();
        assert_eq!(before.len(), 10);
        for (name, old) in &before {
            let expected = old * 0.75 + &online[name] * 0.25;
            let diff = (&after[name] - expected).abs().max().double_value(&[]);
            assert!(diff < 1e-6, "{name}: {diff}");
        }
    }

    /// The DDQN target by hand: the online network's argmax, rated by the target network.
    #[test]
    fn double_dqn_rates_the_online_choice_with_the_target_network() {
        let cfg = LearnConfig::default();
        let mut d = Dqn::new(&cfg, 1, true);
        // Make the two networks differ.
        tch::manual_seed(99);
        let other = nn::VarStore::new(tch::Device::Cpu);
        let _ = Net::new(&other.root(), ACTION_COUNT as i64, &cfg.observation);
        let _ = d.target_vs.copy(&other);
        let s = [[
            27.0_f32, 26.0, 28.0, 33.0, 33.0, 33.0, 33.0, 40.0, 30.0, 20.0, 15.0, -30.0, 60.0, 0.0,
            1.0,
        ]];
        let next = observation_batch(&s);
        let q_online: Vec<f32> = Vec::try_from(d.online.forward(&next).flatten(0, -1)).unwrap();
        let q_target: Vec<f32> = Vec::try_from(d.target.forward(&next).flatten(0, -1)).unwrap();
        let pick = |q: &[f32]| {
            q.iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap()
                .0
        };
        let r = Tensor::from_slice(&[1.5_f32]);
        let alive = Tensor::from_slice(&[0.0_f32]);
        let y: Vec<f32> = Vec::try_from(d.targets(&r, &next, &alive, 0.9)).unwrap();
        assert!((y[0] - (1.5 + 0.9 * q_target[pick(&q_online)])).abs() < 1e-5);
        // DQN takes the target network's own maximum.
        d.double = false;
        let y: Vec<f32> = Vec::try_from(d.targets(&r, &next, &alive, 0.9)).unwrap();
        assert!((y[0] - (1.5 + 0.9 * q_target[pick(&q_target)])).abs() < 1e-5);
        // A terminal transition does not bootstrap.
        let done = Tensor::from_slice(&[1.0_f32]);
        let y: Vec<f32> = Vec::try_from(d.targets(&r, &next, &done, 0.9)).unwrap();
        assert!((y[0] - 1.5).abs() < 1e-6);
    }
}
