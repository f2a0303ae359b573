//! `train generalise`: how far a policy carries. A grid of scenarios (one or two axes,
//! each a scenario field and its values, on top of a base scenario) times the policies;
//! every cell is one `train eval` folder, and this module reads them back into one table
//! (CSV, JSON, markdown) and a heat map of completed joins per policy (SVG and PNG).
//!
//! A cell's numbers are over all its load pairs: completed joins (the whole maneuver's
//! success) with a Wilson 95 % interval, the lowest pair's completed share, the joiner's
//! collisions as the environment counted them and as SUMO's collision output recorded
//! them, and every collision in SUMO's record.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sim_bridge::scenario::{LoadPair, ScenarioConfig};

use crate::report::figure;
use crate::report::output::OutputDir;
use crate::report::{wilson, OutcomeCounts, ReportError};

/// One axis of the grid: a scenario field (dotted, as a scenario file nests it) and the
/// values it takes.
#[derive(Debug, Clone, PartialEq)]
pub struct GridAxis {
    /// `mixed_cav_share`, `hdv.car_following`, ...
    pub key: String,
    /// Its values, as TOML values.
    pub values: Vec<toml::Value>,
}

impl GridAxis {
    /// A value as a cell's name shows it (strings without their quotes).
    pub fn label(value: &toml::Value) -> String {
        match value {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        }
    }
}

/// Parses `KEY=V1,V2,...`: each value a TOML value (`0.25`, `true`, `"krauss"`), a bare
/// word a string (`krauss`).
pub fn parse_axis(text: &str) -> Result<GridAxis, String> {
    let (key, values) = text
        .split_once('=')
        .ok_or_else(|| format!("grid axis {text:?} is not KEY=V1,V2,..."))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("grid axis {text:?} has no key"));
    }
    let values: Vec<toml::Value> = values
        .split(',')
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .map(|v| {
            toml::from_str::<toml::Table>(&format!("v = {v}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(v.to_owned()))
        })
        .collect();
    if values.is_empty() {
        return Err(format!("grid axis {key} has no values"));
    }
    Ok(GridAxis {
        key: key.to_owned(),
        values,
    })
}

/// One cell of the grid: its scenario, and its place on each axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// The folder name: `key=value` per axis, joined by `_`.
    pub name: String,
    /// The value of each axis, as labels.
    pub coordinates: Vec<String>,
    /// The scenario.
    pub scenario: ScenarioConfig,
}

/// Every cell of the grid over `base`, the first axis major; each scenario checked.
pub fn cells(base: &ScenarioConfig, axes: &[GridAxis]) -> Result<Vec<Cell>, String> {
    let mut cells = vec![Cell {
        name: String::new(),
        coordinates: Vec::new(),
        scenario: base.clone(),
    }];
    for axis in axes {
        let mut next = Vec::new();
        for cell in &cells {
            for value in &axis.values {
                let label = GridAxis::label(value);
                let part = format!("{}={label}", axis.key);
                let scenario = cell
                    .scenario
                    .with_value(&axis.key, value.clone(), &part)
                    .map_err(|e| e.to_string())?;
                let name = if cell.name.is_empty() {
                    part
                } else {
                    format!("{}_{part}", cell.name)
                };
                let mut coordinates = cell.coordinates.clone();
                coordinates.push(label);
                next.push(Cell {
                    name,
                    coordinates,
                    scenario,
                });
            }
        }
        cells = next;
    }
    Ok(cells)
}

/// One policy in one cell, over all its load pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellResult {
    /// The policy's label.
    pub policy: String,
    /// The cell's name.
    pub cell: String,
    /// Its value on each axis.
    pub coordinates: Vec<String>,
    /// Finished events.
    pub events: u64,
    /// Completed joins (the whole maneuver).
    pub completed: u64,
    /// Completed share with its Wilson 95 % interval.
    pub completed_rate: f64,
    /// Lower end of the interval.
    pub completed_lo: f64,
    /// Upper end.
    pub completed_hi: f64,
    /// The lowest load pair's completed share, and which pair.
    pub lowest_pair_rate: f64,
    /// That pair.
    pub lowest_pair: Option<LoadPair>,
    /// Joiner collisions as the environment counted them.
    pub joiner_collisions: u64,
    /// Joiner collisions in SUMO's collision output.
    pub sumo_joiner_collisions: u64,
    /// Every collision in SUMO's collision output (any vehicles).
    pub sumo_collisions: u64,
    /// Events abandoned under a veto shield.
    pub abandoned: u64,
}

#[derive(Deserialize)]
struct SummaryFile {
    loads: Vec<LoadEntry>,
}

#[derive(Deserialize)]
struct LoadEntry {
    load: LoadPair,
    counts: OutcomeCounts,
    #[serde(default)]
    world: WorldEntry,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct WorldEntry {
    sumo_joiner_collisions: u64,
    sumo_collisions: u64,
}

impl CellResult {
    /// Reads one cell's `train eval` folder.
    pub fn read(dir: &Path, policy: &str, cell: &Cell) -> Result<CellResult, ReportError> {
        let file: SummaryFile = crate::report::compare::read_summary(dir)?;
        let mut total = OutcomeCounts::default();
        let mut lowest: Option<(f64, LoadPair)> = None;
        let (mut sumo_joiner, mut sumo_all) = (0, 0);
        for entry in &file.loads {
            total.add_counts(&entry.counts);
            sumo_joiner += entry.world.sumo_joiner_collisions;
            sumo_all += entry.world.sumo_collisions;
            let n = entry.counts.finished();
            if n > 0 {
                let rate = entry.counts.success as f64 / n as f64;
                if lowest.is_none_or(|(r, _)| rate < r) {
                    lowest = Some((rate, entry.load));
                }
            }
        }
        let n = total.finished();
        let (lo, hi) = wilson(total.success, n, 1.96).unwrap_or((0.0, 1.0));
        Ok(CellResult {
            policy: policy.to_owned(),
            cell: cell.name.clone(),
            coordinates: cell.coordinates.clone(),
            events: n,
            completed: total.success,
            completed_rate: if n > 0 {
                total.success as f64 / n as f64
            } else {
                0.0
            },
            completed_lo: lo,
            completed_hi: hi,
            lowest_pair_rate: lowest.map_or(0.0, |(r, _)| r),
            lowest_pair: lowest.map(|(_, l)| l),
            joiner_collisions: total.collision,
            sumo_joiner_collisions: sumo_joiner,
            sumo_collisions: sumo_all,
            abandoned: total.abandoned,
        })
    }
}

/// The table: a row per policy and cell.
pub fn markdown(axes: &[GridAxis], results: &[CellResult]) -> String {
    let mut table = String::from("| policy |");
    for axis in axes {
        table.push_str(&format!(" {} |", axis.key));
    }
    table.push_str(
        " events | completed joins | lowest pair | joiner collisions (ours / SUMO) | all SUMO collisions |\n|---|",
    );
    table.push_str(&"---|".repeat(axes.len()));
    table.push_str("---:|---:|---:|---:|---:|\n");
    for r in results {
        table.push_str(&format!("| {} |", r.policy));
        for c in &r.coordinates {
            table.push_str(&format!(" {c} |"));
        }
        table.push_str(&format!(
            " {} | {:.1} % [{:.1}, {:.1}] | {:.1} % {} | {} / {} | {} |\n",
            r.events,
            100.0 * r.completed_rate,
            100.0 * r.completed_lo,
            100.0 * r.completed_hi,
            100.0 * r.lowest_pair_rate,
            r.lowest_pair.map(|l| l.to_string()).unwrap_or_default(),
            r.joiner_collisions,
            r.sumo_joiner_collisions,
            r.sumo_collisions
        ));
    }
    table
}

/// The heat map: a panel per policy, the first axis down, the second across (one column
/// with one axis); each cell's colour and number its completed share, with its joiner
/// collisions when there are any.
pub fn heat_map_svg(
    axes: &[GridAxis],
    policies: &[String],
    results: &[CellResult],
    title: &str,
) -> Result<String, String> {
    use plotters::prelude::*;
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let rows: Vec<String> = axes
        .first()
        .map(|a| a.values.iter().map(GridAxis::label).collect())
        .unwrap_or_default();
    let columns: Vec<String> = axes
        .get(1)
        .map(|a| a.values.iter().map(GridAxis::label).collect())
        .unwrap_or_else(|| vec![String::new()]);
    const CELL_W: i32 = 90;
    const CELL_H: i32 = 44;
    const LEFT: i32 = 110;
    const TOP: i32 = 70;
    // Panels three to a row, so six policies still read.
    const PER_ROW: usize = 3;
    let panel_w = LEFT + CELL_W * columns.len() as i32 + 30;
    let panel_h = TOP + CELL_H * rows.len() as i32;
    let panel_rows = policies.len().div_ceil(PER_ROW).max(1) as i32;
    // Wide enough for the title too (about 8 px a character at 16 px).
    let title_w = 8 * title.chars().count() as i32 + 20;
    let width = (panel_w * policies.len().clamp(1, PER_ROW) as i32)
        .max(360)
        .max(title_w) as u32;
    let height = (20 + panel_h * panel_rows + 50) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let centred = |size| {
            ("sans-serif", size)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center))
        };
        root.draw(&Text::new(
            title.to_owned(),
            (width as i32 / 2, 14),
            centred(16),
        ))
        .map_err(|e| e.to_string())?;
        // Red at 80 % and below, green at 100 %.
        let colour = |rate: f64| {
            let t = ((rate - 0.8) / 0.2).clamp(0.0, 1.0);
            RGBColor(
                (215.0 - 170.0 * t) as u8,
                (60.0 + 115.0 * t) as u8,
                (50.0 + 40.0 * t) as u8,
            )
        };
        for (p, policy) in policies.iter().enumerate() {
            let x0 = (p % PER_ROW) as i32 * panel_w + LEFT;
            let y0 = 20 + (p / PER_ROW) as i32 * panel_h;
            root.draw(&Text::new(
                policy.clone(),
                (x0 + CELL_W * columns.len() as i32 / 2, y0 + 18),
                centred(14),
            ))
            .map_err(|e| e.to_string())?;
            for (c, column) in columns.iter().enumerate() {
                root.draw(&Text::new(
                    column.clone(),
                    (x0 + CELL_W * c as i32 + CELL_W / 2, y0 + TOP - 32),
                    centred(12),
                ))
                .map_err(|e| e.to_string())?;
            }
            for (r, row) in rows.iter().enumerate() {
                let y = y0 + TOP - 20 + CELL_H * r as i32;
                root.draw(&Text::new(
                    row.clone(),
                    (x0 - 50, y + CELL_H / 2),
                    centred(12),
                ))
                .map_err(|e| e.to_string())?;
                for (c, column) in columns.iter().enumerate() {
                    let found = results.iter().find(|res| {
                        res.policy == *policy
                            && res.coordinates.first() == Some(row)
                            && (axes.len() < 2 || res.coordinates.get(1) == Some(column))
                    });
                    let x = x0 + CELL_W * c as i32;
                    let Some(res) = found else { continue };
                    root.draw(&Rectangle::new(
                        [(x + 1, y + 1), (x + CELL_W - 1, y + CELL_H - 1)],
                        colour(res.completed_rate).filled(),
                    ))
                    .map_err(|e| e.to_string())?;
                    let collisions = res.joiner_collisions.max(res.sumo_joiner_collisions);
                    let text = if collisions > 0 {
                        format!("{:.1} % · {collisions} coll.", 100.0 * res.completed_rate)
                    } else {
                        format!("{:.1} %", 100.0 * res.completed_rate)
                    };
                    root.draw(&Text::new(
                        text,
                        (x + CELL_W / 2, y + CELL_H / 2),
                        centred(12).color(&WHITE),
                    ))
                    .map_err(|e| e.to_string())?;
                }
            }
        }
        let axes_text = match axes {
            [a] => format!("rows: {}", a.key),
            [a, b, ..] => format!("rows: {}, columns: {}", a.key, b.key),
            [] => String::new(),
        };
        root.draw(&Text::new(
            format!("completed joins over all load pairs; {axes_text}"),
            (width as i32 / 2, height as i32 - 20),
            centred(12),
        ))
        .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The files [`write_report`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct GeneraliseOutputs {
    /// `generalisation.md`.
    pub markdown: PathBuf,
    /// `generalisation.csv`.
    pub csv: PathBuf,
    /// `generalisation.json`.
    pub json: PathBuf,
    /// `generalisation.svg`.
    pub svg: PathBuf,
    /// `generalisation.png`.
    pub png: PathBuf,
}

/// Writes the table (markdown, CSV, JSON) and the heat map into `dir/report`.
pub fn write_report(
    dir: &Path,
    axes: &[GridAxis],
    policies: &[String],
    results: &[CellResult],
    title: &str,
) -> Result<GeneraliseOutputs, ReportError> {
    let out = OutputDir::prepare(&dir.join("report"))?;
    let markdown = markdown(axes, results);
    let json = serde_json::to_vec_pretty(results)?;
    let mut csv = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["policy".to_owned(), "cell".to_owned()];
    header.extend(axes.iter().map(|a| a.key.clone()));
    header.extend(
        [
            "events",
            "completed",
            "completed_rate",
            "completed_lo",
            "completed_hi",
            "lowest_pair_rate",
            "lowest_pair",
            "joiner_collisions",
            "sumo_joiner_collisions",
            "sumo_collisions",
            "abandoned",
        ]
        .map(String::from),
    );
    let csv_error = |source: csv::Error| ReportError::Csv {
        path: out.file("generalisation.csv"),
        source,
    };
    csv.write_record(&header).map_err(csv_error)?;
    for r in results {
        let mut row = vec![r.policy.clone(), r.cell.clone()];
        row.extend(r.coordinates.iter().cloned());
        row.extend([
            r.events.to_string(),
            r.completed.to_string(),
            format!("{:.4}", r.completed_rate),
            format!("{:.4}", r.completed_lo),
            format!("{:.4}", r.completed_hi),
            format!("{:.4}", r.lowest_pair_rate),
            r.lowest_pair.map(|l| l.to_string()).unwrap_or_default(),
            r.joiner_collisions.to_string(),
            r.sumo_joiner_collisions.to_string(),
            r.sumo_collisions.to_string(),
            r.abandoned.to_string(),
        ]);
        csv.write_record(&row).map_err(csv_error)?;
    }
    let csv = csv
        .into_inner()
        .map_err(|e| csv_error(e.into_error().into()))?;
    let plot_error = |name: &str| {
        let path = out.file(name);
        move |message| ReportError::Plot { path, message }
    };
    let svg =
        heat_map_svg(axes, policies, results, title).map_err(plot_error("generalisation.svg"))?;
    let png = figure::svg_to_png(&svg).map_err(plot_error("generalisation.png"))?;
    out.write_set(&[
        ("generalisation.md", markdown.as_bytes()),
        ("generalisation.csv", &csv),
        ("generalisation.json", &json),
        ("generalisation.svg", svg.as_bytes()),
        ("generalisation.png", &png),
    ])?;
    Ok(GeneraliseOutputs {
        markdown: out.file("generalisation.md"),
        csv: out.file("generalisation.csv"),
        json: out.file("generalisation.json"),
        svg: out.file("generalisation.svg"),
        png: out.file("generalisation.png"),
    })
}
