//! The summaries as text and pictures: CSV rows (load pairs, events, SUMO's collisions),
//! the markdown table, the model card's table, and the stacked-rate figure.

use std::path::Path;

use serde::Serialize;

use super::collisions::{CollisionRecord, CollisionRow};
use super::summary::{wilson, EventRecord, LoadSummary, OutcomeCounts, OutcomeKind, Stats};
use super::ReportError;
use join_env::{CollisionPlace, FailureReason, PlacedCollision};
use sim_bridge::collision_log::LoggedCollision;
use sim_bridge::scenario::LoadPair;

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
    failure_gap_not_closed: u64,
    other_collisions: u64,
    refused_commands: u64,
    sumo_error_lines: u64,
    joiner_overspeed_max_mps: f64,
    /// `rule to vehicle: count; ...`.
    veto_reasons: String,
    /// Landings behind the target (the paper's success), of the finished events.
    lane_change_success: u64,
    lane_change_success_rate: Option<f64>,
    near_collisions: u64,
    sumo_joiner_collisions: u64,
    sumo_near_collisions: u64,
    sumo_after_collisions: u64,
    sumo_collisions: u64,
    /// SUMO's SSM device (empty when it did not run): the joiners' conflicts during and
    /// after their events, the smallest TTC and largest DRAC among them.
    ssm_joiner_conflicts: Option<u64>,
    ssm_after_conflicts: Option<u64>,
    ssm_min_ttc_s: Option<f64>,
    ssm_max_drac_mps2: Option<f64>,
    /// Times the world's floor took a mixed-lane CAV over (empty when it was off).
    floor_takeovers: Option<u64>,
    landing_speed_median_mps: Option<f64>,
    landing_speed_p5_mps: Option<f64>,
    landing_speed_deficit_median_mps: Option<f64>,
    follower_drac_max_mps2: Option<f64>,
    follower_drac_p95_mps2: Option<f64>,
    time_to_platoon_median_s: Option<f64>,
    traffic_time_loss_median_s: Option<f64>,
    /// Decisions whose action the shield replaced, over the finished events; of them,
    /// lane changes.
    shield_substitutions: u64,
    lane_changes_refused: u64,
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
            failure_gap_not_closed: s.failure_reasons.gap_not_closed,
            other_collisions: s.world.other_collisions,
            refused_commands: s.world.refused_commands,
            sumo_error_lines: s.world.sumo_error_lines,
            joiner_overspeed_max_mps: s.world.joiner_overspeed_max_mps,
            veto_reasons: describe_vetoes(&s.veto_reasons, "; "),
            lane_change_success: s.maneuver.landed,
            lane_change_success_rate: s.lane_change_rate(),
            near_collisions: s.maneuver.near_collisions,
            sumo_joiner_collisions: s.world.sumo_joiner_collisions,
            sumo_near_collisions: s.world.sumo_near_collisions,
            sumo_after_collisions: s.world.sumo_after_collisions,
            sumo_collisions: s.world.sumo_collisions,
            ssm_joiner_conflicts: s.world.ssm.map(|c| c.joiner),
            ssm_after_conflicts: s.world.ssm.map(|c| c.after),
            ssm_min_ttc_s: s.world.ssm.and_then(|c| c.min_ttc_s),
            ssm_max_drac_mps2: s.world.ssm.map(|c| c.max_drac_mps2),
            floor_takeovers: s.world.floor_takeovers,
            landing_speed_median_mps: s.maneuver.landing_speed_mps.median,
            landing_speed_p5_mps: s.maneuver.landing_speed_mps.p5,
            landing_speed_deficit_median_mps: s.maneuver.landing_speed_deficit_mps.median,
            follower_drac_max_mps2: s.maneuver.follower_drac_max.max,
            follower_drac_p95_mps2: s.maneuver.follower_drac_max.p95,
            time_to_platoon_median_s: s.maneuver.time_to_platoon_s.median,
            traffic_time_loss_median_s: s.maneuver.traffic_time_loss_s.median,
            shield_substitutions: s.maneuver.shield_substitutions,
            lane_changes_refused: s.maneuver.lane_changes_refused,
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
    /// Landed behind the target (the paper's success).
    landed: bool,
    landing_speed_mps: Option<f32>,
    platoon_lane_speed_mps: Option<f32>,
    follower_drac_max_mps2: Option<f32>,
    near_collisions: Option<u32>,
    /// From selection to the end of the event, s.
    duration_s: Option<f64>,
    /// The other vehicles' time loss within R during the event, vehicle-seconds.
    traffic_time_loss_s: Option<f64>,
    /// Decisions whose action the shield replaced; of them, lane changes.
    shield_substitutions: Option<u32>,
    lane_changes_refused: Option<u32>,
    /// Its environment among the load pair's (`--envs` index).
    env: Option<u16>,
    /// Its event among the environment's (0-based, as `decisions.csv` numbers them).
    event: Option<u64>,
    /// The joiner's SUMO id.
    joiner: Option<String>,
    /// When it ended, s of simulation time.
    ended_at_s: Option<f64>,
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
            landed: r.maneuver.is_some_and(|m| m.landing.is_some()),
            landing_speed_mps: r.maneuver.and_then(|m| m.landing).map(|l| l.speed_mps),
            platoon_lane_speed_mps: r
                .maneuver
                .and_then(|m| m.landing)
                .and_then(|l| l.platoon_lane_speed_mps),
            follower_drac_max_mps2: r
                .maneuver
                .filter(|m| m.landing.is_some())
                .map(|m| m.follower_drac_max),
            near_collisions: r.maneuver.map(|m| m.near_collisions),
            duration_s: r.maneuver.map(|m| m.duration_s()),
            traffic_time_loss_s: r.maneuver.map(|m| m.traffic_time_loss_s),
            shield_substitutions: r.maneuver.map(|m| m.shield_substitutions),
            lane_changes_refused: r.maneuver.map(|m| m.lane_changes_refused),
            env: r.origin.as_ref().map(|o| o.env),
            event: r.origin.as_ref().map(|o| o.event),
            joiner: r.origin.as_ref().map(|o| o.joiner.clone()),
            ended_at_s: r.origin.as_ref().map(|o| o.ended_at_s),
        }),
        Path::new("events.csv"),
    )
}

/// SUMO's collisions, one row each; the header alone when there was none (a reader
/// tells "no collision" from "not written").
pub fn collisions_csv(records: &[CollisionRecord]) -> Result<String, ReportError> {
    let name = Path::new("collisions.csv");
    if records.is_empty() {
        // The header is the rows' field names: written from a blank row, its data line
        // dropped.
        let blank = CollisionRecord {
            load: LoadPair::new(0, 0),
            env: 0,
            placed: PlacedCollision {
                collision: LoggedCollision {
                    time_s: 0.0,
                    collider: String::new(),
                    victim: String::new(),
                    collider_speed: 0.0,
                    victim_speed: 0.0,
                    lane: String::new(),
                    pos: 0.0,
                },
                place: CollisionPlace::default(),
            },
        };
        let text = to_csv(std::iter::once(CollisionRow::from(&blank)), name)?;
        let header = text.lines().next().unwrap_or_default();
        return Ok(format!("{header}\n"));
    }
    to_csv(records.iter().map(CollisionRow::from), name)
}

pub(super) fn to_csv<T: Serialize>(
    rows: impl Iterator<Item = T>,
    name: &Path,
) -> Result<String, ReportError> {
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
    table.push_str(&maneuver_markdown(summaries));
    table.push_str(&ssm_markdown(summaries));
    table.push_str(&floor_markdown(summaries));
    table
}

/// How often the world's floor took a mixed-lane CAV over, one row per load pair, or
/// nothing when it was off.
fn floor_markdown(summaries: &[LoadSummary]) -> String {
    if summaries.iter().all(|s| s.world.floor_takeovers.is_none()) {
        return String::new();
    }
    let mut table = String::from(
        "\n| load (mixed, platoon) veh/h | mixed-lane CAVs the floor took over from SUMO's ACC |\n|---|---:|\n",
    );
    for s in summaries {
        if let Some(n) = s.world.floor_takeovers {
            table.push_str(&format!("| {} | {n} |\n", s.load));
        }
    }
    table
}

/// SUMO's SSM device's figures, one row per load pair, or nothing when it did not run.
fn ssm_markdown(summaries: &[LoadSummary]) -> String {
    if summaries.iter().all(|s| s.world.ssm.is_none()) {
        return String::new();
    }
    let mut table = format!(
        "\n| load (mixed, platoon) veh/h | joiners' conflicts in SUMO's SSM, during the event | within {} s after it | smallest TTC, s | largest DRAC, m/s² |\n\
         |---|---:|---:|---:|---:|\n",
        join_env::AFTERMATH_S
    );
    for s in summaries {
        let Some(c) = s.world.ssm else { continue };
        table.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} |\n",
            s.load,
            c.joiner,
            c.after,
            number(c.min_ttc_s, 2),
            c.max_drac_mps2,
        ));
    }
    table
}

fn number(value: Option<f64>, decimals: usize) -> String {
    value.map_or_else(|| "-".to_string(), |v| format!("{v:.decimals$}"))
}

/// The whole maneuvers, one row per load pair: completed joins next to the paper's
/// lane-change successes, collisions near the maneuver by our count and by SUMO's
/// collision output, landing speeds, the follower's DRAC, time to platooning, the
/// shield's substitutions.
fn maneuver_markdown(summaries: &[LoadSummary]) -> String {
    let mut table = String::from(
        "\n| load (mixed, platoon) veh/h | completed joins | lane change (paper) | joiner collisions (ours / SUMO) | near the maneuver (ours / SUMO) | joiner collisions after the event (SUMO) | all SUMO collisions | landing speed median (p5), m/s | below the platoon lane's speed, median m/s | follower DRAC max (p95), m/s² | selection to platooning, median s | traffic time loss within R, median veh·s | shield substitutions (lane changes) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in summaries {
        let m = &s.maneuver;
        table.push_str(&format!(
            "| {} | {} | {} | {} / {} | {} / {} | {} | {} | {} ({}) | {} | {} ({}) | {} | {} | {} ({}) |\n",
            s.load,
            percent(s.rate(OutcomeKind::Success)),
            percent(s.lane_change_rate()),
            s.counts.collision,
            s.world.sumo_joiner_collisions,
            m.near_collisions,
            s.world.sumo_near_collisions,
            s.world.sumo_after_collisions,
            s.world.sumo_collisions,
            number(m.landing_speed_mps.median, 1),
            number(m.landing_speed_mps.p5, 1),
            number(m.landing_speed_deficit_mps.median, 1),
            number(m.follower_drac_max.max, 2),
            number(m.follower_drac_max.p95, 2),
            number(m.time_to_platoon_s.median, 1),
            number(m.traffic_time_loss_s.median, 0),
            m.shield_substitutions,
            m.lane_changes_refused,
        ));
    }
    table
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
        "| load (mixed, platoon) veh/h | events | completed joins [95 % CI] | lane change (paper) | failure | collision [95 % CI] | abandoned | near the maneuver (ours / SUMO) | landing speed median (p5), m/s | follower DRAC max, m/s² | other collisions |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut total = OutcomeCounts::default();
    let (mut others, mut landed, mut near, mut sumo_near) = (0, 0, 0, 0);
    let mut drac_max: Option<f64> = None;
    for s in summaries {
        let n = s.counts.finished();
        let m = &s.maneuver;
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} / {} | {} ({}) | {} | {} |\n",
            s.load,
            n,
            percent_with_interval(s.counts.success, n),
            percent(s.lane_change_rate()),
            percent(s.rate(OutcomeKind::Failure)),
            percent_with_interval(s.counts.collision, n),
            percent(s.rate(OutcomeKind::Abandoned)),
            m.near_collisions,
            s.world.sumo_near_collisions,
            number(m.landing_speed_mps.median, 1),
            number(m.landing_speed_mps.p5, 1),
            number(m.follower_drac_max.max, 2),
            s.world.other_collisions,
        ));
        total.add_counts(&s.counts);
        others += s.world.other_collisions;
        landed += m.landed;
        near += m.near_collisions;
        sumo_near += s.world.sumo_near_collisions;
        drac_max = match (drac_max, m.follower_drac_max.max) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }
    let n = total.finished();
    table.push_str(&format!(
        "| all | {} | {} | {} | {} | {} | {} | {} / {} | | {} | {} |\n",
        n,
        percent_with_interval(total.success, n),
        percent((n > 0).then(|| landed as f64 / n as f64)),
        percent(total.rate(OutcomeKind::Failure)),
        percent_with_interval(total.collision, n),
        percent(total.rate(OutcomeKind::Abandoned)),
        near,
        sumo_near,
        number(drac_max, 2),
        others,
    ));
    table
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
            .x_label_formatter(&|x| crate::report::figure::category_label(&labels, *x))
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
            crate::report::figure::legend_entry(
                &legend_area,
                row,
                crate::report::figure::LegendMark::Box,
                colour,
                kind.name(),
            )?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}
