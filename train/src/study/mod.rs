//! A study: a grid of learning runs (variant x training seed), each trained to one budget,
//! its policy chosen by one rule and evaluated under one protocol, then aggregated over
//! seeds (docs/RESULTS.md shows the paper's study).
//!
//! A study is a TOML file (`studies/paper.toml`):
//!
//! ```toml
//! seeds = [1, 2, 3]             # training seeds, each variant runs with every one
//! decision_steps = 1_000_000    # the budget of every run
//! selection = "last"            # the policy a run contributes: its last
//!
//! set.evaluation.every = 0       # learn-config keys every variant sets
//!
//! [evaluation]                  # the protocol every chosen policy is evaluated under
//! loads = "all"
//! events_per_load = 100
//! seed = 20_261_215
//!
//! [[evaluation.condition]]      # one evaluation per condition
//! name = "unshielded"
//! shield = "off"
//! braking = "immediate"         # the world, as given whatever `train eval`'s defaults:
//! release_guard_s = 0.0         # these three are the defaults, the paper's
//! mixed_cav_floor = false
//!
//! [[evaluation.condition]]
//! name = "paper-shield"
//! shield = "veto"
//! rules = "paper-ttc"
//! loads = "500,2000;1000,2000;1500,2000;2000,2000"
//! variants = ["ppo-no-ttc"]     # only these variants (none: all)
//!
//! [[variant]]
//! name = "ppo-no-ttc"
//! algo = "ppo"
//! config = "../configs/ppo.toml"  # a learn config, relative to the study file
//! set.env.ttc_penalty = false     # keys of the learn config this variant changes
//! ```
//!
//! Contract: every trial's learn configuration is the variant's config file with its
//! study's `set` and its own `set` merged in, then the study's seed and budget; it is validated as
//! `train learn` validates a config (an unknown key names itself) when the study is
//! loaded, before anything runs. Unknown keys of the study file are refused. Variant and
//! condition names are unique and name folders (`[a-z0-9-]`). The plan is a pure function of the file:
//! trials in seed-major order (every variant's first seed before any second seed), so a
//! study cut short has comparable runs of every variant. An evaluation runs with its
//! condition's shield mode, rules and world and its protocol's seed, events and
//! environments passed explicitly, and one found recorded under other values is refused
//! ([`check_trials`]), so a change of `train eval`'s defaults never reaches a study's
//! results.

mod claims;
mod figures;
pub mod report;
mod runner;
pub mod stats;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::learn::{Algo, LearnConfig};

pub use runner::{
    check_trials, eval_dir, evaluation_finished, progress, run, state, trial_dir, trial_files,
    RunOptions, StudyProgress, TrialFiles, TrialState,
};

/// Why a study file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The file (or a config it names) cannot be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a study (TOML syntax, an unknown key, a wrong type).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the key.
        message: String,
    },
    /// A value is out of its range.
    #[error("{path}: `{key}`: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// Running the study failed.
    #[error("{0}")]
    Run(String),
}

/// How a run's policy is chosen for the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Selection {
    /// The policy at the end of the budget (`policy-last.blob`).
    Last,
}

/// The evaluation protocol of a study: what every condition shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationProtocol {
    /// Load pairs: `all` or `M,P;M,P`.
    pub loads: String,
    /// Finished events per load pair.
    pub events_per_load: u32,
    /// The evaluation seed (never a training seed stream: see `join_env::seed`).
    pub seed: u64,
    /// Environments of each evaluation.
    #[serde(default = "default_envs")]
    pub envs: u8,
    /// The conditions every chosen policy is evaluated under.
    #[serde(rename = "condition")]
    pub conditions: Vec<Condition>,
}

fn default_envs() -> u8 {
    2
}

fn paper_braking() -> String {
    controller::shield::BrakingModel::Immediate.name().into()
}

/// One evaluation condition: a shield (mode, rules, braking model) and the world's
/// release guard and floor, on the protocol's load pairs or its own, for every variant or
/// the named ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Its name (a folder name, `[a-z0-9-]`).
    pub name: String,
    /// Shield mode: `off`, `veto` or `substitute`.
    pub shield: String,
    /// Shield rules (`train eval --shield-rules`); none: the default.
    #[serde(default)]
    pub rules: Option<String>,
    /// The keep-lane braking rule's model of the joiner (`train eval --shield-braking`):
    /// `immediate` (the default here, whatever `train eval`'s: the paper's study) or
    /// `lagged` (only with rules that have the braking rule).
    #[serde(default = "paper_braking")]
    pub braking: String,
    /// The world's release guard, s (`train eval --release-guard`); 0, the default: none,
    /// the paper's world.
    #[serde(default)]
    pub release_guard_s: f32,
    /// The world's floor for every mixed-lane CAV (`train eval --mixed-cav-floor`); off,
    /// the default: SUMO's ACC alone, the paper's world.
    #[serde(default)]
    pub mixed_cav_floor: bool,
    /// Load pairs of this condition; none: the protocol's.
    #[serde(default)]
    pub loads: Option<String>,
    /// Only these variants; empty: all.
    #[serde(default)]
    pub variants: Vec<String>,
}

impl Condition {
    /// Its shield rules' name: `rules`, or the default rule set's.
    pub fn rules_name(&self) -> &str {
        self.rules
            .as_deref()
            .unwrap_or(controller::shield::ShieldConfig::DEFAULT.rules.name())
    }

    /// Whether `variant` is evaluated under this condition.
    pub fn applies_to(&self, variant: &str) -> bool {
        self.variants.is_empty() || self.variants.iter().any(|v| v == variant)
    }
}

/// One row of the study: a learner with its configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its name (a folder name, `[a-z0-9-]`).
    pub name: String,
    /// The learner.
    pub algo: Algo,
    /// A learn config file, relative to the study file (none: the defaults).
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// Learn-config keys this variant sets, as TOML tables (`set.env.ttc_penalty = false`).
    #[serde(default)]
    pub set: toml::Table,
}

/// The study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// Training seeds; every variant runs once with each.
    pub seeds: Vec<u64>,
    /// Decision steps of every run.
    pub decision_steps: u64,
    /// The policy a run contributes.
    #[serde(default = "default_selection")]
    pub selection: Selection,
    /// Learn-config keys every variant sets (before its own `set`).
    #[serde(default)]
    pub set: toml::Table,
    /// The results folder, relative to the study file: what the report needs of every
    /// finished trial, copied there as it finishes, to be kept (committed) when the study
    /// folder is not. A trial found there is not run again.
    #[serde(default)]
    pub results: Option<PathBuf>,
    /// How every chosen policy is evaluated.
    pub evaluation: EvaluationProtocol,
    /// The rows.
    #[serde(rename = "variant")]
    pub variants: Vec<Variant>,
}

fn default_selection() -> Selection {
    Selection::Last
}

/// One learning run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// The variant's name.
    pub variant: String,
    /// The learner.
    pub algo: Algo,
    /// The training seed.
    pub seed: u64,
    /// Its complete learn configuration.
    pub config: LearnConfig,
}

impl Trial {
    /// The trial's folder name under the study's `trials/`: `VARIANT/seed-S`.
    pub fn folder(&self) -> PathBuf {
        Path::new(&self.variant).join(format!("seed-{}", self.seed))
    }
}

/// A loaded, checked study.
#[derive(Debug, Clone)]
pub struct Study {
    /// Where it was read from.
    pub path: PathBuf,
    /// The file as written.
    pub file: StudyFile,
    /// Its trials, seed-major.
    pub trials: Vec<Trial>,
    /// The file's `results` folder, resolved against the file's folder.
    pub results: Option<PathBuf>,
}

impl Study {
    /// Reads and checks a study file, and every trial's learn configuration.
    pub fn load(path: &Path) -> Result<Study, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Study::parse(&text, path)
    }

    /// [`Study::load`] of a text; config paths are relative to `path`'s folder.
    pub fn parse(text: &str, path: &Path) -> Result<Study, StudyError> {
        let file: StudyFile = toml::from_str(text).map_err(|e| StudyError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |key: &str, message: String| StudyError::Invalid {
            path: path.to_path_buf(),
            key: key.to_string(),
            message,
        };
        if file.seeds.is_empty() {
            return Err(invalid("seeds", "needs at least one seed".into()));
        }
        let unique: BTreeSet<_> = file.seeds.iter().collect();
        if unique.len() != file.seeds.len() {
            return Err(invalid("seeds", "a seed appears twice".into()));
        }
        if file.decision_steps == 0 {
            return Err(invalid("decision_steps", "must be positive".into()));
        }
        if file.variants.is_empty() {
            return Err(invalid("variant", "needs at least one [[variant]]".into()));
        }
        check_protocol(&file.evaluation, &file.variants).map_err(|(key, m)| invalid(&key, m))?;
        let mut names = BTreeSet::new();
        let mut configs = Vec::with_capacity(file.variants.len());
        for (i, v) in file.variants.iter().enumerate() {
            let key = format!("variant[{i}].name");
            if !is_folder_name(&v.name) {
                return Err(invalid(&key, format!("{:?} is not [a-z0-9-]+", v.name)));
            }
            if !names.insert(v.name.as_str()) {
                return Err(invalid(&key, format!("{:?} appears twice", v.name)));
            }
            configs.push(variant_config(v, &file.set, path)?);
        }
        let mut trials = Vec::new();
        for &seed in &file.seeds {
            for (v, base) in file.variants.iter().zip(&configs) {
                let mut config = base.clone();
                config.seed = seed;
                config.decision_steps = file.decision_steps;
                config.validate().map_err(|e| StudyError::Invalid {
                    path: path.to_path_buf(),
                    key: format!("variant {:?}", v.name),
                    message: e.to_string(),
                })?;
                trials.push(Trial {
                    variant: v.name.clone(),
                    algo: v.algo,
                    seed,
                    config,
                });
            }
        }
        let results = file.results.as_ref().map(|rel| {
            if rel.as_os_str().is_empty() {
                Err(invalid("results", "is empty".into()))
            } else {
                Ok(path.parent().unwrap_or(Path::new(".")).join(rel))
            }
        });
        let results = results.transpose()?;
        Ok(Study {
            path: path.to_path_buf(),
            file,
            trials,
            results,
        })
    }
}

fn check_protocol(p: &EvaluationProtocol, variants: &[Variant]) -> Result<(), (String, String)> {
    let key = |k: &str| k.to_string();
    join_env::loads::parse_loads(&p.loads).map_err(|e| (key("evaluation.loads"), e.to_string()))?;
    if p.events_per_load == 0 {
        return Err((key("evaluation.events_per_load"), "must be positive".into()));
    }
    if p.envs == 0 {
        return Err((key("evaluation.envs"), "must be positive".into()));
    }
    if p.conditions.is_empty() {
        return Err((
            key("evaluation.condition"),
            "needs at least one [[evaluation.condition]]".into(),
        ));
    }
    let mut names = BTreeSet::new();
    for (i, c) in p.conditions.iter().enumerate() {
        let at = |field: &str| format!("evaluation.condition[{i}].{field}");
        if !is_folder_name(&c.name) {
            return Err((at("name"), format!("{:?} is not [a-z0-9-]+", c.name)));
        }
        if !names.insert(c.name.as_str()) {
            return Err((at("name"), format!("{:?} appears twice", c.name)));
        }
        c.shield
            .parse::<controller::shield::ShieldMode>()
            .map_err(|e| (at("shield"), format!("{:?}: {e}", c.shield)))?;
        let rules = c
            .rules_name()
            .parse::<controller::shield::RuleSet>()
            .map_err(|e| (at("rules"), format!("{:?}: {e}", c.rules_name())))?;
        let braking = c
            .braking
            .parse::<controller::shield::BrakingModel>()
            .map_err(|e| (at("braking"), format!("{:?}: {e}", c.braking)))?;
        if braking == controller::shield::BrakingModel::Lagged
            && !rules.applies(controller::shield::Rule::KeepLaneBraking)
        {
            return Err((
                at("braking"),
                format!(
                    "\"lagged\" models the keep-lane braking rule, which the rules {:?} do not have",
                    rules.name()
                ),
            ));
        }
        if !(c.release_guard_s.is_finite() && c.release_guard_s >= 0.0) {
            return Err((
                at("release_guard_s"),
                format!("must be finite and not negative, got {}", c.release_guard_s),
            ));
        }
        if let Some(loads) = &c.loads {
            join_env::loads::parse_loads(loads).map_err(|e| (at("loads"), e.to_string()))?;
        }
        if let Some(v) = c
            .variants
            .iter()
            .find(|v| !variants.iter().any(|x| &x.name == *v))
        {
            return Err((at("variants"), format!("no variant is named {v:?}")));
        }
    }
    Ok(())
}

fn is_folder_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
}

/// The variant's learn configuration: its file (or the defaults) with `set` merged in.
fn variant_config(
    v: &Variant,
    common: &toml::Table,
    study: &Path,
) -> Result<LearnConfig, StudyError> {
    let mut table = match &v.config {
        Some(rel) => {
            let file = study.parent().unwrap_or(Path::new(".")).join(rel);
            let text = std::fs::read_to_string(&file).map_err(|source| StudyError::Read {
                path: file.clone(),
                source,
            })?;
            text.parse::<toml::Table>().map_err(|e| StudyError::Parse {
                path: file.clone(),
                message: e.to_string(),
            })?
        }
        None => toml::Table::new(),
    };
    merge(&mut table, common);
    merge(&mut table, &v.set);
    let text = toml::to_string(&table).map_err(|e| StudyError::Parse {
        path: study.to_path_buf(),
        message: format!("variant {:?}: {e}", v.name),
    })?;
    LearnConfig::from_toml(&text, &format!("variant {:?}", v.name)).map_err(|e| {
        StudyError::Invalid {
            path: study.to_path_buf(),
            key: format!("variant {:?}", v.name),
            message: e.to_string(),
        }
    })
}

/// Deep merge: tables merge key by key, any other value replaces.
fn merge(into: &mut toml::Table, from: &toml::Table) {
    for (key, value) in from {
        match (into.get_mut(key), value) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            _ => {
                into.insert(key.clone(), value.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests;
