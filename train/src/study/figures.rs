//! The study report's figures, each an SVG document and its PNG (`crate::report::figure`):
//! the learning curves (mean and range over seeds), completed/failed/collided joins per
//! load pair with and without the penalty, and box plots per load pair of decision steps,
//! join distance and landing speed (1.5 x IQR whiskers, no outlier marks, as the paper's).
//!
//! Curves of one variant are aligned by their row: every run logs at the same decision
//! steps (the learn config's `log_every`), so row `i` of every seed is the same moment;
//! a row is shown only where every seed has the value.

use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;
use sim_bridge::scenario::LoadPair;

use super::report::{StudyData, VariantInfo};
use crate::report::figure::{
    category_label, legend_entry, svg_to_png, LegendMark, SERIES_COLOURS as PALETTE,
};
use crate::report::{OutcomeKind, ReportError};

/// A drawn figure.
pub struct Figure {
    /// Its file stem.
    pub name: String,
    /// The SVG document.
    pub svg: String,
    /// Its PNG.
    pub png: Vec<u8>,
}

/// One point of a training curve over seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveBand {
    /// The variant.
    pub variant: String,
    /// The metric (`success_rate`, ...).
    pub metric: &'static str,
    /// Decision steps.
    pub decision_steps: u64,
    /// Seeds with a value here.
    pub seeds: usize,
    /// Their mean.
    pub mean: f64,
    /// Their least.
    pub min: f64,
    /// Their greatest.
    pub max: f64,
}

/// The curves the paper draws (its learning metrics and its reward figure), with their
/// axis labels.
const CURVES: [(&str, &str); 6] = [
    ("success_rate", "success rate"),
    ("failure_rate", "failure rate"),
    ("collision_rate", "collision rate"),
    ("decision_steps_per_event", "decision steps per event"),
    ("events_per_episode", "events per episode"),
    ("episode_reward", "episode reward (unscaled)"),
];

fn metric(row: &crate::learn::metrics::MetricsRow, name: &str) -> Option<f64> {
    match name {
        "success_rate" => row.success_rate,
        "failure_rate" => row.failure_rate,
        "collision_rate" => row.collision_rate,
        "decision_steps_per_event" => row.decision_steps_per_event,
        "events_per_episode" => row.events_per_episode,
        "episode_reward" => row.episode_reward,
        _ => None,
    }
}

/// Every variant's curves, mean and range over its seeds (module docs: rows aligned).
pub fn curve_bands(data: &StudyData) -> Vec<CurveBand> {
    let mut bands = Vec::new();
    for v in &data.variants {
        let runs: Vec<_> = data
            .trials
            .iter()
            .filter(|t| t.variant == v.name && !t.curve.is_empty())
            .map(|t| &t.curve)
            .collect();
        let Some(rows) = runs.iter().map(|c| c.len()).min() else {
            continue;
        };
        for (name, _) in CURVES {
            for i in 0..rows {
                let values: Option<Vec<f64>> = runs.iter().map(|c| metric(&c[i], name)).collect();
                let Some(values) = values.filter(|v| !v.is_empty()) else {
                    continue;
                };
                bands.push(CurveBand {
                    variant: v.name.clone(),
                    metric: name,
                    decision_steps: runs[0][i].decision_steps,
                    seeds: values.len(),
                    mean: values.iter().sum::<f64>() / values.len() as f64,
                    min: values.iter().copied().fold(f64::INFINITY, f64::min),
                    max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                });
            }
        }
    }
    bands
}

/// A variant's colour: one per learner and training shield, so a variant and its twin
/// without the TTC penalty share it (the twin is drawn dashed).
fn colour(data: &StudyData, variant: &str) -> RGBColor {
    let family = |v: &VariantInfo| (v.algo.clone(), v.training_shield.clone());
    let mut families: Vec<(String, String)> = Vec::new();
    for v in &data.variants {
        if !families.contains(&family(v)) {
            families.push(family(v));
        }
    }
    let i = data
        .variant(variant)
        .and_then(|v| families.iter().position(|f| *f == family(v)))
        .unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Draws every figure there is data for; `dir` names the files in errors.
pub fn render_all(
    data: &StudyData,
    curves: &[CurveBand],
    dir: &Path,
) -> Result<Vec<Figure>, ReportError> {
    let mut drawn = Vec::new();
    let mut add = |name: &str, svg: Result<Option<String>, String>| {
        let path = dir.join(format!("{name}.svg"));
        let plot = |message| ReportError::Plot {
            path: path.clone(),
            message,
        };
        if let Some(svg) = svg.map_err(plot)? {
            let png = svg_to_png(&svg).map_err(plot)?;
            drawn.push(Figure {
                name: name.into(),
                svg,
                png,
            });
        }
        Ok::<(), ReportError>(())
    };
    add("learning-curves", learning_curves_svg(data, curves))?;
    add("robustness", robustness_svg(data, "unshielded"))?;
    let successes = |e: &&super::report::EventRow| e.outcome == OutcomeKind::Success.name();
    add(
        "decision-steps",
        box_plot_svg(
            data,
            "unshielded",
            "decision steps per completed join",
            &|e| successes(&e).then_some(f64::from(e.decision_steps)),
        ),
    )?;
    add(
        "join-distance",
        box_plot_svg(
            data,
            "unshielded",
            "join distance, m (completed joins)",
            &|e| e.join_distance_m.filter(|_| successes(&e)),
        ),
    )?;
    add(
        "landing-speed",
        box_plot_svg(
            data,
            "unshielded",
            "landing speed, m/s (completed joins)",
            &|e| e.landing_speed_mps.filter(|_| successes(&e)),
        ),
    )?;
    Ok(drawn)
}

/// Load pairs as the axes show them, `M/P` (the full form does not fit 16 to a row).
fn short_labels(loads: &[LoadPair]) -> Vec<String> {
    loads
        .iter()
        .map(|l| format!("{}/{}", l.mixed_veh_per_h, l.platoon_veh_per_h))
        .collect()
}

/// The variants with the penalty (the paper's learning-curve and box-plot figures).
fn with_penalty(data: &StudyData) -> Vec<&VariantInfo> {
    data.variants.iter().filter(|v| v.ttc_penalty).collect()
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn legend(data: &StudyData, area: &Area<'_>, variants: &[&VariantInfo]) -> Result<(), String> {
    for (row, v) in variants.iter().enumerate() {
        let mark = if v.ttc_penalty {
            LegendMark::Line
        } else {
            LegendMark::DashedLine
        };
        legend_entry(area, row, mark, colour(data, &v.name), &v.name)?;
    }
    Ok(())
}

fn learning_curves_svg(data: &StudyData, curves: &[CurveBand]) -> Result<Option<String>, String> {
    let variants = with_penalty(data);
    if curves.is_empty() || variants.is_empty() {
        return Ok(None);
    }
    let x_max = curves.iter().map(|c| c.decision_steps).max().unwrap_or(1) as f64;
    let mut svg = String::new();
    {
        const LEGEND: u32 = 150;
        let root = SVGBackend::with_string(&mut svg, (1100, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(
                "Training curves: mean over seeds (line) and their range (band)",
                ("sans-serif", 18),
            )
            .map_err(err)?;
        let (plots, legend_area) = root.split_horizontally(1100 - LEGEND);
        let panels = plots.split_evenly((3, 2));
        for (panel, (name, label)) in panels.iter().zip(CURVES) {
            let of = |v: &str| {
                curves
                    .iter()
                    .filter(move |c| c.metric == name && c.variant == v)
                    .collect::<Vec<_>>()
            };
            let y_max = curves
                .iter()
                .filter(|c| c.metric == name)
                .map(|c| c.max)
                .fold(0.0, f64::max);
            let y_max = if name.ends_with("_rate") {
                1.0
            } else {
                y_max * 1.05 + 1e-9
            };
            // Rewards are mostly negative.
            let y_min = curves
                .iter()
                .filter(|c| c.metric == name)
                .map(|c| c.min)
                .fold(0.0, f64::min)
                * 1.05;
            let mut chart = ChartBuilder::on(panel)
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(0f64..x_max, y_min..y_max)
                .map_err(err)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_desc("decision steps")
                .y_desc(label)
                .x_label_formatter(&|x| format!("{:.0}k", x / 1000.0))
                .y_label_formatter(&|y| {
                    if y.abs() >= 1000.0 {
                        format!("{:.0}k", y / 1000.0)
                    } else {
                        format!("{y:.1}")
                    }
                })
                .draw()
                .map_err(err)?;
            for v in &variants {
                let points = of(&v.name);
                if points.is_empty() {
                    continue;
                }
                let c = colour(data, &v.name);
                let band: Vec<(f64, f64)> = points
                    .iter()
                    .map(|p| (p.decision_steps as f64, p.max))
                    .chain(
                        points
                            .iter()
                            .rev()
                            .map(|p| (p.decision_steps as f64, p.min)),
                    )
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))
                    .map_err(err)?;
                chart
                    .draw_series(LineSeries::new(
                        points.iter().map(|p| (p.decision_steps as f64, p.mean)),
                        c.stroke_width(2),
                    ))
                    .map_err(err)?;
            }
        }
        legend(data, &legend_area, &variants)?;
        root.present().map_err(err)?;
    }
    Ok(Some(svg))
}

fn robustness_svg(data: &StudyData, condition: &str) -> Result<Option<String>, String> {
    let loads = data.loads(condition);
    let variants: Vec<&VariantInfo> = data
        .conditions
        .iter()
        .find(|c| c.0 == condition)
        .map(|c| c.1.iter().filter_map(|v| data.variant(v)).collect())
        .unwrap_or_default();
    if loads.is_empty() || variants.is_empty() {
        return Ok(None);
    }
    let labels = short_labels(&loads);
    let mut svg = String::new();
    {
        const LEGEND: u32 = 170;
        let width = 1200;
        let root = SVGBackend::with_string(&mut svg, (width, 1000)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(
                &format!("Per load pair, {condition}, mean over seeds (dashed: trained without the TTC penalty)"),
                ("sans-serif", 18),
            )
            .map_err(err)?;
        let (plots, legend_area) = root.split_horizontally(width - LEGEND);
        let panels = plots.split_evenly((3, 1));
        let kinds = [
            (OutcomeKind::Success, "completed joins"),
            (OutcomeKind::Failure, "failed joins"),
            (OutcomeKind::Collision, "joiner collisions"),
        ];
        for (panel, (kind, label)) in panels.iter().zip(kinds) {
            let rates = |v: &str| -> Vec<(f64, f64)> {
                loads
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &l)| {
                        data.mean_rate(v, condition, l, kind).map(|r| (i as f64, r))
                    })
                    .collect()
            };
            let top = variants
                .iter()
                .flat_map(|v| rates(&v.name))
                .map(|p| p.1)
                .fold(0.0, f64::max);
            let (lo, hi) = if kind == OutcomeKind::Success {
                let low = variants
                    .iter()
                    .flat_map(|v| rates(&v.name))
                    .map(|p| p.1)
                    .fold(1.0, f64::min);
                ((low - 0.02).max(0.0), 1.0)
            } else {
                (0.0, (top * 1.1).max(0.01))
            };
            let mut chart = ChartBuilder::on(panel)
                .margin(8)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(-0.5f64..loads.len() as f64 - 0.5, lo..hi)
                .map_err(err)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_labels(loads.len())
                .x_label_formatter(&|x| category_label(&labels, *x))
                .y_label_formatter(&|y| format!("{:.1} %", 100.0 * y))
                .x_desc("load, mixed/platoon lane, veh/h")
                .y_desc(label)
                .draw()
                .map_err(err)?;
            for v in &variants {
                let c = colour(data, &v.name);
                let points = rates(&v.name);
                if v.ttc_penalty {
                    chart
                        .draw_series(LineSeries::new(points, c.stroke_width(2)))
                        .map_err(err)?;
                } else {
                    chart
                        .draw_series(DashedLineSeries::new(points, 6, 4, c.stroke_width(2)))
                        .map_err(err)?;
                }
            }
        }
        legend(data, &legend_area, &variants)?;
        root.present().map_err(err)?;
    }
    Ok(Some(svg))
}

/// Quartiles and 1.5 x IQR whiskers of `values` (sorted in place): (low whisker, q1,
/// median, q3, high whisker), numpy's linear percentiles.
pub fn box_stats(values: &mut [f64]) -> Option<[f64; 5]> {
    values.sort_by(f64::total_cmp);
    let q = |p| super::stats::percentile(values, p);
    let (q1, median, q3) = (q(0.25)?, q(0.5)?, q(0.75)?);
    let reach = 1.5 * (q3 - q1);
    let low = values
        .iter()
        .copied()
        .find(|&v| v >= q1 - reach)
        .unwrap_or(q1);
    let high = values
        .iter()
        .rev()
        .copied()
        .find(|&v| v <= q3 + reach)
        .unwrap_or(q3);
    Some([low, q1, median, q3, high])
}

type Pick<'a> = dyn Fn(&super::report::EventRow) -> Option<f64> + 'a;

fn box_plot_svg(
    data: &StudyData,
    condition: &str,
    label: &str,
    pick: &Pick<'_>,
) -> Result<Option<String>, String> {
    let loads = data.loads(condition);
    let variants: Vec<&VariantInfo> = with_penalty(data)
        .into_iter()
        .filter(|v| data.evaluated(&v.name, condition).next().is_some())
        .collect();
    if loads.is_empty() || variants.is_empty() {
        return Ok(None);
    }
    let mut boxes = Vec::new();
    for (i, &load) in loads.iter().enumerate() {
        for (k, v) in variants.iter().enumerate() {
            let mut values: Vec<f64> = data
                .events(&v.name, condition)
                .filter(|e| e.load() == load)
                .filter_map(pick)
                .collect();
            if let Some(stats) = box_stats(&mut values) {
                boxes.push((i, k, v.name.as_str(), stats));
            }
        }
    }
    if boxes.is_empty() {
        return Ok(None);
    }
    let y_max = boxes.iter().map(|b| b.3[4]).fold(0.0, f64::max) * 1.05 + 1e-9;
    let y_min = boxes
        .iter()
        .map(|b| b.3[0])
        .fold(f64::INFINITY, f64::min)
        .min(0.0);
    let labels = short_labels(&loads);
    let width = 1200;
    let slot = 0.8 / variants.len() as f64;
    let mut svg = String::new();
    {
        const LEGEND: u32 = 150;
        let root = SVGBackend::with_string(&mut svg, (width, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (plot, legend_area) = root.split_horizontally(width - LEGEND);
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                format!("{label}, {condition}, all seeds (whiskers 1.5 x IQR)"),
                ("sans-serif", 17),
            )
            .margin(10)
            .x_label_area_size(55)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.5f64..loads.len() as f64 - 0.5, y_min..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(WHITE)
            .x_labels(loads.len())
            .x_label_formatter(&|x| category_label(&labels, *x))
            .x_desc("load, mixed/platoon lane, veh/h")
            .y_desc(label)
            .draw()
            .map_err(err)?;
        for (i, k, name, [low, q1, median, q3, high]) in boxes {
            let c = colour(data, name);
            let centre = i as f64 - 0.4 + slot * (k as f64 + 0.5);
            let half = slot * 0.4;
            chart
                .draw_series([
                    Rectangle::new(
                        [(centre - half, q1), (centre + half, q3)],
                        c.mix(0.35).filled(),
                    ),
                    Rectangle::new(
                        [(centre - half, q1), (centre + half, q3)],
                        c.stroke_width(1),
                    ),
                ])
                .map_err(err)?;
            chart
                .draw_series([
                    PathElement::new(
                        vec![(centre - half, median), (centre + half, median)],
                        c.stroke_width(2),
                    ),
                    PathElement::new(vec![(centre, q3), (centre, high)], c.stroke_width(1)),
                    PathElement::new(vec![(centre, q1), (centre, low)], c.stroke_width(1)),
                ])
                .map_err(err)?;
        }
        legend(data, &legend_area, &variants)?;
        root.present().map_err(err)?;
    }
    Ok(Some(svg))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_statistics_are_quartiles_and_whiskers_within_one_and_a_half_iqr() {
        let mut values: Vec<f64> = (1..=9).map(f64::from).chain([40.0]).collect();
        // Sorted: 1..9, 40; q1 = 3.25, median 5.5, q3 = 7.75; reach 6.75: 40 is beyond.
        let [low, q1, median, q3, high] = box_stats(&mut values).unwrap();
        assert_eq!((q1, median, q3), (3.25, 5.5, 7.75));
        assert_eq!((low, high), (1.0, 9.0));
        assert_eq!(box_stats(&mut []), None);
        assert_eq!(box_stats(&mut [2.0]), Some([2.0; 5]));
    }
}
