//! # join-env
//!
//! The platoon-joining environment on the real SUMO (docs/MDP.md, Actions; Events; Reward;
//! Safety shield), on top of `sim-bridge`'s world: what the learners in `train`, the
//! Python package and the cross-crate tests step. It holds the MDP (events and their one
//! [`Judge`], the [reward](mod@reward), the shield's wiring), episodes, the parallel and vector
//! environments, [`seed`]s and [`loads`], and the car's controller in the loop
//! ([`car`]: the same events, judged by the same judge).
//!
//! One [`Env`] drives one SUMO through a [`sim_bridge::world::World`]. A decision step
//! applies one action (after the safety shield) for the decision interval (5 simulation
//! steps) and returns the next observation, the reward (docs/MDP.md, Reward) and, when the
//! join attempt (the *event*) ended, its [`Outcome`]. Simulation steps without a candidate
//! joiner are not decision steps: the environment runs the simulation on until the next
//! event starts, so [`Step::observation`] is always one the agent can act on.
//!
//! Several environments: [`run_parallel`] runs K of them fully independently (one thread,
//! one SUMO and one [`Agent`] each; the way to go for per-environment policies), and
//! [`VecEnv`] steps K in lockstep for batched acting.
//!
//! How an event ends is the [`Judge`]'s (docs/MDP.md, Events), the same one the car's
//! runtime uses. Choices where the paper is silent:
//! - An event is the whole maneuver. A landing behind the target hands the joiner to its
//!   platoon at once (SUMO's CACC closes the gap) and the decision that changed lanes
//!   lasts until the judge ends the event: completed join, collision, lost target, or a
//!   gap not closed in time. Its reward is that outcome's, with the landing's `r_r` and
//!   `r_u` on a success. A wrong landing is watched for the judge's aftermath (0.5 s),
//!   then the joiner becomes a one-vehicle platoon.
//! - A lane change that SUMO did not carry out within the interval counts as a lane-keeping
//!   step at 0 m/s².
//! - A timeout ends the event after the vehicle controller's own limit,
//!   [`ControllerConfig::max_decisions`](controller::ControllerConfig::max_decisions) of [`EnvConfig::controller`] (100 decisions, 50 s),
//!   so the simulated join and the car give up at the same point.
//! - An event still running when the episode is truncated is counted as
//!   [`EventCounts::interrupted`], never given an outcome. A veto (abandonment) earns
//!   [`RewardConfig::abandonment`](crate::reward::RewardConfig::abandonment) (the failure reward by default), a fault 0.
//! - A simulator-fault step ([`Step::fault`]) is no transition: its observation is the one
//!   from before the step (the simulator could not give another), it is neither terminal
//!   nor a truncation to bootstrap from, and a learner must drop it. It still ends the
//!   event ([`Outcome::Fault`]) and the episode (call [`Env::reset`]).
//! - A veto ends the event at once, without simulated time; the next joiner is looked for
//!   one decision interval later (the released joiner cruising meanwhile), never at the
//!   same instant, where the same joiner and observation would simply be vetoed again.
//! - On a step truncated by the episode budget in the middle of an event, the observation
//!   is the state the action led to (the one to bootstrap from).
//! - Between events a joiner is looked for every decision interval (not every simulation
//!   step): each look is a TraCI round trip.
//! - When SUMO dies or TraCI fails inside a step, the running event ends as
//!   [`Outcome::Fault`] and the step is truncated; [`Env::reset`] starts a new SUMO. A
//!   failure outside any event is counted in [`EventCounts::sumo_failures`].
//! - Seeds: episode `e` of an env with seed `s` uses the scenario and SUMO seed
//!   `derive(s, Episode, e)` and the world's selection seed `derive(s, Selection, e)`
//!   ([`crate::seed`]), so the same seed and the same actions give the same trajectory.
//! - CPU pinning ([`EnvConfig::pin_cpu`], off by default): the stepping thread and each
//!   episode's SUMO are pinned to one CPU, so their strict turn-taking stays on one core
//!   (a prefetching SUMO is pinned only when its episode begins).
//! - Episode prefetch ([`EnvConfig::prefetch_episode`], on by default): when an episode
//!   starts, a background thread already prepares the next one (scenario files, SUMO
//!   start, the 1200-step warm-up; nothing there depends on the agent), so a reset only
//!   waits for what is not done yet. The load schedule is therefore asked for episode
//!   `e + 1` when episode `e` starts. The trajectory is the same with or without it; a
//!   second SUMO runs during the prefetch, so turn it off to measure one SUMO strictly
//!   alone, or when there are fewer free cores than environments. An environment in
//!   sumo-gui ([`EnvConfig::gui`]) never prefetches: the next episode's window would open
//!   beside the one being watched.
#![warn(missing_docs)]

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use controller::shield::{Shield, ShieldOutcome, Verdict};
use controller::{observe, Action, Observation, Perception};
use sim_bridge::scenario::LoadPair;
use sim_bridge::world::{JoinEnd, Landing, World, WorldError};

use crate::reward::{reward, JerkSource, RewardCase};

pub mod car;
pub mod loads;
pub mod reward;
pub mod seed;

mod affinity;
mod config;
mod episode;
mod files;
mod judge;
mod ledger;
mod outcome;
mod pool;
mod prefetch;
mod settings;
mod step;
mod vec;

pub use config::{EnvConfig, EnvConfigError, LoadSchedule};
pub use files::write_atomic;
pub use judge::{
    attribute_conflicts, count_collisions, place_collision, place_collisions, CollisionPlace,
    ConflictCounts, EventTrack, Judge, Judgement, LandingFacts, LoggedCounts, ManeuverFacts,
    ManeuverSettings, PlacedCollision, AFTERMATH_S,
};
pub use outcome::{EventCounts, FailureReason, Outcome};
pub use settings::EnvSettings;
pub use step::{Step, StepInfo, Timing};

use episode::{find_joiner, Episodes, NoEvent};
use ledger::WorldCost;
pub(crate) use ledger::{WorldCounts, WorldLedger};
pub use pool::{run_parallel, run_parallel_until, Agent, Budget, EnvJob, EnvRun};
pub(crate) use prefetch::prepare_world;
use prefetch::{Prefetch, Prepared};
pub use vec::{VecEnv, VecStep};

/// The environment cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// A setting is out of its range.
    #[error(transparent)]
    Config(#[from] EnvConfigError),
    /// The car's ECU program could not be started (a car-in-the-loop run on a bus).
    #[error("the car's ECU: {0}")]
    Car(String),
    /// `step` after truncation (or before the first reset) without `reset`.
    #[error("the episode is over: call reset() first")]
    NeedsReset,
    /// SUMO could not be started (after retries).
    #[error("cannot start the simulation after {attempts} attempts: {source}")]
    Start {
        /// Attempts made.
        attempts: u32,
        /// The last error.
        source: WorldError,
    },
    /// No joiner appeared for `max_idle_steps` simulation steps.
    #[error("no candidate joiner for {0} simulation steps (load too low?)")]
    NoJoiner(u32),
    /// A worker thread of a [`VecEnv`] is gone.
    #[error("environment worker {0} stopped")]
    Worker(usize),
    /// Wrong number of actions for a [`VecEnv`].
    #[error("expected {expected} actions, got {got}")]
    ActionCount {
        /// Number of environments.
        expected: usize,
        /// Actions given.
        got: usize,
    },
}

#[derive(Debug, Clone)]
struct Event {
    id: u64,
    decision_steps: u32,
    previous_acceleration: f32,
    /// The one judge of how it ends.
    judge: Judge,
}

/// What a lane change behind the target looked like right after it happened.
#[derive(Debug, Clone, Copy)]
struct LandingSnapshot {
    perception: Perception,
}

/// How many times [`Env::reset`] (and a car-in-the-loop run) tries to start SUMO.
const START_ATTEMPTS: u32 = 3;

/// Books a failed start of SUMO (attempt `attempt`, 1 first): counted and logged; the
/// error to give up with when it is permanent or the attempts are used up, `None` to try
/// again.
pub(crate) fn start_failed(
    counts: &mut EventCounts,
    attempt: u32,
    error: WorldError,
) -> Option<EnvError> {
    counts.sumo_failures += 1;
    tracing::warn!(attempt, %error, "starting the simulation failed");
    (error.is_permanent() || attempt >= START_ATTEMPTS).then_some(EnvError::Start {
        attempts: attempt,
        source: error,
    })
}

/// One environment, one SUMO.
pub struct Env {
    cfg: EnvConfig,
    shield: Shield,
    schedule: Option<Box<dyn LoadSchedule>>,
    world: Option<World>,
    loads: LoadPair,
    episodes: Episodes,
    event: Option<Event>,
    next_event_id: u64,
    needs_reset: bool,
    last_observation: Observation,
    counts: EventCounts,
    timing: Timing,
    /// The counters and cost of the worlds already closed.
    ledger: WorldLedger,
    /// The shield's verdict of the step being taken (None when it allowed the action).
    step_verdict: Option<Verdict>,
    /// The next episode, being prepared.
    prefetch: Option<Prefetch>,
    /// Round trips and world time of prefetched worlds before they were handed over.
    background_worlds: sim_bridge::world::WorldTiming,
}

impl Drop for Env {
    fn drop(&mut self) {
        if let Some(p) = self.prefetch.take() {
            p.cancel();
        }
    }
}

impl Env {
    /// A new environment; SUMO starts at the first [`Env::reset`].
    /// The decision interval in seconds (from the steps and the step length) is written
    /// into the reward's and the shield's settings, so the three cannot disagree.
    pub fn new(cfg: EnvConfig) -> Result<Env, EnvError> {
        cfg.validate()?;
        let decision_interval_s = cfg.decision_interval_s();
        Ok(Env {
            shield: Shield::new(cfg.controller.shield, decision_interval_s),
            loads: cfg.loads,
            cfg,
            schedule: None,
            world: None,
            episodes: Episodes::default(),
            event: None,
            next_event_id: 0,
            needs_reset: true,
            last_observation: Observation::default(),
            counts: EventCounts::default(),
            timing: Timing::default(),
            ledger: WorldLedger::default(),
            step_verdict: None,
            prefetch: None,
            background_worlds: Default::default(),
        })
    }

    /// Sets the load curriculum (applies from the next reset).
    pub fn set_load_schedule(&mut self, schedule: Box<dyn LoadSchedule>) {
        self.schedule = Some(schedule);
    }

    /// Load pair of the running (or last) episode.
    pub fn loads(&self) -> LoadPair {
        self.loads
    }

    /// The counts so far.
    pub fn counters(&self) -> &EventCounts {
        &self.counts
    }

    /// The SUMO id of the joiner of the event that ended last (or was cut off by the end of
    /// its episode), to find that event again in SUMO's outputs and the logs; `None` before
    /// the first.
    pub fn last_event_joiner(&self) -> Option<&str> {
        self.ledger.last_joiner()
    }

    /// SUMO's own record of the collisions in the worlds closed so far, each placed among
    /// its world's events ([`crate::place_collision`]); the running world's join them when
    /// it closes (after [`Self::close`], every world's are here).
    pub fn sumo_collisions(&self) -> &[crate::PlacedCollision] {
        self.ledger.collisions()
    }

    /// The world of the running episode (for tests and tools).
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    /// Mutable access to the world, for tests and tools (e.g. [`World::refresh_all`] to
    /// read every vehicle); changing vehicles through it bypasses the environment.
    pub fn world_mut(&mut self) -> Option<&mut World> {
        self.world.as_mut()
    }

    /// The joiner's current perception, when an event is running.
    pub fn perception(&self) -> Option<Perception> {
        self.world.as_ref().and_then(World::perception)
    }

    /// Where the time went so far.
    pub fn timing(&mut self) -> Timing {
        let live = self.world.as_mut().map(WorldCost::of);
        self.timing
            .with_worlds(self.ledger.cost(live), self.background_worlds)
    }

    /// Ends the running world's SUMO; its counters stay in [`Env::counters`].
    fn close_world(&mut self) {
        if let Some(world) = self.world.take() {
            self.ledger.close(world);
        }
        self.sync_world_counts();
    }

    /// Starts a new episode: a new SUMO with the episode's loads and seed, the warm-up, and
    /// the simulation run on until the first joiner is chosen; returns its observation.
    pub fn reset(&mut self) -> Result<Observation, EnvError> {
        let started = Instant::now();
        let result = self.reset_inner();
        self.sync_world_counts();
        self.timing.env += started.elapsed();
        result
    }

    /// Brings the counters the live world keeps into [`Env::counters`].
    fn sync_world_counts(&mut self) {
        let live = self.world.as_ref().map(WorldCounts::of);
        self.ledger.sync(live, &mut self.counts);
    }

    /// Ends the running episode's SUMO (its log's error lines go into the counters); a
    /// running event stays counted as running. The next [`Env::step`] needs a reset.
    pub fn close(&mut self) {
        self.close_world();
        self.needs_reset = true;
    }

    fn reset_inner(&mut self) -> Result<Observation, EnvError> {
        if let Some(event) = self.event.take() {
            self.counts.interrupted += 1;
            self.ledger.track(event.judge.finish(self.world.as_ref()).1);
        }
        self.close_world();
        let mut attempt = 0;
        loop {
            attempt += 1;
            match self.start_episode() {
                Ok(obs) => return Ok(obs),
                Err(NoEvent::NoJoiner(n)) => return Err(EnvError::NoJoiner(n)),
                Err(NoEvent::World(e)) => {
                    self.close_world();
                    if let Some(failed) = start_failed(&mut self.counts, attempt, e) {
                        return Err(failed);
                    }
                }
            }
        }
    }

    fn loads_for(&mut self, episode: u64) -> LoadPair {
        match self.schedule.as_mut() {
            Some(s) => s.loads_for_episode(episode),
            None => self.cfg.loads,
        }
    }

    fn start_episode(&mut self) -> Result<Observation, NoEvent> {
        let episode = self.episodes.begin();
        let world = match self.prefetch.take() {
            Some(p) if p.episode == episode => {
                self.loads = p.loads;
                let prepared = p.handle.join().unwrap_or_else(|_| {
                    // A bug, not a SUMO fault: prepare the episode here instead.
                    tracing::error!(episode, "the episode prefetch thread panicked");
                    let started = Instant::now();
                    let world = prepare_world(&self.cfg, episode, p.loads, &AtomicBool::new(false));
                    Prepared {
                        world,
                        wall: started.elapsed(),
                    }
                });
                self.timing.background += prepared.wall;
                let world = prepared.world?;
                let t = world.timing();
                self.background_worlds.traci += t.traci;
                self.background_worlds.world += t.world;
                world
            }
            other => {
                if let Some(p) = other {
                    p.cancel();
                }
                self.loads = self.loads_for(episode);
                prepare_world(&self.cfg, episode, self.loads, &AtomicBool::new(false))?
            }
        };
        if let Some(cpu) = self.cfg.pin_cpu {
            let sumo = world.sumo_pid();
            if !(affinity::set(0, Some(cpu))
                && sumo.is_some_and(|pid| affinity::set(pid, Some(cpu))))
            {
                tracing::debug!(cpu, "pinning to the CPU failed; running unpinned");
            }
        }
        // With a window, the next episode's would open beside this one.
        if self.cfg.prefetch_episode && self.cfg.gui.is_none() {
            let loads = self.loads_for(episode + 1);
            self.prefetch = Prefetch::start(&self.cfg, episode + 1, loads);
        }
        self.world = Some(world);
        self.counts.episodes += 1;
        self.needs_reset = false;
        let obs = self.advance_to_event(true)?;
        Ok(obs)
    }

    /// Runs the simulation until a joiner is chosen and returns its first observation.
    /// `look_now`: look for a joiner before the first simulation step; false after an
    /// event that ended without simulated time (a veto), so the next decision comes at
    /// least one decision interval later and not at the same instant with the same joiner.
    fn advance_to_event(&mut self, look_now: bool) -> Result<Observation, NoEvent> {
        let world = self.world.as_mut().ok_or(NoEvent::NoJoiner(0))?;
        let road = world.config().road;
        // A joiner without a usable observation is not an event: it is let go.
        let obs = find_joiner(
            world,
            self.cfg.decision_interval(),
            self.cfg.max_idle_steps,
            look_now,
            true,
            |w| w.perception().and_then(|p| observe(&p, &road).ok()),
        )?;
        let previous_acceleration = match self.cfg.reward.jerk_source {
            JerkSource::Commanded => 0.0,
            JerkSource::Realised => world.perception().map_or(0.0, |p| p.ego.acceleration),
        };
        self.event = Some(Event {
            id: self.next_event_id,
            decision_steps: 0,
            previous_acceleration,
            judge: Judge::new(self.cfg.maneuver, &self.cfg.controller, world),
        });
        self.next_event_id += 1;
        self.counts.started += 1;
        self.episodes.event_started();
        self.last_observation = obs;
        Ok(obs)
    }

    /// Applies `action` (after the shield) for one decision interval.
    ///
    /// `Step::observation` is the observation to act on next: after an event ended
    /// (`terminated` without `truncated`) the first one of the next event; on truncation
    /// the one after this step. After `truncated`, call [`Env::reset`].
    pub fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        let started = Instant::now();
        let result = self.step_inner(action);
        self.sync_world_counts();
        self.timing.env += started.elapsed();
        result
    }

    fn step_inner(&mut self, requested: Action) -> Result<Step, EnvError> {
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        let Some(mut event) = self.event.take() else {
            return Err(EnvError::NeedsReset);
        };
        event.decision_steps += 1;
        self.counts.decision_steps += 1;
        self.timing.decision_steps += 1;
        self.episodes.decided();

        self.step_verdict = None;
        let Decided {
            mut outcome,
            kind,
            applied,
            refused,
        } = match self.run_decision(requested, &mut event) {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!(error = %e, "simulation failed during an event");
                Decided::fault(None, false)
            }
        };
        if refused {
            self.counts.shield_refusals += 1;
        }
        let terms = reward(&kind, &self.cfg.reward);
        let mut truncated = outcome == Some(Outcome::Fault);
        let event_id = event.id;
        let event_decision_step = event.decision_steps;
        let mut maneuver = None;
        if let Some(o) = &outcome {
            self.counts.record(o);
            maneuver = Some(self.finish_event(event.judge, Some(*o)));
        } else {
            self.event = Some(event);
        }
        if self.episodes.over(self.cfg.episode_decision_steps) {
            truncated = true;
        }

        let sim_time = self.world.as_ref().map_or(0.0, World::time);
        let mut observation = self.last_observation;
        if !truncated {
            let next = if let Some(o) = outcome {
                self.advance_to_event(o != Outcome::Abandoned).map_err(Some)
            } else {
                self.current_observation().ok_or(None)
            };
            match next {
                Ok(obs) => observation = obs,
                Err(Some(NoEvent::NoJoiner(n))) => {
                    // The traffic ran out of candidates after this episode's events (its
                    // demand is over): the episode ends here. A fresh episode without any
                    // candidate is still an error (`reset`).
                    tracing::info!(idle_steps = n, "no further joiner: the episode ends early");
                    truncated = true;
                }
                Err(cause) => {
                    if let Some(NoEvent::World(e)) = &cause {
                        tracing::warn!(error = %e, "simulation failed between events");
                    }
                    if let Some(lost) = self.event.take() {
                        // The running event lost its observation: a fault of the simulator.
                        self.counts.record(&Outcome::Fault);
                        outcome = Some(Outcome::Fault);
                        maneuver = Some(self.finish_event(lost.judge, Some(Outcome::Fault)));
                    } else {
                        self.counts.sumo_failures += 1;
                    }
                    truncated = true;
                }
            }
        } else if outcome.is_none() {
            // Cut off by the episode budget mid-event: the learner bootstraps from the
            // state the action led to (docs/MDP.md, Pitfalls of the paper's own implementation,
            // avoided), read before SUMO is closed.
            if let Some(obs) = self.current_observation() {
                observation = obs;
            }
        }
        if truncated {
            if let Some(event) = self.event.take() {
                self.counts.interrupted += 1;
                self.ledger.track(event.judge.finish(self.world.as_ref()).1);
            }
            self.needs_reset = true;
            self.close_world();
        }
        self.last_observation = observation;
        Ok(Step {
            observation,
            reward: terms.total(),
            outcome,
            terminated: outcome.is_some_and(|o| o != Outcome::Fault),
            truncated,
            fault: outcome == Some(Outcome::Fault),
            info: StepInfo {
                event: event_id,
                event_decision_step,
                maneuver,
                requested,
                applied,
                shield_refused: refused,
                shield_verdict: self.step_verdict.take(),
                terms,
                sim_time,
            },
        })
    }

    /// Books the end of an event (see [`WorldLedger::end_event`]).
    fn finish_event(&mut self, judge: Judge, outcome: Option<Outcome>) -> ManeuverFacts {
        self.ledger
            .end_event(judge, outcome, self.world.as_ref(), &mut self.counts)
    }

    fn current_observation(&self) -> Option<Observation> {
        let world = self.world.as_ref()?;
        observe(&world.perception()?, &world.config().road).ok()
    }

    /// The decision proper: shield, action, the interval's simulation steps, the outcome.
    fn run_decision(
        &mut self,
        requested: Action,
        event: &mut Event,
    ) -> Result<Decided, WorldError> {
        let interval = self.cfg.decision_interval();
        let max_steps = u32::from(self.cfg.controller.max_decisions);
        let Some(world) = self.world.as_mut() else {
            return Ok(Decided::fault(None, false));
        };
        let Some(before) = world.perception() else {
            return Ok(Decided::fault(None, false));
        };
        let outcome = self.shield.filter(&before, requested);
        // What a collision during an event is traced back with (`RUST_LOG=join_env=trace`).
        tracing::trace!(
            time_s = world.time(),
            ?requested,
            ?outcome,
            ego = ?before.ego,
            pm = ?before.predecessor_mixed,
            fm = ?before.follower_mixed,
            "decision"
        );
        self.step_verdict = match outcome {
            ShieldOutcome::Allowed => None,
            ShieldOutcome::Substituted(_, v) | ShieldOutcome::Vetoed(v) => Some(v),
        };
        let (applied, refused) = match outcome {
            ShieldOutcome::Allowed => (requested, false),
            ShieldOutcome::Substituted(a, _) => {
                event.judge.note_substitution(requested);
                (a, true)
            }
            ShieldOutcome::Vetoed(_) => {
                world.finish_join(JoinEnd::Released);
                return Ok(Decided::ended(
                    Outcome::Abandoned,
                    RewardCase::Abandoned,
                    None,
                    true,
                ));
            }
        };
        match applied.acceleration() {
            Some(a) => world.accelerate_joiner(a),
            None => world.change_lane_joiner(),
        }

        let mut landing: Option<LandingSnapshot> = None;
        let mut ran = 0;
        // The decision interval, and after a landing the gap closing (no decisions) until
        // the judge ends the event.
        while ran < interval || event.judge.after_lane_change() {
            let window = if ran < interval {
                interval - ran
            } else {
                interval
            };
            let step_s = world.scenario().config().step_length_s;
            let window = event.judge.window(world.time(), step_s, window);
            let advance = world.advance(window)?;
            ran += advance.steps;
            match event.judge.after(world, &advance.report) {
                Judgement::Running => {}
                Judgement::Landed => {
                    if let (Some(Landing::BehindTarget(_)), Some(p)) =
                        (world.landing(), world.perception())
                    {
                        landing = Some(LandingSnapshot { perception: p });
                    }
                    // SUMO's CACC closes the gap from here.
                    world.join_platoon();
                }
                Judgement::Ended(outcome) => {
                    let success = matches!(outcome, Outcome::Success { .. });
                    world.finish_join(if success {
                        JoinEnd::Joined
                    } else {
                        JoinEnd::Released
                    });
                    let kind = match (outcome, landing) {
                        (Outcome::Collision, _) => RewardCase::Collision,
                        (Outcome::Success { .. }, Some(snap)) => match snap.perception.target {
                            Some(target) => RewardCase::Success {
                                joiner: snap.perception.ego,
                                target,
                                following_leader: snap.perception.following_leader,
                            },
                            None => RewardCase::Neutral,
                        },
                        (Outcome::Success { .. }, None) => RewardCase::Neutral,
                        _ => RewardCase::Failure,
                    };
                    return Ok(Decided::ended(outcome, kind, Some(applied), refused));
                }
            }
        }

        if event.decision_steps >= max_steps {
            world.finish_join(JoinEnd::Released);
            return Ok(Decided::ended(
                Outcome::Failure(FailureReason::Timeout),
                RewardCase::Failure,
                Some(applied),
                refused,
            ));
        }
        let Some(after) = world.perception() else {
            return Ok(Decided::fault(Some(applied), refused));
        };
        let acceleration = match self.cfg.reward.jerk_source {
            JerkSource::Commanded => applied.acceleration().unwrap_or(0.0),
            JerkSource::Realised => after.ego.acceleration,
        };
        let kind = RewardCase::KeepLane {
            joiner: after.ego,
            predecessor_mixed: after.predecessor_mixed,
            follower_mixed: after.follower_mixed,
            acceleration,
            previous_acceleration: event.previous_acceleration,
            duration_s: self.cfg.decision_interval_s(),
        };
        event.previous_acceleration = acceleration;
        Ok(Decided {
            outcome: None,
            kind,
            applied: Some(applied),
            refused,
        })
    }
}

/// What one decision step came to.
struct Decided {
    /// How the event ended, if it did.
    outcome: Option<Outcome>,
    /// What the reward is computed from.
    kind: RewardCase,
    /// The action carried out (after the shield), if any.
    applied: Option<Action>,
    /// The shield refused the requested action.
    refused: bool,
}

impl Decided {
    /// The step ended the event with `outcome`, rewarded as `kind`.
    fn ended(outcome: Outcome, kind: RewardCase, applied: Option<Action>, refused: bool) -> Self {
        Decided {
            outcome: Some(outcome),
            kind,
            applied,
            refused,
        }
    }

    /// The world could not say what happened: the event ends as a fault, no reward.
    fn fault(applied: Option<Action>, refused: bool) -> Self {
        Decided::ended(Outcome::Fault, RewardCase::Neutral, applied, refused)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The decision interval in seconds is derived from the steps per decision and the
    /// scenario's step length, and the shield predicts exactly that far (it is not a
    /// setting of its own that could disagree).
    #[test]
    fn the_shield_looks_ahead_one_decision_interval() {
        let mut cfg = EnvConfig::default();
        cfg.controller.decision_every = 4;
        cfg.controller.tick_ms = 50;
        cfg.scenario.step_length_s = 0.05;
        assert!((cfg.decision_interval_s() - 0.2).abs() < 1e-6);
        let env = Env::new(cfg).unwrap();
        assert!((env.shield.decision_interval_s() - 0.2).abs() < 1e-6);
        assert!((EnvConfig::default().decision_interval_s() - 0.5).abs() < 1e-6);
    }
}
