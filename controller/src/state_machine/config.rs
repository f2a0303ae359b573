//! The controller's settings.

use crate::longitudinal::LongitudinalParams;
use crate::messages::InputLimits;
use crate::perception::RoadConfig;
use crate::shield::ShieldConfig;

/// Settings of the controller.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControllerConfig {
    /// Lanes, limits and R.
    pub road: RoadConfig,
    /// Safety shield: mode, rule set and thresholds.
    pub shield: ShieldConfig,
    /// CC/ACC/CACC gains, engine and jerk limits.
    pub longitudinal: LongitudinalParams,
    /// Plausibility limits of received states.
    pub limits: InputLimits,
    /// ACC desired speed on the mixed lane, m/s (docs/MDP.md: 100 km/h).
    pub cruise_speed: f32,
    /// How much faster than the platoon lane's limit a platoon member's CC may drive,
    /// m/s (20 km/h): CACC behind a platoon at the limit could never close a gap
    /// otherwise. The world gives SUMO's platoon members the same desired speed.
    pub member_speed_margin: f32,
    /// Tick period, ms (also the jerk limit's step).
    pub tick_ms: u32,
    /// A decision every this many ticks (docs/MDP.md: 5 x 100 ms = 0.5 s).
    pub decision_every: u8,
    /// Sensor and ego data older than this is stale, ms.
    pub sensor_timeout_ms: u32,
    /// V2V data older than this is stale, ms.
    pub v2v_timeout_ms: u32,
    /// V2V data older than this is forgotten, ms.
    pub v2v_forget_ms: u32,
    /// Decisions per join before it ends as a timeout: 100 (50 s) by default, which the
    /// simulation environment reads too. A target 150 m behind at the lanes' speed
    /// difference of 5.6 m/s needs 27 s just to come alongside; with 60 decisions a
    /// quarter of the rule-based baseline's low-load attempts timed out that way.
    pub max_decisions: u16,
    /// Time allowed for the lane change, ms.
    pub lane_change_timeout_ms: u32,
    /// How long after its request a join waits for the first beacon of its platoon's tail
    /// before it is given up as target lost, ms. A planner decides on what it heard, and
    /// the car may hear it later: beacons are periodic and arrive late or not at all.
    pub target_grace_ms: u32,
    /// Consecutive fallback ticks tolerated during a join.
    pub max_fallback_ticks: u8,
    /// How far ahead of the controller's clock a timestamp may be, ms: a message stamped
    /// later than the last tick + one tick period + this is rejected, and held data
    /// stamped later than the current tick + this is dropped (a bogus future timestamp
    /// must not keep data "fresh").
    pub max_clock_skew_ms: u32,
    /// Gap error below which gap closing is done, m.
    pub gap_tolerance: f32,
    /// Speed difference below which gap closing is done, m/s.
    pub speed_tolerance: f32,
}

impl ControllerConfig {
    /// docs/MDP.md defaults; 300 ms sensor, 500 ms V2V timeouts.
    pub const DEFAULT: ControllerConfig = ControllerConfig {
        road: RoadConfig::DEFAULT,
        shield: ShieldConfig::DEFAULT,
        longitudinal: LongitudinalParams::DEFAULT,
        limits: InputLimits::DEFAULT,
        cruise_speed: RoadConfig::DEFAULT.mixed_speed_limit,
        // In f64 and rounded once, as the world's (f64) member speed.
        member_speed_margin: (20.0f64 / 3.6) as f32,
        tick_ms: 100,
        decision_every: 5,
        sensor_timeout_ms: 300,
        v2v_timeout_ms: 500,
        v2v_forget_ms: 2000,
        max_decisions: 100,
        lane_change_timeout_ms: 3000,
        target_grace_ms: 1000,
        max_fallback_ticks: 5,
        max_clock_skew_ms: 100,
        gap_tolerance: 0.5,
        speed_tolerance: 0.5,
    };

    /// The CC desired speed of a platoon member (the speed cap of CACC), m/s: the platoon
    /// lane's limit plus [`Self::member_speed_margin`].
    pub fn member_desired_speed(&self) -> f32 {
        self.road.platoon_speed_limit + self.member_speed_margin
    }

    /// Time between two policy decisions, s: `decision_every` ticks of `tick_ms`. The
    /// shield predicts this far ahead.
    pub const fn decision_interval_s(&self) -> f32 {
        self.tick_ms as f32 * self.decision_every as f32 / 1000.0
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}
