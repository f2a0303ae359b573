//! Statistics: one [`EventRecord`] per finished join attempt, summed into one
//! [`LoadSummary`] per load pair (pure, no I/O), with Wilson intervals for the rates.

use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use join_env::{EventCounts, FailureReason, ManeuverFacts, Outcome};

/// How one join attempt ended, as the report counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeKind {
    /// Joined behind the target.
    Success,
    /// Ended in the wrong place, lost its target or ran out of decision steps.
    Failure,
    /// The joiner collided.
    Collision,
    /// The shield vetoed the attempt (veto mode only).
    Abandoned,
    /// SUMO or TraCI failed during the event.
    Fault,
    /// Still running when the episode or the run ended.
    Interrupted,
}

impl OutcomeKind {
    /// All kinds, in report column order.
    pub const ALL: [OutcomeKind; 6] = [
        OutcomeKind::Success,
        OutcomeKind::Failure,
        OutcomeKind::Collision,
        OutcomeKind::Abandoned,
        OutcomeKind::Fault,
        OutcomeKind::Interrupted,
    ];

    /// The kinds that are outcomes of a finished event (rates are shares of these).
    pub const FINISHED: [OutcomeKind; 5] = [
        OutcomeKind::Success,
        OutcomeKind::Failure,
        OutcomeKind::Collision,
        OutcomeKind::Abandoned,
        OutcomeKind::Fault,
    ];

    /// The kind of a finished event's outcome.
    pub fn of(outcome: &Outcome) -> OutcomeKind {
        match outcome {
            Outcome::Success { .. } => OutcomeKind::Success,
            Outcome::Failure(_) => OutcomeKind::Failure,
            Outcome::Collision => OutcomeKind::Collision,
            Outcome::Abandoned => OutcomeKind::Abandoned,
            Outcome::Fault => OutcomeKind::Fault,
        }
    }

    /// Lower-case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            OutcomeKind::Success => "success",
            OutcomeKind::Failure => "failure",
            OutcomeKind::Collision => "collision",
            OutcomeKind::Abandoned => "abandoned",
            OutcomeKind::Fault => "fault",
            OutcomeKind::Interrupted => "interrupted",
        }
    }
}

/// One finished join attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRecord {
    /// Load pair it ran under.
    pub load: LoadPair,
    /// How it ended.
    pub outcome: OutcomeKind,
    /// Decision steps it took.
    pub decision_steps: u32,
    /// Head distance joiner to target right after the lane change (successes only), m.
    pub join_distance_m: Option<f64>,
    /// Why it failed (failures only).
    pub failure_reason: Option<FailureReason>,
    /// The shield rule and vehicle that vetoed it (abandonments only), e.g.
    /// `lane-change gap to pp`.
    pub veto: Option<String>,
    /// What the whole maneuver looked like (`None`: not recorded).
    pub maneuver: Option<ManeuverFacts>,
    /// Where to find it again (`None`: not recorded).
    pub origin: Option<EventOrigin>,
}

/// Where an event happened, to find it again: in SUMO's outputs (the collisions'
/// `event_joiner`), in the logs, and with `train eval --only` on the same seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventOrigin {
    /// The environment of its load pair (the `--envs` index).
    pub env: u16,
    /// Its place among the environment's events (0-based, every event counted).
    pub event: u64,
    /// The joiner's SUMO id.
    pub joiner: String,
    /// When it ended (or was cut off), s of simulation time.
    pub ended_at_s: f64,
}

impl EventOrigin {
    /// Environment `i`'s index as events record it (saturating: no run has that many).
    pub fn env_index(i: usize) -> u16 {
        u16::try_from(i).unwrap_or(u16::MAX)
    }

    /// The origin of the event `step` ended (or cut off) in `env` (index `index`);
    /// `None` when the environment has booked no event.
    pub fn last_of(index: u16, env: &join_env::Env, step: &join_env::Step) -> Option<EventOrigin> {
        Some(EventOrigin {
            env: index,
            event: step.info.event,
            joiner: env.last_event_joiner()?.to_owned(),
            ended_at_s: step.info.sim_time,
        })
    }
}

impl EventRecord {
    /// The record of an event that ended with `outcome` after `decision_steps`.
    pub fn of(load: LoadPair, outcome: &Outcome, decision_steps: u32) -> EventRecord {
        let (join_distance_m, failure_reason) = match *outcome {
            Outcome::Success { join_distance } => (Some(f64::from(join_distance)), None),
            Outcome::Failure(reason) => (None, Some(reason)),
            Outcome::Collision | Outcome::Abandoned | Outcome::Fault => (None, None),
        };
        EventRecord {
            load,
            outcome: OutcomeKind::of(outcome),
            decision_steps,
            join_distance_m,
            failure_reason,
            veto: None,
            maneuver: None,
            origin: None,
        }
    }

    /// The record of a step of `env` (index `env_index`) that ended an event, with the
    /// shield's verdict of a veto and where it happened; `None` for any other step.
    pub fn of_step(
        load: LoadPair,
        step: &join_env::Step,
        env_index: u16,
        env: &join_env::Env,
    ) -> Option<EventRecord> {
        let outcome = step.outcome.as_ref()?;
        let mut record = EventRecord::of(load, outcome, step.info.event_decision_step);
        if *outcome == Outcome::Abandoned {
            record.veto = step.info.shield_verdict.as_ref().map(veto_text);
        }
        record.maneuver = step.info.maneuver;
        record.origin = EventOrigin::last_of(env_index, env, step);
        Some(record)
    }

    /// The record of an event the episode's end cut off after `decision_steps` (counted,
    /// never an outcome: docs/MDP.md).
    pub fn interrupted(
        load: LoadPair,
        decision_steps: u32,
        maneuver: Option<ManeuverFacts>,
        origin: Option<EventOrigin>,
    ) -> EventRecord {
        EventRecord {
            load,
            outcome: OutcomeKind::Interrupted,
            decision_steps,
            join_distance_m: None,
            failure_reason: None,
            veto: None,
            maneuver,
            origin,
        }
    }
}

/// A veto as the tables name it: the rule and the vehicle it failed against.
pub fn veto_text(v: &controller::shield::Verdict) -> String {
    format!("{} to {}", v.rule.name(), v.vehicle_name())
}

/// Whether the simulated world behaved during the events of a load pair (from the
/// environments' counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WorldHealth {
    /// Collisions between vehicles other than the joiner.
    pub other_collisions: u64,
    /// Commands SUMO refused in its answers.
    pub refused_commands: u64,
    /// Error lines in SUMO's logs.
    pub sumo_error_lines: u64,
    /// The most the joiner's speed was seen above its limit (lane limit, at most its top
    /// speed), m/s; 0 when never above.
    pub joiner_overspeed_max_mps: f64,
    /// SUMO's own collision output: collisions the event's joiner was in.
    pub sumo_joiner_collisions: u64,
    /// SUMO's own collision output: other collisions near an event's joiner.
    pub sumo_near_collisions: u64,
    /// SUMO's own collision output: collisions an event's joiner was in within
    /// [`join_env::AFTERMATH_S`] after its event ended.
    pub sumo_after_collisions: u64,
    /// SUMO's own collision output: every collision.
    pub sumo_collisions: u64,
    /// SUMO's SSM device (`train eval --ssm`; `None` without it): the conflicts of the
    /// events' joiners during and after their events, and their extremes.
    pub ssm: Option<join_env::ConflictCounts>,
    /// Times the world's floor took a mixed-lane CAV over from SUMO's ACC
    /// (`train eval --mixed-cav-floor`; `None` without it).
    pub floor_takeovers: Option<u64>,
}

impl WorldHealth {
    /// Adds another load pair's figures (counts add up, the overspeed is the larger).
    pub fn add(&mut self, other: &WorldHealth) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let WorldHealth {
            other_collisions,
            refused_commands,
            sumo_error_lines,
            joiner_overspeed_max_mps,
            sumo_joiner_collisions,
            sumo_near_collisions,
            sumo_after_collisions,
            sumo_collisions,
            ssm,
            floor_takeovers,
        } = *other;
        self.other_collisions += other_collisions;
        self.refused_commands += refused_commands;
        self.sumo_error_lines += sumo_error_lines;
        self.joiner_overspeed_max_mps = self.joiner_overspeed_max_mps.max(joiner_overspeed_max_mps);
        self.sumo_joiner_collisions += sumo_joiner_collisions;
        self.sumo_near_collisions += sumo_near_collisions;
        self.sumo_after_collisions += sumo_after_collisions;
        self.sumo_collisions += sumo_collisions;
        match (&mut self.ssm, ssm) {
            (Some(mine), Some(theirs)) => mine.add(&theirs),
            (None, theirs) => self.ssm = theirs,
            (Some(_), None) => {}
        }
        self.floor_takeovers = match (self.floor_takeovers, floor_takeovers) {
            (Some(mine), Some(theirs)) => Some(mine + theirs),
            (mine, theirs) => mine.or(theirs),
        };
    }

    /// The health figures of an environment's counters; `ssm`, `floor`: whether SUMO's SSM
    /// device and the world's floor ran (their counters are zeros otherwise, which would
    /// read as no conflict and no takeover).
    pub fn of(counts: &EventCounts, ssm: bool, floor: bool) -> WorldHealth {
        WorldHealth {
            other_collisions: counts.other_collisions,
            refused_commands: counts.refused_commands,
            sumo_error_lines: counts.sumo_error_lines,
            joiner_overspeed_max_mps: f64::from(counts.joiner_overspeed_max_mps.max(0.0)),
            sumo_joiner_collisions: counts.sumo_joiner_collisions,
            sumo_near_collisions: counts.sumo_near_collisions,
            sumo_after_collisions: counts.sumo_after_collisions,
            sumo_collisions: counts.sumo_collisions,
            ssm: ssm.then_some(counts.ssm),
            floor_takeovers: floor.then_some(counts.floor_takeovers),
        }
    }
}

/// Failures of one load pair by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FailureCounts {
    /// On the platoon lane behind a vehicle other than the target.
    pub behind_other: u64,
    /// On the platoon lane ahead of the target.
    pub ahead_of_target: u64,
    /// The joiner left the road before joining.
    pub joiner_left: u64,
    /// The target left the road (or was removed after a collision of others).
    pub target_lost: u64,
    /// No lane change within the decision limit.
    pub timeout: u64,
    /// Landed behind the target, but the gap did not close in time.
    pub gap_not_closed: u64,
}

impl FailureCounts {
    fn add(&mut self, reason: FailureReason) {
        let count = match reason {
            FailureReason::BehindOtherVehicle => &mut self.behind_other,
            FailureReason::AheadOfTarget => &mut self.ahead_of_target,
            FailureReason::JoinerLeft => &mut self.joiner_left,
            FailureReason::TargetLost => &mut self.target_lost,
            FailureReason::Timeout => &mut self.timeout,
            FailureReason::GapNotClosed => &mut self.gap_not_closed,
        };
        *count += 1;
    }

    /// The count of one reason.
    pub fn get(&self, reason: FailureReason) -> u64 {
        match reason {
            FailureReason::BehindOtherVehicle => self.behind_other,
            FailureReason::AheadOfTarget => self.ahead_of_target,
            FailureReason::JoinerLeft => self.joiner_left,
            FailureReason::TargetLost => self.target_lost,
            FailureReason::Timeout => self.timeout,
            FailureReason::GapNotClosed => self.gap_not_closed,
        }
    }

    /// `reason count, ...` for the non-zero reasons, `-` when there are none.
    pub(super) fn describe(&self) -> String {
        let parts: Vec<String> = FailureReason::ALL
            .iter()
            .filter(|&&r| self.get(r) > 0)
            .map(|&r| format!("{} {}", r.name(), self.get(r)))
            .collect();
        if parts.is_empty() {
            "-".to_string()
        } else {
            parts.join(", ")
        }
    }
}

/// Count, mean and sample standard deviation of a list of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// Mean; `None` without values.
    pub mean: Option<f64>,
    /// Sample standard deviation (n - 1); `None` below two values.
    pub std: Option<f64>,
}

impl Stats {
    /// Statistics of `values`.
    pub fn of(values: &[f64]) -> Stats {
        let count = values.len();
        if count == 0 {
            return Stats {
                count,
                mean: None,
                std: None,
            };
        }
        let n = count as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (count >= 2).then(|| {
            let squares: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
            (squares / (n - 1.0)).sqrt()
        });
        Stats {
            count,
            mean: Some(mean),
            std,
        }
    }
}

/// The median and the 5th percentile of a list of values (nearest rank).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Spread {
    /// Number of values.
    pub count: usize,
    /// The median; `None` without values.
    pub median: Option<f64>,
    /// The 5th percentile; `None` without values.
    pub p5: Option<f64>,
    /// The 95th percentile; `None` without values.
    pub p95: Option<f64>,
    /// The largest; `None` without values.
    pub max: Option<f64>,
}

impl Spread {
    /// The spread of `values` (NaNs left out).
    pub fn of(values: &[f64]) -> Spread {
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
        sorted.sort_by(f64::total_cmp);
        let rank = |q: f64| -> Option<f64> {
            let n = sorted.len();
            if n == 0 {
                return None;
            }
            // Nearest rank: the smallest value with at least q of the values at or below.
            let k = ((q * n as f64).ceil() as usize).clamp(1, n);
            sorted.get(k - 1).copied()
        };
        Spread {
            count: sorted.len(),
            median: rank(0.5),
            p5: rank(0.05),
            p95: rank(0.95),
            max: sorted.last().copied(),
        }
    }
}

/// What the maneuvers of one load pair looked like beyond their outcomes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ManeuverSummary {
    /// Events whose joiner landed behind the target (the paper's success), of the
    /// finished ones.
    pub landed: u64,
    /// Collisions of others within the communication radius of the joiner during the
    /// events.
    pub near_collisions: u64,
    /// The joiner's speed at the landing, m/s.
    pub landing_speed_mps: Spread,
    /// How much slower than the platoon lane's traffic around it the joiner landed, m/s
    /// (that traffic's mean speed minus the joiner's).
    pub landing_speed_deficit_mps: Spread,
    /// The largest DRAC of the vehicle behind the joiner on the platoon lane after the
    /// landing, per landed event, m/s².
    pub follower_drac_max: Spread,
    /// Time from selection to platooning of the completed joins, s.
    pub time_to_platoon_s: Spread,
    /// The time the other vehicles within R lost during each event, vehicle-seconds.
    pub traffic_time_loss_s: Spread,
    /// Decisions whose action the shield replaced by a safe one.
    pub shield_substitutions: u64,
    /// Of those, the ones that asked for the lane change.
    pub lane_changes_refused: u64,
}

impl ManeuverSummary {
    fn of<'a>(records: impl Iterator<Item = &'a EventRecord>) -> ManeuverSummary {
        let mut summary = ManeuverSummary::default();
        let (mut speeds, mut deficits, mut dracs, mut times, mut losses) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in records.filter(|r| r.outcome != OutcomeKind::Interrupted) {
            let Some(m) = r.maneuver else {
                continue;
            };
            summary.near_collisions += u64::from(m.near_collisions);
            summary.shield_substitutions += u64::from(m.shield_substitutions);
            summary.lane_changes_refused += u64::from(m.lane_changes_refused);
            losses.push(m.traffic_time_loss_s);
            if let Some(l) = m.landing {
                summary.landed += 1;
                speeds.push(f64::from(l.speed_mps));
                if let Some(lane) = l.platoon_lane_speed_mps {
                    deficits.push(f64::from(lane - l.speed_mps));
                }
                dracs.push(f64::from(m.follower_drac_max));
            }
            if r.outcome == OutcomeKind::Success {
                times.push(m.duration_s());
            }
        }
        summary.landing_speed_mps = Spread::of(&speeds);
        summary.landing_speed_deficit_mps = Spread::of(&deficits);
        summary.follower_drac_max = Spread::of(&dracs);
        summary.time_to_platoon_s = Spread::of(&times);
        summary.traffic_time_loss_s = Spread::of(&losses);
        summary
    }
}

/// Outcome counts of one load pair.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct OutcomeCounts {
    /// Successes.
    pub success: u64,
    /// Failures.
    pub failure: u64,
    /// Collisions of the joiner.
    pub collision: u64,
    /// Abandoned attempts.
    pub abandoned: u64,
    /// Simulator faults.
    pub fault: u64,
    /// Cut off at the end.
    pub interrupted: u64,
}

impl OutcomeCounts {
    /// The count of one kind.
    pub fn get(&self, kind: OutcomeKind) -> u64 {
        match kind {
            OutcomeKind::Success => self.success,
            OutcomeKind::Failure => self.failure,
            OutcomeKind::Collision => self.collision,
            OutcomeKind::Abandoned => self.abandoned,
            OutcomeKind::Fault => self.fault,
            OutcomeKind::Interrupted => self.interrupted,
        }
    }

    /// Adds `other`'s counts to these.
    pub fn add_counts(&mut self, other: &OutcomeCounts) {
        for kind in OutcomeKind::ALL {
            *self.slot(kind) += other.get(kind);
        }
    }

    fn add(&mut self, kind: OutcomeKind) {
        *self.slot(kind) += 1;
    }

    /// The count of `kind`, to change; every field is one kind's.
    fn slot(&mut self, kind: OutcomeKind) -> &mut u64 {
        match kind {
            OutcomeKind::Success => &mut self.success,
            OutcomeKind::Failure => &mut self.failure,
            OutcomeKind::Collision => &mut self.collision,
            OutcomeKind::Abandoned => &mut self.abandoned,
            OutcomeKind::Fault => &mut self.fault,
            OutcomeKind::Interrupted => &mut self.interrupted,
        }
    }

    /// Events that ended in an outcome (all but the interrupted ones).
    pub fn finished(&self) -> u64 {
        OutcomeKind::FINISHED
            .iter()
            .map(|&kind| self.get(kind))
            .sum()
    }

    /// Share of `kind` among the finished events; `None` without any, and for
    /// [`OutcomeKind::Interrupted`].
    pub fn rate(&self, kind: OutcomeKind) -> Option<f64> {
        let finished = self.finished();
        (finished > 0 && kind != OutcomeKind::Interrupted)
            .then(|| self.get(kind) as f64 / finished as f64)
    }
}

/// The evaluation result of one load pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadSummary {
    /// The load pair.
    pub load: LoadPair,
    /// Events per outcome.
    pub counts: OutcomeCounts,
    /// Decision steps per finished event, all outcomes.
    pub decision_steps: Stats,
    /// Join distance over successes, m.
    pub join_distance_m: Stats,
    /// Failures by reason.
    pub failure_reasons: FailureCounts,
    /// Abandonments by the shield rule and vehicle that vetoed them.
    pub veto_reasons: std::collections::BTreeMap<String, u64>,
    /// The whole maneuvers: landings, collisions near them, landing speeds, the
    /// follower's DRAC, time to platooning.
    pub maneuver: ManeuverSummary,
    /// How the world behaved (filled in by the caller from the environments' counters;
    /// [`summarize`] sees only the events).
    pub world: WorldHealth,
}

impl LoadSummary {
    /// Share of `kind` among this load pair's events.
    pub fn rate(&self, kind: OutcomeKind) -> Option<f64> {
        self.counts.rate(kind)
    }

    /// Share of the finished events whose joiner landed behind the target (the paper's
    /// success).
    pub fn lane_change_rate(&self) -> Option<f64> {
        let n = self.counts.finished();
        (n > 0).then(|| self.maneuver.landed as f64 / n as f64)
    }
}

/// Groups `records` by load pair (rows sorted by load pair) and computes the statistics.
pub fn summarize(records: &[EventRecord]) -> Vec<LoadSummary> {
    let mut loads: Vec<LoadPair> = records.iter().map(|r| r.load).collect();
    loads.sort();
    loads.dedup();
    loads
        .into_iter()
        .map(|load| {
            let mut counts = OutcomeCounts::default();
            let mut steps = Vec::new();
            let mut distances = Vec::new();
            let mut failure_reasons = FailureCounts::default();
            let mut veto_reasons = std::collections::BTreeMap::new();
            for record in records.iter().filter(|r| r.load == load) {
                counts.add(record.outcome);
                if let Some(v) = &record.veto {
                    *veto_reasons.entry(v.clone()).or_insert(0) += 1;
                }
                if let Some(reason) = record.failure_reason {
                    failure_reasons.add(reason);
                }
                if record.outcome != OutcomeKind::Interrupted {
                    steps.push(f64::from(record.decision_steps));
                }
                if record.outcome == OutcomeKind::Success {
                    distances.extend(record.join_distance_m);
                }
            }
            LoadSummary {
                load,
                counts,
                decision_steps: Stats::of(&steps),
                join_distance_m: Stats::of(&distances),
                failure_reasons,
                veto_reasons,
                maneuver: ManeuverSummary::of(records.iter().filter(|r| r.load == load)),
                world: WorldHealth::default(),
            }
        })
        .collect()
}

/// The Wilson score interval (95 % for `z` = 1.96) of `k` successes in `n` trials;
/// `None` without trials.
pub fn wilson(k: u64, n: u64, z: f64) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}
