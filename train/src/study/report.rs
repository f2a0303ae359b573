//! The study's report: every trained trial read back (from the study's results folder, or
//! the study folder when the results do not keep it), aggregated over training seeds, with
//! the paper's numbers beside ours (docs/RESULTS.md, "The paper's study").
//!
//! Contract: the report is a pure function of the files it reads; a trial not trained yet
//! is listed as missing and left out of every aggregate, an evaluation not finished is left
//! out of its condition's, so a study cut short reports what it has and says how much that
//! is. Rates are shares of finished events (`crate::report`'s rule). Aggregates over seeds
//! treat each load pair as a task (`stats`: the interquartile mean over seeds x load pairs,
//! stratified bootstrap intervals over seeds within each pair, the probability of
//! improvement); the bootstrap's seed is fixed, so a report is reproducible.
//!
//! Outputs, in one folder: `report.md`, `aggregates.csv` (per variant and condition),
//! `per-load.csv` (per variant, condition and load pair, means over seeds), `curves.csv`
//! (training curves, mean and range over seeds) and the figures (the private `figures` module).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sim_bridge::scenario::LoadPair;

use super::claims;
use super::figures;
use super::stats;
use super::{evaluation_finished, trial_files, Study, Trial};
use crate::learn::metrics::MetricsRow;
use crate::report::output::OutputDir;
use crate::report::{OutcomeCounts, OutcomeKind, ReportError};

/// The condition without a shield, which the comparisons between variants use.
pub const UNSHIELDED: &str = "unshielded";

/// Bootstrap resamples of every interval.
const BOOTSTRAP_REPS: usize = 2000;
/// The bootstrap's seed (fixed: the same files give the same report).
const BOOTSTRAP_SEED: u64 = 20_261_223;

/// One load pair of an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadResult {
    /// The pair.
    pub load: LoadPair,
    /// Its outcomes.
    pub counts: OutcomeCounts,
    /// Collisions of the joiner in SUMO's own collision output.
    pub sumo_joiner_collisions: u64,
    /// SUMO's: collisions of a joiner within `join_env::AFTERMATH_S` after its event
    /// (0 in summaries written before it was counted).
    pub sumo_after_collisions: u64,
    /// Lane changes the shield refused, all events of the pair (`None` in summaries
    /// written before they were counted).
    pub lane_changes_refused: Option<u64>,
}

/// One row of an evaluation's `events.csv`, as far as the report reads it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EventRow {
    /// Mixed-lane load, veh/h.
    pub load_mixed_veh_per_h: u32,
    /// Platoon-lane load, veh/h.
    pub load_platoon_veh_per_h: u32,
    /// `success`, `failure`, ...
    pub outcome: String,
    /// Decisions the event took.
    pub decision_steps: u32,
    /// Gap to the target at the join (successes), m.
    pub join_distance_m: Option<f64>,
    /// Speed at the landing on the platoon lane (landed events), m/s.
    pub landing_speed_mps: Option<f64>,
    /// The largest DRAC of the vehicle behind the joiner on the platoon lane from the
    /// landing on (landed events), m/s² (absent in files written before it was recorded).
    #[serde(default)]
    pub follower_drac_max_mps2: Option<f64>,
}

impl EventRow {
    /// Its load pair.
    pub fn load(&self) -> LoadPair {
        LoadPair::new(self.load_mixed_veh_per_h, self.load_platoon_veh_per_h)
    }
}

/// A finished evaluation of one trial under one condition.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// Per load pair, in the summary's order.
    pub loads: Vec<LoadResult>,
    /// Every finished event.
    pub events: Vec<EventRow>,
    /// The source revision that evaluated it (`None` in summaries written before it was
    /// recorded).
    pub source_revision: Option<String>,
    /// Its wall time, s (`None` in summaries without it).
    pub wall_s: Option<f64>,
}

impl Evaluated {
    /// The counts of `load`.
    pub fn counts(&self, load: LoadPair) -> Option<&OutcomeCounts> {
        self.loads
            .iter()
            .find(|l| l.load == load)
            .map(|l| &l.counts)
    }

    /// Every pair's counts together.
    pub fn total(&self) -> OutcomeCounts {
        let mut total = OutcomeCounts::default();
        for l in &self.loads {
            total.add_counts(&l.counts);
        }
        total
    }
}

/// One trained trial.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// The variant.
    pub variant: String,
    /// The training seed.
    pub seed: u64,
    /// Wall time of its learning run, s.
    pub wall_s: Option<f64>,
    /// Decision steps it trained for.
    pub decision_steps: Option<u64>,
    /// Its training curves.
    pub curve: Vec<MetricsRow>,
    /// Its finished evaluations by condition.
    pub evals: BTreeMap<String, Evaluated>,
}

/// What a variant is, for grouping: its learner and reward.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantInfo {
    /// Its name.
    pub name: String,
    /// `dqn`, `ddqn` or `ppo`.
    pub algo: String,
    /// Trained with the TTC penalty in the reward.
    pub ttc_penalty: bool,
    /// The shield it trained under (`off` for the paper's variants).
    pub training_shield: String,
}

/// Everything the report shows.
#[derive(Debug, Clone)]
pub struct StudyData {
    /// The study's variants, in file order.
    pub variants: Vec<VariantInfo>,
    /// The conditions, in file order, with the variants each applies to.
    pub conditions: Vec<(String, Vec<String>)>,
    /// The study's seeds.
    pub seeds: Vec<u64>,
    /// The trained trials, in plan order.
    pub trials: Vec<TrialResult>,
    /// The trials not trained yet (`variant/seed-S`).
    pub missing: Vec<String>,
}

#[derive(Deserialize)]
struct TrainedFile {
    #[serde(default)]
    wall_s: Option<f64>,
    #[serde(default)]
    decision_steps: Option<u64>,
}

#[derive(Deserialize)]
struct SummaryFile {
    loads: Vec<SummaryLoad>,
    #[serde(default)]
    source_revision: Option<String>,
    #[serde(default)]
    wall_s: Option<f64>,
}

#[derive(Deserialize)]
struct SummaryLoad {
    load: LoadPair,
    counts: OutcomeCounts,
    #[serde(default)]
    world: SummaryWorld,
    #[serde(default)]
    maneuver: SummaryManeuver,
}

#[derive(Deserialize, Default)]
struct SummaryManeuver {
    #[serde(default)]
    lane_changes_refused: Option<u64>,
}

#[derive(Deserialize, Default)]
struct SummaryWorld {
    #[serde(default)]
    sumo_joiner_collisions: u64,
    #[serde(default)]
    sumo_after_collisions: u64,
}

fn unreadable(path: &Path, message: impl std::fmt::Display) -> ReportError {
    ReportError::Unreadable {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, ReportError> {
    let text = read_text(path)?;
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .collect::<Result<Vec<T>, _>>()
        .map_err(|e| unreadable(path, e))
}

fn read_evaluation(dir: &Path) -> Result<Evaluated, ReportError> {
    let summary: SummaryFile = crate::report::compare::read_summary(dir)?;
    Ok(Evaluated {
        loads: summary
            .loads
            .into_iter()
            .map(|l| LoadResult {
                load: l.load,
                counts: l.counts,
                sumo_joiner_collisions: l.world.sumo_joiner_collisions,
                sumo_after_collisions: l.world.sumo_after_collisions,
                lane_changes_refused: l.maneuver.lane_changes_refused,
            })
            .collect(),
        events: read_csv(&dir.join("events.csv"))?,
        source_revision: summary.source_revision,
        wall_s: summary.wall_s,
    })
}

fn read_trial(
    study: &Study,
    out: &Path,
    trial: &Trial,
) -> Result<Option<TrialResult>, ReportError> {
    let Some(files) = trial_files(study, out, trial) else {
        return Ok(None);
    };
    let trained: TrainedFile = serde_json::from_str(&read_text(&files.trained)?)
        .map_err(|e| unreadable(&files.trained, e))?;
    let mut evals = BTreeMap::new();
    for condition in &study.file.evaluation.conditions {
        let dir = files.eval.join(&condition.name);
        if condition.applies_to(&trial.variant) && evaluation_finished(&dir) {
            evals.insert(condition.name.clone(), read_evaluation(&dir)?);
        }
    }
    Ok(Some(TrialResult {
        variant: trial.variant.clone(),
        seed: trial.seed,
        wall_s: trained.wall_s,
        decision_steps: trained.decision_steps,
        curve: read_csv(&files.metrics)?,
        evals,
    }))
}

impl StudyData {
    /// Reads every trained trial of `study` (its results, else the study folder `out`).
    pub fn collect(study: &Study, out: &Path) -> Result<StudyData, ReportError> {
        super::check_trials(study, out).map_err(|e| ReportError::Unreadable {
            path: out.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut trials = Vec::new();
        let mut missing = Vec::new();
        for trial in &study.trials {
            match read_trial(study, out, trial)? {
                Some(t) => trials.push(t),
                None => missing.push(trial.folder().display().to_string()),
            }
        }
        let variants = study
            .file
            .variants
            .iter()
            .map(|v| {
                let config = study
                    .trials
                    .iter()
                    .find(|t| t.variant == v.name)
                    .map(|t| &t.config.env);
                VariantInfo {
                    name: v.name.clone(),
                    algo: v.algo.name().to_string(),
                    ttc_penalty: config.is_some_and(|c| c.ttc_penalty),
                    training_shield: config.map_or_else(|| "off".into(), |c| c.shield.clone()),
                }
            })
            .collect::<Vec<_>>();
        let conditions = study
            .file
            .evaluation
            .conditions
            .iter()
            .map(|c| {
                let applies = variants
                    .iter()
                    .filter(|v| c.applies_to(&v.name))
                    .map(|v| v.name.clone())
                    .collect();
                (c.name.clone(), applies)
            })
            .collect();
        Ok(StudyData {
            variants,
            conditions,
            seeds: study.file.seeds.clone(),
            trials,
            missing,
        })
    }

    /// The trials of `variant` with a finished evaluation under `condition`.
    pub fn evaluated<'a>(
        &'a self,
        variant: &'a str,
        condition: &'a str,
    ) -> impl Iterator<Item = (&'a TrialResult, &'a Evaluated)> + 'a {
        self.trials
            .iter()
            .filter(move |t| t.variant == variant)
            .filter_map(move |t| t.evals.get(condition).map(|e| (t, e)))
    }

    /// The variant named `name`.
    pub fn variant(&self, name: &str) -> Option<&VariantInfo> {
        self.variants.iter().find(|v| v.name == name)
    }

    /// The paper's variant of `algo`: trained without a shield, with or without the
    /// penalty.
    pub fn paper_variant(&self, algo: &str, ttc_penalty: bool) -> Option<&VariantInfo> {
        self.variants
            .iter()
            .find(|v| v.algo == algo && v.ttc_penalty == ttc_penalty && v.training_shield == "off")
    }

    /// The load pairs of `condition`'s evaluations, sorted.
    pub fn loads(&self, condition: &str) -> Vec<LoadPair> {
        let mut loads: Vec<LoadPair> = self
            .trials
            .iter()
            .filter_map(|t| t.evals.get(condition))
            .flat_map(|e| e.loads.iter().map(|l| l.load))
            .collect();
        loads.sort();
        loads.dedup();
        loads
    }

    /// The `runs x load pairs` matrix of `kind`'s rate for `variant` under `condition`
    /// (a trial missing a pair, or with no finished event there, is left out).
    pub fn scores(&self, variant: &str, condition: &str, kind: OutcomeKind) -> Vec<Vec<f64>> {
        let loads = self.loads(condition);
        self.evaluated(variant, condition)
            .filter_map(|(_, e)| {
                loads
                    .iter()
                    .map(|&l| e.counts(l).and_then(|c| c.rate(kind)))
                    .collect::<Option<Vec<f64>>>()
            })
            .collect()
    }

    /// The `runs x load pairs` matrix of `of` over the finished events of each trial of
    /// `variant` at each pair under `condition` (a trial for which `of` has no value at
    /// some pair is left out, as in [`StudyData::scores`]).
    pub fn per_pair(
        &self,
        variant: &str,
        condition: &str,
        of: impl Fn(&[&EventRow]) -> Option<f64>,
    ) -> Vec<Vec<f64>> {
        let loads = self.loads(condition);
        let mut rows = Vec::new();
        self.evaluated(variant, condition)
            .filter_map(|(_, e)| {
                loads
                    .iter()
                    .map(|&l| {
                        rows.clear();
                        rows.extend(e.events.iter().filter(|row| row.load() == l));
                        of(&rows)
                    })
                    .collect::<Option<Vec<f64>>>()
            })
            .collect()
    }

    /// The `runs x load pairs` matrix of the mean of `value` over the completed joins of
    /// each trial of `variant` at each pair under `condition` (see [`StudyData::per_pair`]).
    pub fn success_means(
        &self,
        variant: &str,
        condition: &str,
        value: fn(&EventRow) -> Option<f64>,
    ) -> Vec<Vec<f64>> {
        let success = OutcomeKind::Success.name();
        self.per_pair(variant, condition, |rows| {
            mean_of(
                rows.iter()
                    .filter(|r| r.outcome == success)
                    .filter_map(|r| value(r)),
            )
        })
    }

    /// The `runs x load pairs` matrix of the share of landings behind the target after
    /// which the vehicle behind the joiner on the platoon lane needed more than
    /// `decel_mps2` to stay clear (DRAC), for `variant` under `condition` (see
    /// [`StudyData::per_pair`]).
    pub fn hard_braking_shares(
        &self,
        variant: &str,
        condition: &str,
        decel_mps2: f64,
    ) -> Vec<Vec<f64>> {
        self.per_pair(variant, condition, |rows| {
            mean_of(
                rows.iter()
                    .filter_map(|r| r.follower_drac_max_mps2)
                    .map(|d| if d > decel_mps2 { 1.0 } else { 0.0 }),
            )
        })
    }

    /// The mean over seeds of `kind`'s rate at `load`.
    pub fn mean_rate(
        &self,
        variant: &str,
        condition: &str,
        load: LoadPair,
        kind: OutcomeKind,
    ) -> Option<f64> {
        mean_of(
            self.evaluated(variant, condition)
                .filter_map(|(_, e)| e.counts(load).and_then(|c| c.rate(kind))),
        )
    }

    /// Every finished event of `variant` under `condition`, all seeds.
    pub fn events<'a>(
        &'a self,
        variant: &'a str,
        condition: &'a str,
    ) -> impl Iterator<Item = &'a EventRow> + 'a {
        self.evaluated(variant, condition)
            .flat_map(|(_, e)| e.events.iter())
    }
}

/// The mean of `values`; `None` when there are none.
pub fn mean_of(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / f64::from(n))
}

/// One aggregate: a variant's rate of one outcome under one condition, over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    /// The variant.
    pub variant: String,
    /// The condition.
    pub condition: String,
    /// `success`, `collision`, ...
    pub outcome: &'static str,
    /// Seeds aggregated.
    pub seeds: usize,
    /// Interquartile mean over seeds x load pairs.
    pub iqm: Option<f64>,
    /// Its stratified bootstrap 95 % interval.
    pub iqm_low: Option<f64>,
    /// Upper end.
    pub iqm_high: Option<f64>,
    /// Mean over seeds x load pairs.
    pub mean: Option<f64>,
    /// Its stratified bootstrap 95 % interval.
    pub mean_low: Option<f64>,
    /// Upper end.
    pub mean_high: Option<f64>,
}

/// The mean of a `runs x load pairs` matrix with its stratified bootstrap 95 % interval
/// (the report's resamples and seed).
pub fn mean_with_ci(scores: &[Vec<f64>]) -> (Option<f64>, Option<(f64, f64)>) {
    (
        stats::mean(scores),
        stats::stratified_bootstrap_ci(scores, stats::mean, BOOTSTRAP_REPS, 0.95, BOOTSTRAP_SEED),
    )
}

/// The aggregate of `kind` for `variant` under `condition`.
pub fn aggregate(data: &StudyData, variant: &str, condition: &str, kind: OutcomeKind) -> Aggregate {
    let scores = data.scores(variant, condition, kind);
    let ci = |f: fn(&[Vec<f64>]) -> Option<f64>| {
        stats::stratified_bootstrap_ci(&scores, f, BOOTSTRAP_REPS, 0.95, BOOTSTRAP_SEED)
    };
    let (iqm_ci, mean_ci) = (ci(stats::iqm), ci(stats::mean));
    Aggregate {
        variant: variant.into(),
        condition: condition.into(),
        outcome: kind.name(),
        seeds: scores.len(),
        iqm: stats::iqm(&scores),
        iqm_low: iqm_ci.map(|c| c.0),
        iqm_high: iqm_ci.map(|c| c.1),
        mean: stats::mean(&scores),
        mean_low: mean_ci.map(|c| c.0),
        mean_high: mean_ci.map(|c| c.1),
    }
}

/// The outcomes every aggregate table shows.
const AGGREGATED: [OutcomeKind; 4] = [
    OutcomeKind::Success,
    OutcomeKind::Failure,
    OutcomeKind::Collision,
    OutcomeKind::Abandoned,
];

/// A rate as a percentage with one decimal; `-` when there is none.
pub fn pct(rate: Option<f64>) -> String {
    rate.map_or_else(|| "-".into(), |r| format!("{:.1}", 100.0 * r))
}

/// A rate with its interval, in %: `v [low, high]`, or `v` alone without an interval.
pub fn pct_ci(value: Option<f64>, low: Option<f64>, high: Option<f64>) -> String {
    match (value, low, high) {
        (Some(v), Some(l), Some(h)) => {
            format!("{:.1} [{:.1}, {:.1}]", 100.0 * v, 100.0 * l, 100.0 * h)
        }
        (v, _, _) => pct(v),
    }
}

/// A number with its interval and one decimal: `v [low, high]`, `v` alone without an
/// interval, `-` without a value.
pub fn num_ci(value: Option<f64>, ci: Option<(f64, f64)>) -> String {
    match (value, ci) {
        (Some(v), Some((l, h))) => format!("{v:.1} [{l:.1}, {h:.1}]"),
        (Some(v), None) => format!("{v:.1}"),
        _ => "-".into(),
    }
}

/// What the report wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ReportOutputs {
    /// The folder.
    pub dir: PathBuf,
    /// Trained trials read.
    pub trials: usize,
    /// Trials not trained yet.
    pub missing: usize,
}

#[derive(Serialize)]
struct PerLoadRow<'a> {
    variant: &'a str,
    condition: &'a str,
    load_mixed_veh_per_h: u32,
    load_platoon_veh_per_h: u32,
    seeds: usize,
    success: Option<f64>,
    failure: Option<f64>,
    collision: Option<f64>,
    abandoned: Option<f64>,
    sumo_joiner_collisions: u64,
}

fn csv_bytes<T: Serialize>(rows: &[T]) -> Result<Vec<u8>, String> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.serialize(row).map_err(|e| e.to_string())?;
    }
    writer.into_inner().map_err(|e| e.to_string())
}

/// Writes the report of `study` (its trials read from its results or the study folder
/// `out`) into `dir`, replacing what was there.
pub fn write(study: &Study, out: &Path, dir: &Path) -> Result<ReportOutputs, ReportError> {
    let data = StudyData::collect(study, out)?;
    let folder = OutputDir::prepare(dir)?;
    let csv_error = |name: &str, message: String| ReportError::Plot {
        path: dir.join(name),
        message,
    };
    let aggregates: Vec<Aggregate> = data
        .conditions
        .iter()
        .flat_map(|(condition, variants)| {
            let data = &data;
            variants.iter().flat_map(move |v| {
                AGGREGATED
                    .iter()
                    .map(move |&kind| aggregate(data, v, condition, kind))
            })
        })
        .collect();
    let mut per_load = Vec::new();
    for (condition, variants) in &data.conditions {
        for v in variants {
            for load in data.loads(condition) {
                let rate = |kind| data.mean_rate(v, condition, load, kind);
                per_load.push(PerLoadRow {
                    variant: v,
                    condition,
                    load_mixed_veh_per_h: load.mixed_veh_per_h,
                    load_platoon_veh_per_h: load.platoon_veh_per_h,
                    seeds: data.evaluated(v, condition).count(),
                    success: rate(OutcomeKind::Success),
                    failure: rate(OutcomeKind::Failure),
                    collision: rate(OutcomeKind::Collision),
                    abandoned: rate(OutcomeKind::Abandoned),
                    sumo_joiner_collisions: data
                        .evaluated(v, condition)
                        .flat_map(|(_, e)| e.loads.iter().filter(|l| l.load == load))
                        .map(|l| l.sumo_joiner_collisions)
                        .sum(),
                });
            }
        }
    }
    let curves = figures::curve_bands(&data);
    let aggregates_csv = csv_bytes(&aggregates).map_err(|m| csv_error("aggregates.csv", m))?;
    let per_load_csv = csv_bytes(&per_load).map_err(|m| csv_error("per-load.csv", m))?;
    let curves_csv = csv_bytes(&curves).map_err(|m| csv_error("curves.csv", m))?;
    let drawn = figures::render_all(&data, &curves, dir)?;
    let names: Vec<String> = drawn.iter().map(|f| f.name.clone()).collect();
    let markdown = markdown(study, &data, &aggregates, &names);
    let svg_names: Vec<String> = names.iter().map(|n| format!("{n}.svg")).collect();
    let png_names: Vec<String> = names.iter().map(|n| format!("{n}.png")).collect();
    let mut files: Vec<(&str, &[u8])> = vec![
        ("report.md", markdown.as_bytes()),
        ("aggregates.csv", &aggregates_csv),
        ("per-load.csv", &per_load_csv),
        ("curves.csv", &curves_csv),
    ];
    for (i, f) in drawn.iter().enumerate() {
        files.push((&svg_names[i], f.svg.as_bytes()));
        files.push((&png_names[i], &f.png));
    }
    folder.write_set(&files)?;
    Ok(ReportOutputs {
        dir: dir.to_path_buf(),
        trials: data.trials.len(),
        missing: data.missing.len(),
    })
}

fn markdown(
    study: &Study,
    data: &StudyData,
    aggregates: &[Aggregate],
    figures: &[String],
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Study report: {}\n", study.path.display());
    let planned = study.trials.len();
    let _ = writeln!(
        md,
        "{} of {planned} trials trained ({} seeds x {} variants, {} decision steps each, \
         policy chosen: {}); missing: {}.\n",
        data.trials.len(),
        data.seeds.len(),
        data.variants.len(),
        study.file.decision_steps,
        match study.file.selection {
            super::Selection::Last => "the last",
        },
        if data.missing.is_empty() {
            "none".to_string()
        } else {
            data.missing.join(", ")
        }
    );
    trials_table(&mut md, data);
    for (condition, _) in &data.conditions {
        let _ = writeln!(
            md,
            "## Over seeds, condition `{condition}`\n\nRates in % of finished events; IQM and \
             mean over seeds x load pairs with stratified bootstrap 95 % intervals; joiner \
             collisions summed over seeds (ours / SUMO's collision output during the \
             event / SUMO's within 10 s after it, 0 in evaluations written before that was \
             counted); behind the substitute shield, the lane changes it refused per event \
             (cut-off events included; `-` where every evaluation predates that count).\n"
        );
        // A refused lane change goes on as another action only behind the substitute
        // shield (behind a veto it abandons the event, counted as such).
        let substituting = study.file.evaluation.conditions.iter().any(|c| {
            &c.name == condition && c.shield == controller::shield::ShieldMode::Substitute.name()
        });
        md.push_str("| variant | seeds | completed IQM | completed mean | failure mean | collision mean | abandoned mean | joiner collisions (ours / SUMO / after) |");
        md.push_str(if substituting {
            " lane changes refused per event |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        } else {
            "\n|---|---:|---:|---:|---:|---:|---:|---:|\n"
        });
        for v in data
            .conditions
            .iter()
            .find(|c| &c.0 == condition)
            .map_or(&[][..], |c| &c.1[..])
        {
            let find = |kind: OutcomeKind| {
                aggregates.iter().find(|a| {
                    &a.variant == v && &a.condition == condition && a.outcome == kind.name()
                })
            };
            let Some(success) = find(OutcomeKind::Success).filter(|a| a.seeds > 0) else {
                continue;
            };
            let mean_of = |kind| {
                find(kind).map_or_else(|| "-".into(), |a| pct_ci(a.mean, a.mean_low, a.mean_high))
            };
            let (ours, sumo, after) =
                data.evaluated(v, condition)
                    .fold((0, 0, 0), |(o, s, a), (_, e)| {
                        let sum = |f: fn(&LoadResult) -> u64| e.loads.iter().map(f).sum::<u64>();
                        (
                            o + e.total().collision,
                            s + sum(|l| l.sumo_joiner_collisions),
                            a + sum(|l| l.sumo_after_collisions),
                        )
                    });
            let _ = write!(
                md,
                "| {v} | {} | {} | {} | {} | {} | {} | {ours} / {sumo} / {after} |",
                success.seeds,
                pct_ci(success.iqm, success.iqm_low, success.iqm_high),
                pct_ci(success.mean, success.mean_low, success.mean_high),
                mean_of(OutcomeKind::Failure),
                mean_of(OutcomeKind::Collision),
                mean_of(OutcomeKind::Abandoned),
            );
            if substituting {
                let _ = write!(md, " {} |", refusals_cell(data, v, condition));
            }
            md.push('\n');
        }
        revisions_line(&mut md, data, condition);
        md.push('\n');
    }
    improvement_table(&mut md, data);
    claims::shield_table(&mut md, data);
    follower_table(&mut md, data);
    if !figures.is_empty() {
        md.push_str("## Figures\n\n");
        for name in figures {
            let _ = writeln!(md, "![{name}]({name}.svg)\n");
        }
    }
    claims::claims(&mut md, data);
    md
}

fn trials_table(md: &mut String, data: &StudyData) {
    md.push_str("## Trials\n\n| variant | algorithm | TTC penalty | trained under shield | seeds trained | learning wall time per trial, h | learning total, h | evaluations total, h |\n|---|---|---|---|---:|---:|---:|---:|\n");
    let (mut total, mut eval_total) = (0.0, 0.0);
    for v in &data.variants {
        let walls: Vec<f64> = data
            .trials
            .iter()
            .filter(|t| t.variant == v.name)
            .filter_map(|t| t.wall_s)
            .collect();
        let sum: f64 = walls.iter().sum();
        total += sum;
        let evals: Vec<f64> = data
            .trials
            .iter()
            .filter(|t| t.variant == v.name)
            .flat_map(|t| t.evals.values().filter_map(|e| e.wall_s))
            .collect();
        let eval_sum: f64 = evals.iter().sum();
        eval_total += eval_sum;
        let hours = |values: &[f64], sum: f64| {
            if values.is_empty() {
                "-".into()
            } else {
                format!("{:.2}", sum / 3600.0)
            }
        };
        let per = if walls.is_empty() {
            "-".into()
        } else {
            walls
                .iter()
                .map(|w| format!("{:.2}", w / 3600.0))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} of {} | {per} | {} | {} |",
            v.name,
            v.algo,
            if v.ttc_penalty { "yes" } else { "no" },
            v.training_shield,
            data.trials.iter().filter(|t| t.variant == v.name).count(),
            data.seeds.len(),
            hours(&walls, sum),
            hours(&evals, eval_sum),
        );
    }
    let _ = writeln!(
        md,
        "\nWall time of the trained trials on the machine that ran them: learning {:.1} h, \
         their evaluations {:.1} h, together {:.1} h.\n",
        total / 3600.0,
        eval_total / 3600.0,
        (total + eval_total) / 3600.0
    );
}

/// Which source revisions ran the evaluations of `condition`, with how many each, so a
/// condition evaluated across code changes says so.
fn revisions_line(md: &mut String, data: &StudyData, condition: &str) {
    let mut revisions: BTreeMap<&str, usize> = BTreeMap::new();
    for trial in &data.trials {
        if let Some(e) = trial.evals.get(condition) {
            let name = e.source_revision.as_deref().unwrap_or("not recorded");
            *revisions.entry(name).or_default() += 1;
        }
    }
    if revisions.is_empty() {
        return;
    }
    let list: Vec<String> = revisions
        .iter()
        .map(|(name, n)| format!("{name} ({n})"))
        .collect();
    let _ = writeln!(
        md,
        "\nEvaluated by source revision (evaluations): {}.",
        list.join(", ")
    );
}

/// Lane changes the shield refused per event of `variant` under `condition` (the cut-off
/// events included), over the evaluations that counted them, and how many those are
/// when not all.
fn refusals_cell(data: &StudyData, variant: &str, condition: &str) -> String {
    let (mut refused, mut events, mut counted, mut all) = (0, 0, 0, 0);
    for (_, e) in data.evaluated(variant, condition) {
        all += 1;
        let per_load: Option<Vec<u64>> = e.loads.iter().map(|l| l.lane_changes_refused).collect();
        if let Some(per_load) = per_load {
            counted += 1;
            refused += per_load.iter().sum::<u64>();
            let total = e.total();
            events += total.finished() + total.interrupted;
        }
    }
    match (counted, events) {
        (0, _) | (_, 0) => "-".into(),
        _ if counted == all => format!("{:.2}", refused as f64 / events as f64),
        _ => format!(
            "{:.2} ({counted} of {all} seeds)",
            refused as f64 / events as f64
        ),
    }
}

/// P(X > Y) on completed joins without a shield, for the pairs of algorithms and for each
/// algorithm with against without the penalty.
fn improvement_table(md: &mut String, data: &StudyData) {
    let condition = UNSHIELDED;
    let mut pairs: Vec<(String, String)> = Vec::new();
    for (x, y) in [("ppo", "dqn"), ("ppo", "ddqn"), ("ddqn", "dqn")] {
        for ttc in [true, false] {
            if let (Some(a), Some(b)) = (data.paper_variant(x, ttc), data.paper_variant(y, ttc)) {
                pairs.push((a.name.clone(), b.name.clone()));
            }
        }
    }
    for algo in ["dqn", "ddqn", "ppo"] {
        if let (Some(a), Some(b)) = (
            data.paper_variant(algo, true),
            data.paper_variant(algo, false),
        ) {
            pairs.push((a.name.clone(), b.name.clone()));
        }
    }
    let rows: Vec<String> = pairs
        .iter()
        .filter_map(|(x, y)| {
            let (sx, sy) = (
                data.scores(x, condition, OutcomeKind::Success),
                data.scores(y, condition, OutcomeKind::Success),
            );
            let p = stats::probability_of_improvement(&sx, &sy)?;
            let ci = stats::probability_of_improvement_ci(
                &sx,
                &sy,
                BOOTSTRAP_REPS,
                0.95,
                BOOTSTRAP_SEED,
            )
            .map_or_else(|| "-".into(), |(lo, hi)| format!("[{lo:.2}, {hi:.2}]"));
            Some(format!(
                "| {x} | {y} | {} x {} | {p:.2} {ci} |",
                sx.len(),
                sy.len()
            ))
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Probability of improvement (completed joins, `{condition}`)\n\nP(X > Y): the chance \
         that a run of X completes more joins than a run of Y at a load pair drawn at random \
         (ties half), over every pair of their seeds, with its stratified bootstrap 95 % \
         interval (each algorithm's seeds resampled within every load pair, independently); \
         an interval above 0.5 means X is better beyond the spread of the seeds.\n\n| X | Y \
         | seeds | P(X > Y) [95 % interval] |\n|---|---|---|---:|"
    );
    for row in rows {
        md.push_str(&row);
        md.push('\n');
    }
    md.push('\n');
}

/// How hard each variant's landings made the vehicle behind the joiner on the platoon lane
/// brake, without a shield: a surrogate safety measure beside the collision counts (the
/// cut-ins a penalty on small TTCs should discourage are the ones that pass without a
/// collision as well).
fn follower_table(md: &mut String, data: &StudyData) {
    let threshold = f64::from(controller::shield::DracParams::DEFAULT.max_decel);
    let mut rows = String::new();
    for v in &data.variants {
        let hard = data.hard_braking_shares(&v.name, UNSHIELDED, threshold);
        if hard.is_empty() {
            continue;
        }
        let landed: Vec<f64> = data
            .events(&v.name, UNSHIELDED)
            .filter_map(|e| e.follower_drac_max_mps2)
            .collect();
        let largest = landed.iter().copied().fold(f64::NAN, f64::max);
        let speed = data.per_pair(&v.name, UNSHIELDED, |rows| {
            mean_of(rows.iter().filter_map(|r| r.landing_speed_mps))
        });
        let (share, share_ci) = mean_with_ci(&hard);
        let (speed, speed_ci) = mean_with_ci(&speed);
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {} | {} | {} |",
            v.name,
            hard.len(),
            landed.len(),
            pct_ci(share, share_ci.map(|c| c.0), share_ci.map(|c| c.1)),
            if largest.is_nan() {
                "-".into()
            } else {
                format!("{largest:.1}")
            },
            num_ci(speed, speed_ci),
        );
    }
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## The vehicle behind the landing (`{UNSHIELDED}`)\n\nHow hard the joiner's lane \
         change made the vehicle behind it on the platoon lane brake, from the landing behind \
         the target on: the share of landings after which that vehicle's DRAC exceeded \
         {threshold} m/s² (SUMO's SSM conflict threshold, and the substitute shield's limit for \
         a lane change), and the joiner's speed at the landing; means over seeds x load pairs \
         of the per-pair values with stratified bootstrap 95 % intervals, the largest DRAC \
         over every seed's landings. A cut-in that forces a hard brake is a conflict even \
         when no collision follows.\n\n| variant | seeds | landings | DRAC above {threshold} \
         m/s², % of landings | largest DRAC, m/s² | landing speed, m/s |\n\
         |---|---:|---:|---:|---:|---:|\n{rows}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An evaluation of one pair: `success` and `interrupted` events, `refused` lane changes
    /// if counted.
    fn evaluated(success: u64, interrupted: u64, refused: Option<u64>) -> Evaluated {
        Evaluated {
            loads: vec![LoadResult {
                load: LoadPair::new(500, 2000),
                counts: OutcomeCounts {
                    success,
                    interrupted,
                    ..OutcomeCounts::default()
                },
                sumo_joiner_collisions: 0,
                sumo_after_collisions: 0,
                lane_changes_refused: refused,
            }],
            events: Vec::new(),
            source_revision: None,
            wall_s: None,
        }
    }

    /// Refusals per event count the cut-off events, and only the evaluations that counted
    /// refusals, saying so when not all did.
    #[test]
    fn refused_lane_changes_per_event_over_the_evaluations_that_counted_them() {
        let trial = |seed, eval: Evaluated| TrialResult {
            variant: "dqn".into(),
            seed,
            wall_s: None,
            decision_steps: None,
            curve: Vec::new(),
            evals: BTreeMap::from([("substitute".to_string(), eval)]),
        };
        let mut data = StudyData {
            variants: Vec::new(),
            conditions: vec![("substitute".into(), vec!["dqn".into()])],
            seeds: vec![1, 2],
            trials: vec![trial(1, evaluated(90, 10, None))],
            missing: Vec::new(),
        };
        assert_eq!(refusals_cell(&data, "dqn", "substitute"), "-");
        data.trials.push(trial(2, evaluated(96, 4, Some(50))));
        assert_eq!(
            refusals_cell(&data, "dqn", "substitute"),
            "0.50 (1 of 2 seeds)"
        );
        data.trials[0] = trial(1, evaluated(90, 10, Some(150)));
        assert_eq!(refusals_cell(&data, "dqn", "substitute"), "1.00");
        assert_eq!(refusals_cell(&data, "ppo", "substitute"), "-");
    }
}
