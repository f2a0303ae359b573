//! `platoon_join._native`: the platoon-joining environment of the `join-env` crate for
//! Python. The Gymnasium classes of the `platoon_join` package (python/README.md) wrap it;
//! this module only converts: configuration in, observations, rewards, flags and the step's
//! facts out, Rust errors as `platoon_join.PlatoonJoinError` with the Rust message.
//!
//! Every call that runs SUMO releases the GIL (`Python::detach`), so Python threads, and
//! the K environments of a `VecEnv`, run while SUMO steps.

use std::sync::Mutex;

use controller::{Action, Feature, Observation, RoadConfig, OBSERVATION_LEN};
use join_env::{EnvConfig, EnvError, EnvSettings, Outcome, Step};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sim_bridge::scenario::{LoadPair, ScenarioConfig, ScenarioFile};

create_exception!(
    _native,
    PlatoonJoinError,
    PyRuntimeError,
    "The environment cannot go on (SUMO failed, died or refused); the message is the Rust error's."
);

fn env_error(e: EnvError) -> PyErr {
    PlatoonJoinError::new_err(e.to_string())
}

/// The environment's configuration from the constructor's arguments: the load pair, the
/// master seed, the other settings as the JSON of a `join_env::EnvSettings` table (the
/// Python side encodes its keywords; a missing key has the Rust default, an unknown one is
/// refused) and the traffic (a scenario file's path, or its table as JSON; neither: the
/// paper's). Built and checked the way the CLI and the learn config build theirs; an error
/// names the setting.
fn config(
    loads: (u32, u32),
    seed: u64,
    settings: &str,
    scenario: Option<Scenario>,
) -> PyResult<EnvConfig> {
    if loads.0 == 0 || loads.1 == 0 {
        return Err(PyValueError::new_err(format!(
            "loads must be positive vehicles per hour, got {loads:?}"
        )));
    }
    let settings: EnvSettings = from_json(settings, "")?;
    let scenario = match scenario {
        None => ScenarioConfig::default(),
        Some(Scenario::File(path)) => {
            ScenarioFile::read(&path)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .config
        }
        Some(Scenario::Table(json)) => {
            let scenario: ScenarioConfig = from_json(&json, "scenario.")?;
            scenario
                .check_ranges()
                .map_err(|e| PyValueError::new_err(format!("scenario: {e}")))?;
            scenario
        }
    };
    settings
        .config(&scenario, seed, LoadPair::new(loads.0, loads.1))
        .map_err(|e| PyValueError::new_err(format!("{}: {}", e.field, e.message)))
}

/// Where the traffic comes from.
enum Scenario {
    /// A scenario file.
    File(std::path::PathBuf),
    /// A scenario table, as JSON.
    Table(String),
}

impl Scenario {
    fn of(file: Option<std::path::PathBuf>, table: Option<String>) -> PyResult<Option<Scenario>> {
        match (file, table) {
            (Some(_), Some(_)) => Err(PyValueError::new_err(
                "scenario: give a file or a table, not both",
            )),
            (Some(path), None) => Ok(Some(Scenario::File(path))),
            (None, Some(json)) => Ok(Some(Scenario::Table(json))),
            (None, None) => Ok(None),
        }
    }
}

/// `T` from JSON, an error naming the key by its path (after `prefix`); an unknown key is
/// named by serde's message.
fn from_json<T: serde::de::DeserializeOwned>(json: &str, prefix: &str) -> PyResult<T> {
    let reader = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(reader).map_err(|e| {
        let path = e.path().to_string();
        match path.as_str() {
            "." => PyValueError::new_err(format!("{prefix}{}", e.inner())),
            _ => PyValueError::new_err(format!("{prefix}{path}: {}", e.inner())),
        }
    })
}

fn action(index: i64) -> PyResult<Action> {
    usize::try_from(index)
        .ok()
        .and_then(Action::from_index)
        .ok_or_else(|| PyValueError::new_err(format!("action {index} is not one of 0..6")))
}

fn observation(o: &Observation) -> Vec<f32> {
    o.as_array().to_vec()
}

/// The outcome's name: success, failure, collision, abandoned or fault.
fn outcome_name(o: &Outcome) -> &'static str {
    match o {
        Outcome::Success { .. } => "success",
        Outcome::Failure(_) => "failure",
        Outcome::Collision => "collision",
        Outcome::Abandoned => "abandoned",
        Outcome::Fault => "fault",
    }
}

/// The step's facts as Gymnasium's `info` (python/README.md lists the keys).
fn info<'py>(py: Python<'py>, step: &Step) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let i = &step.info;
    d.set_item("event", i.event)?;
    d.set_item("event_decision_step", i.event_decision_step)?;
    d.set_item("requested", i.requested.index())?;
    d.set_item("applied", i.applied.map(Action::index))?;
    d.set_item("shield_refused", i.shield_refused)?;
    d.set_item("shield_verdict", i.shield_verdict.map(|v| v.to_string()))?;
    d.set_item("outcome", step.outcome.as_ref().map(outcome_name))?;
    let (join_distance, failure_reason) = match step.outcome {
        Some(Outcome::Success { join_distance }) => (Some(join_distance), None),
        Some(Outcome::Failure(reason)) => (None, Some(reason.name())),
        _ => (None, None),
    };
    d.set_item("join_distance", join_distance)?;
    d.set_item("failure_reason", failure_reason)?;
    d.set_item("fault", step.fault)?;
    d.set_item("sim_time", i.sim_time)?;
    // The whole maneuver, when the event ended (docs/MDP.md, Events).
    let m = i.maneuver;
    let landing = m.and_then(|m| m.landing);
    d.set_item("landed", m.map(|m| m.landing.is_some()))?;
    d.set_item("landing_speed", landing.map(|l| l.speed_mps))?;
    d.set_item(
        "follower_drac_max",
        landing.and(m.map(|m| m.follower_drac_max)),
    )?;
    d.set_item("near_collisions", m.map(|m| m.near_collisions))?;
    d.set_item("maneuver_s", m.map(|m| m.duration_s()))?;
    d.set_item("traffic_time_loss", m.map(|m| m.traffic_time_loss_s))?;
    d.set_item("shield_substitutions", m.map(|m| m.shield_substitutions))?;
    d.set_item("lane_changes_refused", m.map(|m| m.lane_changes_refused))?;
    let terms = PyDict::new(py);
    let t = &i.terms;
    for (name, value) in [
        ("success", t.success),
        ("risk", t.risk),
        ("join_distance", t.join_distance),
        ("failure", t.failure),
        ("collision", t.collision),
        ("jerk", t.jerk),
        ("delay", t.delay),
        ("abandonment", t.abandonment),
    ] {
        terms.set_item(name, value)?;
    }
    d.set_item("reward_terms", terms)?;
    Ok(d)
}

/// The observation's documented bounds on the default road (`controller::Feature::range`).
#[pyfunction]
fn observation_bounds() -> (Vec<f32>, Vec<f32>) {
    let road = RoadConfig::DEFAULT;
    Feature::ALL
        .iter()
        .map(|f| f.range(&road))
        .unzip::<f32, f32, Vec<f32>, Vec<f32>>()
}

/// The names of the 15 observation values, in order.
#[pyfunction]
fn observation_names() -> Vec<&'static str> {
    Feature::ALL.iter().map(|f| f.name()).collect()
}

/// Python may share an object between threads: the environment sits behind a mutex
/// (methods take `&mut self`, so they reach it without locking).
type Slot<T> = Mutex<Option<T>>;

fn slot<T>(m: &mut Slot<T>) -> &mut Option<T> {
    // A panic while holding it cannot happen without `&mut self`; a poisoned slot is
    // still the value it was.
    match m.get_mut() {
        Ok(v) => v,
        Err(poisoned) => poisoned.into_inner(),
    }
}

/// One environment, one SUMO (`join_env::Env`).
#[pyclass(module = "platoon_join._native")]
struct Env {
    config: EnvConfig,
    env: Slot<join_env::Env>,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (loads = (2000, 2000), seed = 0, settings = "{}", scenario_file = None, scenario = None))]
    fn new(
        loads: (u32, u32),
        seed: u64,
        settings: &str,
        scenario_file: Option<std::path::PathBuf>,
        scenario: Option<String>,
    ) -> PyResult<Self> {
        let config = config(
            loads,
            seed,
            settings,
            Scenario::of(scenario_file, scenario)?,
        )?;
        Ok(Env {
            config,
            env: Mutex::new(None),
        })
    }

    /// Starts a new SUMO episode (with a new master seed if given: the environment is
    /// built again) and returns the first observation.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<Vec<f32>> {
        let current = slot(&mut self.env);
        if let Some(seed) = seed {
            if let Some(mut old) = current.take() {
                old.close();
            }
            self.config.seed = seed;
        }
        let config = self.config.clone();
        let result = py.detach(|| {
            if current.is_none() {
                *current = Some(join_env::Env::new(config)?);
            }
            match current.as_mut() {
                Some(env) => env.reset(),
                None => Err(EnvError::NeedsReset),
            }
        });
        result.map(|o| observation(&o)).map_err(env_error)
    }

    /// One decision step: (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action_index: i64,
    ) -> PyResult<(Vec<f32>, f32, bool, bool, Bound<'py, PyDict>)> {
        let a = action(action_index)?;
        let env = slot(&mut self.env)
            .as_mut()
            .ok_or_else(|| PlatoonJoinError::new_err("step before reset"))?;
        let step = py.detach(|| env.step(a)).map_err(env_error)?;
        Ok((
            observation(&step.observation),
            step.reward,
            step.terminated,
            step.truncated,
            info(py, &step)?,
        ))
    }

    /// Ends SUMO; a later reset starts a new one.
    fn close(&mut self) {
        if let Some(mut env) = slot(&mut self.env).take() {
            env.close();
        }
    }

    /// Events so far: (started, success, failure, collision, abandoned, fault,
    /// interrupted).
    fn counts(&mut self) -> (u64, u64, u64, u64, u64, u64, u64) {
        let c = slot(&mut self.env)
            .as_ref()
            .map(|e| *e.counters())
            .unwrap_or_default();
        (
            c.started,
            c.success,
            c.failure,
            c.collision,
            c.abandoned,
            c.fault,
            c.interrupted,
        )
    }
}

/// K environments stepped together, one SUMO and one thread each (`join_env::VecEnv`); a
/// truncated environment resets itself.
#[pyclass(module = "platoon_join._native")]
struct VecEnv {
    config: EnvConfig,
    k: usize,
    env: Slot<join_env::VecEnv>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (num_envs, loads = (2000, 2000), seed = 0, settings = "{}", scenario_file = None, scenario = None))]
    fn new(
        num_envs: usize,
        loads: (u32, u32),
        seed: u64,
        settings: &str,
        scenario_file: Option<std::path::PathBuf>,
        scenario: Option<String>,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let config = config(
            loads,
            seed,
            settings,
            Scenario::of(scenario_file, scenario)?,
        )?;
        Ok(VecEnv {
            config,
            k: num_envs,
            env: Mutex::new(None),
        })
    }

    /// Starts every environment (a new set of SUMOs if `seed` is given); the first
    /// observations.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<Vec<Vec<f32>>> {
        let current = slot(&mut self.env);
        if let Some(seed) = seed {
            // Dropping a VecEnv ends its SUMOs and threads.
            *current = None;
            self.config.seed = seed;
        }
        let (config, k) = (self.config.clone(), self.k);
        let result = py.detach(|| {
            if current.is_none() {
                *current = Some(join_env::VecEnv::new(config, k)?);
            }
            match current.as_mut() {
                Some(env) => env.reset(),
                None => Err(EnvError::NeedsReset),
            }
        });
        result
            .map(|all| all.iter().map(observation).collect())
            .map_err(env_error)
    }

    /// One decision step of every environment: per environment (observation, reward,
    /// terminated, truncated, info, the first observation of the new episode after an
    /// auto-reset or None).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<i64>,
    ) -> PyResult<
        Vec<(
            Vec<f32>,
            f32,
            bool,
            bool,
            Bound<'py, PyDict>,
            Option<Vec<f32>>,
        )>,
    > {
        let actions = actions
            .into_iter()
            .map(action)
            .collect::<PyResult<Vec<_>>>()?;
        let env = slot(&mut self.env)
            .as_mut()
            .ok_or_else(|| PlatoonJoinError::new_err("step before reset"))?;
        let steps = py.detach(|| env.step(&actions)).map_err(env_error)?;
        steps
            .iter()
            .map(|s| {
                Ok((
                    observation(&s.step.observation),
                    s.step.reward,
                    s.step.terminated,
                    s.step.truncated,
                    info(py, &s.step)?,
                    s.reset_observation.as_ref().map(observation),
                ))
            })
            .collect()
    }

    /// Ends every SUMO.
    fn close(&mut self) {
        *slot(&mut self.env) = None;
    }
}

/// The action of decision step `i` in the binding benchmark: the same in Rust and in
/// Python (`platoon_join.bench`), mostly lane keeping with a lane change now and then.
const BENCH_ACTIONS: [usize; 7] = [3, 3, 1, 3, 5, 3, 0];

/// The actions of the binding benchmark, in order (Python steps the same sequence).
#[pyfunction]
fn bench_actions() -> Vec<usize> {
    BENCH_ACTIONS.to_vec()
}

/// The Rust environment alone: `decision_steps` steps of the benchmark's actions after a
/// reset (resetting again on truncation), no Python in between; the seconds the steps
/// took (resets included, as in the Python loop).
#[pyfunction]
#[pyo3(signature = (decision_steps, loads = (2000, 2000), seed = 0))]
fn bench_rust_env(
    py: Python<'_>,
    decision_steps: u64,
    loads: (u32, u32),
    seed: u64,
) -> PyResult<f64> {
    let cfg = config(loads, seed, "{}", None)?;
    py.detach(|| {
        let mut env = join_env::Env::new(cfg)?;
        env.reset()?;
        let started = std::time::Instant::now();
        for i in 0..decision_steps {
            let index = BENCH_ACTIONS
                .get((i % BENCH_ACTIONS.len() as u64) as usize)
                .copied()
                .unwrap_or(3);
            let step = env.step(Action::from_index(index).unwrap_or(Action::Hold))?;
            if step.truncated {
                env.reset()?;
            }
        }
        Ok(started.elapsed().as_secs_f64())
    })
    .map_err(env_error)
}

/// One layer as Python hands it over: `weight[out][in]` (PyTorch's `nn.Linear.weight`)
/// and `bias[out]`.
type PyLayer = (Vec<Vec<f32>>, Vec<f32>);

/// Writes a 15-32-64-64-32-6 network (for example a Stable-Baselines3 actor) as the
/// controller's flash blob at `path` (atomically), so the Rust side (`train eval
/// --policy model:PATH`, the car's controller, the firmware) runs it; the blob's length.
/// `kind` is dqn, ddqn or ppo (an actor's logits); `mean`/`std` an input normalisation.
#[pyfunction]
#[pyo3(signature = (path, layers, name, kind = "ppo", decision_steps = 0, mean = None, std = None))]
fn write_blob(
    path: std::path::PathBuf,
    layers: Vec<PyLayer>,
    name: &str,
    kind: &str,
    decision_steps: u64,
    mean: Option<Vec<f32>>,
    std: Option<Vec<f32>>,
) -> PyResult<usize> {
    use controller::blob::{self, ModelInfo, ModelKind, ModelName, TrainingMetadata};
    use controller::mlp::{Mlp, Normalisation, LAYER_COUNT, LAYER_SIZES};
    if layers.len() != LAYER_COUNT {
        return Err(PyValueError::new_err(format!(
            "{} layers given, the network has {LAYER_COUNT} ({LAYER_SIZES:?})",
            layers.len()
        )));
    }
    for (i, (w, b)) in layers.iter().enumerate() {
        let (inputs, outputs) = (LAYER_SIZES[i], LAYER_SIZES[i + 1]);
        if w.len() != outputs || w.iter().any(|row| row.len() != inputs) || b.len() != outputs {
            return Err(PyValueError::new_err(format!(
                "layer {i} must be weight[{outputs}][{inputs}] and bias[{outputs}]"
            )));
        }
    }
    let kind = match kind {
        "dqn" => ModelKind::Dqn,
        "ddqn" => ModelKind::Ddqn,
        "ppo" => ModelKind::PpoActor,
        other => {
            return Err(PyValueError::new_err(format!(
                "kind {other:?} is not dqn, ddqn or ppo"
            )))
        }
    };
    let normalisation = match (mean, std) {
        (None, None) => None,
        (Some(m), Some(s)) => {
            let (m, s): ([f32; OBSERVATION_LEN], [f32; OBSERVATION_LEN]) =
                match (m.try_into(), s.try_into()) {
                    (Ok(m), Ok(s)) => (m, s),
                    _ => {
                        return Err(PyValueError::new_err(format!(
                            "mean and std need {OBSERVATION_LEN} values each"
                        )))
                    }
                };
            Some(Normalisation::new(m, s).map_err(|e| PyValueError::new_err(e.to_string()))?)
        }
        _ => return Err(PyValueError::new_err("give both mean and std, or neither")),
    };
    let mlp = Mlp::from_fn(
        |l, row, col| layers[l].0[row][col],
        |l, row| layers[l].1[row],
    )
    .with_normalisation(normalisation);
    let info = ModelInfo {
        kind,
        name: ModelName::try_from(name).map_err(|_| {
            PyValueError::new_err(format!(
                "name {name:?} is longer than {} bytes",
                blob::NAME_CAPACITY
            ))
        })?,
        training: TrainingMetadata {
            decision_steps,
            source_revision: Default::default(),
        },
    };
    let bytes = blob::to_vec(&mlp, &info).map_err(|e| PyValueError::new_err(e.to_string()))?;
    join_env::write_atomic(&path, &bytes).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(bytes.len())
}

/// The six outputs of the blob at `path` (f32 or int8) for each observation, computed by
/// the controller's own network.
#[pyfunction]
fn blob_outputs(
    path: std::path::PathBuf,
    observations: Vec<[f32; OBSERVATION_LEN]>,
) -> PyResult<Vec<Vec<f32>>> {
    let bytes = std::fs::read(&path)
        .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
    let bad = |e: controller::blob::BlobError| {
        PyValueError::new_err(format!("{}: not a valid model blob: {e}", path.display()))
    };
    if bytes.starts_with(&controller::quant::MAGIC) {
        let (q, _) = controller::quant::load(&bytes).map_err(bad)?;
        Ok(observations.iter().map(|o| q.forward(o).to_vec()).collect())
    } else {
        let (mlp, _) = controller::blob::load(&bytes).map_err(bad)?;
        Ok(observations
            .iter()
            .map(|o| mlp.forward(o).to_vec())
            .collect())
    }
}

/// Length of the observation vector.
const OBSERVATIONS: usize = OBSERVATION_LEN;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_function(wrap_pyfunction!(observation_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(observation_names, m)?)?;
    m.add_function(wrap_pyfunction!(bench_actions, m)?)?;
    m.add_function(wrap_pyfunction!(bench_rust_env, m)?)?;
    m.add_function(wrap_pyfunction!(write_blob, m)?)?;
    m.add_function(wrap_pyfunction!(blob_outputs, m)?)?;
    m.add("PlatoonJoinError", m.py().get_type::<PlatoonJoinError>())?;
    m.add("OBSERVATION_LEN", OBSERVATIONS)?;
    m.add("ACTION_COUNT", controller::action::ACTION_COUNT)?;
    Ok(())
}
