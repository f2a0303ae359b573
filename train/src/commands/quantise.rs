//! `train quantise`: a model's int8 blob, calibrated and measured on traces. This module
//! owns the command and its summary line; the quantisation is `train::quantise`'s.

use train::cli::QuantiseArgs;
use train::quantise::{quantise, QuantiseRequest};

use super::{to_json, CommandResult, Context, RunError};

/// Runs `train quantise` and prints what it wrote and how close it decides.
pub fn run(args: &QuantiseArgs, _: &Context) -> CommandResult {
    let request = QuantiseRequest {
        model: args.model.clone(),
        calibration: args.calibration.clone(),
        measure: args.measure.clone(),
        out: args.out.clone(),
        name: args.name.clone(),
    };
    let r = quantise(&request).map_err(|e| RunError::Arguments(e.to_string()))?;
    println!(
        "{}: {} bytes (f32: {}); calibrated on {} observations of {} traces; \
         {} of {} decisions equal ({:.2} %) on {} other traces, outputs within {:.4}",
        r.out.display(),
        r.int8_blob_bytes,
        r.f32_blob_bytes,
        r.calibration_observations,
        r.calibration_traces,
        r.equal_decisions,
        r.measured_observations,
        100.0 * r.share_equal,
        r.measured_traces,
        r.max_output_difference
    );
    to_json(&r)
}
