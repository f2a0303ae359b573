//! How the world runs its vehicles.

use controller::longitudinal::LongitudinalParams;
use controller::RoadConfig;

use super::{GuiConfig, SelectionRules};
use crate::scenario::ScenarioConfig;

/// How the world runs its vehicles. [`WorldConfig::from_scenario`] gives the docs/MDP.md values.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Lanes, limits and the communication radius.
    pub road: RoadConfig,
    /// Joiner/target selection.
    pub selection: SelectionRules,
    /// ACC desired speed of platoon leaders, m/s (120 km/h).
    pub platoon_speed: f64,
    /// CC desired speed of platoon members, m/s: the car's
    /// (`ControllerConfig::member_desired_speed`), above the platoon speed so that CACC
    /// can close gaps (SUMO caps a CC vehicle's next speed at it); the leader still sets
    /// the pace.
    pub member_desired_speed: f64,
    /// ACC desired speed of mixed-lane CAVs, m/s (100 km/h).
    pub mixed_cav_speed: f64,
    /// CACC spacing (bumper to bumper), m.
    pub cacc_spacing: f64,
    /// Length of a CAV, m.
    pub cav_length: f32,
    /// Length of an HDV, m.
    pub hdv_length: f32,
    /// `minGap` of a CAV while driving, m (docs/MDP.md: 0); mixed-lane CAVs are inserted with a
    /// larger one (see the scenario's insertion gap) and set to this at departure.
    pub cav_min_gap: f64,
    /// Top speed of a CAV (its vType `maxSpeed`), m/s: with the lane's limit, the joiner's
    /// speed limiter keeps it under this.
    pub cav_max_speed: f32,
    /// Engine lag and vType limits of a CAV (the joiner's speed limiter plans through
    /// them; see `controller::longitudinal`).
    pub cav_longitudinal: LongitudinalParams,
    /// How long SUMO keeps trying a commanded lane change, s.
    pub lane_change_duration: f64,
    /// Radius of the joiner's context subscription, m: the vehicles the world sees
    /// during a join (more than R, so the target stays in view).
    pub context_range: f64,
    /// Most simulation steps [`World::advance`](super::World::advance) runs in one round trip (1: always single
    /// steps). See the module docs on coarse steps.
    pub max_coarse_steps: u32,
    /// Mixed-lane CAVs depart as the insertion stand-in type and get the CC type at
    /// departure (the scenario's `cav.safe_insertion`).
    pub mixed_cav_stand_in: bool,
    /// Run in sumo-gui, the join's roles in colour (see `world::gui`); `None`: headless.
    pub gui: Option<GuiConfig>,
    /// The release guard (see `world::guard`): for at most this long, s, a joiner released
    /// on the mixed lane is driven by the car's cruise law (SUMO's ACC with the
    /// collision-avoidance floor) before SUMO's ACC takes it back; 0 (default): SUMO's ACC
    /// at once, the paper's world. At most the release cooldown counts.
    pub release_guard_s: f64,
    /// The floor for every mixed-lane CAV (see `world::guard`): each one under SUMO's ACC
    /// watches the vehicle ahead of it, and whenever staying behind it takes more than
    /// CC's comfortable deceleration the car's cruise law (SUMO's ACC with the
    /// collision-avoidance floor) drives it until it is calm, as the car's own controller
    /// would; off (default): SUMO's ACC alone, the paper's world. On, every step is single
    /// (no coarse windows).
    pub mixed_cav_floor: bool,
    /// Equip every vehicle with SUMO's SSM device ([`crate::ssm_log`]), read with the
    /// collision output when the world closes; off by default (it slows SUMO down).
    pub ssm: bool,
}

impl WorldConfig {
    /// The most [`WorldConfig::max_coarse_steps`] may be set to (the CLI, the learn config
    /// and the environment check against it): 5 s of simulated time per round trip.
    pub const MAX_COARSE_STEPS_LIMIT: u32 = 50;

    /// [`WorldConfig::max_coarse_steps`] unless set otherwise: one decision interval
    /// (docs/PERFORMANCE.md, Coarse windows).
    pub const DEFAULT_MAX_COARSE_STEPS: u32 = 5;

    /// The docs/MDP.md values for a scenario.
    pub fn from_scenario(s: &ScenarioConfig) -> WorldConfig {
        let road = s.road_config(RoadConfig::DEFAULT.comm_radius);
        WorldConfig {
            road,
            selection: SelectionRules {
                mixed_lane: road.mixed_lane,
                platoon_lane: road.platoon_lane,
                window_behind: 150.0,
                window_ahead: 5.0,
                max_platoon_size: usize::from(s.platoons.max_size),
                min_cruise_steps: (5.0 / s.step_length_s).round() as u64,
                release_cooldown_steps: (SelectionRules::RELEASE_COOLDOWN_S / s.step_length_s)
                    .round() as u64,
                last_start_m: (s.road_length_m as f32 - SelectionRules::ROAD_AHEAD_M).max(0.0),
            },
            platoon_speed: s.platoon_lane_speed_mps,
            member_desired_speed: s.platoon_lane_speed_mps + 20.0 / 3.6,
            mixed_cav_speed: s.mixed_lane_speed_mps,
            cacc_spacing: s.platoons.spacing_m,
            cav_length: s.cav.length_m as f32,
            hdv_length: s.hdv.length_m as f32,
            cav_min_gap: s.cav.min_gap_m,
            cav_max_speed: s.cav.max_speed_mps as f32,
            cav_longitudinal: LongitudinalParams {
                engine_tau: s.cav.engine_tau_s as f32,
                step: s.step_length_s as f32,
                max_accel: s.cav.accel_mps2 as f32,
                max_decel: s.cav.decel_mps2 as f32,
                ..LongitudinalParams::DEFAULT
            },
            lane_change_duration: 0.5,
            context_range: 300.0,
            max_coarse_steps: Self::DEFAULT_MAX_COARSE_STEPS,
            mixed_cav_stand_in: s.cav.safe_insertion,
            gui: None,
            release_guard_s: 0.0,
            mixed_cav_floor: false,
            ssm: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default road the controller assumes is the road the default scenario builds,
    /// to the last bit: the car and the simulator share one set of limits.
    #[test]
    fn the_default_scenarios_road_is_the_controllers_default_road() {
        let world = WorldConfig::from_scenario(&ScenarioConfig::default());
        assert_eq!(world.road, controller::RoadConfig::DEFAULT);
        assert_eq!(world.road, controller::ControllerConfig::DEFAULT.road);
        assert_eq!(
            controller::ControllerConfig::DEFAULT.cruise_speed,
            world.road.mixed_speed_limit
        );
        // SUMO's platoon members may drive as fast as the car's CACC lets it (f64 here,
        // f32 there).
        let member = controller::ControllerConfig::DEFAULT.member_desired_speed();
        assert!((world.member_desired_speed as f32 - member).abs() < 1e-5);
    }
}
