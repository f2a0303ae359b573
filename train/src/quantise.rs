//! `train quantise`: the int8 policy (`controller::quant`) from a shipped `f32` model,
//! calibrated on the observations of recorded traces, and measured on others.
//!
//! The observations are the ones the car's controller decided on: each trace
//! (`train eval --runtime controller --trace`) is replayed through the `f32` model and
//! every decision tick's observation is kept. A trace that no longer replays bit for bit
//! with that model is refused: it was recorded with another policy or another
//! controller, and its observations would not be the model's.

use std::path::{Path, PathBuf};

use controller::quant::{self, QuantMlp};
use controller::trace::Replayer;
use controller::{blob, Mlp, Observation, Policy};
use serde::Serialize;

use join_env::write_atomic;

/// What to quantise, from what, and where to.
#[derive(Debug, Clone)]
pub struct QuantiseRequest {
    /// The `f32` blob.
    pub model: PathBuf,
    /// Trace files or folders of them (`*.pjt`) to calibrate on.
    pub calibration: Vec<PathBuf>,
    /// Trace files or folders of them to measure on (other than the calibration ones).
    pub measure: Vec<PathBuf>,
    /// Where the int8 blob goes.
    pub out: PathBuf,
    /// Its name (default: the model's with `-int8`).
    pub name: Option<String>,
}

/// One observation the two networks decide differently on.
#[derive(Debug, Clone, Serialize)]
pub struct Disagreement {
    /// Its index among the measured observations.
    pub index: usize,
    /// The `f32` network's action index.
    pub f32_action: usize,
    /// The int8 network's.
    pub int8_action: usize,
    /// How close the `f32` network's two best outputs were (its best minus the int8
    /// choice's output).
    pub f32_margin: f32,
}

/// What `train quantise` did and measured.
#[derive(Debug, Clone, Serialize)]
pub struct QuantiseReport {
    /// The `f32` blob.
    pub model: PathBuf,
    /// The int8 blob written.
    pub out: PathBuf,
    /// The int8 blob's name.
    pub name: String,
    /// Bytes of the `f32` blob and of the int8 one.
    pub f32_blob_bytes: usize,
    /// Bytes of the int8 blob.
    pub int8_blob_bytes: usize,
    /// Trace files and observations calibrated on.
    pub calibration_traces: usize,
    /// Observations calibrated on.
    pub calibration_observations: usize,
    /// Trace files measured on.
    pub measured_traces: usize,
    /// Observations measured on.
    pub measured_observations: usize,
    /// Of those, decided alike by both networks.
    pub equal_decisions: usize,
    /// `equal_decisions / measured_observations`.
    pub share_equal: f64,
    /// The largest difference of any output between the two networks.
    pub max_output_difference: f32,
    /// Every observation decided differently.
    pub disagreements: Vec<Disagreement>,
}

/// Why quantising failed.
#[derive(Debug, thiserror::Error)]
pub enum QuantiseError {
    /// A file could not be read or written.
    #[error("{path:?}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The model blob does not load.
    #[error("model {path:?}: {source}")]
    Model {
        /// The blob.
        path: PathBuf,
        /// Why.
        source: blob::BlobError,
    },
    /// A trace does not read, or does not replay with the model.
    #[error("trace {path:?}: {message}")]
    Trace {
        /// The trace.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An output could not be written (the message names the file).
    #[error("cannot write {0}")]
    Write(#[from] std::io::Error),
    /// No trace file was found where one was asked for.
    #[error("no trace files (*.pjt) in {0:?}")]
    NoTraces(Vec<PathBuf>),
    /// The calibration failed.
    #[error("calibration: {0}")]
    Calibration(#[from] quant::QuantiseError),
    /// The int8 blob could not be written.
    #[error("int8 blob: {0}")]
    Blob(blob::BlobError),
    /// The name is too long for a blob.
    #[error("name {0:?} is longer than a blob holds ({max} bytes)", max = blob::NAME_CAPACITY)]
    Name(String),
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
}

/// The trace files of `paths`: files as given, folders' `*.pjt` in name order.
pub fn trace_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, QuantiseError> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let io = |source| QuantiseError::Io {
                path: path.clone(),
                source,
            };
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(io)?
                .map(|e| e.map(|e| e.path()))
                .collect::<Result<_, _>>()
                .map_err(io)?;
            found.retain(|p| p.extension().is_some_and(|e| e == "pjt"));
            found.sort();
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    if files.is_empty() {
        return Err(QuantiseError::NoTraces(paths.to_vec()));
    }
    Ok(files)
}

/// Every observation `mlp` decided on when replaying the trace `bytes`, which must
/// replay bit for bit.
pub fn decision_observations(bytes: &[u8], mlp: &Mlp) -> Result<Vec<Observation>, String> {
    let mut replayer = Replayer::new(bytes, mlp).map_err(|e| e.to_string())?;
    let mut observations = Vec::new();
    while replayer.next_tick().map_err(|e| e.to_string())? {
        let Some(tick) = replayer.tick() else { break };
        if !tick.matches() {
            return Err(format!(
                "tick {} does not replay with this model (recorded with another policy or controller?)",
                tick.index
            ));
        }
        if tick.decided.is_some() {
            if let Some(d) = replayer.last_decision() {
                observations.push(d.observation);
            }
        }
    }
    Ok(observations)
}

fn observations_of(files: &[PathBuf], mlp: &Mlp) -> Result<Vec<Observation>, QuantiseError> {
    let mut all = Vec::new();
    for path in files {
        let bytes = std::fs::read(path).map_err(|source| QuantiseError::Io {
            path: path.clone(),
            source,
        })?;
        let found = decision_observations(&bytes, mlp).map_err(|message| QuantiseError::Trace {
            path: path.clone(),
            message,
        })?;
        all.extend(found);
    }
    Ok(all)
}

/// How often `int8` decides like `f32` on `observations`, and where not.
pub fn compare(
    f32_net: &Mlp,
    int8: &QuantMlp,
    observations: &[Observation],
) -> (usize, f32, Vec<Disagreement>) {
    let mut equal = 0;
    let mut max_difference = 0.0f32;
    let mut disagreements = Vec::new();
    for (index, o) in observations.iter().enumerate() {
        let (a, b) = (f32_net.decide(o), int8.decide(o));
        for (x, y) in a.outputs.iter().zip(b.outputs.iter()) {
            max_difference = max_difference.max((x - y).abs());
        }
        if a.action == b.action {
            equal += 1;
        } else {
            let best = a.outputs[a.action.index()];
            disagreements.push(Disagreement {
                index,
                f32_action: a.action.index(),
                int8_action: b.action.index(),
                f32_margin: best - a.outputs[b.action.index()],
            });
        }
    }
    (equal, max_difference, disagreements)
}

/// Quantises, writes the int8 blob (atomically), its decisions on the probe observations
/// (`models::write_probe_decisions`, `<out stem>.decisions`) and its report
/// (`<out>.json`) next to it, and returns the report.
pub fn quantise(request: &QuantiseRequest) -> Result<QuantiseReport, QuantiseError> {
    let model_bytes = std::fs::read(&request.model).map_err(|source| QuantiseError::Io {
        path: request.model.clone(),
        source,
    })?;
    let (mlp, info) = blob::load(&model_bytes).map_err(|source| QuantiseError::Model {
        path: request.model.clone(),
        source,
    })?;
    let calibration_files = trace_files(&request.calibration)?;
    let measure_files = trace_files(&request.measure)?;
    let calibration = observations_of(&calibration_files, &mlp)?;
    let measured = observations_of(&measure_files, &mlp)?;
    let q = QuantMlp::quantise(&mlp, calibration.iter())?;

    let name = request
        .name
        .clone()
        .unwrap_or_else(|| format!("{}-int8", info.name));
    let mut q_info = info.clone();
    q_info.name =
        blob::ModelName::try_from(name.as_str()).map_err(|_| QuantiseError::Name(name.clone()))?;
    let bytes = quant::to_vec(&q, &q_info).map_err(QuantiseError::Blob)?;
    write_atomic(&request.out, &bytes)?;
    // The greedy decisions on the probe observations, which the models crate's tests check.
    let mut decisions = String::new();
    let _ = models::write_probe_decisions(&q, &mut decisions);
    write_atomic(
        &request.out.with_extension("decisions"),
        decisions.as_bytes(),
    )?;

    let (equal, max_output_difference, disagreements) = compare(&mlp, &q, &measured);
    let report = QuantiseReport {
        model: request.model.clone(),
        out: request.out.clone(),
        name,
        f32_blob_bytes: model_bytes.len(),
        int8_blob_bytes: bytes.len(),
        calibration_traces: calibration_files.len(),
        calibration_observations: calibration.len(),
        measured_traces: measure_files.len(),
        measured_observations: measured.len(),
        equal_decisions: equal,
        share_equal: if measured.is_empty() {
            0.0
        } else {
            equal as f64 / measured.len() as f64
        },
        max_output_difference,
        disagreements,
    };
    let json = serde_json::to_vec_pretty(&report).unwrap_or_default();
    write_atomic(&report_path(&request.out), &json)?;
    Ok(report)
}

/// Where [`quantise`] puts the report of the blob at `out`: `out` with `.json` added.
pub fn report_path(out: &Path) -> PathBuf {
    let mut name = out.as_os_str().to_owned();
    name.push(".json");
    PathBuf::from(name)
}
