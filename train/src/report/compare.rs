//! `train compare EVAL_DIR...`: several `train eval` results side by side, per load pair:
//! one markdown table (success and collision rates with Wilson 95 % intervals) and one
//! figure (success rate bars with their intervals, one colour per evaluation), as SVG and
//! PNG.
//!
//! It reads each folder's `summary.json` and nothing else, so it compares any evaluations
//! that were written, whenever. Load pairs missing from one evaluation are blank in its
//! columns; the rows are the union, sorted.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sim_bridge::scenario::LoadPair;

use crate::report::figure;
use crate::report::output::OutputDir;
use crate::report::{
    percent_with_interval, wilson, OutcomeCounts, RecordedShield, RecordedWorld, ReportError,
};

/// What is read from one evaluation's `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// The policy as `train eval` names it, or the model's name for a `model:` policy.
    pub label: String,
    /// The shield mode it ran with.
    pub shield: String,
    /// The shield's rule set and braking model, where they are not the defaults (`ttc`,
    /// and the set's default model), e.g. `["paper-ttc"]`; empty for summaries that do
    /// not record them.
    pub shield_variant: Vec<String>,
    /// The world's options that are not the evaluation defaults (a release guard of
    /// [`crate::cli::EVALUATION_RELEASE_GUARD_S`], no floor), e.g. `["no release guard"]`.
    pub world_variant: Vec<String>,
    /// Outcome counts per load pair.
    pub loads: Vec<(LoadPair, OutcomeCounts)>,
}

#[derive(Deserialize)]
struct SummaryFile {
    policy: String,
    /// Absent in summaries written before the runtime could be chosen (the environment).
    #[serde(default)]
    runtime: Option<String>,
    #[serde(default)]
    model: Option<ModelName>,
    #[serde(flatten)]
    world: RecordedWorld,
    loads: Vec<LoadCounts>,
}

#[derive(Deserialize)]
struct ModelName {
    name: String,
}

#[derive(Deserialize)]
struct LoadCounts {
    load: LoadPair,
    counts: OutcomeCounts,
}

/// Reads what a report needs of the `train eval` summary in `dir` (`summary.json`).
pub(crate) fn read_summary<T: serde::de::DeserializeOwned>(dir: &Path) -> Result<T, ReportError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| ReportError::Unreadable {
        path,
        message: format!("not a `train eval` summary: {e}"),
    })
}

impl Evaluation {
    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<Evaluation, ReportError> {
        let file: SummaryFile = read_summary(dir)?;
        let name = file.model.map_or(file.policy, |m| m.name);
        Ok(Evaluation {
            label: match file.runtime.as_deref() {
                Some("controller") => format!("{name} via controller"),
                _ => name,
            },
            shield_variant: shield_variant(&file.world.shield),
            world_variant: world_variant(&file.world),
            shield: file.world.shield.mode,
            loads: file.loads.into_iter().map(|l| (l.load, l.counts)).collect(),
        })
    }

    fn counts(&self, load: LoadPair) -> Option<&OutcomeCounts> {
        self.loads.iter().find(|(l, _)| *l == load).map(|(_, c)| c)
    }

    fn total(&self) -> OutcomeCounts {
        let mut total = OutcomeCounts::default();
        for (_, c) in &self.loads {
            total.add_counts(c);
        }
        total
    }

    /// The column heading: label, and the shield unless it is off, with its rule set and
    /// braking model where they are not the defaults, then the world's options that are
    /// not.
    fn heading(&self) -> String {
        let mut parts = Vec::new();
        if self.shield != "off" {
            parts.push(format!("shield {}", self.shield));
            parts.extend(self.shield_variant.iter().cloned());
        }
        parts.extend(self.world_variant.iter().cloned());
        if parts.is_empty() {
            self.label.clone()
        } else {
            format!("{} ({})", self.label, parts.join(", "))
        }
    }
}

/// The shield's settings that are not the defaults, as headings show them: the rule set,
/// and the braking model where it is not the default of that set (a summary that does not
/// record it ran the immediate one).
fn shield_variant(shield: &RecordedShield) -> Vec<String> {
    use controller::shield::{BrakingModel, RuleSet, ShieldConfig};
    let mut variant = Vec::new();
    let Some(rules) = &shield.rules else {
        return variant;
    };
    if *rules != ShieldConfig::DEFAULT.rules.name() {
        variant.push(rules.clone());
    }
    let braking = shield.braking();
    let default = rules
        .parse::<RuleSet>()
        .map(BrakingModel::default_for)
        .unwrap_or_default();
    if braking != default.name() {
        variant.push(format!("{braking} braking"));
    }
    variant
}

/// The world's options that are not an evaluation's defaults, as headings show them.
fn world_variant(world: &RecordedWorld) -> Vec<String> {
    let release_guard_s = world.release_guard_s;
    let mut variant = Vec::new();
    if release_guard_s == 0.0 {
        variant.push("no release guard".to_owned());
    } else if release_guard_s != crate::cli::EVALUATION_RELEASE_GUARD_S {
        variant.push(format!("release guard {release_guard_s} s"));
    }
    if world.mixed_cav_floor {
        variant.push("the floor".to_owned());
    }
    variant
}

/// The load pairs of all evaluations, sorted, each once.
fn all_loads(evaluations: &[Evaluation]) -> Vec<LoadPair> {
    let mut loads: Vec<LoadPair> = evaluations
        .iter()
        .flat_map(|e| e.loads.iter().map(|(l, _)| *l))
        .collect();
    loads.sort();
    loads.dedup();
    loads
}

/// The side-by-side table: per load pair and evaluation, success and collision rates over
/// the finished events with their Wilson 95 % intervals; the last row is all pairs.
pub fn compare_markdown(evaluations: &[Evaluation]) -> String {
    let mut table = String::from("| load (mixed, platoon) veh/h |");
    let mut rule = String::from("|---|");
    for e in evaluations {
        let h = e.heading();
        table.push_str(&format!(" {h}: events | {h}: success | {h}: collision |"));
        rule.push_str("---:|---:|---:|");
    }
    table.push('\n');
    table.push_str(&rule);
    table.push('\n');
    let cells = |c: Option<&OutcomeCounts>| match c {
        Some(c) => {
            let n = c.finished();
            format!(
                " {n} | {} | {} |",
                percent_with_interval(c.success, n),
                percent_with_interval(c.collision, n)
            )
        }
        None => " | | |".to_string(),
    };
    for load in all_loads(evaluations) {
        table.push_str(&format!("| {load} |"));
        for e in evaluations {
            table.push_str(&cells(e.counts(load)));
        }
        table.push('\n');
    }
    table.push_str("| all |");
    for e in evaluations {
        table.push_str(&cells(Some(&e.total())));
    }
    table.push('\n');
    table
}

/// The figure: per load pair one success-rate bar per evaluation, with its Wilson 95 %
/// interval as a whisker.
pub fn compare_svg(evaluations: &[Evaluation], title: &str) -> Result<String, String> {
    use plotters::prelude::*;
    const COLOURS: [RGBColor; 8] = crate::report::figure::SERIES_COLOURS;
    let loads = all_loads(evaluations);
    let groups = loads.len().max(1);
    // Rates near 1 differ by a few points: the axis starts at the tenth below the lowest
    // interval (0 when any is below a half), and says so by its labels.
    let lowest = evaluations
        .iter()
        .flat_map(|e| e.loads.iter())
        .filter_map(|(_, c)| wilson(c.success, c.finished(), 1.96).map(|(lo, _)| lo))
        .fold(1.0f64, f64::min);
    let y_min = if lowest < 0.5 {
        0.0
    } else {
        (lowest * 10.0).floor() / 10.0
    };
    let per_group = evaluations.len().max(1);
    let mut svg = String::new();
    {
        const LEGEND_WIDTH: u32 = 220;
        // 14 px per bar and 16 px between groups keep 16 pairs x 4 evaluations readable.
        let group_width = 16 + 14 * u32::try_from(per_group).unwrap_or(u32::MAX).min(20);
        let width = (160 + group_width * u32::try_from(groups).unwrap_or(u32::MAX).min(64))
            .max(480)
            + LEGEND_WIDTH;
        let root = SVGBackend::with_string(&mut svg, (width, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (plot_area, legend_area) = root.split_horizontally(width - LEGEND_WIDTH);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(60)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..groups as f64 - 0.5, y_min..1f64)
            .map_err(|e| e.to_string())?;
        let labels: Vec<String> = loads.iter().map(|l| l.to_string()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(groups)
            .x_label_formatter(&|x| figure::category_label(&labels, *x))
            .y_desc("success (share of finished events)")
            .x_desc("load (mixed, platoon) veh/h")
            .draw()
            .map_err(|e| e.to_string())?;
        let slot = 0.8 / per_group as f64;
        for (j, (e, colour)) in evaluations.iter().zip(COLOURS.iter().cycle()).enumerate() {
            let offset = -0.4 + slot * (j as f64 + 0.5);
            for (i, &load) in loads.iter().enumerate() {
                let Some(c) = e.counts(load) else { continue };
                let n = c.finished();
                let Some((lo, hi)) = wilson(c.success, n, 1.96) else {
                    continue;
                };
                let x = i as f64 + offset;
                let rate = c.success as f64 / n as f64;
                // No bar at the axis' foot (a zero-height rectangle is invalid SVG); the
                // whisker stays.
                if rate > y_min {
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - 0.42 * slot, y_min), (x + 0.42 * slot, rate.max(y_min))],
                            colour.filled(),
                        )))
                        .map_err(|e| e.to_string())?;
                }
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, lo), (x, hi)],
                        BLACK.stroke_width(1),
                    )))
                    .map_err(|e| e.to_string())?;
            }
            figure::legend_entry(
                &legend_area,
                j,
                figure::LegendMark::Box,
                *colour,
                &e.heading(),
            )?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The files [`write_comparison`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ComparisonOutputs {
    /// `compare.md`.
    pub markdown: PathBuf,
    /// `compare.json`: the evaluations' counts as read.
    pub json: PathBuf,
    /// `compare.svg`.
    pub svg: PathBuf,
    /// `compare.png`.
    pub png: PathBuf,
}

/// Writes the table, the counts and the figure into `dir` (created if needed).
pub fn write_comparison(
    dir: &Path,
    evaluations: &[Evaluation],
) -> Result<ComparisonOutputs, ReportError> {
    let out = OutputDir::prepare(dir)?;
    let markdown = compare_markdown(evaluations);
    let mut json = serde_json::to_vec_pretty(evaluations)?;
    json.push(b'\n');
    let outputs = ComparisonOutputs {
        markdown: out.file("compare.md"),
        json: out.file("compare.json"),
        svg: out.file("compare.svg"),
        png: out.file("compare.png"),
    };
    let svg = compare_svg(
        evaluations,
        "join success per load pair, Wilson 95 % intervals",
    )
    .map_err(|message| ReportError::Plot {
        path: outputs.svg.clone(),
        message,
    })?;
    let png = figure::svg_to_png(&svg).map_err(|message| ReportError::Plot {
        path: outputs.png.clone(),
        message,
    })?;
    out.write_set(&[
        ("compare.md", markdown.as_bytes()),
        ("compare.json", &json),
        ("compare.svg", svg.as_bytes()),
        ("compare.png", &png),
    ])?;
    Ok(outputs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(success: u64, failure: u64, collision: u64) -> OutcomeCounts {
        OutcomeCounts {
            success,
            failure,
            collision,
            ..OutcomeCounts::default()
        }
    }

    fn load(mixed: u32, platoon: u32) -> LoadPair {
        LoadPair {
            mixed_veh_per_h: mixed,
            platoon_veh_per_h: platoon,
        }
    }

    #[test]
    fn the_table_puts_evaluations_side_by_side_with_totals_and_blanks() {
        let model = Evaluation {
            label: "ppo-ttc".into(),
            shield: "off".into(),
            shield_variant: Vec::new(),
            world_variant: Vec::new(),
            loads: vec![
                (load(500, 500), counts(98, 1, 1)),
                (load(2000, 2000), counts(9, 1, 0)),
            ],
        };
        let baseline = Evaluation {
            label: "scripted".into(),
            shield: "veto".into(),
            shield_variant: Vec::new(),
            world_variant: Vec::new(),
            loads: vec![(load(2000, 2000), counts(19, 1, 0))],
        };
        let table = compare_markdown(&[model, baseline]);
        let lines: Vec<&str> = table.lines().collect();
        assert!(
            lines[0].contains("ppo-ttc: success")
                && lines[0].contains("scripted (shield veto): collision")
        );
        assert_eq!(lines.len(), 5, "{table}");
        assert!(
            lines[2].starts_with("| (500, 500) | 100 | 98.0 % [93.0, 99.4] | 1.0 %"),
            "{}",
            lines[2]
        );
        assert!(lines[2].ends_with("| | | |"), "{}", lines[2]);
        assert!(lines[3].contains("| 20 | 95.0 %"), "{}", lines[3]);
        assert!(lines[4].starts_with("| all | 110 | 97.3 %"), "{}", lines[4]);
    }

    #[test]
    fn an_eval_folder_is_read_back_with_its_model_name_and_shield() {
        let dir = tempfile::tempdir().unwrap();
        let summary = serde_json::json!({
            "command": "eval",
            "policy": "model:models/ppo-ttc.blob",
            "model": {"path": "models/ppo-ttc.blob", "kind": "ppo-actor", "name": "ppo-ttc",
                      "decision_steps": 1, "source_revision": "x"},
            "shield": {"mode": "veto", "rules": "ttc"},
            "loads": [{"load": {"mixed_veh_per_h": 500, "platoon_veh_per_h": 2000},
                       "counts": {"success": 3, "failure": 1, "collision": 0, "abandoned": 0,
                                  "fault": 0, "interrupted": 2}}]
        });
        std::fs::write(dir.path().join("summary.json"), summary.to_string()).unwrap();
        let e = Evaluation::read(dir.path()).unwrap();
        assert_eq!(e.label, "ppo-ttc");
        assert_eq!(e.shield, "veto");
        // Written before the braking model was recorded: the immediate one, now not the
        // default of its rules.
        assert_eq!(e.shield_variant, ["immediate braking"]);
        // ... and before the release guard was recorded: none, not the default either.
        assert_eq!(e.world_variant, ["no release guard"]);
        // Another rule set or braking model is named in the heading; the default of the
        // rule set is not.
        let mut guarded = summary.clone();
        guarded["release_guard_s"] = crate::cli::EVALUATION_RELEASE_GUARD_S.into();
        let heading = |shield: serde_json::Value| {
            let mut variant = guarded.clone();
            variant["shield"] = shield;
            std::fs::write(dir.path().join("summary.json"), variant.to_string()).unwrap();
            Evaluation::read(dir.path()).unwrap().heading()
        };
        assert_eq!(
            heading(
                serde_json::json!({"mode": "substitute", "rules": "both", "braking": "immediate"})
            ),
            "ppo-ttc (shield substitute, both, immediate braking)"
        );
        assert_eq!(
            heading(serde_json::json!({"mode": "substitute", "rules": "ttc", "braking": "lagged"})),
            "ppo-ttc (shield substitute)"
        );
        assert_eq!(
            heading(
                serde_json::json!({"mode": "veto", "rules": "paper-ttc", "braking": "immediate"})
            ),
            "ppo-ttc (shield veto, paper-ttc)"
        );
        // The world's options are named where they are not the evaluation's defaults,
        // with the shield off too.
        let world = |guard: f32, floor: bool| {
            let mut variant = guarded.clone();
            variant["shield"] = serde_json::json!({"mode": "off", "rules": "ttc"});
            variant["release_guard_s"] = guard.into();
            variant["mixed_cav_floor"] = floor.into();
            std::fs::write(dir.path().join("summary.json"), variant.to_string()).unwrap();
            Evaluation::read(dir.path()).unwrap().heading()
        };
        assert_eq!(
            world(crate::cli::EVALUATION_RELEASE_GUARD_S, false),
            "ppo-ttc"
        );
        assert_eq!(world(0.0, false), "ppo-ttc (no release guard)");
        assert_eq!(world(4.5, true), "ppo-ttc (release guard 4.5 s, the floor)");
        // The same run through the car's controller says so in its label.
        let mut through_car = summary.clone();
        through_car["runtime"] = "controller".into();
        std::fs::write(dir.path().join("summary.json"), through_car.to_string()).unwrap();
        assert_eq!(
            Evaluation::read(dir.path()).unwrap().label,
            "ppo-ttc via controller"
        );
        std::fs::write(dir.path().join("summary.json"), summary.to_string()).unwrap();
        assert_eq!(
            e.loads,
            vec![(
                load(500, 2000),
                OutcomeCounts {
                    interrupted: 2,
                    ..counts(3, 1, 0)
                }
            )]
        );
        let out = tempfile::tempdir().unwrap();
        let written = write_comparison(out.path(), &[e]).unwrap();
        assert!(std::fs::read_to_string(&written.svg)
            .unwrap()
            .contains("ppo-ttc (shield veto, immediate braking, no release guard)"));
        assert!(std::fs::read(&written.png).unwrap().starts_with(b"\x89PNG"));
    }

    #[test]
    fn a_folder_without_a_summary_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = Evaluation::read(dir.path()).unwrap_err();
        assert!(err.to_string().contains("summary.json"), "{err}");
        std::fs::write(dir.path().join("summary.json"), "{\"policy\": 3}").unwrap();
        let err = Evaluation::read(dir.path()).unwrap_err();
        assert!(
            err.to_string().contains("not a `train eval` summary"),
            "{err}"
        );
    }
}
