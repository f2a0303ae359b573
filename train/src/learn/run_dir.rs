//! A learning run's folder (`--out`), which [`RunDir`] reads and writes:
//! - `config.toml`: the resolved configuration (the command line's overrides included);
//! - `machine.txt`: the machines the run trained on ([`crate::machine`]);
//! - `metrics.csv` and `metrics.jsonl`: one row per log interval (see [`MetricsRow`]);
//! - `checkpoints/step-<n>/` (`tensors.ot` with networks, optimiser moments and the replay
//!   buffer; `state.json` with counters, RNG positions and the curves' windows) and
//!   `checkpoints/latest` naming the newest; written into a temporary folder, renamed, then
//!   `latest` replaced atomically, so a run killed at any moment has a whole checkpoint;
//! - `policy-last.blob` and `policy-best.blob`: the acting network as the controller's
//!   flash blob, after every evaluation (best by success minus collisions);
//! - `eval/step-<n>/`: the evaluation reports.
//!
//! Resuming (`--resume`) loads `latest`, keeps the metrics rows up to its step (so the
//! curves have no gap and no duplicate) and goes on. The environments cannot be
//! checkpointed (a SUMO's state is not saved): the resumed run starts new episodes, with
//! seeds that depend on the resume count, so it never replays the episodes it already saw.

use std::path::{Path, PathBuf};

use controller::Mlp;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::Algo;
use super::error::LearnError;
use super::metrics::MetricsRow;

/// The run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The run folder.
    pub dir: PathBuf,
}

impl RunDir {
    /// The folder (created).
    pub fn create(dir: &Path) -> Result<RunDir, LearnError> {
        std::fs::create_dir_all(dir.join("checkpoints")).map_err(|e| LearnError::io(dir, e))?;
        Ok(RunDir {
            dir: dir.to_path_buf(),
        })
    }

    /// `metrics.csv`.
    pub fn metrics_csv(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }

    /// `metrics.jsonl`.
    pub fn metrics_jsonl(&self) -> PathBuf {
        self.dir.join("metrics.jsonl")
    }

    /// The metrics rows written so far (none when there is no file).
    pub fn read_metrics(&self) -> Result<Vec<MetricsRow>, LearnError> {
        let path = self.metrics_jsonl();
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(Vec::new());
        };
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).map_err(|e| LearnError::io(&path, e)))
            .collect()
    }

    /// Rewrites both metrics files with `rows` (atomically).
    pub fn write_metrics(&self, rows: &[MetricsRow]) -> Result<(), LearnError> {
        let mut jsonl = String::new();
        for r in rows {
            jsonl.push_str(
                &serde_json::to_string(r).map_err(|e| LearnError::io(&self.metrics_jsonl(), e))?,
            );
            jsonl.push('\n');
        }
        join_env::write_atomic(&self.metrics_jsonl(), jsonl.as_bytes())?;
        let mut writer = csv::Writer::from_writer(Vec::new());
        for r in rows {
            writer
                .serialize(r)
                .map_err(|e| LearnError::io(&self.metrics_csv(), e))?;
        }
        let bytes = writer
            .into_inner()
            .map_err(|e| LearnError::io(&self.metrics_csv(), e))?;
        join_env::write_atomic(&self.metrics_csv(), &bytes)?;
        Ok(())
    }

    /// Writes a checkpoint (see the module docs) and makes it `latest`; older ones but the
    /// previous are removed.
    pub fn save_checkpoint(
        &self,
        step: u64,
        tensors: &[(String, tch::Tensor)],
        state: &serde_json::Value,
    ) -> Result<(), LearnError> {
        let root = self.dir.join("checkpoints");
        let name = format!("step-{step}");
        let tmp = root.join(format!("{name}.tmp"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(|e| LearnError::io(&tmp, e))?;
        let named: Vec<(&str, &tch::Tensor)> =
            tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        tch::Tensor::save_multi(&named, tmp.join("tensors.ot"))?;
        let json = serde_json::to_vec_pretty(state).map_err(|e| LearnError::io(&tmp, e))?;
        join_env::write_atomic(&tmp.join("state.json"), &json)?;
        let done = root.join(&name);
        let _ = std::fs::remove_dir_all(&done);
        std::fs::rename(&tmp, &done).map_err(|e| LearnError::io(&done, e))?;
        let previous = std::fs::read_to_string(root.join("latest")).ok();
        join_env::write_atomic(&root.join("latest"), name.as_bytes())?;
        // Keep the newest two.
        if let Ok(entries) = std::fs::read_dir(&root) {
            for entry in entries.flatten() {
                let n = entry.file_name().to_string_lossy().into_owned();
                let keep = n == name
                    || Some(n.trim()) == previous.as_deref().map(str::trim)
                    || n == "latest";
                if !keep && n.starts_with("step-") {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
            }
        }
        Ok(())
    }

    /// The latest checkpoint: its tensors and state.
    pub fn load_checkpoint(
        &self,
    ) -> Result<(Vec<(String, tch::Tensor)>, serde_json::Value), LearnError> {
        let root = self.dir.join("checkpoints");
        let resume = |message: String| LearnError::Resume {
            path: self.dir.clone(),
            message,
        };
        let name = std::fs::read_to_string(root.join("latest"))
            .map_err(|e| resume(format!("no checkpoints/latest ({e})")))?;
        let dir = root.join(name.trim());
        let tensors = tch::Tensor::load_multi(dir.join("tensors.ot"))
            .map_err(|e| resume(format!("{}: {e}", dir.display())))?;
        let text = std::fs::read_to_string(dir.join("state.json"))
            .map_err(|e| resume(format!("{}: {e}", dir.display())))?;
        let state = serde_json::from_str(&text).map_err(|e| resume(format!("state.json: {e}")))?;
        Ok((tensors, state))
    }

    /// Writes the acting network as a flash blob `policy-<which>.blob`.
    pub fn write_policy(
        &self,
        which: &str,
        mlp: &Mlp,
        algo: Algo,
        steps: u64,
    ) -> Result<PathBuf, LearnError> {
        let path = self.dir.join(format!("policy-{which}.blob"));
        let bytes = policy_blob(mlp, algo, &format!("{}-{which}", algo.name()), steps)
            .map_err(|e| LearnError::io(&path, e))?;
        join_env::write_atomic(&path, &bytes)?;
        Ok(path)
    }
}

/// Writes named tensors as safetensors (for PyTorch users).
pub fn write_safetensors(tensors: &[(String, tch::Tensor)], path: &Path) -> Result<(), LearnError> {
    let named: Vec<(&str, &tch::Tensor)> = tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
    tch::Tensor::write_safetensors(&named, path).map_err(LearnError::from)
}

/// The controller blob of a trained network.
pub fn policy_blob(mlp: &Mlp, algo: Algo, name: &str, steps: u64) -> Result<Vec<u8>, String> {
    use controller::blob::{ModelInfo, ModelKind, TrainingMetadata};
    let kind = match algo {
        Algo::Dqn => ModelKind::Dqn,
        Algo::Ddqn => ModelKind::Ddqn,
        Algo::Ppo => ModelKind::PpoActor,
    };
    let mut short = String::new();
    for c in name.chars() {
        if short.len() + c.len_utf8() > controller::blob::NAME_CAPACITY {
            break;
        }
        short.push(c);
    }
    let revision = crate::revision::source_revision();
    let info = ModelInfo {
        kind,
        name: controller::blob::ModelName::try_from(short.as_str()).unwrap_or_default(),
        training: TrainingMetadata {
            decision_steps: steps,
            source_revision: controller::blob::SourceRevision::try_from(revision.as_str())
                .unwrap_or_default(),
        },
    };
    controller::blob::to_vec(mlp, &info).map_err(|e| format!("{e:?}"))
}

/// An RNG's position, for checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    word_pos: u128,
}

impl RngState {
    /// The state of `rng`.
    pub fn of(rng: &ChaCha8Rng) -> RngState {
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// The RNG back.
    pub fn restore(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}
