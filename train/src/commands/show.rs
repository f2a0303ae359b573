//! `train show`: one event of a trace as a figure (SVG and PNG) and a CSV. This module
//! owns the command, [`ShowReport`] and its summary line; the series and the drawing are
//! `train::show`'s.

use controller::ControllerConfig;
use serde::Serialize;
use train::cli::ShowArgs;

use super::{to_json, CommandResult, Context, RunError};

/// Runs `train show` and prints what it wrote.
pub fn run(args: &ShowArgs, _: &Context) -> CommandResult {
    let report = show(args)?;
    println!(
        "{}: event {}, {} ticks, landing {}; figure {}",
        args.trace.display(),
        args.event,
        report.ticks,
        report
            .landing_s
            .map_or_else(|| "none".to_string(), |t| format!("at {t:.1} s")),
        report.png.display()
    );
    to_json(&report)
}

/// What `train show` wrote.
#[derive(Debug, Serialize)]
pub struct ShowReport {
    /// Ticks of the event.
    pub ticks: usize,
    /// When the joiner reached the platoon lane, s after its selection.
    pub landing_s: Option<f64>,
    /// The figure.
    pub svg: std::path::PathBuf,
    /// Its PNG.
    pub png: std::path::PathBuf,
    /// The series.
    pub csv: std::path::PathBuf,
}

/// `train show`: one event of a trace as a figure and a CSV.
fn show(args: &ShowArgs) -> Result<ShowReport, RunError> {
    let bytes = std::fs::read(&args.trace).map_err(|source| RunError::Trace {
        path: args.trace.clone(),
        source,
    })?;
    let bad = |message: String| RunError::Trace {
        path: args.trace.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, message),
    };
    let series =
        train::report::show::read_event(&bytes, args.event).map_err(|e| bad(e.to_string()))?;
    let platoon_lane = ControllerConfig::DEFAULT.road.platoon_lane;
    let svg = train::report::show::event_svg(&series, platoon_lane)
        .map_err(|e| RunError::Arguments(format!("drawing the event: {e}")))?;
    std::fs::create_dir_all(&args.out).map_err(|source| RunError::Trace {
        path: args.out.clone(),
        source,
    })?;
    let stem = format!("event-{}", args.event);
    let svg_path = args.out.join(format!("{stem}.svg"));
    let csv_path = args.out.join(format!("{stem}.csv"));
    let png = train::report::figure::write_svg_and_png(&svg_path, &svg)?;
    join_env::write_atomic(
        &csv_path,
        train::report::show::series_csv(&series).as_bytes(),
    )
    .map_err(train::report::ReportError::from)?;
    Ok(ShowReport {
        ticks: series.samples.len(),
        landing_s: series.landing_s(platoon_lane),
        svg: svg_path,
        png,
        csv: csv_path,
    })
}
