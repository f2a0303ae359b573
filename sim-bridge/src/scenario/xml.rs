//! The SUMO input files of a scenario, as text.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::*;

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

pub(super) fn nodes_xml(config: &ScenarioConfig) -> String {
    format!(
        "<nodes>\n    <node id=\"start\" x=\"0\" y=\"0\"/>\n    <node id=\"end\" x=\"{}\" y=\"0\"/>\n</nodes>\n",
        config.road_length_m
    )
}

pub(super) fn edges_xml(config: &ScenarioConfig) -> String {
    let mixed = config.mixed_lane_speed_mps;
    let platoon = config.platoon_lane_speed_mps;
    format!(
        "<edges>\n    <edge id=\"{EDGE_ID}\" from=\"start\" to=\"end\" numLanes=\"2\" speed=\"{mixed}\">\n        \
         <lane index=\"{MIXED_LANE}\" allow=\"{HDV_CLASS} {CAV_CLASS}\" speed=\"{mixed}\"/>\n        \
         <lane index=\"{PLATOON_LANE}\" allow=\"{CAV_CLASS}\" speed=\"{platoon}\"/>\n    </edge>\n</edges>\n"
    )
}

pub(super) fn vtypes_xml(config: &ScenarioConfig) -> String {
    let hdv = &config.hdv;
    let cav = &config.cav;
    // CC attributes: engine lag and the CACC gains (docs/MDP.md, SUMO's CC model as used; SUMO's
    // defaults, written out so the files say what runs); lanesCount is mandatory for CC.
    let cc = format!(
        "vClass=\"{CAV_CLASS}\" carFollowModel=\"CC\" length=\"{}\" accel=\"{}\" \
         decel=\"{}\" maxSpeed=\"{}\" speedFactor=\"1\" speedDev=\"0\" lanesCount=\"2\" \
         tauEngine=\"{}\" omegaN=\"0.2\" xi=\"1\" c1=\"0.5\" ccAccel=\"1.5\" ccDecel=\"1.5\"",
        cav.length_m, cav.accel_mps2, cav.decel_mps2, cav.max_speed_mps, cav.engine_tau_s
    );
    // Safe insertion: the CC type drives with its own minGap from the start, and the
    // stand-in type SUMO inserts with checks the gap for real (Krauss, never imperfect).
    let (mixed_gap, insertion) = if cav.safe_insertion {
        (
            cav.min_gap_m,
            format!(
                "<vType id=\"{MIXED_CAV_INSERTION_TYPE}\" vClass=\"{CAV_CLASS}\" carFollowModel=\"Krauss\" \
                 tau=\"{INSERTION_HEADWAY_S}\" sigma=\"0\" minGap=\"{INSERTION_STANDSTILL_M}\" length=\"{}\" \
                 accel=\"{}\" decel=\"{}\" emergencyDecel=\"{}\" maxSpeed=\"{}\" speedFactor=\"1\" \
                 speedDev=\"0\" color=\"{}\"/>\n    ",
                cav.length_m,
                cav.accel_mps2,
                cav.decel_mps2,
                cav.decel_mps2,
                cav.max_speed_mps,
                xml_color(MIXED_CAV_COLOR)
            ),
        )
    } else {
        (cav.insertion_gap_m, String::new())
    };
    format!(
        "<additional>\n    {}\n    \
         <vType id=\"{MIXED_CAV_TYPE}\" {cc} minGap=\"{}\" color=\"{}\"/>\n    \
         {insertion}<vType id=\"{PLATOON_CAV_TYPE}\" {cc} minGap=\"{}\" lcKeepRight=\"0\" lcSpeedGain=\"0\" color=\"{}\"/>\n    \
         <route id=\"{ROUTE_ID}\" edges=\"{EDGE_ID}\"/>\n</additional>\n",
        hdv_types_xml(hdv),
        mixed_gap,
        xml_color(MIXED_CAV_COLOR),
        cav.min_gap_m,
        xml_color(PLATOON_CAV_COLOR)
    )
}

/// The human drivers' type [`HDV_TYPE`]: one vType, or with a mix a `vTypeDistribution` of
/// that id whose kinds are `hdv_<i>` with their shares as probabilities (the HDV flow names
/// the distribution; SUMO draws each vehicle's kind).
fn hdv_types_xml(hdv: &HdvParams) -> String {
    let vtype = |id: &str, kind: &HdvParams, probability: String| {
        format!(
            "<vType id=\"{id}\" vClass=\"{HDV_CLASS}\" carFollowModel=\"{}\" \
             sigma=\"{}\" tau=\"{}\" length=\"{}\" minGap=\"{}\" accel=\"{}\" decel=\"{}\" \
             speedFactor=\"{}\" speedDev=\"{}\"{probability} color=\"{}\"/>",
            kind.car_following.sumo_name(),
            kind.sigma,
            kind.tau_s,
            kind.length_m,
            kind.min_gap_m,
            kind.accel_mps2,
            kind.decel_mps2,
            kind.speed_factor_mean,
            kind.speed_factor_dev,
            xml_color(HDV_COLOR),
        )
    };
    if hdv.mix.is_empty() {
        return vtype(HDV_TYPE, hdv, String::new());
    }
    let kinds: String = hdv
        .driver_types()
        .iter()
        .enumerate()
        .map(|(i, (share, kind))| {
            format!(
                "\n        {}",
                vtype(&hdv_kind_type(i), kind, format!(" probability=\"{share}\""))
            )
        })
        .collect();
    format!("<vTypeDistribution id=\"{HDV_TYPE}\">{kinds}\n    </vTypeDistribution>")
}

/// A type colour as SUMO reads it: red, green and blue as fractions of 255 (0.6 for 153),
/// opaque.
fn xml_color([r, g, b, _]: [u8; 4]) -> String {
    let part = |c: u8| f64::from(c) / 255.0;
    format!("{},{},{}", part(r), part(g), part(b))
}

pub(super) fn mixed_routes_xml(config: &ScenarioConfig) -> String {
    let total = f64::from(config.load.mixed_veh_per_h) / 3600.0;
    let flows = [
        (
            HDV_FLOW_ID,
            HDV_TYPE,
            total * (1.0 - config.mixed_cav_share),
        ),
        (
            MIXED_CAV_FLOW_ID,
            if config.cav.safe_insertion {
                MIXED_CAV_INSERTION_TYPE
            } else {
                MIXED_CAV_TYPE
            },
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
pub(super) fn plan_platoons(config: &ScenarioConfig) -> Vec<PlannedPlatoon> {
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

pub(super) fn platoon_routes_xml(config: &ScenarioConfig, platoons: &[PlannedPlatoon]) -> String {
    let pitch = config.cav.length_m + config.platoons.spacing_m;
    // Every leader starts where the longest initial platoon just fits on the road.
    let leader_front = config.platoon_length_m(config.platoons.size_range.1);
    let mut xml = String::from("<routes>\n");
    for platoon in platoons {
        for position in 0..platoon.size {
            let slot = PlatoonMemberId {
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

pub(super) fn sumocfg_xml(config: &ScenarioConfig) -> String {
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
