//! Preparing an episode (scenario files, SUMO start, warm-up), in the background while
//! the previous one runs (see the `env` module docs).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim_bridge::scenario::{draw_scenario, LoadPair, Scenario, ScenarioConfig, ScenarioError};
use sim_bridge::world::{World, WorldConfig, WorldError};

use crate::seed::{derive, Stream};

use super::{affinity, EnvConfig};

/// An episode being prepared on another thread.
pub(super) struct Prefetch {
    pub(super) episode: u64,
    pub(super) loads: LoadPair,
    pub(super) cancel: Arc<AtomicBool>,
    pub(super) handle: JoinHandle<Prepared>,
}

/// A world after its warm-up, and what preparing it cost.
pub(super) struct Prepared {
    pub(super) world: Result<World, WorldError>,
    pub(super) wall: Duration,
}

impl Prefetch {
    pub(super) fn start(cfg: &EnvConfig, episode: u64, loads: LoadPair) -> Option<Prefetch> {
        let cancel = Arc::new(AtomicBool::new(false));
        let (cfg, flag) = (cfg.clone(), Arc::clone(&cancel));
        let handle = std::thread::Builder::new()
            .name(format!("env-prefetch-{episode}"))
            .spawn(move || {
                // Off the environment's CPU: the warm-up runs on whatever core is free.
                if cfg.pin_cpu.is_some() {
                    affinity::set(0, None);
                }
                let started = Instant::now();
                let world = prepare_world(&cfg, episode, loads, &flag);
                Prepared {
                    world,
                    wall: started.elapsed(),
                }
            })
            .ok()?;
        Some(Prefetch {
            episode,
            loads,
            cancel,
            handle,
        })
    }

    /// Stops the preparation and waits for the thread (its SUMO is killed and reaped).
    pub(super) fn cancel(self) {
        self.cancel.store(true, Ordering::Relaxed);
        let _ = self.handle.join();
    }
}

/// The scenario of episode `episode`, its SUMO, and the warm-up; `cancel` stops the
/// warm-up early (the world is then dropped by the caller).
pub(crate) fn prepare_world(
    cfg: &EnvConfig,
    episode: u64,
    loads: LoadPair,
    cancel: &AtomicBool,
) -> Result<World, WorldError> {
    let seed = derive(cfg.seed, Stream::Episode, episode);
    let base = ScenarioConfig {
        load: loads,
        seed,
        ..cfg.scenario.clone()
    };
    let scenario_cfg = if cfg.scenario_draws.is_empty() {
        base
    } else {
        // Checked at every extreme when the configuration was: a draw cannot fail here
        // but on a load pair the configuration did not check.
        let mut rng = ChaCha8Rng::seed_from_u64(derive(cfg.seed, Stream::ScenarioDraw, episode));
        draw_scenario(&base, &cfg.scenario_draws, &mut rng)
            .map_err(|e| WorldError::Scenario(ScenarioError::Drawn(e)))?
    };
    let mut world_cfg = cfg
        .world
        .clone()
        .unwrap_or_else(|| WorldConfig::from_scenario(&scenario_cfg));
    if let Some(n) = cfg.max_coarse_steps {
        world_cfg.max_coarse_steps = n;
    }
    if let Some(s) = cfg.release_guard_s {
        world_cfg.release_guard_s = s;
    }
    world_cfg.ssm |= cfg.ssm;
    world_cfg.mixed_cav_floor |= cfg.mixed_cav_floor;
    if let Some(gui) = &cfg.gui {
        world_cfg.gui = Some(gui.clone());
    }
    let scenario = Scenario::generate(&scenario_cfg)?;
    let mut world = World::start(
        scenario,
        world_cfg,
        derive(cfg.seed, Stream::Selection, episode),
    )?;
    world.run_steps_while(cfg.warmup_steps, || !cancel.load(Ordering::Relaxed))?;
    Ok(world)
}
