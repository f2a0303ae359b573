//! The environment's settings as its front ends give them: a learn config's `[env]`
//! table, `train eval`'s and `train bench-env`'s flags, the Python constructor's keywords.
//! [`EnvSettings::config`] is the one way from them to an [`EnvConfig`]: every front end
//! builds its environments through it, so a setting means the same wherever it is given,
//! and its check (an error naming the setting as the front ends spell it) is the same.
//!
//! Contract: the defaults are the paper's environment (docs/MDP.md), which
//! `EnvConfig::default()` also is, with the shield off; a configuration built here has
//! passed [`EnvConfig::validate`].

use controller::shield::{BrakingModel, RuleSet, ShieldMode, TtcThresholds};
use serde::{Deserialize, Serialize};
use sim_bridge::scenario::{LoadPair, ScenarioConfig};
use sim_bridge::world::WorldConfig;

use crate::reward::{JerkSource, FAILURE_REWARD};
use crate::{EnvConfig, EnvConfigError, ManeuverSettings};

/// What a user may set of an environment (see the module docs); every field has the
/// paper's default, so a TOML table may give any subset (an unknown key is refused).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvSettings {
    /// Decision steps per episode (docs/MDP.md: 1000); `None` (not expressible in TOML)
    /// never truncates.
    pub episode_decision_steps: Option<u32>,
    /// The risk term `r_r` ("with TTC penalty").
    pub ttc_penalty: bool,
    /// The delay term `r_d`.
    pub delay_penalty: bool,
    /// `commanded` or `realised`: the acceleration the jerk term uses.
    pub jerk_source: String,
    /// Reward of an abandonment (only with a veto shield).
    pub abandonment_reward: f32,
    /// Shield mode: `off`, `veto` or `substitute`.
    pub shield: String,
    /// The shield's rules: `ttc`, `paper-ttc`, `rss` or `both` (`controller::shield::RuleSet`).
    pub shield_rules: String,
    /// How the keep-lane braking rule models the joiner: `immediate` (the default here,
    /// `EnvConfig::LEARNING_BRAKING`: the paper's study) or `lagged`
    /// (`controller::shield::BrakingModel`; the car's default).
    pub shield_braking: String,
    /// Least TTC before a lane change, s.
    pub ttc_lane_change_s: f32,
    /// Least TTC to the mixed-lane neighbours before a lane-keeping action, s.
    pub ttc_keep_lane_s: f32,
    /// Least bumper-to-bumper gap to the landing neighbours before a lane change, m.
    pub lane_change_min_gap_m: f32,
    /// Most simulation steps per TraCI round trip (1: exact single stepping).
    pub coarse_steps: u32,
    /// How long the gap may take to close after the landing, s (docs/MDP.md, Events).
    pub gap_closing_limit_s: f32,
    /// How long the joiner must hold the platoon's gap and speed for a completed join, s.
    pub settle_s: f32,
    /// The world's release guard, s (`sim_bridge::world::WorldConfig::release_guard_s`):
    /// how long at most a released joiner is driven by the car's cruise law before SUMO's
    /// ACC takes it back; 0 (default): SUMO's ACC at once, the paper's world.
    pub release_guard_s: f32,
    /// The world's floor for every mixed-lane CAV (`EnvConfig::mixed_cav_floor`): the
    /// car's cruise law drives one under SUMO's ACC whenever staying behind the vehicle
    /// ahead needs it; off (default): SUMO's ACC alone, the paper's world.
    pub mixed_cav_floor: bool,
    /// Equip every vehicle with SUMO's SSM device and count the joiners' conflicts
    /// (`EnvConfig::ssm`); off by default (it slows SUMO down).
    pub ssm: bool,
}

impl Default for EnvSettings {
    fn default() -> Self {
        let shield = controller::shield::ShieldConfig::DEFAULT;
        EnvSettings {
            episode_decision_steps: Some(1000),
            ttc_penalty: true,
            delay_penalty: true,
            jerk_source: JerkSource::Commanded.name().into(),
            abandonment_reward: FAILURE_REWARD,
            shield: ShieldMode::Off.name().into(),
            shield_rules: shield.rules.name().into(),
            shield_braking: EnvConfig::LEARNING_BRAKING.name().into(),
            ttc_lane_change_s: shield.ttc.lane_change,
            ttc_keep_lane_s: shield.ttc.keep_lane,
            lane_change_min_gap_m: shield.lane_change_min_gap,
            coarse_steps: WorldConfig::DEFAULT_MAX_COARSE_STEPS,
            gap_closing_limit_s: ManeuverSettings::DEFAULT.gap_closing_limit_s,
            settle_s: ManeuverSettings::DEFAULT.settle_s,
            release_guard_s: 0.0,
            mixed_cav_floor: false,
            ssm: false,
        }
    }
}

impl EnvSettings {
    /// The check [`EnvSettings::config`] makes, for a front end that learns its seeds and
    /// load pairs later (a learn config is checked when it is read, its episodes' loads
    /// come from the curriculum).
    pub fn validate(&self) -> Result<(), EnvConfigError> {
        let default = EnvConfig::default();
        self.config(&default.scenario, 0, default.loads).map(|_| ())
    }

    /// The checked configuration of an environment with these settings in `scenario`, master
    /// seed `seed` and load pair `loads`; the error names the first setting that is wrong.
    pub fn config(
        &self,
        scenario: &ScenarioConfig,
        seed: u64,
        loads: LoadPair,
    ) -> Result<EnvConfig, EnvConfigError> {
        let invalid = |field: &'static str, message: String| EnvConfigError { field, message };
        let jerk_source = JerkSource::ALL
            .into_iter()
            .find(|j| j.name() == self.jerk_source)
            .ok_or_else(|| {
                invalid(
                    "jerk_source",
                    format!("{:?} is not commanded or realised", self.jerk_source),
                )
            })?;
        let mode: ShieldMode = self
            .shield
            .parse()
            .map_err(|e| invalid("shield", format!("{e}")))?;
        let rules: RuleSet = self
            .shield_rules
            .parse()
            .map_err(|e| invalid("shield_rules", format!("{e}")))?;
        let braking: BrakingModel = self
            .shield_braking
            .parse()
            .map_err(|e| invalid("shield_braking", format!("{e}")))?;
        for (field, value) in [
            ("ttc_lane_change_s", self.ttc_lane_change_s),
            ("ttc_keep_lane_s", self.ttc_keep_lane_s),
            ("lane_change_min_gap_m", self.lane_change_min_gap_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(field, format!("must be >= 0, got {value}")));
            }
        }
        if !self.abandonment_reward.is_finite() {
            return Err(invalid(
                "abandonment_reward",
                format!("must be finite, got {}", self.abandonment_reward),
            ));
        }
        let mut cfg = EnvConfig {
            scenario: scenario.clone(),
            seed,
            loads,
            episode_decision_steps: self.episode_decision_steps,
            max_coarse_steps: Some(self.coarse_steps),
            release_guard_s: Some(f64::from(self.release_guard_s)),
            mixed_cav_floor: self.mixed_cav_floor,
            ssm: self.ssm,
            maneuver: ManeuverSettings {
                gap_closing_limit_s: self.gap_closing_limit_s,
                settle_s: self.settle_s,
                ..ManeuverSettings::DEFAULT
            },
            ..EnvConfig::default()
        };
        cfg.reward.ttc_penalty = self.ttc_penalty;
        cfg.reward.delay_penalty = self.delay_penalty;
        cfg.reward.jerk_source = jerk_source;
        cfg.reward.abandonment = self.abandonment_reward;
        let shield = &mut cfg.controller.shield;
        shield.mode = mode;
        shield.rules = rules;
        shield.braking = braking;
        shield.ttc = TtcThresholds {
            lane_change: self.ttc_lane_change_s,
            keep_lane: self.ttc_keep_lane_s,
        };
        shield.lane_change_min_gap = self.lane_change_min_gap_m;
        cfg.validate().map_err(|e| match e.field {
            // The environment's own names for what these settings set.
            "max_coarse_steps" => invalid("coarse_steps", e.message),
            "maneuver" if e.message.starts_with("settle_s") => invalid("settle_s", e.message),
            "maneuver" => invalid("gap_closing_limit_s", e.message),
            _ => e,
        })?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_default_environment() {
        let built = EnvSettings::default()
            .config(&ScenarioConfig::default(), 7, LoadPair::new(1000, 500))
            .unwrap();
        let reference = EnvConfig {
            seed: 7,
            loads: LoadPair::new(1000, 500),
            ..EnvConfig::default()
        };
        assert_eq!(built.controller, reference.controller);
        assert_eq!(built.reward, reference.reward);
        assert_eq!(built.maneuver, reference.maneuver);
        assert_eq!(
            built.episode_decision_steps,
            reference.episode_decision_steps
        );
        assert_eq!(
            built.max_coarse_steps,
            Some(WorldConfig::DEFAULT_MAX_COARSE_STEPS)
        );
        assert_eq!((built.seed, built.loads), (reference.seed, reference.loads));
    }

    #[test]
    fn every_setting_takes_effect() {
        let s = EnvSettings {
            episode_decision_steps: None,
            ttc_penalty: false,
            delay_penalty: false,
            jerk_source: "realised".into(),
            abandonment_reward: -3.0,
            shield: "substitute".into(),
            shield_rules: "both".into(),
            shield_braking: "lagged".into(),
            ttc_lane_change_s: 3.5,
            ttc_keep_lane_s: 1.5,
            lane_change_min_gap_m: 7.0,
            coarse_steps: 1,
            gap_closing_limit_s: 30.0,
            settle_s: 1.0,
            release_guard_s: 8.0,
            mixed_cav_floor: true,
            ssm: true,
        };
        let c = s
            .config(&ScenarioConfig::default(), 1, LoadPair::new(500, 500))
            .unwrap();
        assert_eq!(c.episode_decision_steps, None);
        assert!(!c.reward.ttc_penalty && !c.reward.delay_penalty);
        assert_eq!(c.reward.jerk_source, JerkSource::Realised);
        assert_eq!(c.reward.abandonment, -3.0);
        assert_eq!(c.controller.shield.mode, ShieldMode::Substitute);
        assert_eq!(c.controller.shield.rules, RuleSet::Both);
        assert_eq!(c.controller.shield.braking, BrakingModel::Lagged);
        assert_eq!(c.controller.shield.ttc.lane_change, 3.5);
        assert_eq!(c.controller.shield.ttc.keep_lane, 1.5);
        assert_eq!(c.controller.shield.lane_change_min_gap, 7.0);
        assert_eq!(c.max_coarse_steps, Some(1));
        assert_eq!(c.maneuver.gap_closing_limit_s, 30.0);
        assert_eq!(c.maneuver.settle_s, 1.0);
        assert_eq!(c.release_guard_s, Some(8.0));
        assert!(c.mixed_cav_floor);
        assert!(c.ssm);
    }

    #[test]
    fn a_wrong_setting_is_named() {
        type Spoil = fn(&mut EnvSettings);
        let cases: [(&str, Spoil); 12] = [
            ("jerk_source", |s| s.jerk_source = "measured".into()),
            ("shield", |s| s.shield = "on".into()),
            ("shield_rules", |s| s.shield_rules = "ttc2".into()),
            ("shield_braking", |s| s.shield_braking = "late".into()),
            ("ttc_lane_change_s", |s| s.ttc_lane_change_s = -1.0),
            ("lane_change_min_gap_m", |s| {
                s.lane_change_min_gap_m = f32::NAN
            }),
            ("coarse_steps", |s| s.coarse_steps = 0),
            ("release_guard_s", |s| s.release_guard_s = -1.0),
            ("coarse_steps", |s| {
                s.coarse_steps = WorldConfig::MAX_COARSE_STEPS_LIMIT + 1
            }),
            ("gap_closing_limit_s", |s| s.gap_closing_limit_s = 0.0),
            ("episode_decision_steps", |s| {
                s.episode_decision_steps = Some(0)
            }),
            ("settle_s", |s| s.settle_s = -1.0),
        ];
        for (field, spoil) in cases {
            let mut s = EnvSettings::default();
            spoil(&mut s);
            let e = s
                .config(&ScenarioConfig::default(), 1, LoadPair::new(500, 500))
                .unwrap_err();
            assert_eq!(e.field, field, "{e}");
            assert_eq!(s.validate().unwrap_err().field, field);
        }
    }
}
