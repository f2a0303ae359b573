//! K environments stepped in parallel, one worker thread (and one SUMO) each.
//!
//! The calling thread sends every worker its command, then collects the answers in env
//! order, so results are deterministic whatever the thread timing. A worker auto-resets its
//! environment after a truncated step and hands back the new episode's first observation.
//! Lockstep means every step waits for the slowest environment; the auto-reset is cheap
//! because the next episode was prepared in the background (`EnvConfig::prefetch_episode`),
//! but policies that act per environment are better served by [`super::run_parallel`].

use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

use controller::{Action, Observation};

use crate::seed::{derive, Stream};

use super::{Env, EnvConfig, EnvError, EventCounts, LoadSchedule, Step, Timing};

/// One environment's step result inside a [`VecEnv`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VecStep {
    /// The step as [`Env::step`] gave it.
    pub step: Step,
    /// After an auto-reset (the step was truncated): the first observation of the new
    /// episode, which is what the agent acts on next.
    pub reset_observation: Option<Observation>,
}

enum Command {
    Reset,
    Step(Action),
    Report,
}

enum Answer {
    Reset(Result<Observation, EnvError>),
    Step(Result<VecStep, EnvError>),
    Report(EventCounts, Timing),
}

struct Worker {
    commands: Sender<Command>,
    answers: Receiver<Answer>,
    thread: Option<JoinHandle<()>>,
}

/// Several environments behind one interface.
pub struct VecEnv {
    workers: Vec<Worker>,
}

fn serve(mut env: Env, commands: Receiver<Command>, answers: Sender<Answer>) {
    while let Ok(command) = commands.recv() {
        let answer = match command {
            Command::Reset => Answer::Reset(env.reset()),
            Command::Step(action) => Answer::Step(env.step(action).and_then(|step| {
                let reset_observation = if step.truncated {
                    Some(env.reset()?)
                } else {
                    None
                };
                Ok(VecStep {
                    step,
                    reset_observation,
                })
            })),
            Command::Report => Answer::Report(*env.counters(), env.timing()),
        };
        if answers.send(answer).is_err() {
            break;
        }
    }
}

impl VecEnv {
    /// `k` environments; environment `i` gets the seed of environment `i`
    /// ([`Stream::Environment`]), as in [`EnvJob::split`](super::EnvJob::split).
    pub fn new(cfg: EnvConfig, k: usize) -> Result<VecEnv, EnvError> {
        Self::with_schedules(cfg, k, |_| None)
    }

    /// Like [`VecEnv::new`], with a load schedule per environment (`None`: fixed loads).
    pub fn with_schedules(
        cfg: EnvConfig,
        k: usize,
        schedule: impl Fn(usize) -> Option<Box<dyn LoadSchedule>>,
    ) -> Result<VecEnv, EnvError> {
        let mut workers = Vec::with_capacity(k);
        for i in 0..k {
            let mut env_cfg = cfg.clone();
            env_cfg.seed = derive(cfg.seed, Stream::Environment, i as u64);
            let mut env = Env::new(env_cfg)?;
            if let Some(s) = schedule(i) {
                env.set_load_schedule(s);
            }
            let (commands, command_rx) = channel();
            let (answer_tx, answers) = channel();
            let thread = std::thread::Builder::new()
                .name(format!("env-{i}"))
                .spawn(move || serve(env, command_rx, answer_tx))
                .map_err(|_| EnvError::Worker(i))?;
            workers.push(Worker {
                commands,
                answers,
                thread: Some(thread),
            });
        }
        Ok(VecEnv { workers })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// True when there are no environments.
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    fn broadcast(&self, make: impl Fn(usize) -> Command) -> Result<(), EnvError> {
        for (i, w) in self.workers.iter().enumerate() {
            w.commands.send(make(i)).map_err(|_| EnvError::Worker(i))?;
        }
        Ok(())
    }

    fn collect<T>(&self, take: impl Fn(Answer) -> Option<T>) -> Result<Vec<T>, EnvError> {
        self.workers
            .iter()
            .enumerate()
            .map(|(i, w)| {
                w.answers
                    .recv()
                    .ok()
                    .and_then(&take)
                    .ok_or(EnvError::Worker(i))
            })
            .collect()
    }

    /// Resets every environment (in parallel).
    pub fn reset(&mut self) -> Result<Vec<Observation>, EnvError> {
        self.broadcast(|_| Command::Reset)?;
        let all = self.collect(|a| match a {
            Answer::Reset(r) => Some(r),
            _ => None,
        })?;
        all.into_iter().collect()
    }

    /// Steps every environment with its action (in parallel); truncated ones auto-reset.
    pub fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        if actions.len() != self.workers.len() {
            return Err(EnvError::ActionCount {
                expected: self.workers.len(),
                got: actions.len(),
            });
        }
        self.broadcast(|i| Command::Step(actions.get(i).copied().unwrap_or(Action::Hold)))?;
        let all = self.collect(|a| match a {
            Answer::Step(r) => Some(r),
            _ => None,
        })?;
        all.into_iter().collect()
    }

    /// Counts and timing of each environment.
    pub fn reports(&self) -> Result<Vec<(EventCounts, Timing)>, EnvError> {
        self.broadcast(|_| Command::Report)?;
        self.collect(|a| match a {
            Answer::Report(c, t) => Some((c, t)),
            _ => None,
        })
    }

    /// The counts of all environments added up.
    pub fn counters(&self) -> Result<EventCounts, EnvError> {
        let mut total = EventCounts::default();
        for (c, _) in self.reports()? {
            total.add(&c);
        }
        Ok(total)
    }
}

impl Drop for VecEnv {
    fn drop(&mut self) {
        for w in &mut self.workers {
            // Closing the command channel ends the worker loop; its Env (and SUMO) drops.
            let (dead, _) = channel();
            w.commands = dead;
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}
