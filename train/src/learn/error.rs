//! Why a learning run failed.

use std::path::{Path, PathBuf};

use join_env::EnvError;

use crate::report::ReportError;

/// A learning run failed.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// The environment cannot go on.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// The configuration is not usable.
    #[error(transparent)]
    Config(#[from] super::ConfigError),
    /// Writing outputs failed.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A file of the run folder could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file in the run folder.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(String),
    /// The run was asked to stop ([`super::trainer::Steering::stop`]); its checkpoint holds
    /// the moment it stopped.
    #[error("stopped at decision step {decision_steps}; `train learn --algo {algo} --out {} --resume` continues it", path.display())]
    Stopped {
        /// The learner.
        algo: super::Algo,
        /// The run folder.
        path: PathBuf,
        /// Decision steps trained.
        decision_steps: u64,
    },
    /// `--resume` without a checkpoint, or a checkpoint that does not fit.
    #[error("cannot resume from {path}: {message}")]
    Resume {
        /// The run folder.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

impl LearnError {
    /// An I/O error about `path`.
    pub fn io(path: &Path, err: impl std::fmt::Display) -> LearnError {
        LearnError::Io {
            path: path.to_path_buf(),
            message: err.to_string(),
        }
    }
}

/// A file that could not be written (its path is in the message).
impl From<std::io::Error> for LearnError {
    fn from(e: std::io::Error) -> Self {
        LearnError::Report(ReportError::Write(e))
    }
}

impl From<tch::TchError> for LearnError {
    fn from(e: tch::TchError) -> Self {
        LearnError::Torch(e.to_string())
    }
}
