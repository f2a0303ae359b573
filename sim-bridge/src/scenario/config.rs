//! What defines a scenario ([`ScenarioConfig`]) and the checks that keep it one SUMO can
//! run.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::ids::{MIXED_LANE, PLATOON_LANE};

/// Per-lane loads, veh/h (docs/MDP.md, Road and traffic).
pub const GRID_LANE_LOADS: [u32; 4] = [500, 1000, 1500, 2000];

/// Traffic load of the two lanes, vehicles per hour. Written `(mixed, platoon)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LoadPair {
    /// Mixed lane (lane 0), all vehicle kinds together.
    pub mixed_veh_per_h: u32,
    /// Platoon lane (lane 1).
    pub platoon_veh_per_h: u32,
}

impl LoadPair {
    /// A load pair `(mixed, platoon)`.
    pub const fn new(mixed_veh_per_h: u32, platoon_veh_per_h: u32) -> Self {
        Self {
            mixed_veh_per_h,
            platoon_veh_per_h,
        }
    }

    /// The 16 pairs (docs/MDP.md, Road and traffic), mixed load major: (500, 500), (500, 1000),
    /// ...
    pub fn grid() -> Vec<LoadPair> {
        GRID_LANE_LOADS
            .iter()
            .flat_map(|&m| GRID_LANE_LOADS.iter().map(move |&p| LoadPair::new(m, p)))
            .collect()
    }
}

impl Default for LoadPair {
    /// (2000, 2000), the heaviest pair, the one docs/PERFORMANCE.md's figures use.
    fn default() -> Self {
        LoadPair::new(2000, 2000)
    }
}

impl fmt::Display for LoadPair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", self.mixed_veh_per_h, self.platoon_veh_per_h)
    }
}

/// A load pair string could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LoadParseError {
    /// Not two comma-separated parts.
    #[error("load pair {0:?} is not of the form M,P (veh/h on the mixed and the platoon lane, e.g. 500,2000)")]
    Shape(String),
    /// A part is not a non-negative integer.
    #[error("load {0:?} is not a whole number of vehicles per hour")]
    NotANumber(String),
}

impl FromStr for LoadPair {
    type Err = LoadParseError;

    /// Parses `M,P`, also `(M, P)`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let inner = text.trim();
        let inner = inner
            .strip_prefix('(')
            .and_then(|rest| rest.strip_suffix(')'))
            .unwrap_or(inner);
        let mut parts = inner.split(',');
        let (Some(mixed), Some(platoon), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(LoadParseError::Shape(text.to_string()));
        };
        let number = |part: &str| {
            part.trim()
                .parse::<u32>()
                .map_err(|_| LoadParseError::NotANumber(part.trim().to_string()))
        };
        Ok(LoadPair::new(number(mixed)?, number(platoon)?))
    }
}

/// The car-following model of the human drivers, as SUMO names it in `carFollowModel`.
/// What each reads of [`HdvParams`] was checked on SUMO (`sim-bridge/tests/scenario_sumo.rs`,
/// `hdv_parameters_each_model_reads`) and is in docs/SCENARIOS.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CarFollowing {
    /// The Intelligent Driver Model (the paper's); deterministic in SUMO: it has no driver
    /// imperfection, `sigma` does nothing.
    #[default]
    Idm,
    /// SUMO's default, Krauss: `sigma` is its driver imperfection (random dawdling).
    Krauss,
    /// The Extended IDM (Salles et al. 2020): `sigma` does nothing either; its own
    /// driver-error terms (`sigmaleader`, `sigmagap`, `sigmaerror`, ...) stay at SUMO's
    /// defaults.
    Eidm,
}

impl CarFollowing {
    /// Every model, in the order of the docs.
    pub const ALL: [CarFollowing; 3] =
        [CarFollowing::Idm, CarFollowing::Krauss, CarFollowing::Eidm];

    /// The `carFollowModel` value SUMO expects.
    pub fn sumo_name(self) -> &'static str {
        match self {
            CarFollowing::Idm => "IDM",
            CarFollowing::Krauss => "Krauss",
            CarFollowing::Eidm => "EIDM",
        }
    }

    /// The name a scenario file uses.
    pub fn name(self) -> &'static str {
        match self {
            CarFollowing::Idm => "idm",
            CarFollowing::Krauss => "krauss",
            CarFollowing::Eidm => "eidm",
        }
    }
}

/// Human-driven vehicle type. Every field is written into the vType; which the chosen
/// model reads is [`CarFollowing`]'s to say.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HdvParams {
    /// The car-following model.
    pub car_following: CarFollowing,
    /// Driver imperfection `sigma`, in [0, 1].
    pub sigma: f64,
    /// SUMO's `tau`: the desired time headway (IDM, EIDM) or the reaction time the safe
    /// speed assumes (Krauss), s.
    pub tau_s: f64,
    /// Length, m.
    pub length_m: f64,
    /// Standstill gap `minGap`, m.
    pub min_gap_m: f64,
    /// Maximum acceleration, m/s^2.
    pub accel_mps2: f64,
    /// Comfortable deceleration, m/s^2.
    pub decel_mps2: f64,
    /// Mean of the drivers' speed factors (their desired speed over the lane's limit).
    pub speed_factor_mean: f64,
    /// Standard deviation of the speed factors (a normal distribution cut to
    /// [0.2, 2], SUMO's bounds).
    pub speed_factor_dev: f64,
    /// Human drivers who differ: kinds of driver, each a share of the human drivers and
    /// what differs from the fields above (SUMO's `vTypeDistribution`). Empty: every human
    /// driver is the one type above.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mix: Vec<HdvDriverType>,
}

/// One kind of human driver in [`HdvParams::mix`]: its share of the human drivers and the
/// fields where it differs from the `[hdv]` table (unset: the table's value). The length
/// is the table's for every kind: the world models every human-driven car at one length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HdvDriverType {
    /// Its share of the human drivers, in (0, 1]; the shares of a mix sum to 1.
    pub share: f64,
    /// The car-following model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub car_following: Option<CarFollowing>,
    /// Driver imperfection `sigma`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// `tau`, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau_s: Option<f64>,
    /// Standstill gap, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_gap_m: Option<f64>,
    /// Maximum acceleration, m/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_mps2: Option<f64>,
    /// Comfortable deceleration, m/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decel_mps2: Option<f64>,
    /// Mean speed factor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_factor_mean: Option<f64>,
    /// Speed-factor standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_factor_dev: Option<f64>,
}

impl HdvDriverType {
    /// A kind of driver with `share` and nothing different from the `[hdv]` table.
    pub fn with_share(share: f64) -> Self {
        Self {
            share,
            car_following: None,
            sigma: None,
            tau_s: None,
            min_gap_m: None,
            accel_mps2: None,
            decel_mps2: None,
            speed_factor_mean: None,
            speed_factor_dev: None,
        }
    }
}

impl HdvParams {
    /// The kinds of human driver on the road, each with its share: the mix resolved
    /// against this table (no mix: this table alone, share 1). The kinds have no mix.
    pub fn driver_types(&self) -> Vec<(f64, HdvParams)> {
        let base = HdvParams {
            mix: Vec::new(),
            ..self.clone()
        };
        if self.mix.is_empty() {
            return vec![(1.0, base)];
        }
        self.mix
            .iter()
            .map(|kind| {
                let resolved = HdvParams {
                    car_following: kind.car_following.unwrap_or(base.car_following),
                    sigma: kind.sigma.unwrap_or(base.sigma),
                    tau_s: kind.tau_s.unwrap_or(base.tau_s),
                    min_gap_m: kind.min_gap_m.unwrap_or(base.min_gap_m),
                    accel_mps2: kind.accel_mps2.unwrap_or(base.accel_mps2),
                    decel_mps2: kind.decel_mps2.unwrap_or(base.decel_mps2),
                    speed_factor_mean: kind.speed_factor_mean.unwrap_or(base.speed_factor_mean),
                    speed_factor_dev: kind.speed_factor_dev.unwrap_or(base.speed_factor_dev),
                    ..base.clone()
                };
                (kind.share, resolved)
            })
            .collect()
    }

    /// Checks the table's own fields (positive, non-negative, sigma at most 1), naming
    /// them `hdv.<field>`.
    fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("hdv.length_m", self.length_m),
            ("hdv.tau_s", self.tau_s),
            ("hdv.speed_factor_mean", self.speed_factor_mean),
            ("hdv.accel_mps2", self.accel_mps2),
            ("hdv.decel_mps2", self.decel_mps2),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::NotPositive { field, value });
            }
        }
        let non_negative = [
            ("hdv.sigma", self.sigma),
            ("hdv.min_gap_m", self.min_gap_m),
            ("hdv.speed_factor_dev", self.speed_factor_dev),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Negative { field, value });
            }
        }
        if self.sigma > 1.0 {
            return Err(ConfigError::AboveOne {
                field: "hdv.sigma",
                value: self.sigma,
            });
        }
        Ok(())
    }

    /// Checks the table and every kind of its mix (shares positive, summing to 1).
    fn validate_with_mix(&self) -> Result<(), ConfigError> {
        self.validate()?;
        if self.mix.is_empty() {
            return Ok(());
        }
        for (index, (share, kind)) in self.driver_types().into_iter().enumerate() {
            if !(share.is_finite() && share > 0.0) {
                return Err(ConfigError::DriverType {
                    index,
                    source: Box::new(ConfigError::NotPositive {
                        field: "share",
                        value: share,
                    }),
                });
            }
            kind.validate().map_err(|source| ConfigError::DriverType {
                index,
                source: Box::new(source),
            })?;
        }
        let sum: f64 = self.mix.iter().map(|kind| kind.share).sum();
        if (sum - 1.0).abs() > 1e-6 {
            return Err(ConfigError::DriverShares(sum));
        }
        Ok(())
    }

    /// SUMO's own `minGap` of a passenger car, m.
    pub const SUMO_MIN_GAP_M: f64 = 2.5;
    /// SUMO's own `tau`, s.
    pub const SUMO_TAU_S: f64 = 1.0;
    /// SUMO's own speed-factor deviation of a passenger car.
    pub const SUMO_SPEED_DEV: f64 = 0.1;
}

impl Default for HdvParams {
    fn default() -> Self {
        Self {
            car_following: CarFollowing::Idm,
            sigma: 0.5,
            tau_s: Self::SUMO_TAU_S,
            length_m: 4.0,
            min_gap_m: Self::SUMO_MIN_GAP_M,
            accel_mps2: 1.5,
            decel_mps2: 4.0,
            speed_factor_mean: 1.0,
            speed_factor_dev: Self::SUMO_SPEED_DEV,
            mix: Vec::new(),
        }
    }
}

/// The time headway of the stand-in type mixed-lane CAVs are inserted with, s: the CC
/// model's ACC headway (`controller::LongitudinalParams::acc_headway`).
pub const INSERTION_HEADWAY_S: f64 = 1.5;
/// The standstill gap of that stand-in type, m: the 2 m of the CC model's ACC law.
pub const INSERTION_STANDSTILL_M: f64 = 2.0;

/// Connected automated vehicle type (SUMO's CC model, i.e. Plexe).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CavParams {
    /// Length, m.
    pub length_m: f64,
    /// SUMO `minGap`, m (0: CACC spacing is the only gap).
    pub min_gap_m: f64,
    /// vType acceleration limit, m/s^2.
    pub accel_mps2: f64,
    /// vType deceleration limit, m/s^2.
    pub decel_mps2: f64,
    /// Top speed, m/s; above the platoon-lane limit so a member can close a gap.
    pub max_speed_mps: f64,
    /// Insert mixed-lane CAVs as a stand-in type SUMO can check (Krauss at the ACC's
    /// 1.5 s time headway and 2 m standstill gap), switched to the CC type at departure
    /// (see the module docs on insertion). `false` inserts them as the CC type with
    /// `minGap` [`CavParams::insertion_gap_m`], for tests that need collisions.
    pub safe_insertion: bool,
    /// With `safe_insertion` off: `minGap` of the mixed-lane CAV type, m, the least
    /// bumper-to-bumper gap SUMO inserts such a CAV at; the world sets it back to
    /// `min_gap_m` at departure.
    pub insertion_gap_m: f64,
    /// Engine lag time constant `tauEngine` of the CC model, s.
    pub engine_tau_s: f64,
}

impl Default for CavParams {
    fn default() -> Self {
        Self {
            length_m: 4.0,
            min_gap_m: 0.0,
            accel_mps2: 2.5,
            decel_mps2: 4.0,
            max_speed_mps: 40.0,
            safe_insertion: true,
            insertion_gap_m: 15.0,
            engine_tau_s: 0.5,
        }
    }
}

/// How platoons are put on the platoon lane (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlatoonInsertion {
    /// Initial platoon sizes, drawn uniformly from `min..=max`.
    pub size_range: (u8, u8),
    /// Largest platoon allowed anywhere (joins stop here); the initial sizes must not exceed it.
    pub max_size: u8,
    /// Bumper-to-bumper spacing inside a platoon, m (the CACC spacing).
    pub spacing_m: f64,
    /// Least time gap between a platoon's tail and the next platoon's leader at insertion, s.
    pub min_headway_s: f64,
}

impl PlatoonInsertion {
    /// The initial platoon sizes by default: 2 to 4 members, drawn uniformly (docs/MDP.md,
    /// Road and traffic).
    pub const DEFAULT_SIZE_RANGE: (u8, u8) = (2, 4);
    /// The largest platoon by default, 8 members: a full one takes no joiner (docs/MDP.md,
    /// Joiner and target selection).
    pub const DEFAULT_MAX_SIZE: u8 = 8;
}

impl Default for PlatoonInsertion {
    fn default() -> Self {
        Self {
            size_range: Self::DEFAULT_SIZE_RANGE,
            max_size: Self::DEFAULT_MAX_SIZE,
            spacing_m: 5.0,
            min_headway_s: 1.5,
        }
    }
}

/// What SUMO does with the vehicles of a collision (`collision.action` in the sumocfg;
/// the only place SUMO gets it from).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionAction {
    /// Remove both vehicles (the project's choice: a collision ends both trips, and the
    /// world relies on it for coarse steps, see [`crate::world`]).
    #[default]
    Remove,
    /// Report it; the vehicles drive on (after `collision.stoptime`, 0 by default).
    Warn,
    /// Report it and teleport the collider ahead (SUMO's own default).
    Teleport,
    /// Neither act nor report.
    None,
}

impl CollisionAction {
    /// The option value SUMO expects.
    pub fn sumo_name(self) -> &'static str {
        match self {
            CollisionAction::Remove => "remove",
            CollisionAction::Warn => "warn",
            CollisionAction::Teleport => "teleport",
            CollisionAction::None => "none",
        }
    }
}

/// SUMO's `--seed` for a scenario seed: SUMO's seed is a C `int`, so the seed is reduced
/// modulo `i32::MAX`.
pub fn sumo_seed(seed: u64) -> i32 {
    i32::try_from(seed % i32::MAX as u64).unwrap_or(0)
}

/// Everything that defines a scenario. `Default` is the scenario of docs/MDP.md, Road and
/// traffic, at load (2000, 2000). Its serde form is a scenario file's table
/// ([`super::ScenarioFile`]): every field but the load pair and the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Length of the straight road, m.
    pub road_length_m: f64,
    /// Speed limit of the mixed lane, m/s.
    pub mixed_lane_speed_mps: f64,
    /// Speed limit of the platoon lane, m/s.
    pub platoon_lane_speed_mps: f64,
    /// Vehicles per hour on each lane. Not part of a scenario file (an evaluation's load
    /// pairs, a run's curriculum set it), so not (de)serialized.
    #[serde(skip)]
    pub load: LoadPair,
    /// Share of CAVs in the mixed-lane load, in [0, 1].
    pub mixed_cav_share: f64,
    /// Human-driven vehicles.
    pub hdv: HdvParams,
    /// Connected automated vehicles.
    pub cav: CavParams,
    /// Platoon-lane insertion.
    pub platoons: PlatoonInsertion,
    /// Demand is generated for `[0, demand_duration_s)`, s. Two hours by default: one
    /// join at a time, each the whole maneuver (about a minute with its gap closing), and
    /// an episode of 1,000 decisions can take well over an hour of simulated time.
    pub demand_duration_s: f64,
    /// Simulation step, s.
    pub step_length_s: f64,
    /// SUMO's collision action.
    pub collision_action: CollisionAction,
    /// Seed of the platoon-lane demand and SUMO's `--seed` in the sumocfg. Set per
    /// episode from the run's seeds, so not (de)serialized either.
    #[serde(skip)]
    pub seed: u64,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            road_length_m: 5000.0,
            mixed_lane_speed_mps: 100.0 / 3.6,
            platoon_lane_speed_mps: 120.0 / 3.6,
            load: LoadPair::default(),
            mixed_cav_share: 0.5,
            hdv: HdvParams::default(),
            cav: CavParams::default(),
            platoons: PlatoonInsertion::default(),
            demand_duration_s: 7200.0,
            step_length_s: 0.1,
            collision_action: CollisionAction::Remove,
            seed: 42,
        }
    }
}

/// A configuration value is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A quantity that must be positive and finite is not.
    #[error("{field} must be positive and finite, got {value}")]
    NotPositive {
        /// Config field path.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A quantity that must be zero or positive and finite is not.
    #[error("{field} must be zero or positive and finite, got {value}")]
    Negative {
        /// Config field path.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A fraction above 1.
    #[error("{field} must be in [0, 1], got {value}")]
    AboveOne {
        /// Config field path.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A lane has no traffic.
    #[error("the {lane} lane load must be positive, got 0 veh/h")]
    ZeroLoad {
        /// "mixed" or "platoon".
        lane: &'static str,
    },
    /// A kind of human driver in `hdv.mix` is out of range (its field named as the `[hdv]`
    /// table's, `share` for its share).
    #[error("hdv.mix[{index}]: {source}")]
    DriverType {
        /// Its place in the mix, from 0.
        index: usize,
        /// What is wrong with it.
        source: Box<ConfigError>,
    },
    /// The shares of `hdv.mix` do not sum to 1.
    #[error("the shares of hdv.mix must sum to 1, got {0}")]
    DriverShares(f64),
    /// A share outside [0, 1].
    #[error("mixed_cav_share must be in [0, 1], got {0}")]
    ShareOutOfRange(f64),
    /// The initial platoon sizes are empty, start at 0 or exceed the maximum.
    #[error("platoon size range {min}..={max} is invalid: need 1 <= min <= max <= max_size ({max_size})")]
    PlatoonSizes {
        /// Smallest initial size.
        min: u8,
        /// Largest initial size.
        max: u8,
        /// The platoon size limit.
        max_size: u8,
    },
    /// The platoon lane cannot carry the load with these platoon sizes and headways.
    #[error("platoon-lane load {load} veh/h exceeds what the lane takes with these platoon sizes and min headway ({capacity:.0} veh/h)")]
    PlatoonLaneOverCapacity {
        /// Requested platoon-lane load.
        load: u32,
        /// The most the insertion scheme can insert.
        capacity: f64,
    },
    /// The mixed lane cannot carry the load: vehicles would queue for insertion without
    /// end (SUMO's memory grows while the simulation stands still).
    #[error("mixed-lane load {load} veh/h exceeds what the lane carries at its speed limit with these vehicles' insertion gaps ({capacity:.0} veh/h)")]
    MixedLaneOverCapacity {
        /// Requested mixed-lane load.
        load: u32,
        /// The most the lane carries.
        capacity: f64,
    },
    /// The road is too short for the platoon insertion zone.
    #[error("road_length_m {length} is too short: inserting a platoon needs {needed} m")]
    RoadTooShort {
        /// Configured length.
        length: f64,
        /// Length of the longest initial platoon.
        needed: f64,
    },
    /// The demand period is shorter than one step.
    #[error("demand_duration_s {duration} is shorter than one step ({step} s)")]
    DemandTooShort {
        /// Demand period.
        duration: f64,
        /// Step length.
        step: f64,
    },
}

impl ScenarioConfig {
    /// Checks every field; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("road_length_m", self.road_length_m),
            ("mixed_lane_speed_mps", self.mixed_lane_speed_mps),
            ("platoon_lane_speed_mps", self.platoon_lane_speed_mps),
            ("cav.length_m", self.cav.length_m),
            ("cav.accel_mps2", self.cav.accel_mps2),
            ("cav.decel_mps2", self.cav.decel_mps2),
            ("cav.max_speed_mps", self.cav.max_speed_mps),
            ("cav.engine_tau_s", self.cav.engine_tau_s),
            ("platoons.spacing_m", self.platoons.spacing_m),
            ("platoons.min_headway_s", self.platoons.min_headway_s),
            ("demand_duration_s", self.demand_duration_s),
            ("step_length_s", self.step_length_s),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::NotPositive { field, value });
            }
        }
        let non_negative = [
            ("cav.min_gap_m", self.cav.min_gap_m),
            ("cav.insertion_gap_m", self.cav.insertion_gap_m),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Negative { field, value });
            }
        }
        self.hdv.validate_with_mix()?;
        if self.load.mixed_veh_per_h == 0 {
            return Err(ConfigError::ZeroLoad { lane: "mixed" });
        }
        if self.load.platoon_veh_per_h == 0 {
            return Err(ConfigError::ZeroLoad { lane: "platoon" });
        }
        if !(0.0..=1.0).contains(&self.mixed_cav_share) {
            return Err(ConfigError::ShareOutOfRange(self.mixed_cav_share));
        }
        let (min, max) = self.platoons.size_range;
        if min == 0 || min > max || max > self.platoons.max_size {
            return Err(ConfigError::PlatoonSizes {
                min,
                max,
                max_size: self.platoons.max_size,
            });
        }
        let needed = self.platoon_length_m(max);
        if needed >= self.road_length_m {
            return Err(ConfigError::RoadTooShort {
                length: self.road_length_m,
                needed,
            });
        }
        if self.demand_duration_s < self.step_length_s {
            return Err(ConfigError::DemandTooShort {
                duration: self.demand_duration_s,
                step: self.step_length_s,
            });
        }
        let capacity = self.mixed_lane_capacity_veh_per_h();
        if f64::from(self.load.mixed_veh_per_h) >= capacity {
            return Err(ConfigError::MixedLaneOverCapacity {
                load: self.load.mixed_veh_per_h,
                capacity,
            });
        }
        let capacity = self.platoon_lane_capacity_veh_per_h();
        if f64::from(self.load.platoon_veh_per_h) >= capacity {
            return Err(ConfigError::PlatoonLaneOverCapacity {
                load: self.load.platoon_veh_per_h,
                capacity,
            });
        }
        Ok(())
    }

    /// The controller's view of this road, with communication radius `comm_radius_m`.
    pub fn road_config(&self, comm_radius_m: f32) -> controller::RoadConfig {
        controller::RoadConfig {
            mixed_lane: MIXED_LANE,
            platoon_lane: PLATOON_LANE,
            // f32 is what the controller computes in; m/s values lose nothing that matters.
            mixed_speed_limit: self.mixed_lane_speed_mps as f32,
            platoon_speed_limit: self.platoon_lane_speed_mps as f32,
            comm_radius: comm_radius_m,
        }
    }

    /// Front of the leader to rear of the tail of an `n`-vehicle platoon, m.
    pub fn platoon_length_m(&self, n: u8) -> f64 {
        let n = f64::from(n);
        n * self.cav.length_m + (n - 1.0).max(0.0) * self.platoons.spacing_m
    }

    /// Mean platoon size of the initial size distribution.
    pub(super) fn mean_platoon_size(&self) -> f64 {
        let (min, max) = self.platoons.size_range;
        (f64::from(min) + f64::from(max)) / 2.0
    }

    /// Least mean interval between platoon insertions (tail passage plus min headway), s.
    pub(super) fn min_mean_platoon_interval_s(&self) -> f64 {
        let mean_length = self.mean_platoon_size() * (self.cav.length_m + self.platoons.spacing_m)
            - self.platoons.spacing_m;
        mean_length / self.platoon_lane_speed_mps + self.platoons.min_headway_s
    }

    /// The largest mixed-lane load (veh/h): every vehicle at the lane's speed limit,
    /// following at the gap it is inserted with. A CAV keeps its insertion gap (the
    /// stand-in type's standstill gap and time headway, or `cav.insertion_gap_m`); an HDV
    /// its `minGap` plus `tau` of time headway (a mix of drivers: the mean over its kinds).
    pub fn mixed_lane_capacity_veh_per_h(&self) -> f64 {
        let v = self.mixed_lane_speed_mps;
        let cav_gap = if self.cav.safe_insertion {
            INSERTION_STANDSTILL_M + INSERTION_HEADWAY_S * v
        } else {
            self.cav.insertion_gap_m
        };
        let cav_spacing = self.cav.length_m + cav_gap;
        let hdv_spacing: f64 = self
            .hdv
            .driver_types()
            .iter()
            .map(|(share, kind)| share * (kind.length_m + kind.min_gap_m + v * kind.tau_s))
            .sum();
        let spacing =
            self.mixed_cav_share * cav_spacing + (1.0 - self.mixed_cav_share) * hdv_spacing;
        3600.0 * v / spacing
    }

    /// The largest platoon-lane load (veh/h) the insertion scheme can produce.
    pub fn platoon_lane_capacity_veh_per_h(&self) -> f64 {
        3600.0 * self.mean_platoon_size() / self.min_mean_platoon_interval_s()
    }
}
