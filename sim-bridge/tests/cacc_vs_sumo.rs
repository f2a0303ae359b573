//! The controller's ACC and CACC laws against SUMO's own (`MSCFModel_CC`), on the real
//! SUMO: a three-vehicle platoon whose leader brakes at -3 m/s² and speeds up again, and a
//! CAV behind a human driver who brakes, for 120 s.
//!
//! Run A lets SUMO drive two platoon members (CACC, fed by SUMO itself: `p2` in its place,
//! `p3` 78 m behind it, closing the gap at SUMO's acceleration and speed limits) and the
//! CAV (ACC); at every step the test also computes what `controller::longitudinal` asks for
//! from what a car would know then (its speed, the radar gap, the front vehicle's and the
//! leader's speed and commanded acceleration from V2V) and compares it with the
//! acceleration SUMO's controller commanded in the next step. Run B drives the same two
//! vehicles with the controller's commands instead (SUMO's fixed acceleration, `ccfa`), and
//! their trajectories must follow run A's.

mod traci_common;

use controller::longitudinal::{acc, actuator_command, cacc, LongitudinalParams};
use controller::VehicleState;
use sim_bridge::traci::Client;

const P: LongitudinalParams = LongitudinalParams::DEFAULT;
/// The CC desired speed of the platoon members and of the ACC car, m/s.
const MEMBER_DESIRED_SPEED: f64 = 30.0;
const STEPS: u32 = 1200;

/// The CAVs of the scene have speed factor 1: under a fixed acceleration SUMO holds a
/// vehicle under its lane's limit times its own speed factor (not the CC desired speed,
/// which caps only SUMO's own laws), and the traci_common CAVs draw a random one.
const VEHICLES: &str = r#"
<vType id="cav1" carFollowModel="CC" length="4" minGap="0" accel="2.5" decel="4" lanesCount="2" speedFactor="1" speedDev="0"/>
<vehicle id="h" type="hdv" route="r" depart="0" departLane="0" departSpeed="25" departPos="400"/>
<vehicle id="a" type="cav1" route="r" depart="0" departLane="0" departSpeed="25" departPos="340"/>
<vehicle id="p0" type="cav1" route="r" depart="0" departLane="1" departSpeed="25" departPos="500"/>
<vehicle id="p1" type="cav1" route="r" depart="0" departLane="1" departSpeed="25" departPos="491"/>
<vehicle id="p2" type="cav1" route="r" depart="0" departLane="1" departSpeed="25" departPos="482"/>
<vehicle id="p3" type="cav1" route="r" depart="0" departLane="1" departSpeed="25" departPos="400"/>
"#;

/// The platoon leader's commanded acceleration at simulation time `t` s: brake at -3 for
/// 2 s, hold, speed up at +1 for 6 s.
fn leader_command(t: f64) -> f64 {
    match t {
        t if (30.0..32.0).contains(&t) => -3.0,
        t if (45.0..51.0).contains(&t) => 1.0,
        _ => 0.0,
    }
}

/// One vehicle's state after every step.
#[derive(Debug, Default, Clone)]
struct Track {
    position: Vec<f64>,
    speed: Vec<f64>,
    /// SUMO's commanded acceleration (`ccsa`'s third field), after its limits.
    sumo_command: Vec<f64>,
    /// What the controller asked for from the state after this step (for the next one).
    controller_command: Vec<f64>,
}

fn set(c: &mut Client, id: &str, key: &str, value: &str) {
    c.set_vehicle_parameter(id, &format!("carFollowModel.{key}"), value)
        .unwrap();
}

/// Speed, commanded acceleration (from SUMO's `ccsa`, 6 significant digits) of a CAV.
fn v2v(c: &mut Client, id: &str) -> (f64, f64) {
    let ccsa = c.vehicle_parameter(id, "carFollowModel.ccsa").unwrap();
    let u: f64 = ccsa.split(':').nth(2).unwrap().parse().unwrap();
    (c.vehicle_speed(id).unwrap(), u)
}

/// A state for the laws: only speeds, accelerations and the gap between ego (at 0) and
/// its front vehicle matter.
fn state(position: f64, speed: f64, acceleration: f64) -> VehicleState {
    VehicleState {
        position: position as f32,
        speed: speed as f32,
        acceleration: acceleration as f32,
        length: 4.0,
        lane: 0,
    }
}

/// Radar: the gap to the vehicle ahead on the lane.
fn radar_gap(c: &mut Client, id: &str) -> f64 {
    c.vehicle_leader(id, 250.0)
        .unwrap()
        .expect("a vehicle ahead")
        .1
}

/// The vehicles the controller is compared on: (id, its front vehicle, its platoon's
/// leader; `None`: ACC behind a human driver).
const SUBJECTS: [(&str, &str, Option<&str>); 3] = [
    ("p2", "p1", Some("p0")),
    ("p3", "p2", Some("p0")),
    ("a", "h", None),
];

/// What the controller commands for each of [`SUBJECTS`].
fn controller_commands(c: &mut Client) -> [f64; 3] {
    SUBJECTS.map(|(id, front_id, leader_id)| {
        let (v, gap) = (c.vehicle_speed(id).unwrap(), radar_gap(c, id));
        let ego = state(0.0, v, 0.0);
        let u = match leader_id {
            Some(leader_id) => {
                let (vf, uf) = v2v(c, front_id);
                let (vl, ul) = v2v(c, leader_id);
                let front = state(gap + 4.0, vf, uf);
                let leader = state(gap + 100.0, vl, ul);
                cacc(&ego, gap as f32, &front, &leader, &P)
            }
            None => {
                let front = state(gap + 4.0, c.vehicle_speed(front_id).unwrap(), 0.0);
                acc(&ego, Some(&front), MEMBER_DESIRED_SPEED as f32, &P)
            }
        };
        f64::from(actuator_command(
            v as f32,
            u,
            MEMBER_DESIRED_SPEED as f32,
            &P,
        ))
    })
}

/// Runs the scene; `controller_drives`: the [`SUBJECTS`] take the controller's commands.
fn run(controller_drives: bool) -> [Track; 3] {
    let world = traci_common::world_on((0.0, 0.0), (6000.0, 0.0), VEHICLES);
    let mut c = traci_common::spawn(&world);
    c.step().unwrap();
    let ds = MEMBER_DESIRED_SPEED.to_string();
    for id in ["v0", "v1", "c0", "h", "a", "p0", "p1", "p2", "p3"] {
        c.set_lane_change_mode(id, 0).unwrap();
    }
    set(&mut c, "p0", "ccac", "1");
    set(&mut c, "p0", "ccds", "40");
    for (id, leader, front) in [("p1", "p0", "p0"), ("p2", "p0", "p1"), ("p3", "p0", "p2")] {
        set(&mut c, id, "ccac", "2");
        set(&mut c, id, "ccsp", "5");
        set(&mut c, id, "ccds", &ds);
        if !(controller_drives && id != "p1") {
            set(&mut c, id, "ccaf", &format!("1:{leader}:{front}"));
        }
    }
    set(&mut c, "a", "ccac", "1");
    set(&mut c, "a", "ccds", &ds);
    c.set_vehicle_speed("h", 25.0).unwrap();

    let mut tracks: [Track; 3] = Default::default();
    let mut command = controller_commands(&mut c);
    for _ in 0..STEPS {
        let t = c.simulation_time().unwrap();
        set(&mut c, "p0", "ccfa", &format!("1:{}", leader_command(t)));
        match t {
            t if (40.0..40.05).contains(&t) => c.slow_down("h", 16.0, 3.0).unwrap(),
            t if (43.0..43.05).contains(&t) => c.set_vehicle_speed("h", 16.0).unwrap(),
            t if (70.0..70.05).contains(&t) => c.set_vehicle_speed("h", 25.0).unwrap(),
            _ => {}
        }
        if controller_drives {
            for ((id, _, _), u) in SUBJECTS.iter().zip(command) {
                set(&mut c, id, "ccfa", &format!("1:{u}"));
            }
        }
        c.step().unwrap();
        command = controller_commands(&mut c);
        for (((id, _, _), track), u) in SUBJECTS.iter().zip(&mut tracks).zip(command) {
            track.position.push(c.vehicle_lane_position(id).unwrap());
            track.speed.push(c.vehicle_speed(id).unwrap());
            track.sumo_command.push(v2v(&mut c, id).1);
            track.controller_command.push(u);
        }
    }
    tracks
}

fn max_difference(a: &[f64], b: &[f64]) -> (f64, usize) {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .enumerate()
        .fold(
            (0.0, 0),
            |(m, at), (i, d)| if d > m { (d, i) } else { (m, at) },
        )
}

#[test]
fn the_controllers_cacc_and_acc_are_sumos() {
    let sumo = run(false);
    let [p2, p3, a] = &sumo;
    // The scene is not trivial: the vehicles brake and speed up, p3 closes its gap at the
    // acceleration limit and up to its desired speed.
    for (name, track, slowest) in [("p2", p2, 20.0), ("p3", p3, 20.0), ("a", a, 17.0)] {
        let min = track.speed.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(min < slowest, "{name} never slowed below {slowest}: {min}");
        let min_u = track.sumo_command.iter().cloned().fold(0.0, f64::min);
        let max_u = track.sumo_command.iter().cloned().fold(0.0, f64::max);
        assert!(
            min_u < -1.0 && max_u > 0.3,
            "{name}: commands {min_u}..{max_u}"
        );
    }
    // Both of SUMO's limits bind for p3: the acceleration limit, and the next speed held
    // at the desired speed (the engine lag then carries it a little beyond).
    let accel_limited = p3
        .sumo_command
        .iter()
        .filter(|&&u| u == f64::from(P.max_accel));
    assert!(accel_limited.count() >= 5);
    let speed_limited = (1..STEPS as usize)
        .filter(|&k| {
            let cap = (MEMBER_DESIRED_SPEED - p3.speed[k - 1]) / f64::from(P.step);
            cap < f64::from(P.max_accel) && (p3.sumo_command[k] - cap).abs() < 1e-4
        })
        .count();
    assert!(speed_limited >= 3, "{speed_limited} speed-limited steps");
    // Law by law: the controller's command from the state after step k is what SUMO's own
    // controller commanded in step k + 1 (to ccsa's 6 digits and f32).
    for ((name, _, _), track) in SUBJECTS.iter().zip(&sumo) {
        let (d, at) = max_difference(
            &track.controller_command[..STEPS as usize - 1],
            &track.sumo_command[1..],
        );
        eprintln!(
            "{name}: commands differ by at most {d:.2e} (step {})",
            at + 1
        );
        assert!(
            d < 1e-3,
            "{name}: command differs by {d} at step {}",
            at + 1
        );
    }

    // Closed loop: the controller driving instead of SUMO's laws.
    let ours = run(true);
    for (((name, _, _), sumo), ours) in SUBJECTS.iter().zip(&sumo).zip(&ours) {
        let (dx, at_x) = max_difference(&sumo.position, &ours.position);
        let (dv, at_v) = max_difference(&sumo.speed, &ours.speed);
        eprintln!("{name}: max position difference {dx:.2e} m (step {at_x}), speed {dv:.2e} m/s (step {at_v})");
        assert!(
            dx < 0.05,
            "{name}: positions differ by {dx} m at step {at_x}"
        );
        assert!(
            dv < 0.01,
            "{name}: speeds differ by {dv} m/s at step {at_v}"
        );
    }
}
