//! `train plot RUN_DIR`: the paper's training figures from a run's `metrics.jsonl`, as SVG
//! and PNG (`curves-rates.svg`: success, failure, collision and abandonment over the last 100
//! events; `curves-reward.svg`: the mean episode reward), both against decision steps.

use std::path::Path;

use super::error::LearnError;
use super::metrics::MetricsRow;
use super::run_dir::RunDir;
use crate::report::figure;

/// Picks one curve's value out of a metrics row.
type Pick = fn(&MetricsRow) -> Option<f64>;

/// Draws the figures of the run in `dir` into it; returns the files written.
pub fn plot_run(dir: &Path) -> Result<Vec<std::path::PathBuf>, LearnError> {
    let run = RunDir {
        dir: dir.to_path_buf(),
    };
    let rows = run.read_metrics()?;
    let mut written = Vec::new();
    let rates: [(&str, Pick); 4] = [
        ("success", |r| r.success_rate),
        ("failure", |r| r.failure_rate),
        ("collision", |r| r.collision_rate),
        ("abandonment", |r| r.abandonment_rate),
    ];
    let path = dir.join("curves-rates.svg");
    let svg = lines_svg(
        &rows,
        &rates,
        "outcome rates, last 100 events",
        Some((0.0, 1.0)),
    )
    .map_err(|e| LearnError::io(&path, e))?;
    let png = figure::write_svg_and_png(&path, &svg)?;
    written.extend([path, png]);
    let reward: [(&str, Pick); 1] = [("episode reward", |r| r.episode_reward)];
    let path = dir.join("curves-reward.svg");
    let svg = lines_svg(
        &rows,
        &reward,
        "mean episode reward (unscaled), last 20 episodes",
        None,
    )
    .map_err(|e| LearnError::io(&path, e))?;
    let png = figure::write_svg_and_png(&path, &svg)?;
    written.extend([path, png]);
    Ok(written)
}

fn lines_svg(
    rows: &[MetricsRow],
    series: &[(&str, Pick)],
    title: &str,
    y_range: Option<(f64, f64)>,
) -> Result<String, String> {
    use plotters::prelude::*;
    const COLOURS: [RGBColor; 4] = [
        RGBColor(46, 139, 87),
        RGBColor(230, 159, 0),
        RGBColor(213, 44, 44),
        RGBColor(120, 120, 200),
    ];
    let x_max = rows
        .iter()
        .map(|r| r.decision_steps)
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let (y_min, y_max) = y_range.unwrap_or_else(|| {
        let values: Vec<f64> = rows
            .iter()
            .flat_map(|r| series.iter().filter_map(move |(_, f)| f(r)))
            .collect();
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi.is_finite() && hi > lo {
            (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        } else {
            (-1.0, 1.0)
        }
    });
    let mut svg = String::new();
    {
        const WIDTH: u32 = 820;
        const LEGEND_WIDTH: u32 = 130;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        // The legend gets its own column so it never hides a curve.
        let (plot_area, legend_area) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x_max, y_min..y_max)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("decision steps")
            .x_label_formatter(&|x| steps_label(*x))
            .draw()
            .map_err(|e| e.to_string())?;
        for (row, ((name, pick), colour)) in series.iter().zip(COLOURS).enumerate() {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| pick(r).map(|y| (r.decision_steps as f64, y)))
                .collect();
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            figure::legend_entry(&legend_area, row, figure::LegendMark::Line, colour, name)?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// A decision-step count as an axis label: `0`, `250k`, `1.5M`.
fn steps_label(steps: f64) -> String {
    if steps >= 1e6 {
        format!("{}M", (steps / 1e5).round() / 10.0)
    } else if steps >= 1e3 {
        format!("{}k", (steps / 1e3).round())
    } else {
        format!("{}", steps.round())
    }
}

#[cfg(test)]
mod tests {
    use super::steps_label;

    #[test]
    fn step_labels_are_short() {
        assert_eq!(steps_label(0.0), "0");
        assert_eq!(steps_label(20_000.0), "20k");
        assert_eq!(steps_label(250_000.0), "250k");
        assert_eq!(steps_label(1_000_000.0), "1M");
        assert_eq!(steps_label(1_500_000.0), "1.5M");
    }
}
