//! Command line of the `train` binary (clap derive) and the parsing of its values. It lives
//! in the library so that tests can read the commands and flags the binary accepts
//! (`Cli::command()`, clap's `CommandFactory`).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use controller::shield::{BrakingModel, RuleSet, ShieldConfig, ShieldMode, TtcThresholds};
use join_env::loads::{parse_load, parse_loads, LoadSelection};
use join_env::EnvSettings;
use sim_bridge::scenario::{LoadPair, ScenarioFile};
use sim_bridge::world::WorldConfig;

/// Platoon joining on real SUMO: evaluation, environment benchmarks and (with the
/// `training` feature) learning.
#[derive(Debug, Parser)]
#[command(name = "train", version, about)]
pub struct Cli {
    /// End with one line of JSON on stdout holding the results (or the error).
    #[arg(long, global = true)]
    pub json: bool,
    /// Log filter in tracing's env-filter syntax (RUST_LOG wins when set). Default: `info`
    /// for `learn`, `bench-learn` and `study` (their log is the run's progress record),
    /// `warn` for the others (their progress is a bar on a terminal, their results go to
    /// stdout).
    #[arg(long, global = true, value_name = "FILTER")]
    pub log: Option<String>,
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

impl Cli {
    /// The log filter to use unless RUST_LOG is set: `--log`, else the subcommand's
    /// [`Command::default_log_filter`].
    pub fn log_filter(&self) -> &str {
        self.log
            .as_deref()
            .unwrap_or_else(|| self.command.default_log_filter())
    }
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Runs a fixed policy for N join events per load pair and reports the outcome rates.
    Eval(Box<EvalArgs>),
    /// Puts `train eval` results side by side: success and collision rates per load pair
    /// with Wilson 95 % intervals (markdown) and a success-rate figure (SVG and PNG).
    Compare(CompareArgs),
    /// Replays a trace of `train eval --runtime controller --trace` through fresh
    /// controllers and checks that every tick commands what the trace holds, bit for bit.
    Replay(ReplayArgs),
    /// Draws one event of a trace of `train eval --runtime controller --trace` as a
    /// time-space diagram with speeds and the joiner's acceleration (SVG, PNG, CSV).
    Show(ShowArgs),
    /// How far policies carry: `train eval` over a grid of scenarios (one or two scenario
    /// fields and their values) for each policy, then one table and a heat map.
    Generalise(Box<GeneraliseArgs>),
    /// Measures environment decision steps per second against bare SUMO.
    BenchEnv(Box<BenchArgs>),
    /// Trains DQN, Double DQN or PPO on the environment (needs the `training` feature).
    Learn(LearnArgs),
    /// Runs a study file: every variant x training seed trained, its policy evaluated;
    /// skips what is done, resumes what was cut off (needs `training`).
    Study(StudyArgs),
    /// Draws a run's training curves (SVG) into its folder (needs `training`).
    Plot(PlotArgs),
    /// Times a short learning run: wall time per 1e5 decision steps and the shares of the
    /// environments, the updates and the weight copies (needs `training`).
    BenchLearn(BenchLearnArgs),
    /// Writes a run's policy as the controller's flash blob plus a `.safetensors` copy
    /// (needs `training`).
    Export(ExportArgs),
    /// Quantises a model to the int8 policy (int8 weights, per-output-channel scales):
    /// calibrates on the decisions of recorded traces, writes its blob and measures how
    /// often it decides like the f32 model on other traces.
    Quantise(QuantiseArgs),
}

impl Command {
    /// The log filter without `--log`: `info` where the log is the progress record (a
    /// learning run or a study, also without a terminal), `warn` where a progress bar and
    /// the printed results say what happens, so no log line falls between the tables.
    pub fn default_log_filter(&self) -> &'static str {
        match self {
            Command::Learn(_) | Command::BenchLearn(_) | Command::Study(_) => "info",
            Command::Eval(_)
            | Command::Compare(_)
            | Command::Replay(_)
            | Command::Show(_)
            | Command::Generalise(_)
            | Command::BenchEnv(_)
            | Command::Plot(_)
            | Command::Export(_)
            | Command::Quantise(_) => "warn",
        }
    }
}

/// `train quantise` arguments.
#[derive(Debug, Args)]
pub struct QuantiseArgs {
    /// The f32 model blob.
    #[arg(long, value_name = "FILE.blob")]
    pub model: PathBuf,
    /// Traces to calibrate on (`train eval --runtime controller --trace` files or their
    /// folder), recorded with this model; repeatable.
    #[arg(long, required = true, value_name = "TRACE|DIR")]
    pub calibration: Vec<PathBuf>,
    /// Other traces to measure on; repeatable.
    #[arg(long, required = true, value_name = "TRACE|DIR")]
    pub measure: Vec<PathBuf>,
    /// Where the int8 blob goes (its report goes next to it, with `.json` added).
    #[arg(long, value_name = "FILE.blob")]
    pub out: PathBuf,
    /// The int8 blob's name (default: the model's with `-int8`).
    #[arg(long)]
    pub name: Option<String>,
}

/// `train replay` arguments.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The trace file (`controller::trace` format).
    #[arg(value_name = "TRACE")]
    pub trace: PathBuf,
    /// The policy to replay with: scripted or model:PATH (default: the one the trace
    /// names; a random policy's draws are not in the trace, so it cannot be replayed).
    #[arg(long, value_parser = parse_policy, value_name = "scripted|model:PATH")]
    pub policy: Option<EvalPolicy>,
}

/// `train show` arguments.
#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The trace file (`controller::trace` format).
    #[arg(value_name = "TRACE")]
    pub trace: PathBuf,
    /// Which event of the trace, 0 the first.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub event: usize,
    /// Where `event-N.svg`, `event-N.png` and `event-N.csv` go.
    #[arg(long, default_value = "out/show", value_name = "DIR")]
    pub out: PathBuf,
}

/// `train compare` arguments.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// `train eval` output folders (each holds a `summary.json`), in column order.
    #[arg(required = true, num_args = 1.., value_name = "EVAL_DIR")]
    pub evals: Vec<PathBuf>,
    /// Where `compare.md`, `compare.json`, `compare.svg` and `compare.png` go.
    #[arg(long, default_value = "out/compare", value_name = "DIR")]
    pub out: PathBuf,
}

/// `train learn` arguments.
#[derive(Debug, Args)]
pub struct LearnArgs {
    /// The learner: DQN, Double DQN or PPO.
    #[arg(long, value_name = "dqn|ddqn|ppo")]
    pub algo: crate::learn::Algo,
    /// The run's configuration (TOML; every key optional, defaults from the paper).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Environments in parallel (overrides the config's `envs`).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64), value_name = "K")]
    pub envs: Option<u16>,
    /// Decision steps to train for (overrides the config's `decision_steps`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), value_name = "N")]
    pub decision_steps: Option<u64>,
    /// The run folder.
    #[arg(long, default_value = "runs/learn", value_name = "DIR")]
    pub out: PathBuf,
    /// Continue the run in `--out` from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
}

/// `train study` arguments.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// The study file (TOML; `studies/paper.toml` is the paper's).
    #[arg(value_name = "FILE.toml")]
    pub file: PathBuf,
    /// The study folder (trials, their runs and evaluations).
    #[arg(long, default_value = "runs/study", value_name = "DIR")]
    pub out: PathBuf,
    /// Print the plan and every trial's state; run nothing.
    #[arg(long)]
    pub plan: bool,
    /// Write the report of what is finished and run nothing (any build): into the study's
    /// `results` folder's `report/`, or `--out`'s `report/` without one. A study run ends
    /// with it too.
    #[arg(long, conflicts_with = "plan")]
    pub report: bool,
    /// Run only this trial (`VARIANT/seed-S`, as `--plan` names them), no report: for a
    /// scheduler that places the trials itself (the Ray driver, docs/CLI.md)
    #[arg(long, value_name = "VARIANT/seed-S", conflicts_with_all = ["plan", "report"])]
    pub trial: Option<String>,
    /// Stop (as on SIGTERM: the running child checkpoints) when the process that started
    /// this one ends, so a scheduler's lost worker leaves no trial running behind it
    #[arg(long)]
    pub with_parent: bool,
    /// Trials run at once, taken in plan order: each is its learning run's environments
    /// (`envs` SUMO processes) and learner, which leave CPU idle while the environments
    /// wait for each other, so 2 on a 2-core machine finish a study sooner (docs/PERFORMANCE.md)
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64), value_name = "N", conflicts_with_all = ["plan", "report", "trial"])]
    pub jobs: u16,
}

/// `train bench-learn` arguments.
#[derive(Debug, Args)]
pub struct BenchLearnArgs {
    /// The learner: DQN, Double DQN or PPO.
    #[arg(long, value_name = "dqn|ddqn|ppo")]
    pub algo: crate::learn::Algo,
    /// Decision steps to time (after DQN's replay warm-up, updates run every step).
    #[arg(long, default_value_t = 20_480, value_parser = clap::value_parser!(u64).range(1..), value_name = "N")]
    pub decision_steps: u64,
    /// Environments in parallel.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=64), value_name = "K")]
    pub envs: u16,
}

/// `train plot` arguments.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The run folder.
    pub run: PathBuf,
}

/// `train export` arguments.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The run folder.
    pub run: PathBuf,
    /// The blob to write (the `.safetensors` copy goes next to it).
    #[arg(long, value_name = "FILE.blob")]
    pub out: PathBuf,
    /// Which policy: the best by evaluation, or the last.
    #[arg(long, value_enum, default_value_t = RunPolicy::Best, value_name = "best|last")]
    pub which: RunPolicy,
    /// The model's name in the blob (at most 32 bytes; default: the file stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Also evaluate it over the 16 load pairs and write its model card (`NAME.md`).
    #[arg(long)]
    pub card: bool,
    /// Finished events per load pair for the card.
    #[arg(long, default_value_t = 100, value_name = "N")]
    pub card_events: u64,
    /// Seed of the card's evaluation (held out from training's seeds).
    #[arg(long, default_value_t = 20_261_215)]
    pub card_seed: u64,
    /// A paragraph for the card (say, that the run stopped short of its budget).
    #[arg(long, value_name = "TEXT")]
    pub note: Option<String>,
}

/// The policy `train eval` runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EvalPolicy {
    /// The rule-based baseline.
    Scripted,
    /// Uniformly random actions.
    Random,
    /// A trained network from a flash blob, acting greedily.
    Model(PathBuf),
}

impl EvalPolicy {
    /// The name in reports: `scripted`, `random` or `model:PATH`.
    pub fn name(&self) -> String {
        match self {
            EvalPolicy::Scripted => "scripted".into(),
            EvalPolicy::Random => "random".into(),
            EvalPolicy::Model(path) => format!("model:{}", path.display()),
        }
    }
}

impl serde::Serialize for EvalPolicy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

fn parse_frame_faults(text: &str) -> Result<join_env::car::frame_faults::FrameFaultSpec, String> {
    text.parse()
        .map_err(|e: join_env::car::spec::SpecError| e.to_string())
}

fn parse_faults(text: &str) -> Result<join_env::car::faults::FaultSpec, String> {
    text.parse()
        .map_err(|e: join_env::car::spec::SpecError| e.to_string())
}

/// Reads and checks a scenario file.
pub fn parse_scenario(text: &str) -> Result<ScenarioFile, String> {
    ScenarioFile::read(std::path::Path::new(text)).map_err(|e| e.to_string())
}

/// Parses `scripted`, `random` or `model:PATH`.
pub fn parse_policy(text: &str) -> Result<EvalPolicy, String> {
    match text {
        "scripted" => Ok(EvalPolicy::Scripted),
        "random" => Ok(EvalPolicy::Random),
        other => match other.strip_prefix("model:") {
            Some(path) if !path.is_empty() => Ok(EvalPolicy::Model(PathBuf::from(path))),
            _ => Err(format!(
                "unknown policy {other:?}: use scripted, random or model:PATH (a flash blob)"
            )),
        },
    }
}

/// Which of a run's policies `train export` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunPolicy {
    /// The best by the run's evaluations (`policy-best.blob`).
    Best,
    /// The last one written (`policy-last.blob`).
    Last,
}

impl RunPolicy {
    /// The run folder's file stem of this policy: `policy-best` or `policy-last`.
    pub fn file_stem(self) -> &'static str {
        match self {
            RunPolicy::Best => "policy-best",
            RunPolicy::Last => "policy-last",
        }
    }
}

/// Which policy drives the joiner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// The rule-based baseline (controller::baseline).
    Scripted,
    /// Uniformly random actions from a seeded RNG.
    Random,
}

/// What runs the joins of an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Runtime {
    /// The RL environment (`join_env`), as in training.
    Env,
    /// The car's controller (`controller::Controller`) fed with the car's messages
    /// (`join_env::car`): the join lifecycle is the firmware's.
    Controller,
    /// The car's controller behind the CAN bus, in process: the messages as frames of
    /// `can/dbc/platoon.dbc`, through the ECU node's receive checks and decoder
    /// (`can::Ecu`), and its command decoded from its own frames (docs/CAN.md).
    Can,
    /// The car's controller as an ECU program (`pj-ecu`, one per event) on a SocketCAN
    /// interface (`--can-interface`): the frames cross a real bus. Where the kernel has
    /// no SocketCAN, run it inside `hil/vm/vcan-vm.sh` (docs/CAN.md).
    Vcan,
}

impl EvalArgs {
    /// The load pairs to run, in `--loads` order, each with its place in `--loads` (which
    /// gives its seed): all of them, or those `--only` names; an `--only` pair that is not
    /// among `--loads` is an error naming it.
    pub fn pairs_to_run(&self) -> Result<Vec<(usize, LoadPair)>, String> {
        let Some(only) = &self.only else {
            return Ok(self.loads.0.iter().copied().enumerate().collect());
        };
        if let Some(missing) = only.0.iter().find(|l| !self.loads.0.contains(l)) {
            return Err(format!(
                "--only {missing}: not among --loads, whose places give the pairs their seeds"
            ));
        }
        Ok(self
            .loads
            .0
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, l)| only.0.contains(l))
            .collect())
    }
}

impl ShieldRuleArgs {
    /// The braking model to run: `--shield-braking`, or the default of `--shield-rules`.
    pub fn braking(&self) -> BrakingModel {
        self.shield_braking
            .unwrap_or_else(|| BrakingModel::default_for(self.shield_rules))
    }
}

impl Runtime {
    /// True for the runtimes with the car's controller in the loop.
    pub fn is_car(self) -> bool {
        matches!(self, Runtime::Controller | Runtime::Can | Runtime::Vcan)
    }
}

/// `train eval` arguments.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Policy to evaluate: scripted, random, or model:PATH (a trained flash blob).
    #[arg(long, value_parser = parse_policy, value_name = "scripted|random|model:PATH")]
    pub policy: EvalPolicy,
    /// Load pairs: `all` (the 16 of docs/MDP.md, Road and traffic), `M,P`, or several `M,P;M,P`.
    #[arg(long, value_parser = parse_loads, value_name = "all|M,P[;M,P...]")]
    pub loads: LoadSelection,
    /// The traffic: a scenario file (`scenarios/*.toml`, docs/SCENARIOS.md); default the
    /// paper's. Every load pair is checked against it before anything runs.
    #[arg(long, value_parser = parse_scenario, value_name = "FILE")]
    pub scenario: Option<ScenarioFile>,
    /// Join events to finish per load pair.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), value_name = "N")]
    pub events: u64,
    /// Run only these pairs of `--loads`, each on the seed of its place there: the same
    /// rows as in the whole run, without the others (e.g. `--loads all --only 1500,1000`
    /// to trace one row of an evaluation of all 16). Each must be among `--loads`.
    #[arg(long, value_parser = parse_loads, value_name = "M,P[;M,P...]")]
    pub only: Option<LoadSelection>,
    /// What runs the joins: env (the RL environment), controller (the car's controller
    /// in the loop, one simulation step per tick; `--coarse-steps` does not apply) or can
    /// (the same behind the CAN codec: frames in process) or vcan (an ECU program on a
    /// SocketCAN bus).
    #[arg(long, value_enum, default_value_t = Runtime::Env)]
    pub runtime: Runtime,
    /// How long after the landing behind the target the gap may take to close before
    /// the event fails as gap-not-closed, s (every runtime; docs/MDP.md, Events).
    #[arg(long, default_value_t = join_env::ManeuverSettings::DEFAULT.gap_closing_limit_s, value_parser = parse_positive_seconds, value_name = "S")]
    pub gap_closing_s: f32,
    /// Also write `decisions.csv`: every decision, with what the shield let through and
    /// why not, the reward and the outcome on the decision that ended its event (the
    /// environment runtime's; the car's controller records its own with `--trace`).
    #[arg(long)]
    pub decisions: bool,
    /// With `--runtime controller`: also record every message the car's controllers
    /// received and every command they returned, with timestamps, into DIR: one file per
    /// load pair and environment, `trace-M-P-envI.pjt` (format: `controller::trace`,
    /// version 3), each written when its pair finishes; `train replay` checks one.
    #[arg(long, value_name = "DIR")]
    pub trace: Option<PathBuf>,
    /// With `--runtime controller`: message faults between the world and the car, e.g.
    /// `drop=0.1` or `delay=200` (keys: drop, drop.ego, drop.sensor, drop.v2v, delay,
    /// dup, reorder, freeze, freeze-ms, corrupt, clock-back; see `join_env::car::faults`).
    #[arg(long, value_parser = parse_faults, value_name = "SPEC")]
    pub faults: Option<join_env::car::faults::FaultSpec>,
    /// With `--runtime can` or `vcan`: frame faults on the bus between the world and the
    /// ECU, e.g.
    /// `drop=0.1`, `delay=200` or `crc=0.01` (keys: drop, delay, dup, reorder, crc,
    /// repeat, skip, flip, stop=MESSAGE@MS; see `join_env::car::frame_faults`).
    #[arg(long, value_parser = parse_frame_faults, value_name = "SPEC")]
    pub frame_faults: Option<join_env::car::frame_faults::FrameFaultSpec>,
    /// With `--runtime vcan`: the SocketCAN interface.
    #[arg(long, default_value = "vcan0", value_name = "IFACE")]
    pub can_interface: String,
    /// With `--runtime vcan`: the ECU program (default: `pj-ecu` next to this program;
    /// build it with `cargo build --release -p hil-ecu`).
    #[arg(long, value_name = "PATH")]
    pub ecu: Option<PathBuf>,
    /// With `--runtime vcan`: write a candump log of every frame into DIR, one file per
    /// load pair and environment (`can-M-P-envI.log`).
    #[arg(long, value_name = "DIR")]
    pub can_log: Option<PathBuf>,
    /// Safety shield mode: off, veto (a refused action abandons the attempt, the paper)
    /// or substitute (the safest admissible action replaces it).
    #[arg(long, default_value_t = ShieldMode::Off, value_name = "off|veto|substitute")]
    pub shield: ShieldMode,
    /// The shield's rule set and braking model.
    #[command(flatten)]
    pub rules: ShieldRuleArgs,
    /// Least TTC before a lane change, s.
    #[arg(long, default_value_t = TtcThresholds::DEFAULT.lane_change, value_parser = parse_seconds, value_name = "S")]
    pub ttc_lane_change: f32,
    /// Least bumper-to-bumper gap to the landing neighbours before a lane change, m (ttc
    /// and both rule sets; paper-ttc only asks for a positive gap).
    #[arg(long, default_value_t = ShieldConfig::DEFAULT.lane_change_min_gap, value_parser = parse_metres, value_name = "M")]
    pub lane_change_min_gap: f32,
    /// Least TTC to the mixed-lane neighbours before a lane-keeping action, s.
    #[arg(long, default_value_t = TtcThresholds::DEFAULT.keep_lane, value_parser = parse_seconds, value_name = "S")]
    pub ttc_keep_lane: f32,
    /// Environments in parallel per load pair (independent, one SUMO each); they share
    /// the events; environment i takes the i-th environment seed of its load pair, so
    /// `--envs 1` runs the first environment of any larger K.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64), default_value_t = 1, value_name = "K")]
    pub envs: u16,
    /// Output folder: created and checked before anything runs; the result files are
    /// written again as one set after every finished load pair, so an error or Ctrl-C
    /// later (exit code 130) keeps the pairs already done.
    #[arg(long, default_value = "out/eval", value_name = "DIR")]
    pub out: PathBuf,
    /// The world's options.
    #[command(flatten)]
    pub world: WorldArgs,
    /// Equip every vehicle with SUMO's SSM device (TTC and DRAC, SSM's thresholds 3 s and
    /// 3 m/s²) and count the conflicts of the events' joiners, during and after their
    /// events, beside SUMO's collision output (docs/MDP.md, Events). Slows SUMO down.
    #[arg(long)]
    pub ssm: bool,
    /// Master seed (SUMO seeds, joiner choice, random policy).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Watch the joins: the first environment of each load pair runs in sumo-gui (the
    /// others stay headless), the view following the joiner (red), its target yellow, the
    /// next platoon's leader purple, the landing neighbours white. Needs an X display
    /// (DISPLAY); the results are those of the same run without it.
    #[arg(long)]
    pub gui: bool,
    /// With --gui: least wall time per simulation step, ms (default: the step length,
    /// real time; 0: as fast as sumo-gui draws). The warm-up goes at this pace too.
    #[arg(long, requires = "gui", value_name = "MS")]
    pub gui_delay_ms: Option<u64>,
    /// With --gui: save a 1200x300 screenshot of the first join into FILE (its extension
    /// picks the format: .png), --gui-screenshot-after s after its joiner was chosen.
    #[arg(long, requires = "gui", value_name = "FILE.png")]
    pub gui_screenshot: Option<PathBuf>,
    /// With --gui-screenshot: when it is taken, s into the first join.
    #[arg(long, requires = "gui_screenshot", default_value_t = 5.0, value_parser = parse_seconds, value_name = "S")]
    pub gui_screenshot_after: f32,
}

/// `train generalise` arguments.
#[derive(Debug, Args)]
pub struct GeneraliseArgs {
    /// A policy to evaluate, scripted, random or model:PATH; repeat the flag for several.
    #[arg(long = "policy", required = true, value_parser = parse_policy, value_name = "scripted|random|model:PATH")]
    pub policies: Vec<EvalPolicy>,
    /// A grid axis: a scenario field (dotted as a scenario file nests it) and its values,
    /// `KEY=V1,V2,...` (TOML values; a bare word is a string), e.g.
    /// `mixed_cav_share=0.25,0.5,0.75` or `hdv.car_following=idm,krauss,eidm`; one or two.
    #[arg(long = "axis", required = true, num_args = 1, value_parser = crate::report::generalise::parse_axis, value_name = "KEY=V1,V2,...")]
    pub axes: Vec<crate::report::generalise::GridAxis>,
    /// The scenario every cell starts from (default the paper's).
    #[arg(long, value_parser = parse_scenario, value_name = "FILE")]
    pub scenario: Option<ScenarioFile>,
    /// Load pairs of every cell: `all`, `M,P` or `M,P;M,P`.
    #[arg(long, default_value = "all", value_parser = parse_loads, value_name = "all|M,P[;M,P...]")]
    pub loads: LoadSelection,
    /// Join events to finish per load pair and cell.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), value_name = "N")]
    pub events: u64,
    /// Safety shield mode (as `train eval`'s).
    #[arg(long, default_value_t = ShieldMode::Substitute, value_name = "off|veto|substitute")]
    pub shield: ShieldMode,
    /// The shield's rule set and braking model (as `train eval`'s).
    #[command(flatten)]
    pub rules: ShieldRuleArgs,
    /// Environments in parallel per load pair.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64), default_value_t = 1, value_name = "K")]
    pub envs: u16,
    /// Master seed of every cell's evaluation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// What runs the joins: env (the RL environment) or controller (the car's controller
    /// in the loop, which `--faults` needs).
    #[arg(long, value_enum, default_value_t = Runtime::Env)]
    pub runtime: Runtime,
    /// With `--runtime controller`: message faults and sensor noise between the world and
    /// the car (as `train eval --faults`), e.g. `radar.range-sd=0.2,gnss-sd=1.5,v2v.age=100`.
    #[arg(long, value_parser = parse_faults, value_name = "SPEC")]
    pub faults: Option<join_env::car::faults::FaultSpec>,
    /// Output folder: `cells/CELL/POLICY/` (each a `train eval` folder, kept as it
    /// finishes and not run again when complete) and `report/`.
    #[arg(long, default_value = "out/generalise", value_name = "DIR")]
    pub out: PathBuf,
    /// The world's options (as `train eval`'s).
    #[command(flatten)]
    pub world: WorldArgs,
}

/// `train bench-env` arguments.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The load pair `M,P`.
    #[arg(long, value_parser = parse_load, value_name = "M,P")]
    pub loads: LoadPair,
    /// The traffic: a scenario file (docs/SCENARIOS.md); default the paper's.
    #[arg(long, value_parser = parse_scenario, value_name = "FILE")]
    pub scenario: Option<ScenarioFile>,
    /// Decision steps to run in total (over all environments).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), value_name = "N")]
    pub decision_steps: u64,
    /// Policy that picks the actions.
    #[arg(long, value_enum, default_value_t = PolicyKind::Random)]
    pub policy: PolicyKind,
    /// Environments in parallel (independent: one thread and one SUMO each).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64), default_value_t = 1, value_name = "K")]
    pub envs: u16,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip timing bare SUMO.
    #[arg(long)]
    pub no_bare_sumo: bool,
    /// With several environments, skip the run of one environment alone (the scaling).
    #[arg(long)]
    pub no_baseline: bool,
    /// Do not also time the car's controller driving the same scenarios (one
    /// environment, one simulation step per tick) after the environment run.
    #[arg(long)]
    pub no_controller_loop: bool,
    /// Pin environment i and its SUMO to CPU i (modulo the CPU count).
    #[arg(long)]
    pub pin: bool,
    /// Do not prepare the next episode in the background (one SUMO per env strictly).
    #[arg(long)]
    pub no_prefetch: bool,
    /// The world's options, as `train eval`'s.
    #[command(flatten)]
    pub world: WorldArgs,
}

/// The shield's rule set and braking model; one definition for the commands that run a
/// shield (`train eval`, `train generalise`, whose shield modes default differently).
#[derive(Debug, Clone, Copy, PartialEq, Args)]
pub struct ShieldRuleArgs {
    /// The shield's rules: ttc (TTC and at least --lane-change-min-gap to the landing
    /// neighbours pp and fp before a lane change; keep-lane TTC, and the DRAC of the vehicle
    /// behind and of the joiner behind pm; docs/MDP.md section 7), paper-ttc (the paper's:
    /// lane change against the target and lf, keep-lane TTC only), rss, or both (ttc and
    /// rss).
    #[arg(long, default_value_t = RuleSet::Ttc, value_name = "ttc|paper-ttc|rss|both")]
    pub shield_rules: RuleSet,
    /// How the keep-lane braking rule (ttc and both rule sets) models the joiner: lagged
    /// (the default with those sets: the action runs its course through the engine lag,
    /// then the strongest braking, with 1 m to spare; a tailgating joiner may not
    /// accelerate) or immediate (at its end-of-action speed now, braking after the engine
    /// lag; what the paper's study ran, and the default with paper-ttc and rss, which
    /// have no braking rule and refuse lagged; docs/MDP.md section 7).
    #[arg(long, value_name = "immediate|lagged")]
    pub shield_braking: Option<BrakingModel>,
}

/// The world's options: how the world steps SUMO and what it adds to SUMO's control of the
/// mixed-lane CAVs; one definition for every command that builds a world (`train eval`,
/// `train generalise`, `train bench-env`). The defaults are the paper's world, but for the
/// release guard of the commands that judge a policy ([`EVALUATION_RELEASE_GUARD_S`]).
#[derive(Debug, Clone, Copy, PartialEq, Args)]
pub struct WorldArgs {
    /// Most simulation steps per TraCI round trip (1: exact single stepping).
    #[arg(long, default_value_t = WorldConfig::DEFAULT_MAX_COARSE_STEPS, value_parser = clap::value_parser!(u32).range(1..=i64::from(WorldConfig::MAX_COARSE_STEPS_LIMIT)), value_name = "N")]
    pub coarse_steps: u32,
    /// The world's release guard: for at most S seconds (within the 10 s release cooldown)
    /// a joiner released on the mixed lane is driven by the car's cruise law, SUMO's ACC
    /// with a collision-avoidance floor, until it is calm; then SUMO's ACC takes it back
    /// (docs/MDP.md, Road and traffic). 0: SUMO's ACC at once, the paper's world. Default:
    /// 10 (the whole cooldown) in `train eval` and `train generalise`, which judge the car
    /// as it drives after a release; 0 in `train bench-env`, which times the learning world.
    #[arg(long, value_parser = parse_seconds, value_name = "S")]
    pub release_guard: Option<f32>,
    /// The world's floor for every mixed-lane CAV: one under SUMO's ACC is driven by the
    /// car's cruise law whenever staying behind the vehicle ahead needs more than CC's
    /// comfortable deceleration, until it is calm (docs/MDP.md, Road and traffic). Off:
    /// SUMO's ACC alone, the paper's world. On, the world steps singly (slower).
    #[arg(long)]
    pub mixed_cav_floor: bool,
}

/// The release guard of the commands that judge a policy (`train eval`, `train
/// generalise`) unless `--release-guard` says otherwise, s: the whole release cooldown,
/// so an ex-joiner drives under the car's own cruise law until it is calm, as the car
/// would (docs/DESIGN.md). Learning keeps the paper's world (0).
pub const EVALUATION_RELEASE_GUARD_S: f32 =
    sim_bridge::world::SelectionRules::RELEASE_COOLDOWN_S as f32;

impl WorldArgs {
    /// The paper's world, every option given: coarse steps at their default, no release
    /// guard, no floor.
    pub const PAPER: Self = Self {
        coarse_steps: WorldConfig::DEFAULT_MAX_COARSE_STEPS,
        release_guard: Some(0.0),
        mixed_cav_floor: false,
    };

    /// The options of a command that judges a policy: an absent release guard is
    /// [`EVALUATION_RELEASE_GUARD_S`].
    pub fn for_evaluation(self) -> Self {
        Self {
            release_guard: Some(self.release_guard.unwrap_or(EVALUATION_RELEASE_GUARD_S)),
            ..self
        }
    }

    /// `settings` with these options in place of its own (a release guard not given keeps
    /// `settings`' own).
    pub fn apply(self, settings: EnvSettings) -> EnvSettings {
        EnvSettings {
            coarse_steps: self.coarse_steps,
            release_guard_s: self.release_guard.unwrap_or(settings.release_guard_s),
            mixed_cav_floor: self.mixed_cav_floor,
            ..settings
        }
    }
}

/// Parses a threshold in seconds: finite and not negative.
pub fn parse_seconds(text: &str) -> Result<f32, String> {
    let value: f32 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(format!(
            "{text:?}: a threshold must be finite and not negative"
        ))
    }
}

/// Parses a duration in seconds that must be positive.
pub fn parse_positive_seconds(text: &str) -> Result<f32, String> {
    match parse_seconds(text)? {
        v if v > 0.0 => Ok(v),
        _ => Err(format!("{text:?}: must be more than 0 s")),
    }
}

/// Parses a distance in metres: finite and not negative.
pub fn parse_metres(text: &str) -> Result<f32, String> {
    let value: f32 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of metres"))?;
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(format!("{text:?}: a gap must be finite and not negative"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::error::ErrorKind;

    #[test]
    fn eval_command_line() {
        let cli = Cli::try_parse_from([
            "train", "eval", "--policy", "scripted", "--loads", "all", "--events", "20",
            "--shield", "veto", "--json",
        ])
        .unwrap();
        assert!(cli.json);
        let Command::Eval(args) = cli.command else {
            panic!("not eval")
        };
        assert_eq!(args.policy, EvalPolicy::Scripted);
        assert_eq!(
            parse_policy("model:models/ppo.blob"),
            Ok(EvalPolicy::Model("models/ppo.blob".into()))
        );
        assert!(parse_policy("model:").unwrap_err().contains("model:PATH"));
        assert!(parse_policy("greedy").unwrap_err().contains("\"greedy\""));
        assert_eq!(args.shield, ShieldMode::Veto);
        assert_eq!(args.rules.shield_rules, RuleSet::Ttc);
        assert_eq!(
            (args.rules.shield_braking, args.rules.braking()),
            (None, BrakingModel::Lagged)
        );
        assert_eq!(args.ttc_lane_change, 2.0);
        assert_eq!(args.ttc_keep_lane, 1.0);
        assert_eq!(args.lane_change_min_gap, 5.0);
        assert_eq!(args.events, 20);
        assert_eq!(args.loads.0.len(), 16);
        assert_eq!(args.out, PathBuf::from("out/eval"));
    }

    #[test]
    fn eval_generalise_and_bench_env_read_the_world_options_alike() {
        let world = |words: &[&str]| match Cli::try_parse_from(words).unwrap().command {
            Command::Eval(args) => args.world,
            Command::Generalise(args) => args.world,
            Command::BenchEnv(args) => args.world,
            _ => panic!("neither eval, generalise nor bench-env"),
        };
        let eval = [
            "train", "eval", "--policy", "random", "--loads", "all", "--events", "1",
        ];
        let generalise = [
            "train",
            "generalise",
            "--policy",
            "scripted",
            "--axis",
            "mixed_cav_share=0.25,0.5",
            "--events",
            "1",
        ];
        let bench = [
            "train",
            "bench-env",
            "--loads",
            "500,500",
            "--decision-steps",
            "1",
        ];
        let options = [
            "--coarse-steps",
            "1",
            "--release-guard",
            "4.5",
            "--mixed-cav-floor",
        ];
        let set = WorldArgs {
            coarse_steps: 1,
            release_guard: Some(4.5),
            mixed_cav_floor: true,
        };
        // A guard given is kept as given, 0 (the paper's world) too.
        assert_eq!(set.for_evaluation(), set);
        assert_eq!(WorldArgs::PAPER.for_evaluation(), WorldArgs::PAPER);
        for command in [&eval[..], &generalise, &bench] {
            assert_eq!(world(&[command, &options].concat()), set);
            let none = world(&[command, &["--release-guard", "0"]].concat());
            assert_eq!(none, WorldArgs::PAPER);
            // Not given: the paper's world but for the guard, which the command decides.
            let unset = world(command);
            assert_eq!(unset.release_guard, None);
            assert_eq!(
                unset.for_evaluation(),
                WorldArgs {
                    release_guard: Some(EVALUATION_RELEASE_GUARD_S),
                    ..WorldArgs::PAPER
                }
            );
            // Applied as it is (`train bench-env`), an unset guard keeps the learning
            // environment's own: the paper's world, field for field.
            assert_eq!(unset.apply(EnvSettings::default()), EnvSettings::default());
        }
        assert_eq!(EVALUATION_RELEASE_GUARD_S, 10.0);
        assert_eq!(
            WorldArgs::PAPER.apply(EnvSettings::default()),
            EnvSettings::default()
        );
        let applied = set.apply(EnvSettings::default());
        assert_eq!(
            (
                applied.coarse_steps,
                applied.release_guard_s,
                applied.mixed_cav_floor
            ),
            (1, 4.5, true)
        );
    }

    #[test]
    fn the_log_filter_is_warn_for_results_and_info_for_learning_unless_given() {
        let filter = |argv: &[&str]| Cli::try_parse_from(argv).unwrap().log_filter().to_string();
        let eval = [
            "train", "eval", "--policy", "scripted", "--loads", "all", "--events", "2",
        ];
        assert_eq!(filter(&eval), "warn");
        assert_eq!(filter(&["train", "compare", "a", "b"]), "warn");
        assert_eq!(filter(&["train", "learn", "--algo", "ppo"]), "info");
        let mut given = eval.to_vec();
        given.extend(["--log", "train=debug"]);
        assert_eq!(filter(&given), "train=debug");
        assert_eq!(
            filter(&["train", "--log", "error", "learn", "--algo", "dqn"]),
            "error"
        );
    }

    #[test]
    fn export_takes_the_best_or_the_last_policy_only() {
        let export = |which: &[&str]| {
            let mut argv = vec!["train", "export", "runs/a", "--out", "models/a.blob"];
            argv.extend_from_slice(which);
            Cli::try_parse_from(argv).map(|cli| match cli.command {
                Command::Export(args) => args.which.file_stem(),
                other => panic!("not export: {other:?}"),
            })
        };
        assert_eq!(export(&[]).unwrap(), "policy-best");
        assert_eq!(export(&["--which", "last"]).unwrap(), "policy-last");
        let err = export(&["--which", "latest"]).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidValue);
        assert!(err.to_string().contains("latest"), "{err}");
    }

    #[test]
    fn shield_options_parse_and_bad_values_are_named() {
        let parse = |extra: &[&str]| {
            let mut argv = vec!["train", "eval", "--policy", "random", "--loads", "500,2000"];
            argv.extend_from_slice(&["--events", "5"]);
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv)
        };
        let cli = parse(&[
            "--shield",
            "substitute",
            "--shield-rules",
            "paper-ttc",
            "--ttc-lane-change",
            "3.5",
            "--ttc-keep-lane",
            "0.5",
        ])
        .unwrap();
        let Command::Eval(args) = cli.command else {
            panic!("not eval")
        };
        assert_eq!(args.shield, ShieldMode::Substitute);
        assert_eq!(args.rules.shield_rules, RuleSet::PaperTtc);
        assert_eq!(
            args.rules.braking(),
            BrakingModel::Immediate,
            "paper-ttc has no braking rule"
        );
        let Command::Eval(asked) = parse(&["--shield-braking", "immediate"]).unwrap().command
        else {
            panic!("not eval")
        };
        assert_eq!(asked.rules.braking(), BrakingModel::Immediate, "asked for");
        assert_eq!((args.ttc_lane_change, args.ttc_keep_lane), (3.5, 0.5));
        let err = parse(&["--shield-rules", "paper"]).unwrap_err().to_string();
        assert!(
            err.contains("\"paper\"") && err.contains("paper-ttc"),
            "{err}"
        );
        let err = parse(&["--shield", "on"]).unwrap_err().to_string();
        assert!(
            err.contains("\"on\"") && err.contains("substitute"),
            "{err}"
        );
        let err = parse(&["--ttc-keep-lane=-1"]).unwrap_err().to_string();
        assert!(err.contains("not negative"), "{err}");
    }

    #[test]
    fn gui_options_need_gui() {
        let parse = |extra: &[&str]| {
            let mut argv = vec![
                "train",
                "eval",
                "--policy",
                "scripted",
                "--loads",
                "1000,1000",
            ];
            argv.extend_from_slice(&["--events", "1"]);
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv)
        };
        let cli = parse(&["--gui", "--gui-delay-ms", "0", "--gui-screenshot", "a.png"]).unwrap();
        let Command::Eval(args) = cli.command else {
            panic!("not eval")
        };
        assert!(args.gui);
        assert_eq!(args.gui_delay_ms, Some(0));
        assert_eq!(args.gui_screenshot, Some(PathBuf::from("a.png")));
        assert_eq!(args.gui_screenshot_after, 5.0);
        let Command::Eval(plain) = parse(&[]).unwrap().command else {
            panic!("not eval")
        };
        assert!(!plain.gui && plain.gui_delay_ms.is_none() && plain.gui_screenshot.is_none());
        for extra in [
            &["--gui-delay-ms", "50"][..],
            &["--gui-screenshot", "a.png"],
            &["--gui", "--gui-screenshot-after", "3"],
        ] {
            let err = parse(extra).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::MissingRequiredArgument, "{extra:?}");
            assert!(err.to_string().contains("--gui"), "{err}");
        }
    }

    #[test]
    fn bench_command_line_and_defaults() {
        let cli = Cli::try_parse_from([
            "train",
            "bench-env",
            "--loads",
            "2000,2000",
            "--decision-steps",
            "1000",
        ])
        .unwrap();
        let Command::BenchEnv(args) = cli.command else {
            panic!("not bench-env")
        };
        assert_eq!(args.loads, LoadPair::new(2000, 2000));
        assert_eq!(args.policy, PolicyKind::Random);
        assert_eq!(args.envs, 1);
        assert!(!args.no_bare_sumo);
    }

    #[test]
    fn bad_values_are_usage_errors() {
        let err = |args: &[&str]| Cli::try_parse_from(args).unwrap_err();
        let e = err(&[
            "train", "eval", "--policy", "scripted", "--loads", "1,2,3", "--events", "5",
        ]);
        assert_eq!(e.kind(), ErrorKind::ValueValidation);
        assert!(e.to_string().contains("M,P"), "{e}");
        let e = err(&[
            "train", "eval", "--policy", "scripted", "--loads", "all", "--events", "0",
        ]);
        assert_eq!(e.kind(), ErrorKind::ValueValidation);
        let e = err(&[
            "train", "eval", "--policy", "greedy", "--loads", "all", "--events", "5",
        ]);
        assert_eq!(e.kind(), ErrorKind::ValueValidation);
        assert!(e.to_string().contains("model:PATH"), "{e}");
        let e = err(&[
            "train",
            "bench-env",
            "--loads",
            "all",
            "--decision-steps",
            "5",
        ]);
        assert_eq!(e.kind(), ErrorKind::ValueValidation);
        let e = err(&[
            "train",
            "bench-env",
            "--loads",
            "1,1",
            "--decision-steps",
            "5",
            "--envs",
            "0",
        ]);
        assert_eq!(e.kind(), ErrorKind::ValueValidation);
        let e = err(&["train", "eval", "--loads", "all", "--events", "5"]);
        assert_eq!(e.kind(), ErrorKind::MissingRequiredArgument);
    }
}
