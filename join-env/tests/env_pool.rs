//! `run_parallel` runs each environment exactly as a lone `Env` would (same seed, same
//! actions), and the episode prefetch does not change a trajectory.

use std::sync::Mutex;

use controller::{Action, Observation};
use join_env::seed::{derive, Stream};
use join_env::{run_parallel, Agent, Budget, Env, EnvConfig, EnvJob, Step};
use sim_bridge::scenario::LoadPair;

static SUMO: Mutex<()> = Mutex::new(());

fn cfg(seed: u64, prefetch: bool) -> EnvConfig {
    EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed,
        episode_decision_steps: Some(30),
        prefetch_episode: prefetch,
        ..EnvConfig::default()
    }
}

const PLAN: [Action; 6] = [
    Action::Hold,
    Action::Accelerate1,
    Action::Brake1,
    Action::Hold,
    Action::ChangeLane,
    Action::Brake2,
];

/// Plays PLAN in order and writes down what it sees.
struct Player {
    next: usize,
    seen: Vec<Observation>,
}

impl Agent for Player {
    fn act(&mut self, observation: &Observation) -> Action {
        self.seen.push(*observation);
        let a = PLAN[self.next % PLAN.len()];
        self.next += 1;
        a
    }
}

/// The observations acted on by a lone environment over `steps` decision steps.
fn lone(config: EnvConfig, steps: usize) -> Vec<Observation> {
    let mut e = Env::new(config).unwrap();
    let mut obs = e.reset().unwrap();
    let mut seen = Vec::new();
    for i in 0..steps {
        seen.push(obs);
        let s: Step = e.step(PLAN[i % PLAN.len()]).unwrap();
        obs = if s.truncated {
            e.reset().unwrap()
        } else {
            s.observation
        };
    }
    seen
}

#[test]
fn parallel_envs_match_lone_envs_and_prefetch_changes_nothing() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    // 35 steps per env: one reset after 30 (a prefetched episode), odd total split 36 + 35.
    let jobs = EnvJob::split(&cfg(20, true), 2, Budget::DecisionSteps(71));
    let runs = run_parallel(
        jobs,
        |_| Player {
            next: 0,
            seen: Vec::new(),
        },
        |_, _| {},
    )
    .unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0].counts.decision_steps, 36);
    assert_eq!(runs[1].counts.decision_steps, 35);
    assert_eq!(runs[0].counts.episodes, 2);
    assert!(runs[0].timing.background > std::time::Duration::ZERO);
    // Environment i runs the i-th environment seed of the set's seed.
    let env_seed = |i| derive(20, Stream::Environment, i);
    assert_eq!(runs[0].agent.seen, lone(cfg(env_seed(0), false), 36));
    assert_eq!(runs[1].agent.seen, lone(cfg(env_seed(1), true), 35));
    assert_ne!(runs[0].agent.seen[..35], runs[1].agent.seen[..]);
}

#[test]
fn an_event_budget_stops_after_that_many_outcomes() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let jobs = vec![EnvJob {
        config: cfg(5, true),
        budget: Budget::Events(3),
    }];
    let runs = run_parallel(jobs, |_| |_: &Observation| Action::ChangeLane, |_, _| {}).unwrap();
    let c = runs[0].counts;
    assert_eq!(c.finished(), 3);
    // The step that ended the third event already started the next one.
    assert_eq!(c.started, 4);
    assert!(c.decision_steps >= 3);
}

/// The SUMO processes this test process started that are still there.
fn sumo_children() -> Vec<i32> {
    let me = std::process::id() as i32;
    procfs::process::all_processes()
        .unwrap()
        .flatten()
        .filter_map(|p| p.stat().ok())
        .filter(|s| s.ppid == me && s.comm.starts_with("sumo"))
        .map(|s| s.pid)
        .collect()
}

/// Dropping an environment stops the episode it was preparing in the background: when
/// the drop returns, no SUMO of it is left (the prefetching one included).
#[test]
fn dropping_an_environment_ends_the_prefetching_sumo() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    // A long warm-up: the next episode is still warming up when the first has its joiner.
    let config = EnvConfig {
        warmup_steps: 8_000,
        ..cfg(8, true)
    };
    let mut e = Env::new(config).unwrap();
    e.reset().unwrap();
    // The prefetching SUMO starts after its scenario files are written.
    let started = std::time::Instant::now();
    while sumo_children().len() < 2 {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(30),
            "no prefetching SUMO beside the episode's: {:?}",
            sumo_children()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    drop(e);
    assert_eq!(sumo_children(), Vec::<i32>::new());
}

/// A load schedule picks each episode's loads (the prefetched episodes' too), the
/// environment says which it runs, and a truncated episode's SUMO is closed at once.
#[test]
fn a_load_schedule_sets_each_episodes_loads() {
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let pairs = [
        LoadPair::new(500, 2000),
        LoadPair::new(2000, 500),
        LoadPair::new(1000, 1000),
    ];
    let mut e = Env::new(EnvConfig {
        episode_decision_steps: Some(3),
        ..cfg(9, true)
    })
    .unwrap();
    e.set_load_schedule(Box::new(move |episode: u64| pairs[episode as usize % 3]));
    for pair in pairs {
        e.reset().unwrap();
        assert_eq!(e.loads(), pair);
        assert_eq!(e.world().unwrap().scenario().config().load, pair);
        while !e.step(Action::Hold).unwrap().truncated {}
        assert!(e.world().is_none(), "SUMO still open after the episode");
    }
    assert_eq!(e.counters().episodes, 3);
}

/// With `pin_cpu`, the environment's thread and its episode's SUMO run on that CPU only.
#[cfg(target_os = "linux")]
#[test]
fn pinning_puts_the_thread_and_its_sumo_on_one_cpu() {
    use rustix::process::Pid;
    use rustix::thread::sched_getaffinity;
    let _g = SUMO.lock().unwrap_or_else(|e| e.into_inner());
    let cpu = if sched_getaffinity(None).unwrap().count() > 1 {
        1
    } else {
        0
    };
    std::thread::spawn(move || {
        let mut e = Env::new(EnvConfig {
            pin_cpu: Some(cpu),
            ..cfg(11, false)
        })
        .unwrap();
        e.reset().unwrap();
        let mine = sched_getaffinity(None).unwrap();
        assert!(mine.count() == 1 && mine.is_set(cpu));
        let sumo = e.world().unwrap().sumo_pid().unwrap();
        let pid = Pid::from_raw(sumo as i32).unwrap();
        let theirs = sched_getaffinity(Some(pid)).unwrap();
        assert!(theirs.count() == 1 && theirs.is_set(cpu), "SUMO not pinned");
    })
    .join()
    .unwrap();
}
