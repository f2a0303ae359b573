//! Evaluation statistics and the files `train eval` writes.
//!
//! [`summarize`] turns one [`EventRecord`] per finished join attempt into a
//! [`LoadSummary`] per load pair (pure, no I/O). [`write_eval_outputs`] writes them into an
//! output folder: `summary.csv`, `summary.md` (a markdown table), `summary.json`,
//! `events.csv` (one row per event) and `rates.svg` (stacked outcome rates per load pair).
//! Every file is written atomically: into a temporary file in the same folder, then renamed,
//! so a reader never sees half a file and an interrupted run leaves the old one intact.
//!
//! Choices: rates are shares of the finished events of a load pair, simulator faults
//! included (docs/MDP.md section 5: counted, never dropped), so the five rates of a row add up
//! to one. Events cut off because an episode or the run ended are counted and shown, but
//! they are an artefact of the episode length, not an outcome of the policy, so they are
//! kept out of the rates. Standard deviations are sample deviations (n - 1) and absent
//! below two values.
//! Join distances are over successes only: no other outcome has one.
//!
//! Next to the joiner's outcomes every output shows whether the world behaved
//! ([`WorldHealth`]): collisions among the other vehicles, commands SUMO refused, error
//! lines in SUMO's log, and how far the joiner's speed ever went above its limit; and the
//! failures broken down by [`FailureReason`]. A policy's numbers mean something only when
//! the first three are 0.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use crate::env::{EventCounts, FailureReason, Outcome};
use crate::output::OutputDir;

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
}

impl EventRecord {
    /// The record of an event that ended with `outcome` after `decision_steps`.
    pub fn of(load: LoadPair, outcome: &Outcome, decision_steps: u32) -> EventRecord {
        let (kind, join_distance_m, failure_reason) = match *outcome {
            Outcome::Success { join_distance } => {
                (OutcomeKind::Success, Some(f64::from(join_distance)), None)
            }
            Outcome::Failure(reason) => (OutcomeKind::Failure, None, Some(reason)),
            Outcome::Collision => (OutcomeKind::Collision, None, None),
            Outcome::Abandoned => (OutcomeKind::Abandoned, None, None),
            Outcome::Fault => (OutcomeKind::Fault, None, None),
        };
        EventRecord {
            load,
            outcome: kind,
            decision_steps,
            join_distance_m,
            failure_reason,
            veto: None,
        }
    }

    /// The record of a step that ended an event, with the shield's verdict of a veto.
    pub fn of_step(load: LoadPair, step: &crate::env::Step) -> Option<EventRecord> {
        let outcome = step.outcome.as_ref()?;
        let mut record = EventRecord::of(load, outcome, step.info.event_decision_step);
        if *outcome == Outcome::Abandoned {
            record.veto = step.info.shield_verdict.map(|v| {
                let who = v.vehicle.map_or("joiner", controller::Role::short_name);
                format!("{} to {who}", v.rule.name())
            });
        }
        Some(record)
    }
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
}

impl WorldHealth {
    /// Adds another load pair's figures (counts add up, the overspeed is the larger).
    pub fn add(&mut self, other: &WorldHealth) {
        self.other_collisions += other.other_collisions;
        self.refused_commands += other.refused_commands;
        self.sumo_error_lines += other.sumo_error_lines;
        self.joiner_overspeed_max_mps = self
            .joiner_overspeed_max_mps
            .max(other.joiner_overspeed_max_mps);
    }

    /// The health figures of an environment's counters.
    pub fn of(counts: &EventCounts) -> WorldHealth {
        WorldHealth {
            other_collisions: counts.other_collisions,
            refused_commands: counts.refused_commands,
            sumo_error_lines: counts.sumo_error_lines,
            joiner_overspeed_max_mps: f64::from(counts.joiner_overspeed_max_mps.max(0.0)),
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
    /// No join within the decision limit.
    pub timeout: u64,
}

impl FailureCounts {
    fn add(&mut self, reason: FailureReason) {
        let count = match reason {
            FailureReason::BehindOtherVehicle => &mut self.behind_other,
            FailureReason::AheadOfTarget => &mut self.ahead_of_target,
            FailureReason::JoinerLeft => &mut self.joiner_left,
            FailureReason::TargetLost => &mut self.target_lost,
            FailureReason::Timeout => &mut self.timeout,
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
        }
    }

    /// `reason count, ...` for the non-zero reasons, `-` when there are none.
    fn describe(&self) -> String {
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
        self.success += other.success;
        self.failure += other.failure;
        self.collision += other.collision;
        self.abandoned += other.abandoned;
        self.fault += other.fault;
        self.interrupted += other.interrupted;
    }

    fn add(&mut self, kind: OutcomeKind) {
        let count = match kind {
            OutcomeKind::Success => &mut self.success,
            OutcomeKind::Failure => &mut self.failure,
            OutcomeKind::Collision => &mut self.collision,
            OutcomeKind::Abandoned => &mut self.abandoned,
            OutcomeKind::Fault => &mut self.fault,
            OutcomeKind::Interrupted => &mut self.interrupted,
        };
        *count += 1;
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
    /// How the world behaved (filled in by the caller from the environments' counters;
    /// [`summarize`] sees only the events).
    pub world: WorldHealth,
}

impl LoadSummary {
    /// Share of `kind` among this load pair's events.
    pub fn rate(&self, kind: OutcomeKind) -> Option<f64> {
        self.counts.rate(kind)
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
                world: WorldHealth::default(),
            }
        })
        .collect()
}

/// One flat CSV row of a [`LoadSummary`].
#[derive(Debug, Serialize)]
struct SummaryRow {
    load_mixed_veh_per_h: u32,
    load_platoon_veh_per_h: u32,
    /// Finished events (the denominator of the rates).
    events: u64,
    success: u64,
    failure: u64,
    collision: u64,
    abandoned: u64,
    fault: u64,
    interrupted: u64,
    success_rate: Option<f64>,
    failure_rate: Option<f64>,
    collision_rate: Option<f64>,
    abandonment_rate: Option<f64>,
    fault_rate: Option<f64>,
    decision_steps_mean: Option<f64>,
    decision_steps_std: Option<f64>,
    join_distance_mean_m: Option<f64>,
    join_distance_std_m: Option<f64>,
    failure_behind_other: u64,
    failure_ahead_of_target: u64,
    failure_joiner_left: u64,
    failure_target_lost: u64,
    failure_timeout: u64,
    other_collisions: u64,
    refused_commands: u64,
    sumo_error_lines: u64,
    joiner_overspeed_max_mps: f64,
    /// `rule to vehicle: count; ...`.
    veto_reasons: String,
}

impl From<&LoadSummary> for SummaryRow {
    fn from(s: &LoadSummary) -> Self {
        SummaryRow {
            load_mixed_veh_per_h: s.load.mixed_veh_per_h,
            load_platoon_veh_per_h: s.load.platoon_veh_per_h,
            events: s.counts.finished(),
            success: s.counts.success,
            failure: s.counts.failure,
            collision: s.counts.collision,
            abandoned: s.counts.abandoned,
            fault: s.counts.fault,
            interrupted: s.counts.interrupted,
            success_rate: s.rate(OutcomeKind::Success),
            failure_rate: s.rate(OutcomeKind::Failure),
            collision_rate: s.rate(OutcomeKind::Collision),
            abandonment_rate: s.rate(OutcomeKind::Abandoned),
            fault_rate: s.rate(OutcomeKind::Fault),
            decision_steps_mean: s.decision_steps.mean,
            decision_steps_std: s.decision_steps.std,
            join_distance_mean_m: s.join_distance_m.mean,
            join_distance_std_m: s.join_distance_m.std,
            failure_behind_other: s.failure_reasons.behind_other,
            failure_ahead_of_target: s.failure_reasons.ahead_of_target,
            failure_joiner_left: s.failure_reasons.joiner_left,
            failure_target_lost: s.failure_reasons.target_lost,
            failure_timeout: s.failure_reasons.timeout,
            other_collisions: s.world.other_collisions,
            refused_commands: s.world.refused_commands,
            sumo_error_lines: s.world.sumo_error_lines,
            joiner_overspeed_max_mps: s.world.joiner_overspeed_max_mps,
            veto_reasons: describe_vetoes(&s.veto_reasons, "; "),
        }
    }
}

/// One flat CSV row of an [`EventRecord`].
#[derive(Debug, Serialize)]
struct EventRow {
    load_mixed_veh_per_h: u32,
    load_platoon_veh_per_h: u32,
    outcome: &'static str,
    decision_steps: u32,
    join_distance_m: Option<f64>,
    failure_reason: Option<&'static str>,
    veto: Option<String>,
}

/// Writing the outputs failed.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or folder could not be written.
    #[error("cannot write {path:?}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system reported.
        source: std::io::Error,
    },
    /// CSV encoding failed.
    #[error("cannot encode CSV for {path:?}: {source}")]
    Csv {
        /// The CSV file being written.
        path: PathBuf,
        /// What the CSV writer reported.
        source: csv::Error,
    },
    /// JSON encoding failed.
    #[error("cannot encode JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// An input file is not what it should be.
    #[error("cannot read {path:?}: {message}")]
    Unreadable {
        /// The file read.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Drawing the plot failed.
    #[error("cannot draw {path:?}: {message}")]
    Plot {
        /// The figure being drawn.
        path: PathBuf,
        /// What the plotting library said.
        message: String,
    },
}

/// The summary CSV.
pub fn summary_csv(summaries: &[LoadSummary]) -> Result<String, ReportError> {
    to_csv(
        summaries.iter().map(SummaryRow::from),
        Path::new("summary.csv"),
    )
}

/// The per-event CSV.
pub fn events_csv(records: &[EventRecord]) -> Result<String, ReportError> {
    to_csv(
        records.iter().map(|r| EventRow {
            load_mixed_veh_per_h: r.load.mixed_veh_per_h,
            load_platoon_veh_per_h: r.load.platoon_veh_per_h,
            outcome: r.outcome.name(),
            decision_steps: r.decision_steps,
            join_distance_m: r.join_distance_m,
            failure_reason: r.failure_reason.map(FailureReason::name),
            veto: r.veto.clone(),
        }),
        Path::new("events.csv"),
    )
}

fn to_csv<T: Serialize>(rows: impl Iterator<Item = T>, name: &Path) -> Result<String, ReportError> {
    let csv_error = |source| ReportError::Csv {
        path: name.to_path_buf(),
        source,
    };
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.serialize(row).map_err(csv_error)?;
    }
    let bytes = writer
        .into_inner()
        .map_err(|err| csv_error(err.into_error().into()))?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// `rule to vehicle N` joined by `separator`, most frequent first; `-` for none.
fn describe_vetoes(vetoes: &std::collections::BTreeMap<String, u64>, separator: &str) -> String {
    if vetoes.is_empty() {
        return "-".into();
    }
    let mut by_count: Vec<(&String, &u64)> = vetoes.iter().collect();
    by_count.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    by_count
        .iter()
        .map(|(reason, n)| format!("{reason} {n}"))
        .collect::<Vec<_>>()
        .join(separator)
}

fn percent(rate: Option<f64>) -> String {
    rate.map_or_else(|| "-".to_string(), |r| format!("{:.1} %", 100.0 * r))
}

fn mean_std(stats: &Stats, decimals: usize) -> String {
    match (stats.mean, stats.std) {
        (Some(mean), Some(std)) => format!("{mean:.decimals$} ± {std:.decimals$}"),
        (Some(mean), None) => format!("{mean:.decimals$}"),
        _ => "-".to_string(),
    }
}

/// The markdown table: one row per load pair, the joiner's outcomes, then the failure
/// reasons and the world's health (other collisions, refused commands, SUMO error lines,
/// the joiner's worst overspeed).
pub fn summary_markdown(summaries: &[LoadSummary]) -> String {
    let mut table = String::from(
        "| load (mixed, platoon) veh/h | events | success | failure | collision | abandoned | fault | decision steps / event | join distance (m) | interrupted | failure reasons | veto reasons | other collisions | refused cmds | SUMO errors | max overspeed (m/s) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|---:|---:|---:|\n",
    );
    for s in summaries {
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} |\n",
            s.load,
            s.counts.finished(),
            percent(s.rate(OutcomeKind::Success)),
            percent(s.rate(OutcomeKind::Failure)),
            percent(s.rate(OutcomeKind::Collision)),
            percent(s.rate(OutcomeKind::Abandoned)),
            percent(s.rate(OutcomeKind::Fault)),
            mean_std(&s.decision_steps, 1),
            mean_std(&s.join_distance_m, 2),
            s.counts.interrupted,
            s.failure_reasons.describe(),
            describe_vetoes(&s.veto_reasons, ", "),
            s.world.other_collisions,
            s.world.refused_commands,
            s.world.sumo_error_lines,
            s.world.joiner_overspeed_max_mps,
        ));
    }
    table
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

/// `k` of `n` as a percentage with its Wilson 95 % interval, `-` without trials.
pub fn percent_with_interval(k: u64, n: u64) -> String {
    match wilson(k, n, 1.96) {
        Some((lo, hi)) => format!(
            "{:.1} % [{:.1}, {:.1}]",
            100.0 * k as f64 / n as f64,
            100.0 * lo,
            100.0 * hi
        ),
        None => "-".into(),
    }
}

/// The evaluation table of a model card: per load pair the rates with their Wilson 95 %
/// intervals, then all pairs together.
pub fn card_table(summaries: &[LoadSummary]) -> String {
    let mut table = String::from(
        "| load (mixed, platoon) veh/h | events | success [95 % CI] | failure | collision [95 % CI] | abandoned | other collisions |\n\
         |---|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut total = OutcomeCounts::default();
    let mut others = 0;
    for s in summaries {
        let n = s.counts.finished();
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            s.load,
            n,
            percent_with_interval(s.counts.success, n),
            percent(s.rate(OutcomeKind::Failure)),
            percent_with_interval(s.counts.collision, n),
            percent(s.rate(OutcomeKind::Abandoned)),
            s.world.other_collisions,
        ));
        total.success += s.counts.success;
        total.failure += s.counts.failure;
        total.collision += s.counts.collision;
        total.abandoned += s.counts.abandoned;
        total.fault += s.counts.fault;
        total.interrupted += s.counts.interrupted;
        others += s.world.other_collisions;
    }
    let n = total.finished();
    table.push_str(&format!(
        "| all | {} | {} | {} | {} | {} | {} |\n",
        n,
        percent_with_interval(total.success, n),
        percent(total.rate(OutcomeKind::Failure)),
        percent_with_interval(total.collision, n),
        percent(total.rate(OutcomeKind::Abandoned)),
        others,
    ));
    table
}

/// Writes `contents` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    // A temporary file is private (0600) by default; what we write is meant to be read,
    // so it gets the mode of any new file: 0666 less the user's umask.
    let mut builder = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut file = builder.tempfile_in(dir).map_err(io)?;
    file.write_all(contents).map_err(io)?;
    file.as_file().sync_all().map_err(io)?;
    file.persist(path).map_err(|err| io(err.error))?;
    Ok(())
}

/// Draws the outcome rates per load pair as stacked bars into an SVG document.
pub fn rates_svg(summaries: &[LoadSummary], title: &str) -> Result<String, String> {
    use plotters::prelude::*;

    const COLOURS: [RGBColor; 5] = [
        RGBColor(46, 139, 87),
        RGBColor(230, 159, 0),
        RGBColor(213, 44, 44),
        RGBColor(120, 120, 200),
        RGBColor(90, 90, 90),
    ];
    let mut svg = String::new();
    {
        const LEGEND_WIDTH: u32 = 110;
        let width = 160 + 70 * u32::try_from(summaries.len()).unwrap_or(u32::MAX).min(40);
        let width = width.max(480) + LEGEND_WIDTH;
        let root = SVGBackend::with_string(&mut svg, (width, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        // The legend gets its own column so it never hides a bar.
        let (plot_area, legend_area) = root.split_horizontally(width - LEGEND_WIDTH);
        let bars = summaries.len().max(1);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(60)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..bars as f64 - 0.5, 0f64..1f64)
            .map_err(|e| e.to_string())?;
        let labels: Vec<String> = summaries.iter().map(|s| s.load.to_string()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(bars)
            .x_label_formatter(&|x| crate::figure::category_label(&labels, *x))
            .y_desc("share of events")
            .x_desc("load (mixed, platoon) veh/h")
            .draw()
            .map_err(|e| e.to_string())?;
        for (kind, colour) in OutcomeKind::FINISHED.iter().zip(COLOURS) {
            // Empty segments are left out: a zero-height rectangle is invalid SVG.
            let rectangles = summaries.iter().enumerate().filter_map(|(i, s)| {
                let share = s.rate(*kind).unwrap_or(0.0);
                if share <= 0.0 {
                    return None;
                }
                let below: f64 = OutcomeKind::FINISHED
                    .iter()
                    .take_while(|k| *k != kind)
                    .map(|&k| s.rate(k).unwrap_or(0.0))
                    .sum();
                let x = i as f64;
                Some(Rectangle::new(
                    [(x - 0.35, below), (x + 0.35, below + share)],
                    colour.filled(),
                ))
            });
            chart.draw_series(rectangles).map_err(|e| e.to_string())?;
        }
        // Topmost stack segment first, as the bars read from top to bottom.
        for (row, (kind, colour)) in OutcomeKind::FINISHED.iter().zip(COLOURS).rev().enumerate() {
            crate::figure::legend_entry(
                &legend_area,
                row,
                crate::figure::LegendMark::Box,
                colour,
                kind.name(),
            )?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// Paths of the files [`write_eval_outputs`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct EvalOutputs {
    /// The output folder.
    pub dir: PathBuf,
    /// `summary.csv`.
    pub summary_csv: PathBuf,
    /// `summary.md`.
    pub summary_markdown: PathBuf,
    /// `summary.json`.
    pub summary_json: PathBuf,
    /// `events.csv`.
    pub events_csv: PathBuf,
    /// `rates.svg`.
    pub plot: PathBuf,
    /// `rates.png`, the same figure rasterised.
    pub plot_png: PathBuf,
}

/// Writes all evaluation outputs into `out` as one set (see [`OutputDir::write_set`]).
/// `summary_json` is the whole report as the caller wants it serialized (run settings plus
/// the summaries).
pub fn write_eval_outputs(
    out: &OutputDir,
    records: &[EventRecord],
    summaries: &[LoadSummary],
    summary_json: &impl Serialize,
    plot_title: &str,
) -> Result<EvalOutputs, ReportError> {
    let outputs = EvalOutputs {
        dir: out.path().to_path_buf(),
        summary_csv: out.file("summary.csv"),
        summary_markdown: out.file("summary.md"),
        summary_json: out.file("summary.json"),
        events_csv: out.file("events.csv"),
        plot: out.file("rates.svg"),
        plot_png: out.file("rates.png"),
    };
    let csv = summary_csv(summaries)?;
    let markdown = summary_markdown(summaries);
    let mut json = serde_json::to_vec_pretty(summary_json)?;
    json.push(b'\n');
    let events = events_csv(records)?;
    let svg = rates_svg(summaries, plot_title).map_err(|message| ReportError::Plot {
        path: outputs.plot.clone(),
        message,
    })?;
    let png = crate::figure::svg_to_png(&svg).map_err(|message| ReportError::Plot {
        path: outputs.plot_png.clone(),
        message,
    })?;
    out.write_set(&[
        ("summary.csv", csv.as_bytes()),
        ("summary.md", markdown.as_bytes()),
        ("summary.json", &json),
        ("events.csv", events.as_bytes()),
        ("rates.svg", svg.as_bytes()),
        ("rates.png", &png),
    ])?;
    Ok(outputs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(
        load: (u32, u32),
        outcome: OutcomeKind,
        steps: u32,
        distance: Option<f64>,
    ) -> EventRecord {
        EventRecord {
            load: LoadPair::new(load.0, load.1),
            outcome,
            decision_steps: steps,
            join_distance_m: distance,
            failure_reason: (outcome == OutcomeKind::Failure).then_some(FailureReason::Timeout),
            veto: (outcome == OutcomeKind::Abandoned).then(|| "keep-lane TTC to pm".to_string()),
        }
    }

    fn sample() -> Vec<EventRecord> {
        vec![
            record((1000, 500), OutcomeKind::Success, 10, Some(12.0)),
            record((500, 2000), OutcomeKind::Success, 4, Some(10.0)),
            record((500, 2000), OutcomeKind::Success, 6, Some(14.0)),
            record((500, 2000), OutcomeKind::Failure, 60, None),
            record((500, 2000), OutcomeKind::Collision, 2, None),
            record((500, 2000), OutcomeKind::Interrupted, 30, None),
        ]
    }

    #[test]
    fn veto_reasons_are_counted_most_frequent_first() {
        let mut records = sample();
        for reason in [
            "lane-change gap to pp",
            "lane-change TTC to fp",
            "lane-change gap to pp",
        ] {
            records.push(EventRecord {
                veto: Some(reason.to_string()),
                ..record((500, 2000), OutcomeKind::Abandoned, 1, None)
            });
        }
        let summaries = summarize(&records);
        assert_eq!(
            summaries[0].veto_reasons.get("lane-change gap to pp"),
            Some(&2)
        );
        let table = summary_markdown(&summaries);
        assert!(
            table.contains("| lane-change gap to pp 2, lane-change TTC to fp 1 |"),
            "{table}"
        );
    }

    #[test]
    fn failure_reasons_and_world_health_are_in_every_output() {
        let mut records = sample();
        records.push(EventRecord {
            failure_reason: Some(FailureReason::BehindOtherVehicle),
            ..record((500, 2000), OutcomeKind::Failure, 3, None)
        });
        let mut summaries = summarize(&records);
        assert_eq!(summaries[0].failure_reasons.timeout, 1);
        assert_eq!(summaries[0].failure_reasons.behind_other, 1);
        assert_eq!(summaries[1].failure_reasons, FailureCounts::default());
        summaries[0].world = WorldHealth {
            other_collisions: 3,
            refused_commands: 4,
            sumo_error_lines: 5,
            joiner_overspeed_max_mps: 0.25,
        };
        let table = summary_markdown(&summaries);
        let row = table.lines().nth(2).unwrap();
        assert!(
            row.ends_with("| behind-other 1, timeout 1 | - | 3 | 4 | 5 | 0.250 |"),
            "{row}"
        );
        assert!(table
            .lines()
            .nth(3)
            .unwrap()
            .ends_with("| - | - | 0 | 0 | 0 | 0.000 |"));
        let csv = summary_csv(&summaries).unwrap();
        let header = csv.lines().next().unwrap();
        assert!(header.ends_with(
            "failure_behind_other,failure_ahead_of_target,failure_joiner_left,failure_target_lost,\
             failure_timeout,other_collisions,refused_commands,sumo_error_lines,joiner_overspeed_max_mps,\
             veto_reasons"
        ), "{header}");
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .ends_with(",1,0,0,0,1,3,4,5,0.25,-"));
        let events = events_csv(&records).unwrap();
        assert!(events
            .lines()
            .next()
            .unwrap()
            .ends_with(",failure_reason,veto"));
        assert_eq!(
            events.lines().last(),
            Some("500,2000,failure,3,,behind-other,")
        );
    }

    #[test]
    fn wilson_interval_by_hand() {
        // 98 of 100: centre (0.98 + 1.9208 / 100) / 1.038416 = 0.962241, half-width
        // 1.96 sqrt(0.000196 + 0.00009604) / 1.038416 = 0.032256.
        let (lo, hi) = wilson(98, 100, 1.96).unwrap();
        assert!(
            (lo - 0.929985).abs() < 1e-5 && (hi - 0.994497).abs() < 1e-5,
            "{lo} {hi}"
        );
        // 0 of 50: [0, z^2 / (n + z^2)] = [0, 0.071348].
        let (lo, hi) = wilson(0, 50, 1.96).unwrap();
        assert_eq!(lo, 0.0);
        assert!((hi - 3.8416 / 53.8416).abs() < 1e-9);
        assert_eq!(wilson(0, 0, 1.96), None);
        let table = card_table(&summarize(&sample()));
        assert!(table.contains("| (500, 2000) | 4 | 50.0 % ["), "{table}");
        assert!(
            table
                .lines()
                .last()
                .unwrap()
                .starts_with("| all | 5 | 60.0 % ["),
            "{table}"
        );
    }

    #[test]
    fn stats_are_mean_and_sample_std() {
        let s = Stats::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.count, 8);
        assert_eq!(s.mean, Some(5.0));
        // Sum of squares 32, over n - 1 = 7.
        assert!((s.std.unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(Stats::of(&[3.0]).std, None);
        assert_eq!(Stats::of(&[3.0]).mean, Some(3.0));
        assert_eq!(Stats::of(&[]).mean, None);
    }

    #[test]
    fn summaries_group_by_load_and_rates_add_up() {
        let summaries = summarize(&sample());
        assert_eq!(summaries.len(), 2);
        // Sorted by load pair: (500, 2000) before (1000, 500).
        let heavy = &summaries[0];
        assert_eq!(heavy.load, LoadPair::new(500, 2000));
        assert_eq!(heavy.counts.finished(), 4);
        assert_eq!(heavy.counts.interrupted, 1);
        assert_eq!(heavy.rate(OutcomeKind::Interrupted), None);
        assert_eq!(heavy.rate(OutcomeKind::Success), Some(0.5));
        assert_eq!(heavy.rate(OutcomeKind::Failure), Some(0.25));
        assert_eq!(heavy.rate(OutcomeKind::Collision), Some(0.25));
        assert_eq!(heavy.rate(OutcomeKind::Abandoned), Some(0.0));
        let total: f64 = OutcomeKind::FINISHED
            .iter()
            .map(|&k| heavy.rate(k).unwrap())
            .sum();
        assert!((total - 1.0).abs() < 1e-12);
        // Steps over the finished events: (4 + 6 + 60 + 2) / 4 = 18.
        assert_eq!(heavy.decision_steps.mean, Some(18.0));
        // Distances over successes only: 10 and 14 -> mean 12, std sqrt(8).
        assert_eq!(heavy.join_distance_m.count, 2);
        assert_eq!(heavy.join_distance_m.mean, Some(12.0));
        assert!((heavy.join_distance_m.std.unwrap() - 8f64.sqrt()).abs() < 1e-12);
        let light = &summaries[1];
        assert_eq!(light.counts.success, 1);
        assert_eq!(light.join_distance_m.std, None);
    }

    #[test]
    fn no_events_give_no_rates() {
        assert!(summarize(&[]).is_empty());
        assert_eq!(OutcomeCounts::default().rate(OutcomeKind::Success), None);
    }

    #[test]
    fn csv_has_one_row_per_load_and_empty_missing_values() {
        let csv = summary_csv(&summarize(&sample())).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("load_mixed_veh_per_h,load_platoon_veh_per_h,events,success,"));
        assert!(lines[1].starts_with("500,2000,4,2,1,1,0,0,1,0.5,0.25,0.25,0.0,0.0,18.0,"));
        // One success: join distance mean 12, no std.
        assert!(lines[2].contains(",12.0,,0,"), "{}", lines[2]);
        let events = events_csv(&sample()).unwrap();
        assert_eq!(events.lines().nth(4), Some("500,2000,failure,60,,timeout,"));
    }

    #[test]
    fn markdown_table_shows_percentages_and_mean_std() {
        let table = summary_markdown(&summarize(&sample()));
        let rows: Vec<&str> = table.lines().collect();
        assert_eq!(rows.len(), 4);
        assert_eq!(
            rows[2],
            "| (500, 2000) | 4 | 50.0 % | 25.0 % | 25.0 % | 0.0 % | 0.0 % | 18.0 ± 28.0 | 12.00 ± 2.83 | 1 | timeout 1 | - | 0 | 0 | 0 | 0.000 |"
        );
    }

    #[test]
    fn outputs_are_written_atomically_and_replace_old_files() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("eval");
        let records = sample();
        let summaries = summarize(&records);
        let out = OutputDir::prepare(&out).unwrap();
        let outputs = write_eval_outputs(&out, &records, &summaries, &summaries, "test").unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&outputs.summary_json).unwrap()).unwrap();
        assert_eq!(json[0]["counts"]["success"], 2);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(&outputs.summary_json)
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o044, 0o044, "readable by others: {mode:o}");
        }
        let svg = std::fs::read_to_string(&outputs.plot).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("(500, 2000)") && svg.contains("collision")
        );
        // Second write replaces, and no temporary files are left behind.
        write_eval_outputs(&out, &records[..1], &summarize(&records[..1]), &(), "test").unwrap();
        assert_eq!(
            std::fs::read_to_string(&outputs.summary_json).unwrap(),
            "null\n"
        );
        let mut names: Vec<String> = std::fs::read_dir(out.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "events.csv",
                "rates.png",
                "rates.svg",
                "summary.csv",
                "summary.json",
                "summary.md"
            ]
        );
    }
}
