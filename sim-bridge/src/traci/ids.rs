//! Numeric identifiers of the TraCI protocol (API version 22, SUMO 1.28), checked against
//! `traci/constants.py` of the reference client. Only what this crate uses is listed.

/// The TraCI API version this client speaks (`getVersion` must report it).
pub const API_VERSION: i32 = 22;

/// SUMO's "no value" double (`INVALID_DOUBLE_VALUE`), also used as "no end" for subscriptions.
pub const INVALID_DOUBLE: f64 = -1_073_741_824.0;

/// Command identifiers (the byte after a command's length).
pub mod cmd {
    /// Ask for the API version.
    pub const GET_VERSION: u8 = 0x00;
    /// Advance the simulation (payload: target time as a raw double, 0 = one step).
    pub const SIMULATION_STEP: u8 = 0x02;
    /// Close the connection; SUMO shuts down when the last client leaves.
    pub const CLOSE: u8 = 0x7f;
    /// Add a filter to the most recent vehicle context subscription.
    pub const ADD_SUBSCRIPTION_FILTER: u8 = 0x7e;
    /// Vehicle domain: get a variable.
    pub const GET_VEHICLE_VARIABLE: u8 = 0xa4;
    /// Vehicle domain: set a variable.
    pub const SET_VEHICLE_VARIABLE: u8 = 0xc4;
    /// Vehicle domain: variable subscription.
    pub const SUBSCRIBE_VEHICLE_VARIABLE: u8 = 0xd4;
    /// Vehicle domain: context subscription (objects around a vehicle).
    pub const SUBSCRIBE_VEHICLE_CONTEXT: u8 = 0x84;
    /// Edge domain: context subscription (e.g. every vehicle on an edge, with a range of a
    /// few metres: range 0 returned only part of them, checked with SUMO 1.28).
    pub const SUBSCRIBE_EDGE_CONTEXT: u8 = 0x8a;
    /// Simulation domain: get a variable.
    pub const GET_SIM_VARIABLE: u8 = 0xab;
    /// Simulation domain: set a variable.
    pub const SET_SIM_VARIABLE: u8 = 0xcb;
    /// Simulation domain: variable subscription.
    pub const SUBSCRIBE_SIM_VARIABLE: u8 = 0xdb;
    /// GUI domain: get a variable of a view (sumo-gui only).
    pub const GET_GUI_VARIABLE: u8 = 0xac;
    /// GUI domain: set a variable of a view (sumo-gui only; plain sumo refuses it).
    pub const SET_GUI_VARIABLE: u8 = 0xcc;

    /// The response to a get command carries `get id + 0x10`.
    pub const GET_RESPONSE_OFFSET: u8 = 0x10;
    /// The response to a subscribe command carries `subscribe id + 0x10`.
    pub const SUBSCRIBE_RESPONSE_OFFSET: u8 = 0x10;
}

/// Vehicle variables (get, set and subscribe share one number space).
pub mod vehicle {
    /// Ids of all vehicles in the network (string list).
    pub const ID_LIST: u8 = 0x00;
    /// Number of vehicles in the network (int).
    pub const ID_COUNT: u8 = 0x01;
    /// `changeLane` (set: compound of lane index byte and duration double).
    pub const CHANGE_LANE: u8 = 0x13;
    /// `slowDown` (set: compound of speed and duration doubles).
    pub const SLOW_DOWN: u8 = 0x14;
    /// Speed in m/s (get: double; set: double, negative releases the speed).
    pub const SPEED: u8 = 0x40;
    /// Position of the front bumper, x and y in m (position 2D).
    pub const POSITION: u8 = 0x42;
    /// Angle in degrees (double).
    pub const ANGLE: u8 = 0x43;
    /// Vehicle length in m (double).
    pub const LENGTH: u8 = 0x44;
    /// Colour sumo-gui draws the vehicle in (RGBA colour); set once, it replaces the
    /// vType's colour for good (TraCI cannot unset it).
    pub const COLOR: u8 = 0x45;
    /// Maximum acceleration of the vType in m/s^2 (double).
    pub const ACCEL: u8 = 0x46;
    /// Minimum gap to the leader in m (double; setting it gives the vehicle its own
    /// copy of its vType).
    pub const MIN_GAP: u8 = 0x4c;
    /// Type id (string).
    pub const TYPE: u8 = 0x4f;
    /// Edge id (string).
    pub const ROAD_ID: u8 = 0x50;
    /// Lane id (string).
    pub const LANE_ID: u8 = 0x51;
    /// Lane index, 0 = rightmost (int).
    pub const LANE_INDEX: u8 = 0x52;
    /// Distance of the front bumper from the lane start in m (double).
    pub const LANE_POSITION: u8 = 0x56;
    /// `moveTo` (set: compound of lane id, position, reason).
    pub const MOVE_TO: u8 = 0x5c;
    /// Leader within a look-ahead distance (get: typed double parameter; compound of id and gap).
    pub const LEADER: u8 = 0x68;
    /// Current acceleration in m/s^2 (get: double); set: compound of acceleration and duration.
    pub const ACCELERATION: u8 = 0x72;
    /// Follower (compound of id and gap), like [`LEADER`].
    pub const FOLLOWER: u8 = 0x78;
    /// Generic parameter (get: typed string key; set: compound of key and value strings).
    pub const PARAMETER: u8 = 0x7e;
    /// Speed mode bit set (int).
    pub const SPEED_MODE: u8 = 0xb3;
    /// Lane-change mode bit set (int).
    pub const LANE_CHANGE_MODE: u8 = 0xb6;
    /// Neighbours on adjacent lanes (get: ubyte mode parameter; untyped list of id and distance).
    pub const NEIGHBORS: u8 = 0xbf;
}

/// Simulation variables.
pub mod simulation {
    /// Current simulation time in s (double).
    pub const TIME: u8 = 0x66;
    /// Ids of the vehicles that departed in the last step (string list).
    pub const DEPARTED_IDS: u8 = 0x74;
    /// Ids of the vehicles that arrived in the last step (string list).
    pub const ARRIVED_IDS: u8 = 0x7a;
    /// Step length in s (double).
    pub const DELTA_T: u8 = 0x7b;
    /// Vehicles in the network plus those still waiting to be inserted (int).
    pub const MIN_EXPECTED_NUMBER: u8 = 0x7d;
    /// Number of vehicles in a collision in the last step (int).
    pub const COLLIDING_NUMBER: u8 = 0x80;
    /// Ids of the vehicles in a collision in the last step (string list).
    pub const COLLIDING_IDS: u8 = 0x81;
    /// The collisions of the last step (see [`crate::traci::Collision`]).
    pub const COLLISIONS: u8 = 0x23;
    /// A generic parameter (get: typed string key; string). Key [`COLLISION_COUNT_KEY`]
    /// gives the collisions since the start.
    pub const PARAMETER: u8 = 0x7e;
    /// The value of one of SUMO's options (get: the option's name as the object id; string), as
    /// SUMO runs with it (config file and command line combined).
    pub const OPTION: u8 = 0x32;
    /// Key of [`PARAMETER`]: collisions since the start of the run (a decimal string;
    /// checked on SUMO 1.28.0).
    pub const COLLISION_COUNT_KEY: &str = "stats.safety.collisions";
}

/// GUI variables of a view (`traci/_gui.py` of the reference client).
pub mod gui {
    /// The view sumo-gui opens at start-up (the reference client's `DEFAULT_VIEW`).
    pub const DEFAULT_VIEW: &str = "View #0";
    /// Zoom in percent (double): 100 fits the whole network into the view.
    pub const VIEW_ZOOM: u8 = 0xa0;
    /// The colouring scheme by name (string), e.g. `"real world"`.
    pub const VIEW_SCHEMA: u8 = 0xa2;
    /// A screenshot after the next simulation step (set: compound of the file name string
    /// and the width and height ints, -1 for the view's own size; the format follows the
    /// file's extension).
    pub const SCREENSHOT: u8 = 0xa5;
    /// The vehicle the view follows (string; an empty id stops following).
    pub const TRACK_VEHICLE: u8 = 0xa6;
}

/// Type tags that precede typed values.
pub mod ty {
    /// Longitude and latitude (two doubles).
    pub const POSITION_LON_LAT: u8 = 0x00;
    /// x and y (two doubles).
    pub const POSITION_2D: u8 = 0x01;
    /// Longitude, latitude and altitude (three doubles).
    pub const POSITION_LON_LAT_ALT: u8 = 0x02;
    /// x, y and z (three doubles).
    pub const POSITION_3D: u8 = 0x03;
    /// Edge id string, position double, lane ubyte.
    pub const POSITION_ROADMAP: u8 = 0x04;
    /// Count (ubyte, 0 then int32 when larger) and that many x, y double pairs.
    pub const POLYGON: u8 = 0x06;
    /// Unsigned byte.
    pub const UBYTE: u8 = 0x07;
    /// Signed byte.
    pub const BYTE: u8 = 0x08;
    /// Signed 32-bit integer.
    pub const INTEGER: u8 = 0x09;
    /// 64-bit float.
    pub const DOUBLE: u8 = 0x0b;
    /// int32 length and UTF-8 bytes.
    pub const STRING: u8 = 0x0c;
    /// int32 count and that many (untyped) strings.
    pub const STRING_LIST: u8 = 0x0e;
    /// int32 count and that many typed values.
    pub const COMPOUND: u8 = 0x0f;
    /// int32 count and that many (untyped) doubles.
    pub const DOUBLE_LIST: u8 = 0x10;
    /// Red, green, blue, alpha bytes.
    pub const COLOR: u8 = 0x11;
}

/// Result codes of a status response.
pub mod status {
    /// The command succeeded.
    pub const OK: u8 = 0x00;
    /// SUMO does not implement the command.
    pub const NOT_IMPLEMENTED: u8 = 0x01;
    /// The command failed; the description says why.
    pub const ERROR: u8 = 0xff;
}
