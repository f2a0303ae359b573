//! `train plot`: a learning run's curves as figures, by `train::learn::plot` (the
//! `training` feature; without it the command fails with [`super::NO_TRAINING`]). This module
//! owns the command and its output, one file name a line.

use train::cli::PlotArgs;

#[cfg(not(feature = "training"))]
use super::NO_TRAINING;
use super::{CommandResult, Context, Failure};

/// Runs `train plot`.
pub fn run(args: &PlotArgs, _: &Context) -> CommandResult {
    plot(args).map_err(Failure::Failed)
}

#[cfg(not(feature = "training"))]
fn plot(_: &PlotArgs) -> Result<serde_json::Value, String> {
    Err(NO_TRAINING.into())
}

/// Runs `train plot`.
#[cfg(feature = "training")]
fn plot(args: &PlotArgs) -> Result<serde_json::Value, String> {
    let files = train::learn::plot::plot_run(&args.run).map_err(|e| e.to_string())?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(serde_json::json!({ "command": "plot", "files": files }))
}
