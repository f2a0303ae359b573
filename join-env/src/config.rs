//! What an environment is configured with.

use controller::shield::{BrakingModel, Rule, ShieldConfig, ShieldMode};
use controller::ControllerConfig;
use sim_bridge::scenario::{FieldDraw, LoadPair, ScenarioConfig};
use sim_bridge::world::{GuiConfig, WorldConfig};

use super::ManeuverSettings;
use crate::reward::RewardConfig;

/// Chooses the load pair of each episode (the curriculum hook).
pub trait LoadSchedule: Send {
    /// The load pair for episode `episode` (0-based).
    fn loads_for_episode(&mut self, episode: u64) -> LoadPair;
}

impl<F: FnMut(u64) -> LoadPair + Send> LoadSchedule for F {
    fn loads_for_episode(&mut self, episode: u64) -> LoadPair {
        self(episode)
    }
}

/// Everything that defines an environment.
#[derive(Debug, Clone)]
pub struct EnvConfig {
    /// Road, vehicles and demand; `load` and `seed` are replaced per episode.
    pub scenario: ScenarioConfig,
    /// Scenario fields drawn anew for every episode on top of `scenario` (domain
    /// randomisation; empty: every episode the same scenario).
    pub scenario_draws: Vec<FieldDraw>,
    /// How the world runs its vehicles; `None` derives it from the scenario.
    pub world: Option<WorldConfig>,
    /// Master seed.
    pub seed: u64,
    /// Loads when no [`LoadSchedule`] is set.
    pub loads: LoadPair,
    /// Simulation steps before the first decision (docs/MDP.md: 1200).
    pub warmup_steps: u32,
    /// Decision steps per episode (docs/MDP.md: 1000); `None` never truncates.
    pub episode_decision_steps: Option<u32>,
    /// Simulation steps without any candidate joiner before giving up with an error.
    pub max_idle_steps: u32,
    /// The vehicle controller's configuration; the environment takes from it what the car
    /// and the simulated join must share: the decision period (`decision_every` ticks of
    /// `tick_ms`, one simulation step per tick), the safety shield (`shield`; mode off by
    /// default here) and the event's decision limit (`max_decisions`, a timeout after it).
    pub controller: ControllerConfig,
    /// Reward switches.
    pub reward: RewardConfig,
    /// Prepare the next episode (scenario, SUMO start, warm-up) in the background while
    /// this one runs (see the module docs); never with [`EnvConfig::gui`], where it would
    /// open a second window.
    pub prefetch_episode: bool,
    /// Pin the thread that steps the environment, and its SUMO, to this CPU (Linux; see
    /// the module docs). `None` (default) leaves scheduling to the OS.
    pub pin_cpu: Option<usize>,
    /// Overrides the world's [`WorldConfig::max_coarse_steps`] (1: exact single
    /// stepping); `None` keeps the world's.
    pub max_coarse_steps: Option<u32>,
    /// Overrides the world's [`WorldConfig::release_guard_s`] (0: SUMO's ACC takes a
    /// released joiner at once); `None` keeps the world's.
    pub release_guard_s: Option<f64>,
    /// Turns on the world's floor for every mixed-lane CAV
    /// ([`WorldConfig::mixed_cav_floor`]): the car's cruise law drives one under SUMO's ACC
    /// whenever staying behind the vehicle ahead needs it; off by default (the paper's
    /// world; on, the world steps singly).
    pub mixed_cav_floor: bool,
    /// Equip every vehicle with SUMO's SSM device (`sim_bridge::ssm_log`) and read its
    /// conflicts against the events, beside the collision output; off by default (it
    /// slows SUMO down).
    pub ssm: bool,
    /// When an event is a completed join, and how long gap closing may take
    /// (docs/MDP.md, Events).
    pub maneuver: ManeuverSettings,
    /// Run every episode in sumo-gui, one after the other (`sim_bridge::world` shows the
    /// join's roles in colour); `None` (default): headless.
    pub gui: Option<GuiConfig>,
}

impl EnvConfig {
    /// The learning environment's braking model for the shield's keep-lane braking rule:
    /// the immediate one, which the paper's study trained and was evaluated under, while
    /// the car's default ([`ShieldConfig::DEFAULT`]) is the lagged one. Kept so that a
    /// learn configuration pinned without the key reads the rule it was trained under.
    pub const LEARNING_BRAKING: BrakingModel = BrakingModel::Immediate;

    /// Simulation steps per decision step: the controller's `decision_every` ticks, one
    /// simulation step each (docs/MDP.md: 5). The controller's configuration owns the
    /// decision period; [`EnvConfig::validate`] holds the scenario's step length to its tick.
    pub fn decision_interval(&self) -> u32 {
        u32::from(self.controller.decision_every)
    }

    /// Time one decision step lasts, s: [`EnvConfig::decision_interval`] simulation steps of
    /// the scenario's step length. Derived, never stored, so nothing can disagree with it.
    pub fn decision_interval_s(&self) -> f32 {
        (f64::from(self.decision_interval()) * self.scenario.step_length_s) as f32
    }

    /// Checks every setting; the error names the field.
    pub fn validate(&self) -> Result<(), EnvConfigError> {
        let invalid = |field: &'static str, message: String| Err(EnvConfigError { field, message });
        // At the load pair this configuration runs (a schedule's pairs are its own to check).
        ScenarioConfig {
            load: self.loads,
            ..self.scenario.clone()
        }
        .validate()
        .or_else(|e| invalid("scenario", e.to_string()))?;
        for draw in &self.scenario_draws {
            let extremes = match draw.extremes(&self.scenario) {
                Ok(extremes) => extremes,
                Err(e) => return invalid("scenario_draws", e.to_string()),
            };
            for extreme in extremes {
                ScenarioConfig {
                    load: self.loads,
                    ..extreme
                }
                .validate()
                .or_else(|e| invalid("scenario_draws", format!("{}: {e}", draw.key)))?;
            }
        }
        let tick_s = f64::from(self.controller.tick_ms) / 1000.0;
        if (tick_s - self.scenario.step_length_s).abs() > 1e-9 {
            return invalid(
                "controller.tick_ms",
                format!(
                    "{} ms, but the scenario steps {} s: the car ticks once per simulation step",
                    self.controller.tick_ms, self.scenario.step_length_s
                ),
            );
        }
        if self.controller.decision_every == 0 {
            return invalid(
                "controller.decision_every",
                "must be at least 1 tick".into(),
            );
        }
        if self.episode_decision_steps == Some(0) {
            return invalid(
                "episode_decision_steps",
                "must be at least 1 (or none: never truncate)".into(),
            );
        }
        if self.max_idle_steps == 0 {
            return invalid("max_idle_steps", "must be at least 1".into());
        }
        let limit = WorldConfig::MAX_COARSE_STEPS_LIMIT;
        if let Some(n) = self.max_coarse_steps {
            if !(1..=limit).contains(&n) {
                return invalid("max_coarse_steps", format!("{n} is not in 1..={limit}"));
            }
        }
        if let Some(s) = self.release_guard_s {
            if !(s.is_finite() && s >= 0.0) {
                return invalid("release_guard_s", format!("must be >= 0 s, got {s}"));
            }
        }
        // The lagged braking model shapes the keep-lane braking rule: asked for with a rule
        // set that has no such rule it would silently change nothing.
        let shield = &self.controller.shield;
        if shield.braking == BrakingModel::Lagged && !shield.rules.applies(Rule::KeepLaneBraking) {
            return invalid(
                "controller.shield.braking",
                format!(
                    "the lagged braking model shapes the keep-lane braking rule, which the \
                     `{}` rule set does not have (it belongs to `ttc` and `both`)",
                    shield.rules
                ),
            );
        }
        // The lagged braking model bounds the joiner through its engine lag: a shorter
        // lag than the engine's would not bound it.
        let engine_lag = self.scenario.cav.engine_tau_s;
        if shield.braking == BrakingModel::Lagged
            && f64::from(shield.drac.response_time) < engine_lag
        {
            return invalid(
                "controller.shield.drac.response_time",
                format!(
                    "{} s is below the CAVs' engine lag ({engine_lag} s): the lagged braking \
                     model needs at least that lag",
                    shield.drac.response_time
                ),
            );
        }
        self.maneuver
            .validate()
            .or_else(|e| invalid("maneuver", e))?;
        Ok(())
    }
}

/// A setting of an [`EnvConfig`] out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("environment setting `{field}`: {message}")]
pub struct EnvConfigError {
    /// The field, as in [`EnvConfig`] (dotted for nested settings).
    pub field: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            scenario: ScenarioConfig::default(),
            scenario_draws: Vec::new(),
            world: None,
            seed: 0,
            loads: LoadPair::new(2000, 2000),
            warmup_steps: 1200,
            episode_decision_steps: Some(1000),
            max_idle_steps: 36_000,
            controller: ControllerConfig {
                shield: ShieldConfig {
                    mode: ShieldMode::Off,
                    braking: Self::LEARNING_BRAKING,
                    ..ShieldConfig::DEFAULT
                },
                ..ControllerConfig::DEFAULT
            },
            reward: RewardConfig::default(),
            prefetch_episode: true,
            pin_cpu: None,
            max_coarse_steps: None,
            release_guard_s: None,
            mixed_cav_floor: false,
            ssm: false,
            maneuver: ManeuverSettings::DEFAULT,
            gui: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_decides_every_half_second() {
        let cfg = EnvConfig::default();
        assert_eq!(cfg.validate(), Ok(()));
        assert_eq!(cfg.decision_interval(), 5);
        assert!((cfg.decision_interval_s() - 0.5).abs() < 1e-6);
    }

    /// A change that makes a configuration invalid.
    type Breakage = fn(&mut EnvConfig);

    /// Every setting out of range is refused with its field named.
    #[test]
    fn bad_settings_name_their_field() {
        let cases: [(&str, Breakage); 10] = [
            ("controller.tick_ms", |c| c.controller.tick_ms = 50),
            ("controller.decision_every", |c| {
                c.controller.decision_every = 0
            }),
            ("episode_decision_steps", |c| {
                c.episode_decision_steps = Some(0)
            }),
            ("max_idle_steps", |c| c.max_idle_steps = 0),
            ("max_coarse_steps", |c| c.max_coarse_steps = Some(0)),
            ("max_coarse_steps", |c| {
                c.max_coarse_steps = Some(WorldConfig::MAX_COARSE_STEPS_LIMIT + 1)
            }),
            ("maneuver", |c| c.maneuver.gap_closing_limit_s = 0.0),
            ("controller.shield.drac.response_time", |c| {
                c.controller.shield.braking = BrakingModel::Lagged;
                c.controller.shield.drac.response_time = 0.25;
            }),
            ("controller.shield.braking", |c| {
                c.controller.shield.braking = BrakingModel::Lagged;
                c.controller.shield.rules = controller::shield::RuleSet::PaperTtc;
            }),
            ("controller.shield.braking", |c| {
                c.controller.shield.braking = BrakingModel::Lagged;
                c.controller.shield.rules = controller::shield::RuleSet::Rss;
            }),
        ];
        for (field, break_it) in cases {
            let mut cfg = EnvConfig::default();
            break_it(&mut cfg);
            let err = cfg.validate().unwrap_err();
            assert_eq!(err.field, field, "{err}");
            assert!(err.to_string().contains(field), "{err}");
        }
        let mut cfg = EnvConfig::default();
        cfg.scenario.demand_duration_s = 0.0;
        assert_eq!(cfg.validate().unwrap_err().field, "scenario");
        // The immediate model does not bound through the lag: any response time is its.
        let mut cfg = EnvConfig::default();
        cfg.controller.shield.drac.response_time = 0.25;
        assert_eq!(cfg.validate(), Ok(()));
        // The scenario's step and the controller's tick move together.
        let mut cfg = EnvConfig::default();
        cfg.controller.tick_ms = 50;
        cfg.scenario.step_length_s = 0.05;
        assert_eq!(cfg.validate(), Ok(()));
        assert!((cfg.decision_interval_s() - 0.25).abs() < 1e-6);
    }
}
