//! The names SUMO sees: the edge, lanes, vehicle types (and their colours) and classes,
//! flows, and the platoon vehicles' `platoon<k>.<i>` id scheme.

/// The one edge of the network.
pub const EDGE_ID: &str = "road";
/// The route every vehicle takes (just [`EDGE_ID`]).
pub const ROUTE_ID: &str = "through";
/// Index of the outer, mixed lane (HDVs and CAVs).
pub const MIXED_LANE: u8 = 0;
/// Index of the inner, CAV-only platoon lane.
pub const PLATOON_LANE: u8 = 1;
/// vType id of human-driven vehicles (IDM by default), or of their `vTypeDistribution`
/// when the scenario mixes kinds of driver ([`hdv_kind_type`]).
pub const HDV_TYPE: &str = "hdv";

/// vType id of the `i`-th kind of human driver in a mix (`hdv_0`, `hdv_1`, ...).
pub fn hdv_kind_type(i: usize) -> String {
    format!("{HDV_TYPE}_{i}")
}
/// vType id of CAVs inserted on the mixed lane (CC model).
pub const MIXED_CAV_TYPE: &str = "cav";
/// vType id mixed-lane CAVs are inserted with (SUMO's Krauss model at the ACC's time
/// headway and standstill gap, so SUMO's insertion check is a real one); the world gives
/// them [`MIXED_CAV_TYPE`] at departure.
pub const MIXED_CAV_INSERTION_TYPE: &str = "cav_insert";
/// vType id of CAVs inserted in platoons on the platoon lane (CC model, no keep-right).
pub const PLATOON_CAV_TYPE: &str = "cav_platoon";
/// Colour of [`HDV_TYPE`] (RGBA), grey: sumo-gui draws a vehicle in its type's colour
/// unless told otherwise.
pub const HDV_COLOR: [u8; 4] = [153, 153, 153, 255];
/// Colour of [`MIXED_CAV_TYPE`] and [`MIXED_CAV_INSERTION_TYPE`], light blue.
pub const MIXED_CAV_COLOR: [u8; 4] = [0, 153, 255, 255];
/// Colour of [`PLATOON_CAV_TYPE`], green.
pub const PLATOON_CAV_COLOR: [u8; 4] = [0, 204, 0, 255];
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

/// Position of a platoon-lane vehicle in its initial platoon, parsed from its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PlatoonMemberId {
    /// The platoon `k`.
    pub platoon: u32,
    /// Position `i`, 0 = leader.
    pub position: u8,
}

impl PlatoonMemberId {
    /// Parses `platoon<k>.<i>`; `None` for any other id.
    pub fn from_vehicle_id(id: &str) -> Option<PlatoonMemberId> {
        let (platoon, position) = id.strip_prefix(PLATOON_ID_PREFIX)?.split_once('.')?;
        let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if !digits(platoon) || !digits(position) {
            return None;
        }
        Some(PlatoonMemberId {
            platoon: platoon.parse().ok()?,
            position: position.parse().ok()?,
        })
    }

    /// The SUMO vehicle id.
    pub fn vehicle_id(&self) -> String {
        format!("{PLATOON_ID_PREFIX}{}.{}", self.platoon, self.position)
    }
}
