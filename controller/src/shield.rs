//! The safety shield: checks an action against the current perception before it is
//! applied (docs/MDP.md, Safety shield), and in substitute mode picks a safer action
//! instead.
//!
//! Four rule sets ([`RuleSet`]), TTC with [`crate::ttc`]'s SUMO definition (the one TTC
//! of the project) and RSS:
//!
//! - **[`RuleSet::Ttc`]** (the default): the TTC rules on the vehicles that will
//!   actually be around the joiner after a lane change:
//!   - lane change (action 0): the joiner is projected onto the platoon lane; both
//!     bumper-to-bumper gaps to its landing neighbours `pp` and `fp` must be at least
//!     [`ShieldConfig::lane_change_min_gap`] (the 5 m CACC spacing), and
//!     `min(TTC(e, pp), TTC(e, fp)) >= 2 s`;
//!   - keep lane (actions 1..5): `min(TTC(e, fm), TTC(e, pm)) >= 1 s`;
//!   - and, beyond the paper, the vehicle behind the joiner must be able to stay behind
//!     it: its deceleration rate to avoid a crash ([`crate::ttc::drac_after`], SUMO's SSM
//!     DRAC with the follower's engine lag as response time) at most
//!     [`DracParams::max_decel`] (3 m/s², SSM's threshold). Before a lane change that is
//!     `fp` behind the landing, against the slower of the joiner and `pp` (CACC takes the
//!     joiner to the speed of the vehicle it lands behind); before lane keeping it is `fm`
//!     against the joiner's speed at the end of the action. Ending events at the landing
//!     hid what the TTC rule lets through: a joiner that slipped in at 9 m/s in front of
//!     a platoon leader at 22 m/s, 2 s of TTC away, was rear-ended after its "success".
//!   - and the joiner itself must be able to stay behind the vehicle ahead on its lane
//!     (`pm`) with its own strongest braking action ([`Action::strongest_braking`],
//!     2 m/s²): the deceleration it needs after the engine lag, at its speed at the end
//!     of the action, behind `pm` braking as it does now until it stops
//!     ([`crate::ttc::decel_to_stay_behind`]; `pm`'s DRAC when `pm` holds its speed), at
//!     most that. The 1 s TTC rule alone let a policy close in until no action passed;
//!     the ACC that takes over then brakes harder than any action, but from there it
//!     could not stop the car either (SUMO's collision output: the ex-joiner into `pm`
//!     within 1.5 s of giving up). Judged as if `pm` held its speed, the rule still gave
//!     up too late behind a `pm` braking into a queue (the ex-joiner into it 0.6-3.1 s
//!     later, at walking speed).
//! - **[`RuleSet::PaperTtc`]** (the paper's rules, kept to reproduce it): the same
//!   keep-lane rule, but the lane change is checked against `target` and `lf`, with
//!   positive gaps. Those are
//!   the joiner's landing neighbours only when it changes lanes just behind the target
//!   with nothing between the target and `lf`. A lane change anywhere else lands in
//!   front of a platoon-lane vehicle (`fp`) this rule never looks at, and a policy that
//!   changes lanes anywhere (a random one, early in training) is rear-ended by it. Where
//!   the paper's rule is right, `pp` is the target and `fp` is `lf`, so the default
//!   checks the same pair there.
//! - **[`RuleSet::Rss`]** (Shalev-Shwartz et al. 2017, longitudinal safe distance): for
//!   each pair the gap from the rear car's front to the front car's rear must be at least
//!   `d_min = v_r ρ + ½ a_max ρ² + (v_r + ρ a_max)² / (2 b_min) - v_f² / (2 b_max)`,
//!   clamped at 0. The lane-change rule checks the joiner against `target`, `lf`, `pp`
//!   and `fp`; the keep-lane rule checks it against `pm` and `fm`.
//! - **[`RuleSet::Both`]**: [`RuleSet::Ttc`] and [`RuleSet::Rss`]; an action must pass
//!   every rule of both.
//!
//! **The lagged braking model** ([`BrakingModel::Lagged`], the default; the learning
//! environment keeps [`BrakingModel::Immediate`], the rule the paper's study ran and
//! trained under). The immediate model puts
//! the joiner at its end-of-action speed now and lets it brake after the lag `τ`, from the
//! gap now: it misses the distance the action closes and an acceleration still building
//! in the engine, so a joiner tailgating `pm` at its speed passed with +2 m/s² and could
//! not stop in time by the next decision. The lagged model bounds the joiner's position
//! through the action (command `a` for the look-ahead `T`) and after it (command `-b`,
//! the strongest braking action), with SUMO's first-order lag:
//!
//! - while a command `c` is held, the acceleration stays between `a0` and `c`, so
//!   `v(t) <= v0 + max(a0, c) t`; the gap must stay positive over the whole action (its
//!   smallest value is at the end, or where a joiner braking harder than `pm` comes down
//!   to its speed);
//! - the settling speed `v + τ a` moves by exactly `c t`
//!   ([`crate::longitudinal`]'s invariant), so after the action it is
//!   `v0 + τ a0 + a T`, and with the joiner braking at `b` from there its speed is at
//!   most that plus `τ b`; while the engine still brakes harder than `b`, or once the
//!   speed floor at 0 has cut the invariant, the end-of-action bound is the larger;
//! - `pm` brakes as it does now until it stops (holds its speed if it is not braking).
//!
//! The action passes when that bound, braking at `b`, stays behind `pm`
//! ([`crate::ttc::decel_to_stay_behind`], no further response time) with 1 m to spare
//! ([`FLOOR_MARGIN_M`], the car's floor's; SUMO's Euler positions need some) whenever it
//! closes in or `pm` brakes; a bound that neither closes in nor has a braking `pm` ahead
//! needs no margin, and a bound that has stopped passes. `τ` is
//! [`DracParams::response_time`], which must be at least the engine's lag (the
//! environment checks it). Since the bound after the action contains the next decision's
//! bound for the strongest braking (for a decision interval no longer than the lag), a
//! joiner that passes nearly always passes with that action at the next decision while
//! `pm` brakes no harder than it did (property-tested through SUMO's engine, up to its
//! Euler steps). It is judged on the state the action starts from, also for a substitute
//! candidate (whose other rules look at the predicted state).
//!
//! A missing vehicle passes every rule. Non-finite data fails (TTC gives 0 s for it,
//! and a NaN comparison never passes); a non-finite joiner state fails with
//! [`Rule::InvalidInput`].
//!
//! Choices where the paper is silent:
//!
//! - The rules look at the state **now**, as the paper does. Every lane-keeping action
//!   therefore gets the same verdict, so substitution needs a look-ahead: each
//!   lane-keeping candidate is checked again on the state predicted at the end of the
//!   decision interval (everyone at constant acceleration, speeds not below 0). Only
//!   keep-lane rules take part, and those are the same in [`RuleSet::Ttc`] and
//!   [`RuleSet::PaperTtc`].
//! - **Substitute** = among the five lane-keeping actions, the one whose acceleration is
//!   closest to the requested one (0 m/s² for a refused lane change; ties go to the
//!   lower acceleration) that passes the predicted check. The substitute can be the
//!   requested lane-keeping action itself when its own acceleration clears the conflict
//!   within the interval. When none passes, no action is admissible and substitute mode
//!   vetoes like veto mode: the attempt is given up and the car's ACC, which brakes up to
//!   the vType's limit (harder than the -2 m/s² action), takes over; the braking rule
//!   keeps the joiner where that is still enough while `pm` goes on braking as it does. (Taking the
//!   action with the best predicted margin instead let a random policy rear-end a slower
//!   car on the mixed lane: -2 m/s² through the engine lag could not shed a 3 m/s closing
//!   speed.)

use crate::action::Action;
use crate::longitudinal::FLOOR_MARGIN_M;
use crate::perception::{Perception, Role, VehicleState};
use crate::ttc::{decel_to_stay_behind, drac_after, gap_between, ttc_between};

/// What the shield does with a refused action (docs/MDP.md, Safety shield).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ShieldMode {
    /// No checks: every action is allowed.
    Off,
    /// A refused action is vetoed (the paper: the attempt ends as an abandonment).
    Veto,
    /// A refused action is replaced by the safest admissible one (see the module docs).
    Substitute,
}

impl ShieldMode {
    /// All modes, in declaration order.
    pub const ALL: [ShieldMode; 3] = [ShieldMode::Off, ShieldMode::Veto, ShieldMode::Substitute];

    /// The command-line spelling: `"off"`, `"veto"` or `"substitute"` (what
    /// [`str::parse`] accepts).
    pub const fn name(self) -> &'static str {
        match self {
            ShieldMode::Off => "off",
            ShieldMode::Veto => "veto",
            ShieldMode::Substitute => "substitute",
        }
    }
}

impl core::fmt::Display for ShieldMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for ShieldMode {
    type Err = ParseNameError;

    /// Parses a [`ShieldMode::name`] (exact, case-sensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ShieldMode::ALL
            .into_iter()
            .find(|mode| mode.name() == s)
            .ok_or_else(|| ParseNameError::new(NameKind::ShieldMode, s))
    }
}

/// Which rules the shield applies (see the module docs for each set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum RuleSet {
    /// The paper's TTC rules: a lane change is checked against `target` and `lf`, lane
    /// keeping against `pm` and `fm`. Kept to reproduce the paper.
    PaperTtc,
    /// The default TTC rules: a lane change is checked against the landing neighbours
    /// `pp` and `fp`, lane keeping against `pm` and `fm` (as in [`RuleSet::PaperTtc`]).
    Ttc,
    /// The RSS safe-distance rules only (lane change: `target`, `lf`, `pp`, `fp`; lane
    /// keeping: `pm`, `fm`).
    Rss,
    /// [`RuleSet::Ttc`] and [`RuleSet::Rss`]; an action must pass every rule.
    Both,
}

impl RuleSet {
    /// All rule sets, in declaration order.
    pub const ALL: [RuleSet; 4] = [RuleSet::PaperTtc, RuleSet::Ttc, RuleSet::Rss, RuleSet::Both];

    /// The command-line spelling: `"paper-ttc"`, `"ttc"`, `"rss"` or `"both"` (what
    /// [`str::parse`] accepts).
    pub const fn name(self) -> &'static str {
        match self {
            RuleSet::PaperTtc => "paper-ttc",
            RuleSet::Ttc => "ttc",
            RuleSet::Rss => "rss",
            RuleSet::Both => "both",
        }
    }

    /// Whether `rule` is one of this set's rules (from the rule table, the one place the
    /// sets are defined), e.g. the keep-lane braking rule that [`BrakingModel`] shapes.
    pub fn applies(self, rule: Rule) -> bool {
        RULES
            .iter()
            .any(|row| row.rule == rule && row.sets.contains(&self))
    }
}

impl core::fmt::Display for RuleSet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for RuleSet {
    type Err = ParseNameError;

    /// Parses a [`RuleSet::name`] (exact, case-sensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        RuleSet::ALL
            .into_iter()
            .find(|rules| rules.name() == s)
            .ok_or_else(|| ParseNameError::new(NameKind::RuleSet, s))
    }
}

/// How the keep-lane braking rule ([`Rule::KeepLaneBraking`]) models the joiner
/// (docs/MDP.md section 7); both judge `pm` braking as it does now until it stops.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum BrakingModel {
    /// The joiner at its speed at the end of the action from now on, braking after the
    /// engine lag, from the gap now. What the paper's study was evaluated with, and the
    /// learning environment's default; it misses the distance the action itself closes
    /// and an acceleration still building in the engine, so a joiner tailgating at `pm`'s
    /// speed may accelerate.
    Immediate,
    /// The action runs its course through the engine lag, then the strongest braking
    /// action through the lag ([`Shield`]'s module docs give the bounds); a joiner that
    /// passes can still stay behind `pm` with that action at the next decision. The
    /// car's default.
    #[default]
    Lagged,
}

impl BrakingModel {
    /// All models, in declaration order.
    pub const ALL: [BrakingModel; 2] = [BrakingModel::Immediate, BrakingModel::Lagged];

    /// The command-line spelling: `"immediate"` or `"lagged"` (what [`str::parse`]
    /// accepts).
    pub const fn name(self) -> &'static str {
        match self {
            BrakingModel::Immediate => "immediate",
            BrakingModel::Lagged => "lagged",
        }
    }

    /// The default model with `rules`: [`ShieldConfig::DEFAULT`]'s where the set has the
    /// keep-lane braking rule the model shapes, else [`BrakingModel::Immediate`] (the
    /// model then shapes nothing, and asking for the lagged one is a mistake).
    pub fn default_for(rules: RuleSet) -> BrakingModel {
        if rules.applies(Rule::KeepLaneBraking) {
            ShieldConfig::DEFAULT.braking
        } else {
            BrakingModel::Immediate
        }
    }
}

impl core::fmt::Display for BrakingModel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for BrakingModel {
    type Err = ParseNameError;

    /// Parses a [`BrakingModel::name`] (exact, case-sensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BrakingModel::ALL
            .into_iter()
            .find(|model| model.name() == s)
            .ok_or_else(|| ParseNameError::new(NameKind::BrakingModel, s))
    }
}

/// How many bytes of a refused name a [`ParseNameError`] keeps (longer ones are cut at a
/// character boundary and shown with `...`).
const SHOWN_NAME_LEN: usize = 32;

/// What a [`ParseNameError`] failed to parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum NameKind {
    ShieldMode,
    RuleSet,
    BrakingModel,
}

/// A string that is not the name of a [`ShieldMode`] or [`RuleSet`]. Its message names
/// the refused value (its first 32 bytes) and lists the accepted ones.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ParseNameError {
    kind: NameKind,
    value: heapless::String<SHOWN_NAME_LEN>,
    truncated: bool,
}

impl ParseNameError {
    fn new(kind: NameKind, value: &str) -> Self {
        let mut shown = heapless::String::new();
        let mut truncated = false;
        for c in value.chars() {
            if shown.push(c).is_err() {
                truncated = true;
                break;
            }
        }
        ParseNameError {
            kind,
            value: shown,
            truncated,
        }
    }

    /// The refused value, cut to its first 32 bytes (at a character boundary).
    pub fn value(&self) -> &str {
        self.value.as_str()
    }

    /// The names that would have been accepted.
    pub fn accepted(&self) -> &'static [&'static str] {
        match self.kind {
            NameKind::ShieldMode => &SHIELD_MODE_NAMES,
            NameKind::RuleSet => &RULE_SET_NAMES,
            NameKind::BrakingModel => &BRAKING_MODEL_NAMES,
        }
    }
}

const SHIELD_MODE_NAMES: [&str; 3] = [
    ShieldMode::Off.name(),
    ShieldMode::Veto.name(),
    ShieldMode::Substitute.name(),
];

const BRAKING_MODEL_NAMES: [&str; 2] =
    [BrakingModel::Immediate.name(), BrakingModel::Lagged.name()];

const RULE_SET_NAMES: [&str; 4] = [
    RuleSet::PaperTtc.name(),
    RuleSet::Ttc.name(),
    RuleSet::Rss.name(),
    RuleSet::Both.name(),
];

impl core::fmt::Display for ParseNameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let what = match self.kind {
            NameKind::ShieldMode => "shield mode",
            NameKind::RuleSet => "shield rule set",
            NameKind::BrakingModel => "shield braking model",
        };
        let ellipsis = if self.truncated { "..." } else { "" };
        write!(f, "unknown {what} \"{}{ellipsis}\" (expected ", self.value)?;
        for (i, name) in self.accepted().iter().enumerate() {
            let separator = match i {
                0 => "",
                _ => ", ",
            };
            write!(f, "{separator}\"{name}\"")?;
        }
        f.write_str(")")
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParseNameError {}

/// TTC thresholds, s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TtcThresholds {
    /// Minimum TTC to the lane-change rule's vehicles before a lane change (`pp` and
    /// `fp`; `target` and `lf` with [`RuleSet::PaperTtc`]) (docs/MDP.md: 2 s).
    pub lane_change: f32,
    /// Minimum TTC to `pm` and `fm` before a lane-keeping action (docs/MDP.md: 1 s).
    pub keep_lane: f32,
}

impl TtcThresholds {
    /// docs/MDP.md, Safety shield: 2 s and 1 s.
    pub const DEFAULT: TtcThresholds = TtcThresholds {
        lane_change: 2.0,
        keep_lane: 1.0,
    };
}

/// RSS longitudinal parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RssParams {
    /// Response time ρ of the rear car, s.
    pub response_time: f32,
    /// Maximum acceleration of the rear car during the response time, m/s².
    pub max_accel: f32,
    /// Minimum braking the rear car applies after the response time, m/s² (positive).
    pub min_brake: f32,
    /// Maximum braking of the front car, m/s² (positive).
    pub max_brake: f32,
}

impl RssParams {
    /// ρ = 0.5 s, a_max = 2.5 m/s² (the CAV's accel), b_min = b_max = 4 m/s² (the decel
    /// of both vTypes, docs/MDP.md, Road and traffic: nobody brakes harder than their vType
    /// allows).
    pub const DEFAULT: RssParams = RssParams {
        response_time: 0.5,
        max_accel: 2.5,
        min_brake: 4.0,
        max_brake: 4.0,
    };
}

/// The DRAC rules' settings: how hard the vehicle behind the joiner may have to brake.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DracParams {
    /// Most deceleration the vehicle behind may need, m/s² (SUMO's SSM device flags a
    /// DRAC above 3 m/s² as a conflict).
    pub max_decel: f32,
    /// Time before the vehicle behind brakes at all, s: the CC model's engine lag.
    pub response_time: f32,
}

impl DracParams {
    /// SUMO's SSM threshold, 3 m/s², and the 0.5 s engine lag (docs/MDP.md, SUMO's CC model as
    /// used).
    pub const DEFAULT: DracParams = DracParams {
        max_decel: 3.0,
        response_time: 0.5,
    };
}

/// Everything the shield needs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShieldConfig {
    /// What happens to a refused action.
    pub mode: ShieldMode,
    /// Which rules apply.
    pub rules: RuleSet,
    /// TTC thresholds.
    pub ttc: TtcThresholds,
    /// RSS parameters.
    pub rss: RssParams,
    /// Least bumper-to-bumper gap to each landing neighbour (`pp`, `fp`) before a lane
    /// change in [`RuleSet::Ttc`] and [`RuleSet::Both`], m: the CACC spacing, 5 m. A
    /// positive gap is not enough: a joiner that landed 2.1 m behind a target that was
    /// pulling away (TTC infinite) became its CACC follower, the platoon braked, and the
    /// soft CACC gains could not open the gap in time. [`RuleSet::PaperTtc`] keeps the
    /// paper's "positive".
    pub lane_change_min_gap: f32,
    /// The DRAC rules of [`RuleSet::Ttc`] and [`RuleSet::Both`].
    pub drac: DracParams,
    /// How the keep-lane braking rule of [`RuleSet::Ttc`] and [`RuleSet::Both`] models
    /// the joiner.
    #[serde(default)]
    pub braking: BrakingModel,
}

impl ShieldConfig {
    /// Veto mode, the landing-neighbour TTC rules ([`RuleSet::Ttc`]), docs/MDP.md
    /// thresholds, the lagged braking model. The paper's shield is this with
    /// [`RuleSet::PaperTtc`] and [`BrakingModel::Immediate`].
    pub const DEFAULT: ShieldConfig = ShieldConfig {
        mode: ShieldMode::Veto,
        rules: RuleSet::Ttc,
        ttc: TtcThresholds::DEFAULT,
        rss: RssParams::DEFAULT,
        lane_change_min_gap: 5.0,
        drac: DracParams::DEFAULT,
        braking: BrakingModel::Lagged,
    };
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The rule that refused an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Rule {
    /// Lane change: the bumper-to-bumper gap to the vehicle is not positive (m).
    LaneChangeGap,
    /// Lane change: TTC below the lane-change threshold (s).
    LaneChangeTtc,
    /// Keep lane: TTC below the keep-lane threshold (s).
    KeepLaneTtc,
    /// Lane change: gap below the RSS safe distance (m).
    LaneChangeRss,
    /// Keep lane: gap below the RSS safe distance (m).
    KeepLaneRss,
    /// Lane change: the vehicle that would follow the joiner on the platoon lane would
    /// need to brake harder than allowed (m/s²).
    LaneChangeDrac,
    /// Keep lane: the vehicle behind on the mixed lane would need to brake harder than
    /// allowed (m/s²).
    KeepLaneDrac,
    /// Keep lane: the joiner would need to brake harder than its strongest braking
    /// action to stay behind the vehicle ahead on the mixed lane (m/s²).
    KeepLaneBraking,
    /// The joiner's (`vehicle == None`) or a vehicle's state is not finite.
    InvalidInput,
}

impl Rule {
    /// Short name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            Rule::LaneChangeGap => "lane-change gap",
            Rule::LaneChangeTtc => "lane-change TTC",
            Rule::KeepLaneTtc => "keep-lane TTC",
            Rule::LaneChangeRss => "lane-change RSS distance",
            Rule::KeepLaneRss => "keep-lane RSS distance",
            Rule::LaneChangeDrac => "lane-change DRAC",
            Rule::KeepLaneDrac => "keep-lane DRAC",
            Rule::KeepLaneBraking => "keep-lane braking",
            Rule::InvalidInput => "invalid input",
        }
    }
}

/// Why an action was refused: the rule, the vehicle, what was measured and what was
/// required (s for TTC rules, m for gap and RSS rules; NaN for invalid input).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Verdict {
    /// The rule that failed.
    pub rule: Rule,
    /// The vehicle it failed against; `None` is the joiner itself (invalid input only).
    pub vehicle: Option<Role>,
    /// The measured TTC (s) or gap (m).
    pub measured: f32,
    /// The threshold it had to reach.
    pub required: f32,
}

impl Verdict {
    /// The vehicle it failed against as logs and outputs name it: its role's short name
    /// (`pp`, `fm`, ...), `joiner` for the joiner's own state.
    pub const fn vehicle_name(&self) -> &'static str {
        match self.vehicle {
            Some(role) => role.short_name(),
            None => "joiner",
        }
    }
}

impl core::fmt::Display for Verdict {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let who = self.vehicle_name();
        match self.rule {
            Rule::InvalidInput => write!(f, "{}: state of {} is not finite", self.rule.name(), who),
            Rule::LaneChangeGap if self.required > 0.0 => write!(
                f,
                "{} to {}: {:.2} m < {:.2} m",
                self.rule.name(),
                who,
                self.measured,
                self.required
            ),
            Rule::LaneChangeGap => write!(
                f,
                "{} to {}: {:.2} m, must be positive",
                self.rule.name(),
                who,
                self.measured
            ),
            Rule::LaneChangeDrac | Rule::KeepLaneDrac => write!(
                f,
                "{} of {}: {:.2} m/s² > {:.2} m/s²",
                self.rule.name(),
                who,
                self.measured,
                self.required
            ),
            Rule::KeepLaneBraking => write!(
                f,
                "{} to {}: {:.2} m/s² > {:.2} m/s²",
                self.rule.name(),
                who,
                self.measured,
                self.required
            ),
            Rule::LaneChangeTtc | Rule::KeepLaneTtc => write!(
                f,
                "{} to {}: {:.2} s < {:.2} s",
                self.rule.name(),
                who,
                self.measured,
                self.required
            ),
            _ => write!(
                f,
                "{} to {}: {:.2} m < {:.2} m",
                self.rule.name(),
                who,
                self.measured,
                self.required
            ),
        }
    }
}

/// What the shield did with a requested action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShieldOutcome {
    /// The action passes (or the shield is off).
    Allowed,
    /// Veto mode: the action was refused.
    Vetoed(Verdict),
    /// Substitute mode: the requested action was refused (verdict) and this one applies.
    Substituted(Action, Verdict),
}

impl ShieldOutcome {
    /// The action to apply, or `None` after a veto.
    pub fn applied(&self, requested: Action) -> Option<Action> {
        match self {
            ShieldOutcome::Allowed => Some(requested),
            ShieldOutcome::Vetoed(_) => None,
            ShieldOutcome::Substituted(action, _) => Some(*action),
        }
    }
}

/// RSS minimum safe distance, m, for a rear car at `rear_speed` behind a front car at
/// `front_speed` (clamped at 0; NaN in, NaN out, which fails every comparison).
pub fn rss_safe_distance(rear_speed: f32, front_speed: f32, params: &RssParams) -> f32 {
    let rho = params.response_time;
    let speed_after_response = rear_speed + rho * params.max_accel;
    let d = rear_speed * rho
        + 0.5 * params.max_accel * rho * rho
        + speed_after_response * speed_after_response / (2.0 * params.min_brake)
        - front_speed * front_speed / (2.0 * params.max_brake);
    if d < 0.0 {
        0.0
    } else {
        d
    }
}

/// What a row of [`RULES`] measures and how it passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Check {
    /// The bumper-to-bumper gap is positive (the paper's lane-change rule).
    PositiveGap,
    /// The gap is at least [`ShieldConfig::lane_change_min_gap`].
    MinGap,
    /// TTC at least [`TtcThresholds::lane_change`].
    LaneChangeTtc,
    /// TTC at least [`TtcThresholds::keep_lane`].
    KeepLaneTtc,
    /// The gap at least the RSS safe distance.
    Rss,
    /// The vehicle behind brakes at most [`DracParams::max_decel`] to stay behind the
    /// joiner at its speed at the end of the action.
    DracKeepLane,
    /// The vehicle behind the landing brakes at most [`DracParams::max_decel`] to stay
    /// behind the joiner at the slower of its speed and `pp`'s.
    DracLanding,
    /// The joiner brakes at most [`Action::strongest_braking`] to stay behind the vehicle
    /// ahead braking as it does: at its speed at the end of the action
    /// ([`BrakingModel::Immediate`]), or after the action through its engine lag
    /// ([`BrakingModel::Lagged`]).
    BrakingKeepLane,
}

/// One rule of the shield: for which action kind and rule sets it applies, what it checks
/// and on which vehicles (in this order).
#[derive(Debug, Clone, Copy)]
struct RuleRow {
    rule: Rule,
    lane_change: bool,
    check: Check,
    roles: &'static [Role],
    sets: &'static [RuleSet],
}

const TTC_SETS: &[RuleSet] = &[RuleSet::PaperTtc, RuleSet::Ttc, RuleSet::Both];
const LANDING_SETS: &[RuleSet] = &[RuleSet::Ttc, RuleSet::Both];
const RSS_SETS: &[RuleSet] = &[RuleSet::Rss, RuleSet::Both];
const PAPER: &[RuleSet] = &[RuleSet::PaperTtc];
const PAPER_ROLES: &[Role] = &[Role::FollowingLeader, Role::Target];
const LANDING_ROLES: &[Role] = &[Role::FollowerPlatoon, Role::PredecessorPlatoon];
const RSS_LANE_CHANGE_ROLES: &[Role] = &[
    Role::FollowingLeader,
    Role::Target,
    Role::PredecessorPlatoon,
    Role::FollowerPlatoon,
];

/// Every rule of every rule set (the module docs say why each is there). An action is
/// checked against the rows of its kind whose `sets` hold the configured [`RuleSet`], in
/// this order, vehicle by vehicle; the first failure is the verdict.
#[rustfmt::skip]
const RULES: [RuleRow; 12] = [
    // Keep lane: the mixed-lane neighbours, behind first, TTC then RSS for each.
    RuleRow { rule: Rule::KeepLaneTtc,    lane_change: false, check: Check::KeepLaneTtc,   roles: &[Role::FollowerMixed],    sets: TTC_SETS },
    RuleRow { rule: Rule::KeepLaneRss,    lane_change: false, check: Check::Rss,           roles: &[Role::FollowerMixed],    sets: RSS_SETS },
    RuleRow { rule: Rule::KeepLaneTtc,    lane_change: false, check: Check::KeepLaneTtc,   roles: &[Role::PredecessorMixed], sets: TTC_SETS },
    RuleRow { rule: Rule::KeepLaneRss,    lane_change: false, check: Check::Rss,           roles: &[Role::PredecessorMixed], sets: RSS_SETS },
    RuleRow { rule: Rule::KeepLaneDrac,   lane_change: false, check: Check::DracKeepLane,  roles: &[Role::FollowerMixed],    sets: LANDING_SETS },
    RuleRow { rule: Rule::KeepLaneBraking, lane_change: false, check: Check::BrakingKeepLane, roles: &[Role::PredecessorMixed], sets: LANDING_SETS },
    // Lane change: the joiner projected onto the platoon lane; gaps, then TTC, then the
    // vehicle behind the landing, then RSS.
    RuleRow { rule: Rule::LaneChangeGap,  lane_change: true,  check: Check::PositiveGap,   roles: PAPER_ROLES,               sets: PAPER },
    RuleRow { rule: Rule::LaneChangeGap,  lane_change: true,  check: Check::MinGap,        roles: LANDING_ROLES,             sets: LANDING_SETS },
    RuleRow { rule: Rule::LaneChangeTtc,  lane_change: true,  check: Check::LaneChangeTtc, roles: PAPER_ROLES,               sets: PAPER },
    RuleRow { rule: Rule::LaneChangeTtc,  lane_change: true,  check: Check::LaneChangeTtc, roles: LANDING_ROLES,             sets: LANDING_SETS },
    RuleRow { rule: Rule::LaneChangeDrac, lane_change: true,  check: Check::DracLanding,   roles: &[Role::FollowerPlatoon],  sets: LANDING_SETS },
    RuleRow { rule: Rule::LaneChangeRss,  lane_change: true,  check: Check::Rss,           roles: RSS_LANE_CHANGE_ROLES,     sets: RSS_SETS },
];

/// The shield: a configuration plus the checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shield {
    /// Mode, rules and thresholds.
    pub config: ShieldConfig,
    /// How far ahead the substitute check predicts, s: the time one action lasts, the
    /// decision interval of whoever runs the shield (not a setting of its own, so it
    /// cannot disagree with the decision rate).
    look_ahead_s: f32,
}

impl Shield {
    /// A shield with this configuration for actions that each last `decision_interval_s`
    /// (e.g. [`ControllerConfig::decision_interval_s`](crate::ControllerConfig::decision_interval_s)).
    pub const fn new(config: ShieldConfig, decision_interval_s: f32) -> Self {
        Shield {
            config,
            look_ahead_s: decision_interval_s,
        }
    }

    /// The look-ahead of the substitute check, s.
    pub const fn decision_interval_s(&self) -> f32 {
        self.look_ahead_s
    }

    /// What the environment and the controller call: checks `requested` against the
    /// perception and, depending on the mode, allows, vetoes or substitutes it.
    pub fn filter(&self, perception: &Perception, requested: Action) -> ShieldOutcome {
        if self.config.mode == ShieldMode::Off {
            return ShieldOutcome::Allowed;
        }
        let verdict = match self.check(perception, requested) {
            Ok(()) => return ShieldOutcome::Allowed,
            Err(verdict) => verdict,
        };
        match self.config.mode {
            ShieldMode::Off => ShieldOutcome::Allowed,
            // Nothing is substituted on data that is not finite: the prediction would
            // overwrite the joiner's acceleration and hide it.
            ShieldMode::Veto => ShieldOutcome::Vetoed(verdict),
            ShieldMode::Substitute if verdict.rule == Rule::InvalidInput => {
                ShieldOutcome::Vetoed(verdict)
            }
            ShieldMode::Substitute => match self.substitute(perception, requested) {
                Some(action) => ShieldOutcome::Substituted(action, verdict),
                None => ShieldOutcome::Vetoed(verdict),
            },
        }
    }

    /// Checks one action against the current state with the configured rules (the mode
    /// is ignored); `Err` names the first rule and vehicle that failed.
    pub fn check(&self, perception: &Perception, action: Action) -> Result<(), Verdict> {
        self.evaluate(perception, perception, action)
    }

    /// Runs every row of [`RULES`] that applies to `action` under the configured rule set,
    /// in table order, and returns the first failure. `perception` is the state the rules
    /// look at (predicted, for a substitute candidate); `now` is the state the action
    /// starts from, which [`BrakingModel::Lagged`] predicts through the action itself.
    fn evaluate(
        &self,
        perception: &Perception,
        now: &Perception,
        action: Action,
    ) -> Result<(), Verdict> {
        if let Err(vehicle) = perception.check_finite() {
            return Err(Verdict {
                rule: Rule::InvalidInput,
                vehicle,
                measured: f32::NAN,
                required: f32::NAN,
            });
        }
        let lane_change = !action.keeps_lane();
        let rules = self.config.rules;
        for row in RULES
            .iter()
            .filter(|r| r.lane_change == lane_change && r.sets.contains(&rules))
        {
            for &role in row.roles {
                let Some(other) = perception.get(role) else {
                    continue;
                };
                let (verdict, passed) = self.measure(row, role, other, perception, now, action);
                if !passed {
                    return Err(verdict);
                }
            }
        }
        Ok(())
    }

    /// One row's check of the vehicle in `role`: its verdict, and whether it passed.
    fn measure(
        &self,
        row: &RuleRow,
        role: Role,
        other: &VehicleState,
        perception: &Perception,
        now: &Perception,
        action: Action,
    ) -> (Verdict, bool) {
        let ego = &perception.ego;
        let verdict = |measured: f32, required: f32| Verdict {
            rule: row.rule,
            vehicle: Some(role),
            measured,
            required,
        };
        match row.check {
            Check::PositiveGap => {
                let v = verdict(gap_between(ego, other), 0.0);
                (v, v.measured > 0.0)
            }
            Check::MinGap => {
                let min_gap = self.config.lane_change_min_gap;
                let v = verdict(gap_between(ego, other), min_gap);
                // "At least" a minimum gap; with none set, "positive" (a zero gap fails).
                let passed = if min_gap > 0.0 {
                    v.measured >= min_gap
                } else {
                    v.measured > 0.0
                };
                (v, passed)
            }
            Check::LaneChangeTtc | Check::KeepLaneTtc => {
                let required = match row.check {
                    Check::LaneChangeTtc => self.config.ttc.lane_change,
                    _ => self.config.ttc.keep_lane,
                };
                let v = verdict(ttc_between(ego, other), required);
                (v, v.measured >= v.required)
            }
            Check::Rss => {
                let v = self.rss_verdict(row.rule, role, ego, other);
                (v, v.measured >= v.required)
            }
            Check::DracKeepLane => {
                let speed = self.speed_after(ego, action);
                let v = self.drac_verdict(row.rule, role, other, ego, speed);
                (v, v.measured <= v.required)
            }
            Check::BrakingKeepLane => {
                let needed = match self.config.braking {
                    BrakingModel::Immediate => {
                        let mut joiner = *ego;
                        joiner.speed = self.speed_after(ego, action);
                        // Behind a `pm` that brakes (into a queue), holding its speed is
                        // not the worst case: the joiner must stay behind it braking as it
                        // does.
                        decel_to_stay_behind(
                            &joiner,
                            other.speed,
                            -other.acceleration,
                            gap_between(ego, other),
                            self.config.drac.response_time,
                        )
                    }
                    // From the state the action starts in, whatever state the other rules
                    // look at: this model predicts the action itself.
                    BrakingModel::Lagged => self.lagged_braking_needed(
                        &now.ego,
                        now.get(role).unwrap_or(other),
                        action.acceleration().unwrap_or(0.0),
                    ),
                };
                let v = verdict(needed, Action::strongest_braking());
                (v, v.measured <= v.required)
            }
            Check::DracLanding => {
                // Behind the landing, CACC takes the joiner towards the speed of the
                // vehicle it lands behind: the slower of the two is what the follower
                // must get down to.
                let speed = perception
                    .predecessor_platoon
                    .map_or(ego.speed, |ahead| ego.speed.min(ahead.speed));
                let v = self.drac_verdict(row.rule, role, other, ego, speed);
                (v, v.measured <= v.required)
            }
        }
    }

    /// [`BrakingModel::Lagged`]: the constant deceleration the joiner needs to stay behind
    /// `ahead` (braking as it does now until it stops) once it has driven `accel` for the
    /// look-ahead `T` through its engine lag `τ` ([`DracParams::response_time`]) and the
    /// strongest braking action `b` has then been commanded. The joiner's position is
    /// bounded from above (module docs, the lagged braking model); the answer is at most
    /// `b` when that bound stays behind `ahead` (by the margin, when it closes in or
    /// `ahead` brakes).
    fn lagged_braking_needed(&self, ego: &VehicleState, ahead: &VehicleState, accel: f32) -> f32 {
        let lag = self.config.drac.response_time.max(0.0);
        let horizon = self.look_ahead_s;
        let brake = Action::strongest_braking();
        let ahead_decel = (-ahead.acceleration).max(0.0);
        let ahead_speed = ahead.speed.max(0.0);
        let gap_now = gap_between(ego, ahead);
        // Through the lag the acceleration stays between a0 and the command, so during
        // the action v(t) <= v0 + max(a0, a) t.
        let speed = ego.speed.max(0.0);
        let most_accel = ego.acceleration.max(accel);
        let gap_at = |t: f32| {
            gap_now + distance_covered(ahead_speed, -ahead_decel, t)
                - distance_covered(speed, most_accel, t)
        };
        let gap = gap_at(horizon);
        // The gap's smallest value over the action: at its end, or where the bound, closing
        // in and braking harder than `ahead`, comes down to its speed (once either has
        // stopped the gap only grows or only shrinks).
        let mut smallest = gap;
        let converging = -(most_accel + ahead_decel);
        if converging > 0.0 && speed > ahead_speed {
            let meet = (speed - ahead_speed) / converging;
            if meet < horizon {
                smallest = smallest.min(gap_at(meet));
            }
        }
        // No room now, or none at some time of the action (NaN from speeds too large to
        // square counts as none).
        if gap_now.min(smallest) <= 0.0 || smallest.is_nan() {
            return f32::INFINITY;
        }
        // Braking at b from there, the speed is at most the settling speed `v + τ a`
        // (which moves by exactly `command × t` through the lag) plus `τ b`, or, while
        // the engine still brakes harder than b, the speed bound at the end of the action.
        let settling = speed + lag * ego.acceleration + accel * horizon;
        let mut joiner = *ego;
        joiner.speed = (settling + lag * brake)
            .max(speed + most_accel * horizon)
            .max(0.0);
        // A joiner whose bound has stopped stays where it is, behind `ahead`.
        if joiner.speed <= 0.0 {
            return 0.0;
        }
        decel_to_stay_behind(
            &joiner,
            (ahead_speed - ahead_decel * horizon).max(0.0),
            ahead_decel,
            gap - FLOOR_MARGIN_M,
            0.0,
        )
    }

    /// The joiner's speed at the end of a lane-keeping `action` (its current speed for a
    /// lane change), never below 0.
    fn speed_after(&self, ego: &VehicleState, action: Action) -> f32 {
        let accel = action.acceleration().unwrap_or(0.0);
        (ego.speed + accel * self.look_ahead_s).max(0.0)
    }

    /// The DRAC of `behind` following the joiner `ego` that drives at `speed`, after the
    /// follower's response time ([`crate::ttc::drac_after`]).
    fn drac_verdict(
        &self,
        rule: Rule,
        role: Role,
        behind: &VehicleState,
        ego: &VehicleState,
        speed: f32,
    ) -> Verdict {
        Verdict {
            rule,
            vehicle: Some(role),
            measured: drac_after(
                behind,
                speed,
                gap_between(ego, behind),
                self.config.drac.response_time,
            ),
            required: self.config.drac.max_decel,
        }
    }

    fn rss_verdict(
        &self,
        rule: Rule,
        role: Role,
        ego: &VehicleState,
        other: &VehicleState,
    ) -> Verdict {
        let (rear, front) = if ego.position >= other.position {
            (other, ego)
        } else {
            (ego, other)
        };
        Verdict {
            rule,
            vehicle: Some(role),
            measured: gap_between(ego, other),
            required: rss_safe_distance(rear.speed, front.speed, &self.config.rss),
        }
    }

    /// The substitute for a refused action, `None` when no lane-keeping action passes the
    /// predicted check (module docs).
    fn substitute(&self, perception: &Perception, requested: Action) -> Option<Action> {
        let wanted = requested.acceleration().unwrap_or(0.0);
        // Lane-keeping actions by closeness to the wanted acceleration, ties to the lower
        // acceleration (the later, i.e. more braking, action in index order).
        let mut candidates = [
            Action::Accelerate2,
            Action::Accelerate1,
            Action::Hold,
            Action::Brake1,
            Action::Brake2,
        ];
        let distance = |a: &Action| libm::fabsf(a.acceleration().unwrap_or(0.0) - wanted);
        // Insertion sort by distance; stable, and the list is fixed at five.
        for i in 1..candidates.len() {
            let mut j = i;
            while j > 0 {
                let (Some(prev), Some(cur)) = (candidates.get(j - 1), candidates.get(j)) else {
                    break;
                };
                if distance(cur) <= distance(prev) {
                    candidates.swap(j - 1, j);
                    j -= 1;
                } else {
                    break;
                }
            }
        }
        for candidate in candidates {
            let Some(accel) = candidate.acceleration() else {
                continue;
            };
            let predicted = predict(perception, accel, self.look_ahead_s);
            if self.evaluate(&predicted, perception, candidate).is_ok() {
                return Some(candidate);
            }
        }
        None
    }
}

/// How far a vehicle at `speed` goes in `horizon` s at constant `accel`, stopping rather
/// than reversing (then `v² / (2 |a|)`).
fn distance_covered(speed: f32, accel: f32, horizon: f32) -> f32 {
    let end_speed = speed + accel * horizon;
    if end_speed >= 0.0 {
        (speed + end_speed) * 0.5 * horizon
    } else {
        speed * speed / (2.0 * -accel)
    }
}

/// The perception `horizon` seconds ahead: the joiner at `ego_accel`, everyone else at
/// their own acceleration, nobody reversing.
fn predict(perception: &Perception, ego_accel: f32, horizon: f32) -> Perception {
    let advance = |v: &VehicleState, accel: f32| -> VehicleState {
        let mut next = *v;
        next.position = v.position + distance_covered(v.speed, accel, horizon);
        next.speed = (v.speed + accel * horizon).max(0.0);
        next.acceleration = accel;
        next
    };
    let mut out = Perception::alone(advance(&perception.ego, ego_accel));
    for role in Role::ALL {
        out.set(
            role,
            perception.get(role).map(|v| advance(v, v.acceleration)),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::fmt::Write;

    /// A shield of `mode` and `rules` with the immediate braking model, whose figures the
    /// tests below work out by hand ([`lagged`] for the lagged model).
    fn shield(mode: ShieldMode, rules: RuleSet) -> Shield {
        Shield::new(
            ShieldConfig {
                mode,
                rules,
                braking: BrakingModel::Immediate,
                ..ShieldConfig::DEFAULT
            },
            crate::ControllerConfig::DEFAULT.decision_interval_s(),
        )
    }

    /// [`ShieldConfig::DEFAULT`] at the default controller's decision rate.
    fn default_shield() -> Shield {
        Shield::new(
            ShieldConfig::DEFAULT,
            crate::ControllerConfig::DEFAULT.decision_interval_s(),
        )
    }

    /// The `Display` text of `value`, in a fixed buffer (no allocation in this crate).
    fn text(value: &dyn core::fmt::Display) -> heapless::String<256> {
        let mut out = heapless::String::new();
        write!(out, "{value}").unwrap();
        out
    }

    /// `predict` by hand: constant acceleration over the horizon, a vehicle that would
    /// reverse stops instead, everyone else at its own acceleration.
    #[test]
    fn prediction_by_hand() {
        let mut ego = VehicleState::car(1000.0, 20.0, 0);
        ego.acceleration = 1.0; // ignored: the joiner gets the candidate's acceleration
        let mut p = Perception::alone(ego);
        let mut pm = VehicleState::car(1030.0, 0.5, 0);
        pm.acceleration = -4.0; // stops after 0.125 s, 0.5² / 8 = 0.03125 m on
        p.predecessor_mixed = Some(pm);
        let mut fm = VehicleState::car(980.0, 24.0, 0);
        fm.acceleration = 3.0;
        p.follower_mixed = Some(fm);
        let q = predict(&p, -2.0, 0.5);
        // Ego: 20 -> 19 m/s, (20 + 19) / 2 * 0.5 = 9.75 m.
        assert_eq!(q.ego.speed, 19.0);
        assert_eq!(q.ego.position, 1009.75);
        assert_eq!(q.ego.acceleration, -2.0);
        let pm = q.predecessor_mixed.unwrap();
        assert_eq!((pm.speed, pm.position - 1030.0), (0.0, 0.03125));
        // fm: 24 -> 25.5 m/s, (24 + 25.5) / 2 * 0.5 = 12.375 m.
        let fm = q.follower_mixed.unwrap();
        assert_eq!((fm.speed, fm.position), (25.5, 992.375));
        assert!(q.target.is_none());
    }

    /// [`BrakingModel::Lagged`] in mode `mode` with the default rules.
    fn lagged(mode: ShieldMode) -> Shield {
        Shield::new(
            ShieldConfig {
                mode,
                braking: BrakingModel::Lagged,
                ..ShieldConfig::DEFAULT
            },
            0.5,
        )
    }

    /// A joiner at 17.8 m/s with acceleration `a0`, `gap` m behind `pm` at `pm_speed`
    /// braking at `pm_decel`.
    fn behind_pm(a0: f32, gap: f32, pm_speed: f32, pm_decel: f32) -> Perception {
        let mut p = Perception::alone(VehicleState {
            acceleration: a0,
            ..VehicleState::car(0.0, 17.8, 0)
        });
        p.predecessor_mixed = Some(VehicleState {
            acceleration: -pm_decel,
            ..VehicleState::car(gap + 4.0, pm_speed, 0)
        });
        p
    }

    fn braking_needed(shield: &Shield, p: &Perception, action: Action) -> f32 {
        match shield.check(p, action) {
            Ok(()) => 0.0,
            Err(v) => {
                assert_eq!(v.rule, Rule::KeepLaneBraking);
                v.measured
            }
        }
    }

    /// The lagged braking model's figures worked out by hand (T = τ = 0.5 s, b = 2 m/s²,
    /// 1 m margin): 2 m behind `pm` at the joiner's 17.8 m/s, +2 m/s² goes 0.25 m further
    /// than `pm` (gap 1.75 m), its settling speed becomes 18.8 m/s, braking from 19.8 m/s
    /// it needs 2² / (2 × 0.75) m/s²; holding needs 1² / (2 × 1), and with +1 still in
    /// the engine 1.5² / (2 × 0.875).
    #[test]
    fn lagged_braking_by_hand() {
        let s = lagged(ShieldMode::Veto);
        let p = behind_pm(0.0, 2.0, 17.8, 0.0);
        let needed = braking_needed(&s, &p, Action::Accelerate2);
        assert!((needed - 4.0 / 1.5).abs() < 1e-3, "{needed}");
        assert_eq!(s.check(&p, Action::Hold), Ok(()));
        // Holding: braking from 18.8 m/s, 1² / (2 × 1).
        let hold = s.lagged_braking_needed(&p.ego, &p.predecessor_mixed.unwrap(), 0.0);
        assert!((hold - 0.5).abs() < 1e-3, "{hold}");
        let still = behind_pm(1.0, 2.0, 17.8, 0.0);
        let hold = s.lagged_braking_needed(&still.ego, &still.predecessor_mixed.unwrap(), 0.0);
        assert!((hold - 2.25 / 1.75).abs() < 1e-3, "{hold}");
        // The immediate model passes the +2 m/s² (nothing closes now).
        let immediate = shield(ShieldMode::Veto, RuleSet::Ttc);
        assert_eq!(immediate.check(&p, Action::Accelerate2), Ok(()));
    }

    /// Behind a braking `pm` (20 m/s at 2 m/s², 20 m ahead of a joiner at 20 m/s), the
    /// strongest braking action: `pm` covers 9.75 m in the 0.5 s, the joiner's bound 10 m
    /// (its engine is still at 0 m/s²), so 19.75 m; from 20 m/s behind `pm` at
    /// 19 m/s stopping at 2 m/s², stopping 1 m behind where `pm` stops takes
    /// 20² / (2 (18.75 + 19² / 4)).
    #[test]
    fn lagged_braking_behind_a_braking_pm_by_hand() {
        let s = lagged(ShieldMode::Veto);
        let mut p = Perception::alone(VehicleState::car(0.0, 20.0, 0));
        p.predecessor_mixed = Some(VehicleState {
            acceleration: -2.0,
            ..VehicleState::car(24.0, 20.0, 0)
        });
        let pm = p.predecessor_mixed.unwrap();
        let needed = s.lagged_braking_needed(&p.ego, &pm, -2.0);
        let expected = 400.0 / (2.0 * (18.75 + 361.0 / 4.0));
        assert!((needed - expected).abs() < 1e-4, "{needed} vs {expected}");
        // An engine braking harder than b, asked for -1: the end-of-action bound, not the
        // settling speed plus τ b, is the speed to brake from (20 - 0.5, not
        // 20 - 2 - 0.5 + 1).
        let mut hard = p;
        hard.ego.acceleration = -4.0;
        hard.predecessor_mixed = Some(VehicleState::car(14.0, 10.0, 0));
        let pm = hard.predecessor_mixed.unwrap();
        // Gap 10 + 5 - (10 - 0.125) = 5.125 m (the bound at -1); closing 9.5 m/s with
        // 4.125 m of room.
        let needed = s.lagged_braking_needed(&hard.ego, &pm, -1.0);
        assert!((needed - 9.5 * 9.5 / 8.25).abs() < 1e-3, "{needed}");
    }

    /// A stopped joiner stays behind: it passes the strongest braking even within the
    /// 1 m margin of a `pm` that brakes to a stop (0.5 m ahead, at 1 m/s, 3 m/s²).
    #[test]
    fn a_stopped_joiner_passes_the_lagged_braking_rule() {
        let s = lagged(ShieldMode::Veto);
        let mut p = Perception::alone(VehicleState::car(0.0, 0.0, 0));
        p.predecessor_mixed = Some(VehicleState {
            acceleration: -3.0,
            ..VehicleState::car(4.5, 1.0, 0)
        });
        let pm = p.predecessor_mixed.unwrap();
        assert_eq!(s.lagged_braking_needed(&p.ego, &pm, -2.0), 0.0);
        // Rolling at 1 m/s instead, the bound is not stopped and 0.5 m is inside the margin.
        p.ego.speed = 1.0;
        assert_eq!(s.lagged_braking_needed(&p.ego, &pm, -2.0), f32::INFINITY);
    }

    /// A gap that closes and opens again within the action: behind a `pm` holding
    /// 19.5 m/s, a joiner at 20 m/s already braking at 2 m/s² comes down to `pm`'s speed
    /// after 0.25 s, 0.0625 m closer, and is back at its first gap at the end, where it no
    /// longer closes in (so the end alone would pass it from any gap): 0.07 m is enough,
    /// 0.05 m is not.
    #[test]
    fn lagged_braking_looks_at_the_whole_action() {
        let s = lagged(ShieldMode::Veto);
        let mut p = Perception::alone(VehicleState {
            acceleration: -2.0,
            ..VehicleState::car(0.0, 20.0, 0)
        });
        p.predecessor_mixed = Some(VehicleState::car(4.07, 19.5, 0));
        let pm = p.predecessor_mixed.unwrap();
        assert_eq!(s.lagged_braking_needed(&p.ego, &pm, -2.0), 0.0);
        p.predecessor_mixed = Some(VehicleState::car(4.05, 19.5, 0));
        let pm = p.predecessor_mixed.unwrap();
        assert_eq!(s.lagged_braking_needed(&p.ego, &pm, -2.0), f32::INFINITY);
    }

    /// With a 2 s look-ahead the gap can close and open again by more than the margin:
    /// 0.1 m behind a `pm` at 19.5 m/s braking at 1 m/s², a joiner at 20 m/s braking at
    /// 2 m/s² meets its speed after 0.5 s 0.125 m closer (it touches), and is 1.1 m behind
    /// at the end; from 0.2 m it passes.
    #[test]
    fn lagged_braking_with_a_braking_pm_looks_at_the_whole_action() {
        let s = Shield::new(lagged(ShieldMode::Veto).config, 2.0);
        let mut p = Perception::alone(VehicleState {
            acceleration: -2.0,
            ..VehicleState::car(0.0, 20.0, 0)
        });
        let pm = |gap: f32| VehicleState {
            acceleration: -1.0,
            ..VehicleState::car(gap + 4.0, 19.5, 0)
        };
        p.predecessor_mixed = Some(pm(0.1));
        assert_eq!(
            s.lagged_braking_needed(&p.ego, &pm(0.1), -2.0),
            f32::INFINITY
        );
        assert!(s.lagged_braking_needed(&p.ego, &pm(0.2), -2.0) < 1.0);
    }

    /// Substitute mode does not work around data that is not finite: a NaN acceleration of
    /// the joiner (which the prediction would overwrite) vetoes.
    #[test]
    fn a_substitute_is_not_made_from_data_that_is_not_finite() {
        let s = lagged(ShieldMode::Substitute);
        let p = behind_pm(f32::NAN, 2.0, 17.8, 0.0);
        match s.filter(&p, Action::Accelerate2) {
            ShieldOutcome::Vetoed(verdict) => assert_eq!(verdict.rule, Rule::InvalidInput),
            other => panic!("expected a veto, got {other:?}"),
        }
    }

    /// No room now, or none left by the end of the action: nothing is enough.
    #[test]
    fn lagged_braking_without_room_is_infinite() {
        let s = lagged(ShieldMode::Veto);
        let touching = behind_pm(0.0, 0.0, 17.8, 0.0);
        let pm = touching.predecessor_mixed.unwrap();
        assert_eq!(
            s.lagged_braking_needed(&touching.ego, &pm, -2.0),
            f32::INFINITY
        );
        // Touching now, even behind a `pm` pulling away (20 against 10 m/s).
        let mut away = Perception::alone(VehicleState::car(0.0, 10.0, 0));
        away.predecessor_mixed = Some(VehicleState::car(4.0, 20.0, 0));
        let pm = away.predecessor_mixed.unwrap();
        assert_eq!(s.lagged_braking_needed(&away.ego, &pm, -2.0), f32::INFINITY);
        // 0.2 m behind a stopped car at 17.8 m/s: gone by the end of the action.
        let stopped = behind_pm(0.0, 0.2, 0.0, 0.0);
        let pm = stopped.predecessor_mixed.unwrap();
        assert_eq!(
            s.lagged_braking_needed(&stopped.ego, &pm, -2.0),
            f32::INFINITY
        );
    }

    /// A substitute candidate is judged by the lagged model from the state now, not from
    /// its predicted state (where the model would predict the action a second time): 2 m
    /// behind `pm`, +2 is refused and +1 passes from now (1.5² / (2 × 0.875) m/s²), though
    /// from its own predicted state it would not.
    #[test]
    fn a_lagged_substitute_is_judged_from_the_state_now() {
        let s = lagged(ShieldMode::Substitute);
        let p = behind_pm(0.0, 2.0, 17.8, 0.0);
        let plus_one = s.lagged_braking_needed(&p.ego, &p.predecessor_mixed.unwrap(), 1.0);
        assert!((plus_one - 2.25 / 1.75).abs() < 1e-3, "{plus_one}");
        let predicted = predict(&p, 1.0, 0.5);
        assert!(
            s.lagged_braking_needed(&predicted.ego, &predicted.predecessor_mixed.unwrap(), 1.0)
                > 2.0
        );
        assert!(matches!(
            s.filter(&p, Action::Accelerate2),
            ShieldOutcome::Substituted(Action::Accelerate1, _)
        ));
    }

    /// The substitute is the admissible lane-keeping action closest to the requested
    /// acceleration, judged one look-ahead ahead, which is the shield's decision interval.
    #[test]
    fn the_substitute_is_the_closest_admissible_action_one_interval_ahead() {
        // pm 0.9 m ahead, 1 m/s slower: TTC 0.9 s now, every action is refused.
        let mut p = Perception::alone(VehicleState::car(1000.0, 20.0, 0));
        p.predecessor_mixed = Some(VehicleState::car(1004.9, 19.0, 0));
        let s = shield(ShieldMode::Substitute, RuleSet::Ttc);
        assert_eq!(s.decision_interval_s(), 0.5);
        // 0.5 s on: +2, +1 and 0 still close in under 1 s; -1 leaves 0.525 m at 0.5 m/s
        // (1.05 s); -2 stops closing. Closest to +2 that passes: -1.
        match s.filter(&p, Action::Accelerate2) {
            ShieldOutcome::Substituted(applied, verdict) => {
                assert_eq!(applied, Action::Brake1);
                assert_eq!(verdict.rule, Rule::KeepLaneTtc);
            }
            other => panic!("expected a substitute, got {other:?}"),
        }
        // Asked for -2, the closest is -2 itself (refused now, safe by the interval's end),
        // though -1 passes too: the order is by closeness, whatever the index order.
        assert!(matches!(
            s.filter(&p, Action::Brake2),
            ShieldOutcome::Substituted(Action::Brake2, _)
        ));
        // Looking 0.2 s ahead instead, -1 leaves 0.72 m at 0.8 m/s (0.9 s) and only -2
        // passes (0.74 m at 0.6 m/s): the look-ahead is the one given to the shield.
        let short = Shield::new(s.config, 0.2);
        assert_eq!(short.decision_interval_s(), 0.2);
        assert!(matches!(
            short.filter(&p, Action::Accelerate2),
            ShieldOutcome::Substituted(Action::Brake2, _)
        ));
    }

    /// The RSS rule set keeps lanes by RSS alone: a TTC under 1 s does not matter when the
    /// RSS distance is met.
    #[test]
    fn rss_alone_ignores_the_ttc_keep_lane_rule() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 10.0, 0));
        // pm 0.9 m ahead, 1 m/s slower: TTC 0.9 s.
        p.predecessor_mixed = Some(VehicleState::car(1004.9, 9.0, 0));
        let lenient = RssParams {
            response_time: 0.0,
            max_accel: 0.0,
            min_brake: 20.0,
            max_brake: 4.0,
        };
        assert_eq!(rss_safe_distance(10.0, 9.0, &lenient), 0.0);
        let config = |rules| ShieldConfig {
            mode: ShieldMode::Veto,
            rules,
            rss: lenient,
            ..ShieldConfig::DEFAULT
        };
        let rss = Shield::new(config(RuleSet::Rss), 0.5);
        assert_eq!(rss.check(&p, Action::Hold), Ok(()));
        let both = Shield::new(config(RuleSet::Both), 0.5);
        assert_eq!(
            both.check(&p, Action::Hold).unwrap_err().rule,
            Rule::KeepLaneTtc
        );
    }

    /// RSS judges the rear car's braking: the required distance is the one of whichever of
    /// the two is behind.
    #[test]
    fn rss_takes_the_rear_car_as_the_one_that_must_brake() {
        let s = shield(ShieldMode::Veto, RuleSet::Rss);
        let ego = VehicleState::car(1000.0, 20.0, 0);
        let ahead = VehicleState::car(1050.0, 30.0, 0);
        let behind = VehicleState::car(950.0, 30.0, 0);
        let v = s.rss_verdict(Rule::KeepLaneRss, Role::PredecessorMixed, &ego, &ahead);
        assert_eq!(
            v.required,
            rss_safe_distance(20.0, 30.0, &RssParams::DEFAULT)
        );
        let v = s.rss_verdict(Rule::KeepLaneRss, Role::FollowerMixed, &ego, &behind);
        assert_eq!(
            v.required,
            rss_safe_distance(30.0, 20.0, &RssParams::DEFAULT)
        );
        assert!(v.required > 0.0 && v.measured == 46.0);
    }

    #[test]
    fn an_invalid_input_verdict_names_the_vehicle() {
        let v = Verdict {
            rule: Rule::InvalidInput,
            vehicle: Some(Role::Target),
            measured: f32::NAN,
            required: 0.0,
        };
        let t = text(&v);
        assert!(t.contains("not finite") && t.contains("target"), "{t}");
        let joiner = Verdict { vehicle: None, ..v };
        assert!(text(&joiner).contains("state of joiner is not finite"));
        assert_eq!(joiner.vehicle_name(), "joiner");
        let fp = Verdict {
            vehicle: Some(Role::FollowerPlatoon),
            ..v
        };
        assert_eq!(fp.vehicle_name(), "fp");
    }

    #[test]
    fn lane_change_into_a_safe_gap_is_allowed() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // target: gap 11 m, not closing; lf: gap 36 m, closing 1 m/s: 36 s.
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        p.following_leader = Some(VehicleState::car(960.0, 31.0, 1));
        // Just behind the target: the landing neighbours are the target and lf.
        p.predecessor_platoon = p.target;
        p.follower_platoon = p.following_leader;
        for rules in [RuleSet::PaperTtc, RuleSet::Ttc] {
            let s = shield(ShieldMode::Veto, rules);
            assert_eq!(s.filter(&p, Action::ChangeLane), ShieldOutcome::Allowed);
        }
    }

    #[test]
    fn fast_following_leader_is_refused_with_its_ttc() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 27.0, 0));
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        // gap = 1000 - 4 - 980 = 16 m, closing at 33 - 27 = 6 m/s: TTC 2.667 s (passes);
        p.following_leader = Some(VehicleState::car(980.0, 33.0, 1));
        let s = shield(ShieldMode::Veto, RuleSet::PaperTtc);
        assert_eq!(s.check(&p, Action::ChangeLane), Ok(()));
        // ... at 36 m/s: 16 / 9 = 1.778 s < 2 s.
        p.following_leader = Some(VehicleState::car(980.0, 36.0, 1));
        match s.filter(&p, Action::ChangeLane) {
            ShieldOutcome::Vetoed(v) => {
                assert_eq!(v.rule, Rule::LaneChangeTtc);
                assert_eq!(v.vehicle, Some(Role::FollowingLeader));
                assert!((v.measured - 16.0 / 9.0).abs() < 1e-5);
                assert_eq!(v.required, 2.0);
            }
            other => panic!("expected a veto, got {other:?}"),
        }
    }

    #[test]
    fn overlapping_target_fails_the_paper_gap_rule_first() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(1003.0, 30.0, 1)); // its rear at 999: overlap
        let v = shield(ShieldMode::Veto, RuleSet::PaperTtc)
            .check(&p, Action::ChangeLane)
            .unwrap_err();
        assert_eq!(v.rule, Rule::LaneChangeGap);
        assert_eq!(v.vehicle, Some(Role::Target));
        assert_eq!(v.measured, -1.0);
    }

    #[test]
    fn the_default_is_veto_with_the_landing_neighbour_ttc_rules() {
        assert_eq!(ShieldConfig::DEFAULT.mode, ShieldMode::Veto);
        assert_eq!(ShieldConfig::DEFAULT.rules, RuleSet::Ttc);
        assert_eq!(ShieldConfig::DEFAULT.ttc, TtcThresholds::DEFAULT);
        assert_eq!(default_shield().config, ShieldConfig::DEFAULT);
    }

    #[test]
    fn closing_platoon_follower_is_refused_by_ttc_but_not_by_the_paper_rules() {
        // The joiner changes lanes well ahead of the target's following platoon, right in
        // front of a platoon-lane car.
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // Target 11 m ahead at equal speed (TTC infinite), lf 46 m behind the joiner's rear
        // (1000 - 4 - 950) at equal speed (infinite): no conflict for the paper's rule.
        p.target = Some(VehicleState::car(1015.0, 30.0, 1));
        p.following_leader = Some(VehicleState::car(950.0, 30.0, 1));
        p.predecessor_platoon = p.target;
        // fp: front at 990, gap 1000 - 4 - 990 = 6 m (above the 5 m minimum), closing
        // 42 - 30 = 12 m/s: 0.5 s.
        p.follower_platoon = Some(VehicleState::car(990.0, 42.0, 1));
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::PaperTtc).filter(&p, Action::ChangeLane),
            ShieldOutcome::Allowed
        );
        let expected = Verdict {
            rule: Rule::LaneChangeTtc,
            vehicle: Some(Role::FollowerPlatoon),
            measured: 0.5,
            required: 2.0,
        };
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::Ttc).filter(&p, Action::ChangeLane),
            ShieldOutcome::Vetoed(expected)
        );
        assert_eq!(
            default_shield().check(&p, Action::ChangeLane),
            Err(expected)
        );
        assert_eq!(text(&expected), "lane-change TTC to fp: 0.50 s < 2.00 s");
        // Both: the TTC rules come first.
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::Both).check(&p, Action::ChangeLane),
            Err(expected)
        );
    }

    #[test]
    fn without_a_minimum_gap_the_landing_rule_asks_for_a_positive_one() {
        let rules = Shield::new(
            ShieldConfig {
                lane_change_min_gap: 0.0,
                ..ShieldConfig::DEFAULT
            },
            crate::ControllerConfig::DEFAULT.decision_interval_s(),
        );
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.follower_platoon = Some(VehicleState::car(900.0, 30.0, 1)); // 96 m, not closing
                                                                      // pp's rear 0.5 m ahead of the joiner's front, at its speed: positive, passes.
        p.predecessor_platoon = Some(VehicleState::car(1004.5, 30.0, 1));
        assert_eq!(rules.check(&p, Action::ChangeLane), Ok(()));
        // Touching (a zero gap) is not positive.
        p.predecessor_platoon = Some(VehicleState::car(1004.0, 30.0, 1));
        let v = rules.check(&p, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle, v.measured, v.required),
            (
                Rule::LaneChangeGap,
                Some(Role::PredecessorPlatoon),
                0.0,
                0.0
            )
        );
    }

    #[test]
    fn overlapping_platoon_predecessor_fails_the_gap_rule() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // A target far ahead (gap 36 m, equal speed): the paper's rule sees no conflict.
        p.target = Some(VehicleState::car(1040.0, 30.0, 1));
        // pp: rear at 1003 - 4 = 999, one metre behind the joiner's front: gap -1 m.
        p.predecessor_platoon = Some(VehicleState::car(1003.0, 30.0, 1));
        p.follower_platoon = Some(VehicleState::car(900.0, 30.0, 1)); // 96 m, not closing
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::PaperTtc).check(&p, Action::ChangeLane),
            Ok(())
        );
        let v = default_shield().check(&p, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle, v.measured, v.required),
            (
                Rule::LaneChangeGap,
                Some(Role::PredecessorPlatoon),
                -1.0,
                5.0
            )
        );
        assert_eq!(text(&v), "lane-change gap to pp: -1.00 m < 5.00 m");
        // A positive gap under the CACC spacing fails the landing rule, not the paper's:
        // pp rear at 1008.9 - 4, 4.9 m ahead (not closing, TTC infinite).
        p.predecessor_platoon = Some(VehicleState::car(1008.9, 30.0, 1));
        let v = default_shield().check(&p, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::LaneChangeGap, Some(Role::PredecessorPlatoon))
        );
        assert!((v.measured - 4.9).abs() < 1e-3);
        let paper = shield(ShieldMode::Veto, RuleSet::PaperTtc);
        assert_eq!(paper.check(&p, Action::ChangeLane), Ok(()));
        // Exactly the minimum passes.
        p.predecessor_platoon = Some(VehicleState::car(1009.0, 30.0, 1));
        assert_eq!(default_shield().check(&p, Action::ChangeLane), Ok(()));
        // The paper's "positive" is strict: with pp and the target touching, it fails.
        p.predecessor_platoon = Some(VehicleState::car(1004.0, 30.0, 1));
        p.target = p.predecessor_platoon;
        let v = paper.check(&p, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle, v.measured, v.required),
            (Rule::LaneChangeGap, Some(Role::Target), 0.0, 0.0)
        );
        assert_eq!(
            text(&v),
            "lane-change gap to target: 0.00 m, must be positive"
        );
    }

    #[test]
    fn lane_change_with_distant_landing_neighbours_passes_ttc() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // pp: gap 1040 - 4 - 1000 = 36 m, 1 m/s slower: 36 s.
        p.predecessor_platoon = Some(VehicleState::car(1040.0, 29.0, 1));
        // fp: gap 1000 - 4 - 950 = 46 m, closing 1 m/s: 46 s.
        p.follower_platoon = Some(VehicleState::car(950.0, 31.0, 1));
        let s = shield(ShieldMode::Veto, RuleSet::Ttc);
        assert_eq!(s.filter(&p, Action::ChangeLane), ShieldOutcome::Allowed);
        // The threshold is the configured one: 36 s passes 30 s, fails 40 s.
        let mut strict = s;
        strict.config.ttc.lane_change = 30.0;
        assert_eq!(strict.check(&p, Action::ChangeLane), Ok(()));
        strict.config.ttc.lane_change = 40.0;
        let v = strict.check(&p, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::LaneChangeTtc, Some(Role::PredecessorPlatoon))
        );
        assert!((v.measured - 36.0).abs() < 1e-4);
    }

    #[test]
    fn keep_lane_rule_uses_pm_and_fm_and_thresholds_are_configurable() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // fm: gap 1000 - 4 - 990 = 6 m, closing 5 m/s: 1.2 s.
        p.follower_mixed = Some(VehicleState::car(990.0, 35.0, 0));
        // The keep-lane TTC rule is the same in both TTC sets; the default's DRAC rule
        // (off here) is tested on its own.
        for rules in [RuleSet::PaperTtc, RuleSet::Ttc] {
            let mut s = shield(ShieldMode::Veto, rules);
            s.config.drac.max_decel = f32::INFINITY;
            assert_eq!(s.check(&p, Action::Hold), Ok(()));
            s.config.ttc.keep_lane = 1.5;
            let v = s.check(&p, Action::Hold).unwrap_err();
            assert_eq!(
                (v.rule, v.vehicle),
                (Rule::KeepLaneTtc, Some(Role::FollowerMixed))
            );
            assert!((v.measured - 1.2).abs() < 1e-5);
            // The lane-keeping rule ignores platoon-lane vehicles and vice versa.
            assert_eq!(s.check(&p, Action::ChangeLane), Ok(()));
        }
    }

    /// The joiner must be able to stay behind the vehicle ahead with its own strongest
    /// braking action: the TTC rule alone let it close to where only more than -2 m/s²
    /// could stop it, and the car's ACC took over too late. The paper's set has no such
    /// rule.
    #[test]
    fn the_joiner_must_be_able_to_brake_behind_the_vehicle_ahead() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // pm 10 m ahead (bumper to bumper) at 25 m/s: TTC 2 s passes.
        p.predecessor_mixed = Some(VehicleState::car(1014.0, 25.0, 0));
        let s = shield(ShieldMode::Veto, RuleSet::Ttc);
        // Hold: Δv 5 over 10 - 2.5 m after the engine lag: 25 / 15 = 1.67 m/s².
        assert_eq!(s.check(&p, Action::Hold), Ok(()));
        // Accelerate1: 30.5 m/s at the end, Δv 5.5: 30.25 / (2 (10 - 2.75)) = 2.09.
        let v = s.check(&p, Action::Accelerate1).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::KeepLaneBraking, Some(Role::PredecessorMixed))
        );
        assert!((v.measured - 30.25 / 14.5).abs() < 1e-5, "{}", v.measured);
        assert_eq!(v.required, Action::strongest_braking());
        assert_eq!(text(&v), "keep-lane braking to pm: 2.09 m/s² > 2.00 m/s²");
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::PaperTtc).check(&p, Action::Accelerate1),
            Ok(())
        );
        // Substitute: after 0.5 s of Hold the gap is 7.5 m at Δv 5 (25 / 10 = 2.5, out);
        // after Brake1 it is 7.625 m at Δv 4.5, and Brake1 again needs 16 / 11.25 = 1.42.
        let sub = shield(ShieldMode::Substitute, RuleSet::Ttc);
        assert!(matches!(
            sub.filter(&p, Action::Accelerate2),
            ShieldOutcome::Substituted(Action::Brake1, v) if v.rule == Rule::KeepLaneBraking
        ));
    }

    /// Behind a `pm` braking into a queue, holding its speed is not the worst case: the
    /// joiner must be able to stay behind it while it goes on braking to a stop, or the
    /// attempt is given up while the ACC can still stop the car.
    #[test]
    fn the_joiner_must_be_able_to_brake_behind_a_braking_vehicle_ahead() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 20.0, 0));
        // pm 20 m ahead (bumper to bumper) at the joiner's 20 m/s: no DRAC at all.
        let mut pm = VehicleState::car(1024.0, 20.0, 0);
        p.predecessor_mixed = Some(pm);
        let s = shield(ShieldMode::Veto, RuleSet::Ttc);
        assert_eq!(s.check(&p, Action::Hold), Ok(()));
        // Braking at 3 m/s² it stops 66.7 m on; the joiner, braking after the 0.5 s
        // engine lag, must stop within 20 + 66.7 - 10 m: 400 / 153.3 = 2.61 m/s².
        pm.acceleration = -3.0;
        p.predecessor_mixed = Some(pm);
        let v = s.check(&p, Action::Hold).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::KeepLaneBraking, Some(Role::PredecessorMixed))
        );
        assert!((v.measured - 400.0 / (2.0 * (10.0 + 400.0 / 6.0))).abs() < 1e-4);
        // No lane-keeping action is enough after the interval either: given up, to the
        // ACC, which brakes harder than any action.
        let sub = shield(ShieldMode::Substitute, RuleSet::Ttc);
        assert!(matches!(
            sub.filter(&p, Action::Hold),
            ShieldOutcome::Vetoed(v) if v.rule == Rule::KeepLaneBraking
        ));
        // Braking gently (1 m/s²) it stops 200 m on: 400 / 420 = 0.95 m/s², Hold passes.
        pm.acceleration = -1.0;
        p.predecessor_mixed = Some(pm);
        assert_eq!(s.check(&p, Action::Hold), Ok(()));
    }

    /// The vehicle behind the joiner must not need more than the DRAC threshold: on the
    /// mixed lane against the joiner's speed at the end of its action, on the platoon lane
    /// against the slower of the joiner and the vehicle it lands behind; the paper's set
    /// has no such rule.
    #[test]
    fn drac_rules_protect_the_vehicle_behind() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        // fm 20 m behind (gap 16 m) at 34 m/s. Hold: Δv 4, 16 - 2 = 14 m: 16 / 28.
        p.follower_mixed = Some(VehicleState::car(980.0, 34.0, 0));
        let s = shield(ShieldMode::Veto, RuleSet::Ttc);
        assert_eq!(s.check(&p, Action::Hold), Ok(()));
        // Brake2: 29 m/s after 0.5 s, Δv 5: 25 / (2 (16 - 2.5)) = 0.926.
        assert_eq!(s.check(&p, Action::Brake2), Ok(()));
        let mut strict = s;
        strict.config.drac.max_decel = 0.9;
        let v = strict.check(&p, Action::Brake2).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::KeepLaneDrac, Some(Role::FollowerMixed))
        );
        assert!((v.measured - 25.0 / 27.0).abs() < 1e-5, "{}", v.measured);
        assert_eq!(v.required, 0.9);
        assert!(text(&v).contains("keep-lane DRAC of fm"), "{}", text(&v));
        assert_eq!(strict.check(&p, Action::Hold), Ok(()), "16/28 = 0.571");

        // Lane change: fp 45 m behind at 33 m/s, pp 30 m ahead at 25 m/s, TTC to fp
        // 41 / 3 = 13.7 s passes; the joiner goes to 25 m/s behind pp: Δv 8,
        // 64 / (2 (41 - 4)) = 0.865.
        let mut q = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        q.follower_platoon = Some(VehicleState::car(955.0, 33.0, 1));
        q.predecessor_platoon = Some(VehicleState::car(1030.0, 25.0, 1));
        assert_eq!(s.check(&q, Action::ChangeLane), Ok(()));
        let mut strict = s;
        strict.config.drac.max_decel = 0.8;
        let v = strict.check(&q, Action::ChangeLane).unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::LaneChangeDrac, Some(Role::FollowerPlatoon))
        );
        assert!((v.measured - 64.0 / 74.0).abs() < 1e-5, "{}", v.measured);
        // Without pp the joiner keeps its own 30 m/s: Δv 3, 9 / (2 (41 - 1.5)) = 0.114.
        q.predecessor_platoon = None;
        assert_eq!(strict.check(&q, Action::ChangeLane), Ok(()));
        // A slow joiner in front of a fast follower with 2 s of TTC: the TTC rule passes,
        // the DRAC rule does not (22 m/s behind 9 m/s, gap 26 m: 169 / (2 (26 - 6.5))).
        let mut slow = Perception::alone(VehicleState::car(1000.0, 9.0, 0));
        slow.follower_platoon = Some(VehicleState::car(970.0, 22.0, 1));
        let v = s.check(&slow, Action::ChangeLane).unwrap_err();
        assert_eq!(v.rule, Rule::LaneChangeDrac);
        assert!((v.measured - 169.0 / 39.0).abs() < 1e-4, "{}", v.measured);
        for rules in [RuleSet::PaperTtc, RuleSet::Rss] {
            let s = shield(ShieldMode::Veto, rules);
            assert!(
                s.check(&slow, Action::ChangeLane).map_err(|v| v.rule) != Err(Rule::LaneChangeDrac)
            );
        }
        assert_eq!(
            shield(ShieldMode::Veto, RuleSet::Both)
                .check(&slow, Action::ChangeLane)
                .map_err(|v| v.rule),
            Err(Rule::LaneChangeDrac)
        );
    }

    #[test]
    fn missing_vehicles_pass_and_off_allows_everything() {
        let p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        for rules in RuleSet::ALL {
            let s = shield(ShieldMode::Veto, rules);
            for a in Action::ALL {
                assert_eq!(s.filter(&p, a), ShieldOutcome::Allowed);
            }
        }
        let mut bad = p;
        bad.target = Some(VehicleState::car(1003.0, 30.0, 1));
        bad.predecessor_platoon = bad.target;
        assert_eq!(
            shield(ShieldMode::Off, RuleSet::Both).filter(&bad, Action::ChangeLane),
            ShieldOutcome::Allowed
        );
    }

    #[test]
    fn rss_distance_by_hand() {
        // v_r = v_f = 30, ρ 0.5, a 2.5, b 4/4:
        // 15 + 0.3125 + 31.25² / 8 - 900 / 8 = 15.3125 + 122.0703 - 112.5 = 24.8828
        let d = rss_safe_distance(30.0, 30.0, &RssParams::DEFAULT);
        assert!((d - 24.882_8).abs() < 1e-3, "{d}");
        // A much faster front car: clamped at 0.
        assert_eq!(rss_safe_distance(5.0, 40.0, &RssParams::DEFAULT), 0.0);
    }

    #[test]
    fn rss_is_stronger_than_ttc_for_a_short_gap_at_equal_speed() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 30.0, 0));
        p.target = Some(VehicleState::car(1015.0, 30.0, 1)); // gap 11 m < 24.88 m
        p.predecessor_platoon = p.target;
        for rules in [RuleSet::PaperTtc, RuleSet::Ttc] {
            assert_eq!(
                shield(ShieldMode::Veto, rules).check(&p, Action::ChangeLane),
                Ok(())
            );
        }
        let v = shield(ShieldMode::Veto, RuleSet::Rss)
            .check(&p, Action::ChangeLane)
            .unwrap_err();
        assert_eq!(
            (v.rule, v.vehicle),
            (Rule::LaneChangeRss, Some(Role::Target))
        );
        assert_eq!(v.measured, 11.0);
        let v = shield(ShieldMode::Veto, RuleSet::Both)
            .check(&p, Action::ChangeLane)
            .unwrap_err();
        assert_eq!(v.rule, Rule::LaneChangeRss);
    }

    #[test]
    fn refused_lane_change_is_substituted_by_hold_when_that_is_safe() {
        let mut p = Perception::alone(VehicleState::car(1000.0, 27.0, 0));
        // fp: gap 1000 - 4 - 980 = 16 m, closing 9 m/s: 1.78 s < 2 s.
        p.follower_platoon = Some(VehicleState::car(980.0, 36.0, 1));
        p.following_leader = p.follower_platoon;
        for (rules, role) in [
            (RuleSet::Ttc, Role::FollowerPlatoon),
            (RuleSet::PaperTtc, Role::FollowingLeader),
        ] {
            let s = shield(ShieldMode::Substitute, rules);
            match s.filter(&p, Action::ChangeLane) {
                ShieldOutcome::Substituted(a, v) => {
                    assert_eq!(a, Action::Hold);
                    assert_eq!((v.rule, v.vehicle), (Rule::LaneChangeTtc, Some(role)));
                }
                other => panic!("expected a substitute, got {other:?}"),
            }
        }
    }

    #[test]
    fn substitute_escapes_a_closing_follower_by_accelerating() {
        // fm: gap 6 m, closing 7 m/s -> TTC 0.857 s now. After 0.5 s with ego at +a:
        // gap = 6 - 7*0.5 + 0.5*a*0.25, closing 7 - 0.5a. a=-1: gap 2.375 closing 7.5
        // (0.32 s); a=+2: gap 2.75, closing 6 -> 0.458 s. Nothing reaches 1 s, so no
        // action is admissible: a veto. The same with either TTC set (same keep-lane rule).
        for rules in [RuleSet::Ttc, RuleSet::PaperTtc] {
            let mut p = Perception::alone(VehicleState::car(1000.0, 28.0, 0));
            p.follower_mixed = Some(VehicleState::car(990.0, 35.0, 0));
            let s = shield(ShieldMode::Substitute, rules);
            match s.filter(&p, Action::Brake1) {
                ShieldOutcome::Vetoed(v) => assert_eq!(v.rule, Rule::KeepLaneTtc),
                other => panic!("expected a veto, got {other:?}"),
            }
            // fm 0.9 m behind, closing 1 m/s: 0.9 s now. After 0.5 s, gap' = 0.9 - 0.5 +
            // 0.125 a, closing' = 1 - 0.5 a: a = 0 gives 0.4 s, a = +1 gives 0.525 / 0.5 =
            // 1.05 s (passes), a = +2 never closes. Requested -1: the closest passing is +1.
            p.follower_mixed = Some(VehicleState::car(995.1, 29.0, 0));
            assert!(s.check(&p, Action::Brake1).is_err());
            assert_eq!(
                s.filter(&p, Action::Brake1).applied(Action::Brake1),
                Some(Action::Accelerate1)
            );
        }
    }

    #[test]
    fn non_finite_joiner_is_refused() {
        let p = Perception::alone(VehicleState::car(f32::NAN, 30.0, 0));
        let v = default_shield().check(&p, Action::Hold).unwrap_err();
        assert_eq!((v.rule, v.vehicle), (Rule::InvalidInput, None));
    }

    #[test]
    fn names_round_trip_through_from_str() {
        let rule_names: [&str; 4] = RuleSet::ALL.map(RuleSet::name);
        assert_eq!(rule_names, ["paper-ttc", "ttc", "rss", "both"]);
        for rules in RuleSet::ALL {
            assert_eq!(rules.name().parse::<RuleSet>(), Ok(rules));
            assert_eq!(text(&rules).as_str(), rules.name());
        }
        let mode_names: [&str; 3] = ShieldMode::ALL.map(ShieldMode::name);
        assert_eq!(mode_names, ["off", "veto", "substitute"]);
        for mode in ShieldMode::ALL {
            assert_eq!(mode.name().parse::<ShieldMode>(), Ok(mode));
            assert_eq!(text(&mode).as_str(), mode.name());
        }
        let braking_names: [&str; 2] = BrakingModel::ALL.map(BrakingModel::name);
        assert_eq!(braking_names, ["immediate", "lagged"]);
        for model in BrakingModel::ALL {
            assert_eq!(model.name().parse::<BrakingModel>(), Ok(model));
            assert_eq!(text(&model).as_str(), model.name());
        }
        let e = "late".parse::<BrakingModel>().unwrap_err();
        assert_eq!(
            text(&e),
            r#"unknown shield braking model "late" (expected "immediate", "lagged")"#
        );
    }

    #[test]
    fn the_keep_lane_braking_rule_belongs_to_the_ttc_and_both_sets_only() {
        // In `RuleSet::ALL`'s order: paper-ttc, ttc, rss, both.
        let with = RuleSet::ALL.map(|set| set.applies(Rule::KeepLaneBraking));
        assert_eq!(with, [false, true, false, true]);
        assert!(RuleSet::PaperTtc.applies(Rule::LaneChangeTtc));
        assert!(!RuleSet::PaperTtc.applies(Rule::LaneChangeRss));
        assert!(RuleSet::Rss.applies(Rule::KeepLaneRss));
    }

    #[test]
    fn the_default_braking_model_is_lagged_where_the_rules_have_the_braking_rule() {
        // In `RuleSet::ALL`'s order: paper-ttc, ttc, rss, both.
        let defaults = RuleSet::ALL.map(BrakingModel::default_for);
        use BrakingModel::{Immediate, Lagged};
        assert_eq!(defaults, [Immediate, Lagged, Immediate, Lagged]);
        assert_eq!(ShieldConfig::DEFAULT.braking, Lagged);
        assert_eq!(BrakingModel::default(), Lagged);
    }

    #[test]
    fn unknown_names_are_refused_with_the_value_and_the_accepted_ones() {
        let e = "paper".parse::<RuleSet>().unwrap_err();
        assert_eq!(e.value(), "paper");
        assert_eq!(e.accepted(), RuleSet::ALL.map(RuleSet::name));
        assert_eq!(
            text(&e),
            r#"unknown shield rule set "paper" (expected "paper-ttc", "ttc", "rss", "both")"#
        );
        // Exact spelling only: no case folding, no trimming, no empty name.
        for bad in ["TTC", " ttc", "ttc ", "", "paper_ttc"] {
            assert_eq!(bad.parse::<RuleSet>().unwrap_err().value(), bad);
        }
        let e = "Veto".parse::<ShieldMode>().unwrap_err();
        assert_eq!(e.accepted(), ShieldMode::ALL.map(ShieldMode::name));
        assert_eq!(
            text(&e),
            r#"unknown shield mode "Veto" (expected "off", "veto", "substitute")"#
        );
        assert!("ttc".parse::<ShieldMode>().is_err());
        assert!("veto".parse::<RuleSet>().is_err());
    }

    #[test]
    fn a_long_unknown_name_is_cut_at_a_character_boundary() {
        // 40 ASCII bytes: the first 32 are kept.
        let long = "abcdefghijklmnopqrstuvwxyz0123456789ABCD";
        let e = long.parse::<RuleSet>().unwrap_err();
        assert_eq!(e.value(), "abcdefghijklmnopqrstuvwxyz012345");
        assert!(text(&e)
            .starts_with(r#"unknown shield rule set "abcdefghijklmnopqrstuvwxyz012345..." "#));
        // 11 three-byte characters (33 bytes): 10 fit, the 11th would split.
        let wide = "€€€€€€€€€€€";
        let e = wide.parse::<ShieldMode>().unwrap_err();
        assert_eq!(e.value(), "€€€€€€€€€€");
        // Exactly 32 bytes: kept whole, no ellipsis.
        let exact = "abcdefghijklmnopqrstuvwxyz012345";
        let e = exact.parse::<ShieldMode>().unwrap_err();
        assert_eq!(e.value(), exact);
        assert!(!text(&e).contains("..."));
    }
}
