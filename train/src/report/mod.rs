//! Every report the project writes, on top of the atomic writer (`join_env::write_atomic`):
//! evaluation statistics and the files `train eval` writes (here), result folders that are
//! swapped in whole ([`output`]), figures as SVG and PNG ([`figure`]), evaluations side by
//! side ([`compare`]), `train bench-env`'s arithmetic ([`bench`](mod@bench)) and one event drawn from
//! a trace ([`show`]), and what a summary records of its world ([`RecordedWorld`]). The learning curves are drawn by `learn::plot` through [`figure`].
//!
//! [`summarize`] turns one [`EventRecord`] per finished join attempt into a
//! [`LoadSummary`] per load pair (pure, no I/O). [`write_eval_outputs`] writes them into an
//! output folder: `summary.csv`, `summary.md` (a markdown table), `summary.json`,
//! `events.csv` (one row per event), `collisions.csv` (SUMO's record of the collisions,
//! one row each, [`collisions`]), on request `decisions.csv` (one row per decision,
//! [`decisions`]) and `rates.svg` (stacked outcome rates per load pair).
//! Every file is written atomically: into a temporary file in the same folder, then renamed,
//! so a reader never sees half a file and an interrupted run leaves the old one intact.
//!
//! Choices: rates are shares of the finished events of a load pair, simulator faults
//! included (docs/MDP.md, Events: counted, never dropped), so the five rates of a row add up
//! to one. Events cut off because an episode or the run ended are counted and shown, but
//! they are an artefact of the episode length, not an outcome of the policy, so they are
//! kept out of the rates. Standard deviations are sample deviations (n - 1) and absent
//! below two values.
//! Join distances are over successes only: no other outcome has one.
//!
//! Next to the joiner's outcomes every output shows whether the world behaved
//! ([`WorldHealth`]): collisions among the other vehicles, commands SUMO refused, error
//! lines in SUMO's log, and how far the joiner's speed ever went above its limit; and the
//! failures broken down by [`FailureReason`](join_env::FailureReason). A policy's numbers mean something only when
//! the first three are 0.

pub mod bench;
pub mod collisions;
pub mod compare;
pub mod decisions;
pub mod figure;
pub mod generalise;
pub mod output;
mod recorded;
mod render;
pub mod show;
mod summary;
#[cfg(test)]
mod tests;

use std::path::PathBuf;

use serde::Serialize;

use output::OutputDir;

pub use collisions::CollisionRecord;
pub use decisions::{decisions_csv, DecisionRecord};
pub use recorded::{RecordedShield, RecordedWorld};
pub use render::{
    card_table, collisions_csv, events_csv, percent_with_interval, rates_svg, summary_csv,
    summary_markdown,
};
pub use summary::{
    summarize, veto_text, wilson, EventOrigin, EventRecord, FailureCounts, LoadSummary,
    ManeuverSummary, OutcomeCounts, OutcomeKind, Spread, Stats, WorldHealth,
};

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
    /// A file could not be written (the message names it).
    #[error("cannot write {0}")]
    Write(#[from] std::io::Error),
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
    /// `collisions.csv`: SUMO's record of the collisions, one row each.
    pub collisions_csv: PathBuf,
    /// `decisions.csv`, one row per decision, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decisions_csv: Option<PathBuf>,
    /// `rates.svg`.
    pub plot: PathBuf,
    /// `rates.png`, the same figure rasterised.
    pub plot_png: PathBuf,
}

/// The rows of an evaluation, one file each.
#[derive(Debug, Clone, Copy)]
pub struct EvalRows<'a> {
    /// Every event, finished or cut off (`events.csv`).
    pub events: &'a [EventRecord],
    /// SUMO's collisions (`collisions.csv`).
    pub collisions: &'a [CollisionRecord],
    /// Every decision (`decisions.csv`), when asked for.
    pub decisions: Option<&'a [DecisionRecord]>,
}

/// Writes all evaluation outputs into `out` as one set (see [`OutputDir::write_set`]).
/// `summary_json` is the whole report as the caller wants it serialized (run settings plus
/// the summaries).
pub fn write_eval_outputs(
    out: &OutputDir,
    rows: EvalRows<'_>,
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
        collisions_csv: out.file("collisions.csv"),
        decisions_csv: rows.decisions.map(|_| out.file("decisions.csv")),
        plot: out.file("rates.svg"),
        plot_png: out.file("rates.png"),
    };
    let csv = summary_csv(summaries)?;
    let markdown = summary_markdown(summaries);
    let mut json = serde_json::to_vec_pretty(summary_json)?;
    json.push(b'\n');
    let events = events_csv(rows.events)?;
    let collisions = collisions_csv(rows.collisions)?;
    let decisions = rows.decisions.map(decisions_csv).transpose()?;
    let svg = rates_svg(summaries, plot_title).map_err(|message| ReportError::Plot {
        path: outputs.plot.clone(),
        message,
    })?;
    let png = crate::report::figure::svg_to_png(&svg).map_err(|message| ReportError::Plot {
        path: outputs.plot_png.clone(),
        message,
    })?;
    let mut files: Vec<(&str, &[u8])> = vec![
        ("summary.csv", csv.as_bytes()),
        ("summary.md", markdown.as_bytes()),
        ("summary.json", &json),
        ("events.csv", events.as_bytes()),
        ("collisions.csv", collisions.as_bytes()),
        ("rates.svg", svg.as_bytes()),
        ("rates.png", &png),
    ];
    // An earlier run's decisions in the folder are not this run's.
    let mut retired = Vec::new();
    match &decisions {
        Some(d) => files.push(("decisions.csv", d.as_bytes())),
        None => retired.push("decisions.csv"),
    }
    out.write_set_retiring(&files, &retired)?;
    Ok(outputs)
}
