//! The highway scenario of docs/MDP.md section 1, generated from a [`ScenarioConfig`] into SUMO
//! input files.
//!
//! Files written into one directory (names are fixed, see [`ScenarioFiles`]):
//! `road.nod.xml` + `road.edg.xml` (converted by the venv's `netconvert` into
//! `road.net.xml`), `vtypes.add.xml`, `mixed.rou.xml`, `platoon.rou.xml`, `scenario.sumocfg`.
//! netconvert runs once per distinct road in a process; later scenarios with the same
//! road get a copy of its output (episodes change the flows, not the road).
//!
//! Choices where the paper is silent:
//! - One straight edge [`EDGE_ID`], lane 0 open to [`HDV_CLASS`] and [`CAV_CLASS`], lane 1
//!   to [`CAV_CLASS`] only, so SUMO itself keeps HDVs off the platoon lane.
//! - Mixed lane: two SUMO flows ([`HDV_FLOW_ID`], [`MIXED_CAV_FLOW_ID`]) with Poisson
//!   arrivals (`period="exp(rate)"`, drawn by SUMO from its `--seed`), departing on lane 0
//!   at their desired speed; SUMO delays an insertion until that is safe. (`"max"` would
//!   insert a CC vehicle at full speed a few metres behind a slow HDV: CC's secure gap is
//!   tiny, and rear-end collisions followed.) Vehicle ids are `hdv.<n>` and `cav.<n>`.
//! - Platoon lane: whole platoons are inserted at once as explicit vehicles, because a
//!   SUMO flow cannot insert groups. Platoon arrivals are a shifted Poisson process drawn
//!   from [`ScenarioConfig::seed`]: a platoon never starts closer than
//!   [`PlatoonInsertion::min_headway_s`] behind the previous platoon's tail, and the mean
//!   vehicle rate equals the configured load. Sizes are uniform in
//!   [`PlatoonInsertion::size_range`]; members depart in the same step as their leader,
//!   [`PlatoonInsertion::spacing_m`] apart, at the platoon-lane speed (`departSpeed
//!   "desired"`, which is exactly the lane limit for speed factor 1; SUMO's CC model
//!   accepts this close insertion, checked). Vehicle ids are `platoon<k>.<i>`, `i = 0` the
//!   leader; [`PlatoonSlot::from_vehicle_id`] parses them.
//! - What the world must do with them: when `platoon<k>.*` depart, make `.0` the leader
//!   (ACC at the platoon-lane speed) and every `.i` a CACC member behind `.i-1` (auto-feed
//!   `ccaf = "1:platoon<k>.0:platoon<k>.<i-1>"`, spacing 5 m), and forbid autonomous lane
//!   changes of all of them. Until then they drive CC's default (human-like) mode, which
//!   only lets gaps grow, never shrink. The platoon-lane type [`PLATOON_CAV_TYPE`] already
//!   has SUMO's keep-right and speed-gain lane changes off, so bare SUMO (no world) also
//!   keeps the platoons on lane 1.
//! - The sumocfg holds the step length, the collision options of docs/MDP.md section 1
//!   (`collision.mingap-factor 0`, action [`ScenarioConfig::collision_action`]), the seed
//!   and `time-to-teleport -1`: a jammed vehicle must not silently jump ahead or vanish,
//!   or events could not be accounted for. The sumocfg is the one owner of these:
//!   [`Scenario::sumo_config`] starts SUMO on it without repeating any of them on the
//!   command line (where they would win).
//! - Bare SUMO (no world attached) is only a load test: CC's default mode drives through
//!   the engine lag with `minGap` 0, so its CAVs now and then rear-end a braking HDV or a
//!   mixed-lane CAV cutting into the platoon lane (3 collisions in 300 s at (2000, 2000),
//!   seen as SUMO warnings). The world switches every CAV to ACC/CACC at departure and
//!   decides which mixed-lane CAVs may change lanes.
//! - Mixed-lane CAVs are inserted with a safe gap: SUMO's CC model declares every insertion
//!   speed safe (`MSCFModel_CC::insertionFollowSpeed` returns the speed itself), so with
//!   `minGap` 0 SUMO put a CAV at the desired speed centimetres behind a slower vehicle,
//!   and the engine lag made the rear-end collision certain (all background collisions
//!   seen were such, within the first 50 m). The mixed-lane CAV type therefore has
//!   `minGap` = [`CavParams::insertion_gap_m`] (15 m: a 8 m/s closing speed, a 20 m/s
//!   HDV ahead of a 27.8 m/s CAV, costs 11 m under full braking through the 0.5 s lag),
//!   which SUMO's insertion check does respect; the world sets each one back to the
//!   `minGap` 0 of docs/MDP.md when it takes the vehicle over at departure. Platoons are inserted
//!   at their spacing with `minGap` 0.
//! - HDVs keep SUMO's default speed distribution for passenger cars (speed factor deviation
//!   0.1 around the lane limit); CAVs have no deviation (their desired speed is set by CC).
//! - HDV `sigma` (docs/MDP.md: IDM with imperfection 0.5) is written into the vType, but SUMO
//!   1.28's IDM has no driver imperfection: with the same seed, sigma 0.5 and 0 give
//!   identical trajectories (test `sumo_idm_ignores_hdv_sigma`). HDVs are therefore
//!   deterministic IDM drivers; the traffic's randomness is the Poisson arrivals and the
//!   speed-factor spread. We keep IDM as the paper says rather than switch to Krauss (whose
//!   sigma does act) and say so here.

use std::fmt;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Mutex;

use rand::{Rng, SeedableRng};

use crate::traci::SumoConfig;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::sumo::{self, FindError};

/// The one edge of the network.
pub const EDGE_ID: &str = "road";
/// The route every vehicle takes (just [`EDGE_ID`]).
pub const ROUTE_ID: &str = "through";
/// Index of the outer, mixed lane (HDVs and CAVs).
pub const MIXED_LANE: u8 = 0;
/// Index of the inner, CAV-only platoon lane.
pub const PLATOON_LANE: u8 = 1;
/// vType id of human-driven vehicles (IDM).
pub const HDV_TYPE: &str = "hdv";
/// vType id of CAVs inserted on the mixed lane (CC model).
pub const MIXED_CAV_TYPE: &str = "cav";
/// vType id of CAVs inserted in platoons on the platoon lane (CC model, no keep-right).
pub const PLATOON_CAV_TYPE: &str = "cav_platoon";
/// SUMO vehicle class of HDVs.
pub const HDV_CLASS: &str = "passenger";
/// SUMO vehicle class of CAVs; the platoon lane allows only this class.
pub const CAV_CLASS: &str = "custom1";
/// Flow id of mixed-lane HDVs; their vehicle ids are `hdv.<n>`.
pub const HDV_FLOW_ID: &str = "hdv";
/// Flow id of mixed-lane CAVs; their vehicle ids are `cav.<n>`.
pub const MIXED_CAV_FLOW_ID: &str = "cav";
/// Prefix of platoon vehicle ids, `platoon<k>.<i>`.
pub const PLATOON_ID_PREFIX: &str = "platoon";
/// Per-lane loads of docs/MDP.md section 1, veh/h.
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

    /// The 16 pairs of docs/MDP.md section 1, mixed load major: (500, 500), (500, 1000), ...
    pub fn grid() -> Vec<LoadPair> {
        GRID_LANE_LOADS
            .iter()
            .flat_map(|&m| GRID_LANE_LOADS.iter().map(move |&p| LoadPair::new(m, p)))
            .collect()
    }
}

impl Default for LoadPair {
    /// (2000, 2000), the heaviest pair, the one the README performance figures use.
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

/// Human-driven vehicle type (SUMO IDM).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HdvParams {
    /// Driver imperfection `sigma`.
    pub sigma: f64,
    /// Length, m.
    pub length_m: f64,
    /// Maximum acceleration, m/s^2.
    pub accel_mps2: f64,
    /// Comfortable deceleration, m/s^2.
    pub decel_mps2: f64,
}

impl Default for HdvParams {
    fn default() -> Self {
        Self {
            sigma: 0.5,
            length_m: 4.0,
            accel_mps2: 1.5,
            decel_mps2: 4.0,
        }
    }
}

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
    /// `minGap` of the mixed-lane CAV type, m: the least bumper-to-bumper gap SUMO
    /// inserts such a CAV at. The world sets it back to `min_gap_m` at departure (see the
    /// module docs on insertion).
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

impl Default for PlatoonInsertion {
    fn default() -> Self {
        Self {
            size_range: (2, 4),
            max_size: 8,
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

/// Everything that defines a scenario. `Default` is docs/MDP.md section 1 at load (2000, 2000).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Length of the straight road, m.
    pub road_length_m: f64,
    /// Speed limit of the mixed lane, m/s.
    pub mixed_lane_speed_mps: f64,
    /// Speed limit of the platoon lane, m/s.
    pub platoon_lane_speed_mps: f64,
    /// Vehicles per hour on each lane.
    pub load: LoadPair,
    /// Share of CAVs in the mixed-lane load, in [0, 1].
    pub mixed_cav_share: f64,
    /// Human-driven vehicles.
    pub hdv: HdvParams,
    /// Connected automated vehicles.
    pub cav: CavParams,
    /// Platoon-lane insertion.
    pub platoons: PlatoonInsertion,
    /// Demand is generated for `[0, demand_duration_s)`, s.
    pub demand_duration_s: f64,
    /// Simulation step, s.
    pub step_length_s: f64,
    /// SUMO's collision action.
    pub collision_action: CollisionAction,
    /// Seed of the platoon-lane demand and SUMO's `--seed` in the sumocfg.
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
            demand_duration_s: 3600.0,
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
    /// A lane has no traffic.
    #[error("the {lane} lane load must be positive, got 0 veh/h")]
    ZeroLoad {
        /// "mixed" or "platoon".
        lane: &'static str,
    },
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
            ("hdv.length_m", self.hdv.length_m),
            ("hdv.accel_mps2", self.hdv.accel_mps2),
            ("hdv.decel_mps2", self.hdv.decel_mps2),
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
            ("hdv.sigma", self.hdv.sigma),
            ("cav.min_gap_m", self.cav.min_gap_m),
            ("cav.insertion_gap_m", self.cav.insertion_gap_m),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Negative { field, value });
            }
        }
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
    fn mean_platoon_size(&self) -> f64 {
        let (min, max) = self.platoons.size_range;
        (f64::from(min) + f64::from(max)) / 2.0
    }

    /// Least mean interval between platoon insertions (tail passage plus min headway), s.
    fn min_mean_platoon_interval_s(&self) -> f64 {
        let mean_length = self.mean_platoon_size() * (self.cav.length_m + self.platoons.spacing_m)
            - self.platoons.spacing_m;
        mean_length / self.platoon_lane_speed_mps + self.platoons.min_headway_s
    }

    /// The largest mixed-lane load (veh/h): every vehicle at the lane's speed limit,
    /// following at the gap it is inserted with. A CAV keeps `cav.insertion_gap_m`; an HDV
    /// SUMO's IDM defaults, which its vType leaves alone (minGap 2.5 m plus 1 s of time
    /// headway).
    pub fn mixed_lane_capacity_veh_per_h(&self) -> f64 {
        const HDV_IDM_MIN_GAP_M: f64 = 2.5;
        const HDV_IDM_TAU_S: f64 = 1.0;
        let v = self.mixed_lane_speed_mps;
        let cav_spacing = self.cav.length_m + self.cav.insertion_gap_m;
        let hdv_spacing = self.hdv.length_m + HDV_IDM_MIN_GAP_M + v * HDV_IDM_TAU_S;
        let spacing =
            self.mixed_cav_share * cav_spacing + (1.0 - self.mixed_cav_share) * hdv_spacing;
        3600.0 * v / spacing
    }

    /// The largest platoon-lane load (veh/h) the insertion scheme can produce.
    pub fn platoon_lane_capacity_veh_per_h(&self) -> f64 {
        3600.0 * self.mean_platoon_size() / self.min_mean_platoon_interval_s()
    }
}

/// One platoon planned for insertion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedPlatoon {
    /// `k` in the vehicle ids `platoon<k>.<i>`.
    pub index: u32,
    /// Departure time, s (a multiple of the step length).
    pub depart_s: f64,
    /// Number of vehicles.
    pub size: u8,
}

/// Position of a platoon-lane vehicle in its initial platoon, parsed from its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PlatoonSlot {
    /// The platoon `k`.
    pub platoon: u32,
    /// Position `i`, 0 = leader.
    pub position: u8,
}

impl PlatoonSlot {
    /// Parses `platoon<k>.<i>`; `None` for any other id.
    pub fn from_vehicle_id(id: &str) -> Option<PlatoonSlot> {
        let (platoon, position) = id.strip_prefix(PLATOON_ID_PREFIX)?.split_once('.')?;
        let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if !digits(platoon) || !digits(position) {
            return None;
        }
        Some(PlatoonSlot {
            platoon: platoon.parse().ok()?,
            position: position.parse().ok()?,
        })
    }

    /// The SUMO vehicle id.
    pub fn vehicle_id(&self) -> String {
        format!("{PLATOON_ID_PREFIX}{}.{}", self.platoon, self.position)
    }
}

/// Scenario generation failed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The configuration is invalid.
    #[error("invalid scenario config: {0}")]
    Config(#[from] ConfigError),
    /// netconvert is not installed.
    #[error(transparent)]
    Find(#[from] FindError),
    /// Writing a file failed.
    #[error("cannot write {path:?}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// netconvert could not be run or failed.
    #[error("netconvert failed ({status}): {stderr}")]
    Netconvert {
        /// Exit status or spawn error.
        status: String,
        /// Its standard error.
        stderr: String,
    },
}

/// The generated files of one scenario.
#[derive(Debug, Clone)]
pub struct ScenarioFiles {
    /// Directory holding everything.
    pub dir: PathBuf,
    /// The SUMO configuration to pass as `-c`.
    pub sumocfg: PathBuf,
    /// The network.
    pub net: PathBuf,
    /// The platoons on the platoon lane, in departure order.
    pub platoons: Vec<PlannedPlatoon>,
}

impl ScenarioFiles {
    /// Validates `config` and writes the scenario into `dir` (created if missing; files of
    /// the same names are replaced).
    pub fn write(config: &ScenarioConfig, dir: &Path) -> Result<ScenarioFiles, ScenarioError> {
        config.validate()?;
        let netconvert = sumo::find_netconvert()?;
        std::fs::create_dir_all(dir).map_err(|source| ScenarioError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let file = |name: &str| dir.join(name);

        let nodes = nodes_xml(config);
        let edges = edges_xml(config);
        write_file(&file(NODES_FILE), &nodes)?;
        write_file(&file(EDGES_FILE), &edges)?;
        write_network(&netconvert, dir, &nodes, &edges)?;
        write_file(&file(VTYPES_FILE), &vtypes_xml(config))?;
        write_file(&file(MIXED_ROUTES_FILE), &mixed_routes_xml(config))?;
        let platoons = plan_platoons(config);
        write_file(
            &file(PLATOON_ROUTES_FILE),
            &platoon_routes_xml(config, &platoons),
        )?;
        write_file(&file(SUMOCFG_FILE), &sumocfg_xml(config))?;

        Ok(ScenarioFiles {
            dir: dir.to_path_buf(),
            sumocfg: file(SUMOCFG_FILE),
            net: file(NET_FILE),
            platoons,
        })
    }
}

/// A scenario in its own temporary directory, deleted when this value is dropped.
#[derive(Debug)]
pub struct Scenario {
    files: ScenarioFiles,
    config: ScenarioConfig,
    _dir: tempfile::TempDir,
}

impl Scenario {
    /// Writes `config` into a fresh temporary directory.
    pub fn generate(config: &ScenarioConfig) -> Result<Scenario, ScenarioError> {
        crate::leftovers::clean_once();
        let dir = tempfile::Builder::new()
            .prefix(&crate::leftovers::scenario_prefix())
            .tempdir()
            .map_err(|source| ScenarioError::Io {
                path: std::env::temp_dir(),
                source,
            })?;
        let files = ScenarioFiles::write(config, dir.path())?;
        Ok(Scenario {
            files,
            config: config.clone(),
            _dir: dir,
        })
    }

    /// The generated files.
    pub fn files(&self) -> &ScenarioFiles {
        &self.files
    }

    /// The configuration it was generated from.
    pub fn config(&self) -> &ScenarioConfig {
        &self.config
    }

    /// How to start SUMO on this scenario: its sumocfg as written, so step length,
    /// collision handling and seed are the config's.
    pub fn sumo_config(&self) -> SumoConfig {
        SumoConfig::new(self.files.sumocfg.clone())
    }
}

const NODES_FILE: &str = "road.nod.xml";
const EDGES_FILE: &str = "road.edg.xml";
const NET_FILE: &str = "road.net.xml";
const VTYPES_FILE: &str = "vtypes.add.xml";
const MIXED_ROUTES_FILE: &str = "mixed.rou.xml";
const PLATOON_ROUTES_FILE: &str = "platoon.rou.xml";
const SUMOCFG_FILE: &str = "scenario.sumocfg";

fn write_file(path: &Path, contents: &str) -> Result<(), ScenarioError> {
    let io = |source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    };
    // No fsync: these are inputs SUMO reads right away through the page cache, and a
    // scenario is regenerated from its config rather than recovered after a crash.
    let mut file = std::fs::File::create(path).map_err(io)?;
    file.write_all(contents.as_bytes()).map_err(io)
}

/// Networks built so far in this process, by netconvert binary and input files: the road
/// is the same for every episode while the flows change, and a netconvert run costs a
/// good part of an episode's work.
static NETWORKS: Mutex<Vec<(NetworkKey, String)>> = Mutex::new(Vec::new());
/// Enough for every road a run uses; the oldest is forgotten first.
const NETWORKS_KEPT: usize = 8;

#[derive(PartialEq, Eq)]
struct NetworkKey {
    netconvert: PathBuf,
    nodes: String,
    edges: String,
}

/// Writes the network file into `dir`: from the cache when netconvert already converted
/// these inputs in this process, otherwise by running it (and caching its output).
fn write_network(
    netconvert: &Path,
    dir: &Path,
    nodes: &str,
    edges: &str,
) -> Result<(), ScenarioError> {
    let key = NetworkKey {
        netconvert: netconvert.to_path_buf(),
        nodes: nodes.to_owned(),
        edges: edges.to_owned(),
    };
    let net_path = dir.join(NET_FILE);
    let cached = NETWORKS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, net)| net.clone());
    if let Some(net) = cached {
        return write_file(&net_path, &net);
    }
    run_netconvert(netconvert, dir)?;
    let net = std::fs::read_to_string(&net_path).map_err(|source| ScenarioError::Io {
        path: net_path.clone(),
        source,
    })?;
    let mut networks = NETWORKS.lock().unwrap_or_else(|e| e.into_inner());
    if !networks.iter().any(|(k, _)| *k == key) {
        if networks.len() >= NETWORKS_KEPT {
            networks.remove(0);
        }
        networks.push((key, net));
    }
    Ok(())
}

fn run_netconvert(netconvert: &Path, dir: &Path) -> Result<(), ScenarioError> {
    let output = sumo::command(netconvert)
        .current_dir(dir)
        .args(["--node-files", NODES_FILE, "--edge-files", EDGES_FILE])
        .args(["--output-file", NET_FILE, "--no-turnarounds", "true"])
        .output()
        .map_err(|err| ScenarioError::Netconvert {
            status: format!("cannot run {netconvert:?}: {err}"),
            stderr: String::new(),
        })?;
    if output.status.success() {
        Ok(())
    } else {
        Err(ScenarioError::Netconvert {
            status: output.status.to_string(),
            stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        })
    }
}

fn nodes_xml(config: &ScenarioConfig) -> String {
    format!(
        "<nodes>\n    <node id=\"start\" x=\"0\" y=\"0\"/>\n    <node id=\"end\" x=\"{}\" y=\"0\"/>\n</nodes>\n",
        config.road_length_m
    )
}

fn edges_xml(config: &ScenarioConfig) -> String {
    let mixed = config.mixed_lane_speed_mps;
    let platoon = config.platoon_lane_speed_mps;
    format!(
        "<edges>\n    <edge id=\"{EDGE_ID}\" from=\"start\" to=\"end\" numLanes=\"2\" speed=\"{mixed}\">\n        \
         <lane index=\"{MIXED_LANE}\" allow=\"{HDV_CLASS} {CAV_CLASS}\" speed=\"{mixed}\"/>\n        \
         <lane index=\"{PLATOON_LANE}\" allow=\"{CAV_CLASS}\" speed=\"{platoon}\"/>\n    </edge>\n</edges>\n"
    )
}

fn vtypes_xml(config: &ScenarioConfig) -> String {
    let hdv = &config.hdv;
    let cav = &config.cav;
    // CC attributes: engine lag and the CACC gains of docs/MDP.md section 10 (SUMO's defaults,
    // written out so the files say what runs); lanesCount is mandatory for CC.
    let cc = format!(
        "vClass=\"{CAV_CLASS}\" carFollowModel=\"CC\" length=\"{}\" accel=\"{}\" \
         decel=\"{}\" maxSpeed=\"{}\" speedFactor=\"1\" speedDev=\"0\" lanesCount=\"2\" \
         tauEngine=\"{}\" omegaN=\"0.2\" xi=\"1\" c1=\"0.5\" ccAccel=\"1.5\" ccDecel=\"1.5\"",
        cav.length_m, cav.accel_mps2, cav.decel_mps2, cav.max_speed_mps, cav.engine_tau_s
    );
    format!(
        "<additional>\n    <vType id=\"{HDV_TYPE}\" vClass=\"{HDV_CLASS}\" carFollowModel=\"IDM\" \
         sigma=\"{}\" length=\"{}\" accel=\"{}\" decel=\"{}\" color=\"0.6,0.6,0.6\"/>\n    \
         <vType id=\"{MIXED_CAV_TYPE}\" {cc} minGap=\"{}\" color=\"0,0.6,1\"/>\n    \
         <vType id=\"{PLATOON_CAV_TYPE}\" {cc} minGap=\"{}\" lcKeepRight=\"0\" lcSpeedGain=\"0\" color=\"0,0.8,0\"/>\n    \
         <route id=\"{ROUTE_ID}\" edges=\"{EDGE_ID}\"/>\n</additional>\n",
        hdv.sigma, hdv.length_m, hdv.accel_mps2, hdv.decel_mps2, cav.insertion_gap_m, cav.min_gap_m
    )
}

fn mixed_routes_xml(config: &ScenarioConfig) -> String {
    let total = f64::from(config.load.mixed_veh_per_h) / 3600.0;
    let flows = [
        (
            HDV_FLOW_ID,
            HDV_TYPE,
            total * (1.0 - config.mixed_cav_share),
        ),
        (
            MIXED_CAV_FLOW_ID,
            MIXED_CAV_TYPE,
            total * config.mixed_cav_share,
        ),
    ];
    let mut xml = String::from("<routes>\n");
    for (id, vtype, rate_per_s) in flows {
        // A share of exactly 0 or 1 leaves one flow empty; SUMO rejects exp(0).
        if rate_per_s > 0.0 {
            xml.push_str(&format!(
                "    <flow id=\"{id}\" type=\"{vtype}\" route=\"{ROUTE_ID}\" begin=\"0\" end=\"{}\" \
                 period=\"exp({rate_per_s})\" departLane=\"{MIXED_LANE}\" departSpeed=\"desired\"/>\n",
                config.demand_duration_s
            ));
        }
    }
    xml.push_str("</routes>\n");
    xml
}

/// Draws the platoon-lane demand (see the module docs).
fn plan_platoons(config: &ScenarioConfig) -> Vec<PlannedPlatoon> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let (min, max) = config.platoons.size_range;
    let mean_interval =
        3600.0 * config.mean_platoon_size() / f64::from(config.load.platoon_veh_per_h);
    // validate() guarantees this is positive.
    let mean_extra = mean_interval - config.min_mean_platoon_interval_s();
    let step = config.step_length_s;
    let exponential = |rng: &mut ChaCha8Rng| -mean_extra * (1.0 - rng.gen::<f64>()).ln();

    let mut platoons = Vec::new();
    let mut time = exponential(&mut rng);
    while time < config.demand_duration_s {
        let size = rng.gen_range(min..=max);
        platoons.push(PlannedPlatoon {
            index: u32::try_from(platoons.len()).unwrap_or(u32::MAX),
            // SUMO inserts at step boundaries; the plan says when it really happens (the
            // rounding to microseconds only removes floating-point noise from the file).
            depart_s: ((time / step).ceil() * step * 1e6).round() / 1e6,
            size,
        });
        time += config.platoon_length_m(size) / config.platoon_lane_speed_mps
            + config.platoons.min_headway_s
            + exponential(&mut rng);
    }
    platoons
}

fn platoon_routes_xml(config: &ScenarioConfig, platoons: &[PlannedPlatoon]) -> String {
    let pitch = config.cav.length_m + config.platoons.spacing_m;
    // Every leader starts where the longest initial platoon just fits on the road.
    let leader_front = config.platoon_length_m(config.platoons.size_range.1);
    let mut xml = String::from("<routes>\n");
    for platoon in platoons {
        for position in 0..platoon.size {
            let slot = PlatoonSlot {
                platoon: platoon.index,
                position,
            };
            xml.push_str(&format!(
                "    <vehicle id=\"{}\" type=\"{PLATOON_CAV_TYPE}\" route=\"{ROUTE_ID}\" depart=\"{:.3}\" \
                 departLane=\"{PLATOON_LANE}\" departPos=\"{:.3}\" departSpeed=\"desired\"/>\n",
                slot.vehicle_id(),
                platoon.depart_s,
                leader_front - f64::from(position) * pitch,
            ));
        }
    }
    xml.push_str("</routes>\n");
    xml
}

fn sumocfg_xml(config: &ScenarioConfig) -> String {
    format!(
        "<configuration>\n    <input>\n        <net-file value=\"{NET_FILE}\"/>\n        \
         <additional-files value=\"{VTYPES_FILE}\"/>\n        \
         <route-files value=\"{MIXED_ROUTES_FILE},{PLATOON_ROUTES_FILE}\"/>\n    </input>\n    \
         <time>\n        <step-length value=\"{}\"/>\n    </time>\n    <processing>\n        \
         <collision.mingap-factor value=\"0\"/>\n        <collision.action value=\"{}\"/>\n        \
         <time-to-teleport value=\"-1\"/>\n    </processing>\n    <random_number>\n        \
         <seed value=\"{}\"/>\n    </random_number>\n    <report>\n        \
         <no-step-log value=\"true\"/>\n    </report>\n</configuration>\n",
        config.step_length_s,
        config.collision_action.sumo_name(),
        sumo_seed(config.seed),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn invalid(edit: impl FnOnce(&mut ScenarioConfig)) -> ConfigError {
        let mut config = ScenarioConfig::default();
        edit(&mut config);
        config.validate().unwrap_err()
    }

    #[test]
    fn defaults_are_spec_section_1() {
        let c = ScenarioConfig::default();
        assert_eq!(c.road_length_m, 5000.0);
        assert!((c.mixed_lane_speed_mps - 27.78).abs() < 0.01);
        assert!((c.platoon_lane_speed_mps - 33.33).abs() < 0.01);
        assert_eq!(c.mixed_cav_share, 0.5);
        assert_eq!(
            (
                c.hdv.sigma,
                c.hdv.length_m,
                c.hdv.accel_mps2,
                c.hdv.decel_mps2
            ),
            (0.5, 4.0, 1.5, 4.0)
        );
        assert_eq!(
            (
                c.cav.length_m,
                c.cav.min_gap_m,
                c.cav.accel_mps2,
                c.cav.decel_mps2
            ),
            (4.0, 0.0, 2.5, 4.0)
        );
        assert_eq!(c.platoons.size_range, (2, 4));
        assert_eq!(c.platoons.max_size, 8);
        assert_eq!(c.step_length_s, 0.1);
        c.validate().unwrap();
        let road = c.road_config(200.0);
        let spec = controller::RoadConfig::DEFAULT;
        assert_eq!(
            (road.mixed_lane, road.platoon_lane),
            (spec.mixed_lane, spec.platoon_lane)
        );
        assert!((road.mixed_speed_limit - spec.mixed_speed_limit).abs() < 1e-5);
        assert!((road.platoon_speed_limit - spec.platoon_speed_limit).abs() < 1e-5);
        assert_eq!(road.comm_radius, 200.0);
    }

    #[test]
    fn every_spec_load_pair_is_valid() {
        let grid = LoadPair::grid();
        assert_eq!(grid.len(), 16);
        assert_eq!(grid[1], LoadPair::new(500, 1000));
        for load in grid {
            ScenarioConfig {
                load,
                ..ScenarioConfig::default()
            }
            .validate()
            .unwrap();
        }
    }

    #[test]
    fn validation_names_the_bad_field() {
        assert_eq!(
            invalid(|c| c.road_length_m = 0.0),
            ConfigError::NotPositive {
                field: "road_length_m",
                value: 0.0
            }
        );
        assert!(matches!(
            invalid(|c| c.platoon_lane_speed_mps = f64::NAN),
            ConfigError::NotPositive {
                field: "platoon_lane_speed_mps",
                ..
            }
        ));
        assert_eq!(
            invalid(|c| c.hdv.sigma = -0.1),
            ConfigError::Negative {
                field: "hdv.sigma",
                value: -0.1
            }
        );
        assert_eq!(
            invalid(|c| c.load.mixed_veh_per_h = 0),
            ConfigError::ZeroLoad { lane: "mixed" }
        );
        assert_eq!(
            invalid(|c| c.load.platoon_veh_per_h = 0),
            ConfigError::ZeroLoad { lane: "platoon" }
        );
        assert_eq!(
            invalid(|c| c.mixed_cav_share = 1.5),
            ConfigError::ShareOutOfRange(1.5)
        );
        assert_eq!(
            invalid(|c| c.mixed_cav_share = -0.01),
            ConfigError::ShareOutOfRange(-0.01)
        );
        assert!(matches!(
            invalid(|c| c.platoons.size_range = (0, 3)),
            ConfigError::PlatoonSizes { .. }
        ));
        assert!(matches!(
            invalid(|c| c.platoons.size_range = (4, 3)),
            ConfigError::PlatoonSizes { .. }
        ));
        assert!(matches!(
            invalid(|c| c.platoons.size_range = (2, 9)),
            ConfigError::PlatoonSizes { .. }
        ));
        // 4 vehicles of 4 m with 5 m spacing: 31 m.
        assert_eq!(
            invalid(|c| c.road_length_m = 31.0),
            ConfigError::RoadTooShort {
                length: 31.0,
                needed: 31.0
            }
        );
        assert!(matches!(
            invalid(|c| c.demand_duration_s = 0.05),
            ConfigError::DemandTooShort { .. }
        ));
    }

    #[test]
    fn platoon_lane_capacity_is_enforced() {
        // Mean size 3, mean platoon length 3*9-5 = 22 m, at 33.33 m/s: 0.66 s + 1.5 s headway
        // = 2.16 s per platoon, so 3600 * 3 / 2.16 = 5000 veh/h.
        let config = ScenarioConfig::default();
        assert!((config.platoon_lane_capacity_veh_per_h() - 5000.0).abs() < 1e-6);
        // Mixed lane by hand: half CAVs at 4 + 15 m, half HDVs at length + 2.5 m + 1 s x v.
        let v = config.mixed_lane_speed_mps;
        let spacing = 0.5 * (config.cav.length_m + config.cav.insertion_gap_m)
            + 0.5 * (config.hdv.length_m + 2.5 + v);
        assert!((config.mixed_lane_capacity_veh_per_h() - 3600.0 * v / spacing).abs() < 1e-6);
        assert!(
            config.mixed_lane_capacity_veh_per_h() > 2000.0,
            "the grid's top load fits"
        );
        assert!(matches!(
            invalid(|c| c.load.mixed_veh_per_h = 99_999_999),
            ConfigError::MixedLaneOverCapacity {
                load: 99_999_999,
                ..
            }
        ));
        assert!(matches!(
            invalid(|c| c.load.platoon_veh_per_h = 5000),
            ConfigError::PlatoonLaneOverCapacity { load: 5000, .. }
        ));
        ScenarioConfig {
            load: LoadPair::new(500, 4999),
            ..config
        }
        .validate()
        .unwrap();
    }

    #[test]
    fn load_pairs_parse_and_print() {
        assert_eq!("500,2000".parse::<LoadPair>(), Ok(LoadPair::new(500, 2000)));
        assert_eq!(
            " (1000, 1500) ".parse::<LoadPair>(),
            Ok(LoadPair::new(1000, 1500))
        );
        assert_eq!(LoadPair::new(500, 2000).to_string(), "(500, 2000)");
        assert_eq!(
            "500".parse::<LoadPair>(),
            Err(LoadParseError::Shape("500".into()))
        );
        assert_eq!(
            "1,2,3".parse::<LoadPair>(),
            Err(LoadParseError::Shape("1,2,3".into()))
        );
        assert_eq!(
            "500,x".parse::<LoadPair>(),
            Err(LoadParseError::NotANumber("x".into()))
        );
        assert_eq!(
            "-5,10".parse::<LoadPair>(),
            Err(LoadParseError::NotANumber("-5".into()))
        );
    }

    #[test]
    fn platoon_slots_round_trip_and_reject_other_ids() {
        let slot = PlatoonSlot {
            platoon: 12,
            position: 3,
        };
        assert_eq!(slot.vehicle_id(), "platoon12.3");
        assert_eq!(PlatoonSlot::from_vehicle_id("platoon12.3"), Some(slot));
        for other in [
            "cav.3",
            "hdv.0",
            "platoon",
            "platoon1",
            "platoon.1",
            "platoon1.",
            "platoon1.x",
            "platoon1.999",
            "platoon+1.2",
        ] {
            assert_eq!(PlatoonSlot::from_vehicle_id(other), None, "{other}");
        }
    }

    #[test]
    fn platoon_plan_matches_the_load_and_keeps_headways() {
        let config = ScenarioConfig {
            load: LoadPair::new(1000, 1500),
            demand_duration_s: 36_000.0,
            seed: 7,
            ..ScenarioConfig::default()
        };
        let plan = plan_platoons(&config);
        let vehicles: u32 = plan.iter().map(|p| u32::from(p.size)).sum();
        // 10 h at 1500 veh/h = 15000 expected; the Poisson-type spread over ~5000 platoons
        // is well under 3 %.
        let rate = f64::from(vehicles) / 10.0;
        assert!((rate - 1500.0).abs() < 45.0, "rate {rate}");
        for pair in plan.windows(2) {
            let gap_s = pair[1].depart_s - pair[0].depart_s;
            let tail_s = config.platoon_length_m(pair[0].size) / config.platoon_lane_speed_mps;
            // Rounding to the 0.1 s step can take away at most one step.
            assert!(
                gap_s >= tail_s + config.platoons.min_headway_s - 0.1 - 1e-9,
                "{pair:?}"
            );
        }
        assert!(plan.iter().all(|p| (2..=4).contains(&p.size)));
        assert!(plan.iter().any(|p| p.size == 2) && plan.iter().any(|p| p.size == 4));
        // Same seed, same plan; other seed, other plan.
        assert_eq!(plan, plan_platoons(&config));
        assert_ne!(plan, plan_platoons(&ScenarioConfig { seed: 8, ..config }));
    }

    #[test]
    fn config_round_trips_through_json_and_fills_defaults() {
        let config = ScenarioConfig {
            load: LoadPair::new(500, 2000),
            ..ScenarioConfig::default()
        };
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(
            serde_json::from_str::<ScenarioConfig>(&json).unwrap(),
            config
        );
        let partial: ScenarioConfig =
            serde_json::from_str(r#"{"load":{"mixed_veh_per_h":500,"platoon_veh_per_h":2000}}"#)
                .unwrap();
        assert_eq!(partial, config);
        assert!(serde_json::from_str::<ScenarioConfig>(r#"{"road_lenght_m":1}"#).is_err());
    }
}
