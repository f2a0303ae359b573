//! What an environment is configured with.

use controller::shield::{ShieldConfig, ShieldMode};
use controller::ControllerConfig;
use sim_bridge::scenario::{LoadPair, ScenarioConfig};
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
    /// How the world runs its vehicles; `None` derives it from the scenario.
    pub world: Option<WorldConfig>,
    /// Master seed.
    pub seed: u64,
    /// Loads when no [`LoadSchedule`] is set.
    pub loads: LoadPair,
    /// Simulation steps before the first decision (docs/MDP.md: 1200).
    pub warmup_steps: u32,
    /// Simulation steps per decision step (docs/MDP.md: 5).
    pub decision_interval: u32,
    /// Decision steps per episode (docs/MDP.md: 1000); `None` never truncates.
    pub episode_decision_steps: Option<u32>,
    /// Simulation steps without any candidate joiner before giving up with an error.
    pub max_idle_steps: u32,
    /// The vehicle controller's configuration; the environment takes from it what the car
    /// and the simulated join must share: the safety shield (`shield`; mode off by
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
    /// When an event is a completed join, and how long gap closing may take
    /// (docs/MDP.md, Events).
    pub maneuver: ManeuverSettings,
    /// Run every episode in sumo-gui, one after the other (`sim_bridge::world` shows the
    /// join's roles in colour); `None` (default): headless.
    pub gui: Option<GuiConfig>,
}

impl EnvConfig {
    /// Time one decision step lasts, s: [`EnvConfig::decision_interval`] simulation steps of
    /// the scenario's step length. Derived, never stored, so nothing can disagree with it.
    pub fn decision_interval_s(&self) -> f32 {
        (f64::from(self.decision_interval) * self.scenario.step_length_s) as f32
    }
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            scenario: ScenarioConfig::default(),
            world: None,
            seed: 0,
            loads: LoadPair::new(2000, 2000),
            warmup_steps: 1200,
            decision_interval: 5,
            episode_decision_steps: Some(1000),
            max_idle_steps: 36_000,
            controller: ControllerConfig {
                shield: ShieldConfig {
                    mode: ShieldMode::Off,
                    ..ShieldConfig::DEFAULT
                },
                ..ControllerConfig::DEFAULT
            },
            reward: RewardConfig::default(),
            prefetch_episode: true,
            pin_cpu: None,
            max_coarse_steps: None,
            maneuver: ManeuverSettings::DEFAULT,
            gui: None,
        }
    }
}
