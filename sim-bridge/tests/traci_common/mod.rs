//! A tiny hand-written SUMO world for the TraCI tests: one straight 2-lane edge and a few
//! vehicles at known places, converted with the project's netconvert.

#![allow(dead_code)]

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
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    write(
        p,
        "n.nod.xml",
        &format!(r#"<nodes><node id="a" x="0" y="0"/><node id="b" x="{length_m}" y="0"/></nodes>"#),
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
