//! The reward (docs/MDP.md, Reward) as a pure function of what happened in one decision step.
//!
//! `r = a_s (r_s + r_r + r_u) + a_f r_f + a_c r_c + a_k (r_r + r_j + r_d)`
//!
//! The environment describes the step with a [`RewardCase`] (the vehicle states right after
//! the step) and [`reward`] turns it into [`RewardTerms`]. TTCs come from
//! [`controller::ttc`], the project's one TTC definition.
//!
//! Choices where the paper is silent:
//! - A missing vehicle (no `lf`, no `pm`, ...) poses no risk: its TTC is infinite.
//! - Which acceleration the jerk term differences is a setting ([`JerkSource`]). The
//!   default is the *commanded* one, the action's acceleration (the paper's
//!   `(a_t - a_{t-1}) / 0.5 s` over the agent's choices): what the agent controls. The
//!   *realised* one is the joiner's measured acceleration at the end of each decision
//!   interval; through the CC model's 0.5 s engine lag it changes by at most about 60 % of
//!   a command step within an interval (a -2 m/s² action after holding gave -0.33 to
//!   -1.20 m/s² over the five steps), so with the ±2 m/s² actions it almost never
//!   passes the 4 m/s³ threshold and the term all but vanishes.
//! - The previous acceleration of the jerk term starts each event at 0 m/s² (commanded)
//!   or at the joiner's measured acceleration when the event began (realised), so the
//!   first commanded step of an event can never exceed the threshold.
//! - An abandoned attempt (shield veto) earns [`RewardConfig::abandonment`], by default
//!   the failure reward: a free abandonment would beat every lane-keeping step and teach
//!   a veto-mode learner to provoke vetoes. A simulator fault earns 0 and is no
//!   transition at all (the environment marks it).

use controller::ttc::ttc_between;
use controller::VehicleState;

/// Which acceleration the jerk term `r_j` differences (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum JerkSource {
    /// The action's acceleration (the agent's decision; the paper's reading).
    #[default]
    Commanded,
    /// The joiner's measured acceleration at the end of the decision interval.
    Realised,
}

impl JerkSource {
    /// Both, in CLI order.
    pub const ALL: [JerkSource; 2] = [JerkSource::Commanded, JerkSource::Realised];

    /// The name used on the command line and in reports.
    pub const fn name(self) -> &'static str {
        match self {
            JerkSource::Commanded => "commanded",
            JerkSource::Realised => "realised",
        }
    }
}

/// Reward switches and constants (defaults: docs/MDP.md, Reward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardConfig {
    /// Apply the risk term `r_r` (the "with TTC penalty" variants).
    pub ttc_penalty: bool,
    /// Apply `r_d = -1` per lane-keeping step (the paper's delayed-joining penalty).
    pub delay_penalty: bool,
    /// The acceleration the jerk term uses.
    pub jerk_source: JerkSource,
    /// Reward of an abandoned attempt (shield veto); default [`FAILURE_REWARD`].
    pub abandonment: f32,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            ttc_penalty: true,
            delay_penalty: true,
            jerk_source: JerkSource::Commanded,
            abandonment: FAILURE_REWARD,
        }
    }
}

/// Success bonus `r_s`.
pub const SUCCESS_REWARD: f32 = 100.0;
/// Risk penalty on success when min(TTC(e, lf), TTC(e, target)) is under [`SUCCESS_TTC_S`].
pub const SUCCESS_RISK_PENALTY: f32 = -100.0;
/// TTC threshold for the success risk term, s.
pub const SUCCESS_TTC_S: f32 = 2.0;
/// Risk penalty on lane keeping when min(TTC(e, fm), TTC(e, pm)) is under [`KEEP_TTC_S`].
pub const KEEP_RISK_PENALTY: f32 = -50.0;
/// TTC threshold for the lane-keeping risk term, s.
pub const KEEP_TTC_S: f32 = 1.0;
/// Failure penalty `r_f`.
pub const FAILURE_REWARD: f32 = -50.0;
/// Collision penalty `r_c`.
pub const COLLISION_REWARD: f32 = -10_000.0;
/// |jerk| above this (m/s³) is penalised by -|jerk|.
pub const JERK_THRESHOLD: f32 = 4.0;
/// Delay penalty `r_d` per lane-keeping step.
pub const DELAY_REWARD: f32 = -1.0;

/// The case the reward of one decision step is computed for, with the states its terms
/// need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RewardCase {
    /// The join was completed (the joiner drives in the platoon); the states right after
    /// its lane change, which the paper's terms judge.
    Success {
        /// The joiner's state.
        joiner: VehicleState,
        /// The target (the joiner's new leader).
        target: VehicleState,
        /// The leader of the platoon behind the target platoon, if any.
        following_leader: Option<VehicleState>,
    },
    /// The join failed (docs/MDP.md, Events).
    Failure,
    /// The joiner collided.
    Collision,
    /// The joiner kept its lane; states at the end of the step.
    KeepLane {
        /// The joiner's state.
        joiner: VehicleState,
        /// Its predecessor on the mixed lane, if any.
        predecessor_mixed: Option<VehicleState>,
        /// Its follower on the mixed lane, if any.
        follower_mixed: Option<VehicleState>,
        /// This step's acceleration for the jerk term (commanded or realised, as
        /// [`RewardConfig::jerk_source`] says), m/s².
        acceleration: f32,
        /// The same acceleration one decision step earlier (see the module docs for the
        /// first step of an event).
        previous_acceleration: f32,
        /// How long the step lasted (the decision interval), s: the jerk's denominator.
        duration_s: f32,
    },
    /// The shield refused the action in veto mode: the attempt is abandoned.
    Abandoned,
    /// The simulator failed: no reward (and no transition).
    Neutral,
}

/// The reward split into its terms (docs/MDP.md, Reward) (0 where a term does not apply).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    /// `r_s`.
    pub success: f32,
    /// `r_r` (success or lane-keeping variant).
    pub risk: f32,
    /// `r_u(d)`.
    pub join_distance: f32,
    /// `r_f`.
    pub failure: f32,
    /// `r_c`.
    pub collision: f32,
    /// `r_j`.
    pub jerk: f32,
    /// `r_d`.
    pub delay: f32,
    /// The abandonment reward (not a term of the paper, which leaves it at 0).
    pub abandonment: f32,
}

impl RewardTerms {
    /// The scalar reward: the sum of all terms.
    pub fn total(&self) -> f32 {
        self.success
            + self.risk
            + self.join_distance
            + self.failure
            + self.collision
            + self.jerk
            + self.delay
            + self.abandonment
    }
}

/// `r_u(d)`: d < 10 m gives -2 (10 - d); 10..=20 m gives 0; d > 20 m gives -0.5 (d - 20).
pub fn join_distance_term(d: f32) -> f32 {
    if d < 10.0 {
        -2.0 * (10.0 - d)
    } else if d > 20.0 {
        -0.5 * (d - 20.0)
    } else {
        0.0
    }
}

/// The smaller TTC of the joiner against two optional neighbours (infinite when missing).
fn min_ttc(joiner: &VehicleState, a: Option<&VehicleState>, b: Option<&VehicleState>) -> f32 {
    let ttc =
        |other: Option<&VehicleState>| other.map_or(f32::INFINITY, |o| ttc_between(joiner, o));
    ttc(a).min(ttc(b))
}

/// The reward terms of one step.
pub fn reward(kind: &RewardCase, cfg: &RewardConfig) -> RewardTerms {
    let mut terms = RewardTerms::default();
    match kind {
        RewardCase::Success {
            joiner,
            target,
            following_leader,
        } => {
            terms.success = SUCCESS_REWARD;
            if cfg.ttc_penalty
                && min_ttc(joiner, Some(target), following_leader.as_ref()) < SUCCESS_TTC_S
            {
                terms.risk = SUCCESS_RISK_PENALTY;
            }
            terms.join_distance = join_distance_term(target.position - joiner.position);
        }
        RewardCase::Failure => terms.failure = FAILURE_REWARD,
        RewardCase::Collision => terms.collision = COLLISION_REWARD,
        RewardCase::KeepLane {
            joiner,
            predecessor_mixed,
            follower_mixed,
            acceleration,
            previous_acceleration,
            duration_s,
        } => {
            if cfg.ttc_penalty
                && min_ttc(joiner, predecessor_mixed.as_ref(), follower_mixed.as_ref()) < KEEP_TTC_S
            {
                terms.risk = KEEP_RISK_PENALTY;
            }
            let jerk = (acceleration - previous_acceleration) / duration_s;
            if jerk.abs() > JERK_THRESHOLD {
                terms.jerk = -jerk.abs();
            }
            if cfg.delay_penalty {
                terms.delay = DELAY_REWARD;
            }
        }
        RewardCase::Abandoned => terms.abandonment = cfg.abandonment,
        RewardCase::Neutral => {}
    }
    terms
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL_ON: RewardConfig = RewardConfig {
        ttc_penalty: true,
        delay_penalty: true,
        jerk_source: JerkSource::Commanded,
        abandonment: FAILURE_REWARD,
    };
    const ALL_OFF: RewardConfig = RewardConfig {
        ttc_penalty: false,
        delay_penalty: false,
        jerk_source: JerkSource::Commanded,
        abandonment: 0.0,
    };

    #[test]
    fn jerk_sources_are_named_as_on_the_command_line() {
        let names: Vec<_> = JerkSource::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(names, ["commanded", "realised"]);
    }

    #[test]
    fn a_success_at_exactly_the_ttc_threshold_is_not_risky() {
        // Target 8 m ahead (gap 4 m) at 28 m/s, joiner 30 m/s: TTC exactly 2 s, no lf.
        let kind = RewardCase::Success {
            joiner: VehicleState::car(1000.0, 30.0, 1),
            target: VehicleState::car(1008.0, 28.0, 1),
            following_leader: None,
        };
        assert_eq!(reward(&kind, &ALL_ON).risk, 0.0);
        // A hair closer, it is.
        let closer = RewardCase::Success {
            joiner: VehicleState::car(1000.0, 30.0, 1),
            target: VehicleState::car(1007.99, 28.0, 1),
            following_leader: None,
        };
        assert_eq!(reward(&closer, &ALL_ON).risk, -100.0);
    }

    #[test]
    fn join_distance_term_by_hand() {
        assert_eq!(join_distance_term(6.0), -8.0); // -2 (10 - 6)
        assert_eq!(join_distance_term(10.0), 0.0);
        assert_eq!(join_distance_term(15.0), 0.0);
        assert_eq!(join_distance_term(20.0), 0.0);
        assert_eq!(join_distance_term(30.0), -5.0); // -0.5 (30 - 20)
    }

    #[test]
    fn safe_success_in_band() {
        // Joiner at 1000 (30 m/s), target 15 m ahead at 31 m/s: d = 15 -> r_u = 0.
        // lf 40 m behind at 30 m/s: not closing -> TTC infinite. r = 100.
        let kind = RewardCase::Success {
            joiner: VehicleState::car(1000.0, 30.0, 1),
            target: VehicleState::car(1015.0, 31.0, 1),
            following_leader: Some(VehicleState::car(960.0, 30.0, 1)),
        };
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.success, 100.0);
        assert_eq!(t.risk, 0.0);
        assert_eq!(t.join_distance, 0.0);
        assert_eq!(t.total(), 100.0);
    }

    #[test]
    fn risky_close_success() {
        // Target 8 m ahead (gap 8 - 4 = 4 m) at 28 m/s, joiner 30 m/s: TTC = 4 / 2 = 2 s
        // (not < 2). lf 10 m behind at 34 m/s: gap = 1000 - 4 - 990 = 6 m, closing
        // 4 m/s -> TTC 1.5 s < 2 -> r_r = -100. d = 8 -> r_u = -2 (10 - 8) = -4.
        let kind = RewardCase::Success {
            joiner: VehicleState::car(1000.0, 30.0, 1),
            target: VehicleState::car(1008.0, 28.0, 1),
            following_leader: Some(VehicleState::car(990.0, 34.0, 1)),
        };
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.risk, -100.0);
        assert_eq!(t.join_distance, -4.0);
        assert_eq!(t.total(), 100.0 - 100.0 - 4.0);
        // Without the TTC penalty only r_s + r_u remain.
        assert_eq!(reward(&kind, &ALL_OFF).total(), 96.0);
    }

    #[test]
    fn success_risk_from_target_alone() {
        // Target gap 25 - 4 = 21 m, closing at 12 m/s: TTC 1.75 s < 2. d = 25: r_u = -2.5.
        let kind = RewardCase::Success {
            joiner: VehicleState::car(1000.0, 40.0, 1),
            target: VehicleState::car(1025.0, 28.0, 1),
            following_leader: None,
        };
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.risk, -100.0);
        assert_eq!(t.join_distance, -2.5);
        assert_eq!(t.total(), -2.5);
    }

    #[test]
    fn failure_and_collision() {
        assert_eq!(reward(&RewardCase::Failure, &ALL_ON).total(), -50.0);
        assert_eq!(reward(&RewardCase::Collision, &ALL_ON).total(), -10_000.0);
        assert_eq!(reward(&RewardCase::Collision, &ALL_OFF).total(), -10_000.0);
        assert_eq!(reward(&RewardCase::Neutral, &ALL_ON).total(), 0.0);
    }

    #[test]
    fn abandonment_costs_the_failure_reward_by_default_and_is_a_setting() {
        let t = reward(&RewardCase::Abandoned, &RewardConfig::default());
        assert_eq!(t.abandonment, -50.0);
        assert_eq!(t.total(), -50.0);
        assert_eq!(reward(&RewardCase::Abandoned, &ALL_OFF).total(), 0.0);
        let cfg = RewardConfig {
            abandonment: -7.5,
            ..ALL_ON
        };
        assert_eq!(reward(&RewardCase::Abandoned, &cfg).total(), -7.5);
    }

    fn keep(acc: f32, prev: f32, pm: Option<VehicleState>, fm: Option<VehicleState>) -> RewardCase {
        RewardCase::KeepLane {
            joiner: VehicleState::car(1000.0, 25.0, 0),
            predecessor_mixed: pm,
            follower_mixed: fm,
            acceleration: acc,
            previous_acceleration: prev,
            duration_s: 0.5,
        }
    }

    #[test]
    fn quiet_keep_lane_costs_the_delay_only() {
        // pm ahead at 26 m/s pulls away; fm behind at 25 m/s does not close: no risk.
        let kind = keep(
            1.0,
            0.0,
            Some(VehicleState::car(1030.0, 26.0, 0)),
            Some(VehicleState::car(980.0, 25.0, 0)),
        );
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.delay, -1.0);
        assert_eq!(t.jerk, 0.0); // (1 - 0) / 0.5 = 2 <= 4
        assert_eq!(t.risk, 0.0);
        assert_eq!(t.total(), -1.0);
        assert_eq!(reward(&kind, &ALL_OFF).total(), 0.0);
    }

    #[test]
    fn keep_lane_jerk_and_risk() {
        // +2 after -2: jerk = 4 / 0.5 = 8 > 4 -> -8.
        // fm 6 m behind (gap 1000 - 4 - 994 = 2 m) at 28 m/s vs 25: TTC 2/3 s < 1 -> -50.
        let kind = keep(2.0, -2.0, None, Some(VehicleState::car(994.0, 28.0, 0)));
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.jerk, -8.0);
        assert_eq!(t.risk, -50.0);
        assert_eq!(t.total(), -8.0 - 50.0 - 1.0);
        // The jerk term has no switch.
        assert_eq!(reward(&kind, &ALL_OFF).total(), -8.0);
    }

    #[test]
    fn keep_lane_risk_from_predecessor() {
        // pm gap 1010 - 4 - 1000 = 6 m, joiner 25 vs pm 18: TTC 6/7 s < 1 -> -50.
        // 1 -> 0: jerk -2, |jerk| <= 4.
        let kind = keep(0.0, 1.0, Some(VehicleState::car(1010.0, 18.0, 0)), None);
        let t = reward(&kind, &ALL_ON);
        assert_eq!(t.risk, -50.0);
        assert_eq!(t.jerk, 0.0);
        assert_eq!(t.total(), -51.0);
        // Exactly at the threshold is not risky: gap 7 m, closing 7 m/s -> TTC 1 s.
        let kind = keep(0.0, 0.0, Some(VehicleState::car(1011.0, 18.0, 0)), None);
        assert_eq!(reward(&kind, &ALL_ON).risk, 0.0);
    }

    #[test]
    fn jerk_exactly_at_threshold_is_free_and_just_above_is_not() {
        // -1 -> +1: jerk 4 (not > 4). +2 -> -1: jerk -6 -> -6.
        assert_eq!(reward(&keep(1.0, -1.0, None, None), &ALL_OFF).jerk, 0.0);
        assert_eq!(reward(&keep(-1.0, 2.0, None, None), &ALL_OFF).jerk, -6.0);
    }
}
