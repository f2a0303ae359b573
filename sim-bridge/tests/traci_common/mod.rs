//! A tiny hand-written SUMO world for the TraCI tests: one straight 2-lane edge and a few
//! vehicles at known places, converted with the project's netconvert.

#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use sim_bridge::traci::{Client, SumoConfig};

/// A generated world; the directory lives as long as this value.
pub struct World {
    pub dir: tempfile::TempDir,
    pub sumocfg: PathBuf,
}

/// Extra `<vehicle>` lines may be given; the default ones are
/// `v0` (HDV, lane 0, 100 m, 20 m/s), `v1` (HDV, lane 0, 50 m, 20 m/s) and
/// `c0` (CC CAV, lane 1, 60 m, 20 m/s).
pub fn world(length_m: f64, extra_vehicles: &str) -> World {
    world_on((0.0, 0.0), (length_m, 0.0), extra_vehicles)
}

/// [`world`] on a straight edge `e` from `from` to `to` (x, y in m).
pub fn world_on(from: (f64, f64), to: (f64, f64), extra_vehicles: &str) -> World {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let ((ax, ay), (bx, by)) = (from, to);
    write(
        p,
        "n.nod.xml",
        &format!(
            r#"<nodes><node id="a" x="{ax}" y="{ay}"/><node id="b" x="{bx}" y="{by}"/></nodes>"#
        ),
    );
    write(
        p,
        "n.edg.xml",
        r#"<edges><edge id="e" from="a" to="b" numLanes="2" speed="33.33"/></edges>"#,
    );
    let netconvert = sim_bridge::sumo::find_netconvert().unwrap();
    let out = sim_bridge::sumo::command(&netconvert)
        .current_dir(p)
        .args([
            "--node-files",
            "n.nod.xml",
            "--edge-files",
            "n.edg.xml",
            "-o",
            "net.xml",
            "--no-turnarounds",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "netconvert: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    write(
        p,
        "r.rou.xml",
        &format!(
            r#"<routes>
<vType id="hdv" length="4" accel="1.5" decel="4" sigma="0"/>
<vType id="cav" carFollowModel="CC" length="4" minGap="0" accel="2.5" decel="4" lanesCount="2"/>
<route id="r" edges="e"/>
<vehicle id="v0" type="hdv" route="r" depart="0" departLane="0" departSpeed="20" departPos="100"/>
<vehicle id="v1" type="hdv" route="r" depart="0" departLane="0" departSpeed="20" departPos="50"/>
<vehicle id="c0" type="cav" route="r" depart="0" departLane="1" departSpeed="20" departPos="60"/>
{extra_vehicles}
</routes>"#
        ),
    );
    write(
        p,
        "s.sumocfg",
        // The simulation's options live in the config file (SumoConfig passes none of them).
        r#"<configuration><input><net-file value="net.xml"/><route-files value="r.rou.xml"/></input>
<time><step-length value="0.1"/></time>
<processing><collision.action value="remove"/><collision.mingap-factor value="0"/></processing>
<random_number><seed value="42"/></random_number></configuration>"#,
    );
    let sumocfg = p.join("s.sumocfg");
    World { dir, sumocfg }
}

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

/// The test configuration: short reply timeout so that a bug shows as an error, not a hang.
pub fn config(world: &World) -> SumoConfig {
    let mut config = SumoConfig::new(&world.sumocfg);
    config.reply_timeout = Duration::from_secs(20);
    config
}

pub fn spawn(world: &World) -> Client {
    Client::spawn(&config(world)).unwrap()
}

/// True while a process with this id exists (zombies included).
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// The attributes of one `<tag a="x" .../>` line, after the tag name.
fn attributes(mut rest: &str) -> HashMap<String, String> {
    let mut attributes = HashMap::new();
    while let Some((name, after)) = rest.split_once("=\"") {
        let Some((value, tail)) = after.split_once('"') else {
            break;
        };
        attributes.insert(name.trim().to_string(), value.to_string());
        rest = tail;
    }
    attributes
}

/// The attributes of every `<tag .../>` element of a SUMO output (one element per line).
pub fn elements(xml: &str, tag: &str) -> Vec<HashMap<String, String>> {
    let open = format!("<{tag} ");
    xml.lines()
        .filter_map(|line| line.trim_start().strip_prefix(open.as_str()))
        .map(attributes)
        .collect()
}

/// The `<vehicle>` records of an FCD output, each with the time of its `<timestep>`.
pub fn fcd_records(xml: &str) -> Vec<(f64, HashMap<String, String>)> {
    let mut time = f64::NAN;
    let mut records = Vec::new();
    for line in xml.lines().map(str::trim_start) {
        if let Some(rest) = line.strip_prefix("<timestep ") {
            time = attributes(rest)["time"].parse().unwrap();
        } else if let Some(rest) = line.strip_prefix("<vehicle ") {
            records.push((time, attributes(rest)));
        }
    }
    records
}

/// One conflict of an SSM output with trajectories: its ego and foe and, per time step,
/// the time and the TTC and the DRAC (`None` where SSM writes `NA`, empty where the
/// measure was not asked for).
pub struct SsmConflict {
    pub ego: String,
    pub foe: String,
    pub ttc: Vec<(f64, Option<f64>)>,
    pub drac: Vec<(f64, Option<f64>)>,
}

/// The conflicts of an SSM device output written with `--device.ssm.trajectories`.
pub fn ssm_conflicts(xml: &str) -> Vec<SsmConflict> {
    let values = |rest: &str| -> Vec<String> {
        attributes(rest)["values"]
            .split_whitespace()
            .map(str::to_string)
            .collect()
    };
    let mut conflicts = Vec::new();
    let mut times: Vec<f64> = Vec::new();
    for line in xml.lines().map(str::trim_start) {
        if let Some(rest) = line.strip_prefix("<conflict ") {
            let a = attributes(rest);
            conflicts.push(SsmConflict {
                ego: a["ego"].clone(),
                foe: a["foe"].clone(),
                ttc: Vec::new(),
                drac: Vec::new(),
            });
        } else if let Some(rest) = line.strip_prefix("<timeSpan ") {
            times = values(rest).iter().map(|v| v.parse().unwrap()).collect();
        } else {
            for (tag, is_ttc) in [("<TTCSpan ", true), ("<DRACSpan ", false)] {
                let Some(rest) = line.strip_prefix(tag) else {
                    continue;
                };
                let span = values(rest)
                    .iter()
                    .map(|v| v.parse().ok())
                    .collect::<Vec<_>>();
                assert_eq!(
                    span.len(),
                    times.len(),
                    "{tag} and timeSpan differ in length"
                );
                if let Some(c) = conflicts.last_mut() {
                    let series = times.iter().copied().zip(span).collect();
                    if is_ttc {
                        c.ttc = series;
                    } else {
                        c.drac = series;
                    }
                }
            }
        }
    }
    conflicts
}
