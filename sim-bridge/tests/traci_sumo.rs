//! The TraCI client against the real SUMO (the project venv's `sumo`).

mod traci_common;

use sim_bridge::traci::ids::{cmd, simulation, vehicle};
use sim_bridge::traci::{
    Answer, Arg, Batch, Client, ContextFilter, DecodeError, Error, Problem, Value,
};
use traci_common::{config, spawn, world};

const STATE_VARS: [u8; 6] = [
    vehicle::SPEED,
    vehicle::POSITION,
    vehicle::LANE_INDEX,
    vehicle::LANE_POSITION,
    vehicle::ACCELERATION,
    vehicle::LENGTH,
];

#[test]
fn version_round_trip() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    let (api, software) = c.version().unwrap();
    assert_eq!(api, 22);
    assert!(software.contains("1.28"), "{software}");
    let pid = c.sumo_pid().unwrap();
    c.close().unwrap();
    assert!(
        !traci_common::process_exists(pid),
        "SUMO {pid} is still there after close"
    );
}

#[test]
fn stepping_advances_time_by_the_step_length() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    assert_eq!(c.simulation_time().unwrap(), 0.0);
    for _ in 0..10 {
        c.step().unwrap();
    }
    assert!((c.simulation_time().unwrap() - 1.0).abs() < 1e-9);
    // Stepping to an absolute time.
    let mut b = Batch::new();
    b.simulation_step(2.5);
    c.execute(&b).unwrap().check().unwrap();
    assert!((c.simulation_time().unwrap() - 2.5).abs() < 1e-9);
    let mut ids = c.vehicle_ids().unwrap();
    ids.sort();
    assert_eq!(ids, ["c0", "v0", "v1"]);
}

#[test]
fn a_batch_answers_like_separate_round_trips() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    for _ in 0..20 {
        c.step().unwrap();
    }
    let ids = ["v0", "v1", "c0"];
    let mut b = Batch::new();
    let mut expected = Vec::new();
    let mut cav_ccsa = usize::MAX;
    for id in ids {
        for var in STATE_VARS {
            b.get_vehicle(var, id);
            expected.push(c.get(cmd::GET_VEHICLE_VARIABLE, var, id, None).unwrap());
        }
        b.get_vehicle_leader(id, 200.0);
        expected.push(
            c.get(
                cmd::GET_VEHICLE_VARIABLE,
                vehicle::LEADER,
                id,
                Some(Arg::Double(200.0)),
            )
            .unwrap(),
        );
        let ccsa = b.get_vehicle_parameter(id, "carFollowModel.ccsa");
        if id == "c0" {
            cav_ccsa = ccsa;
        }
        expected.push(Value::String(
            c.vehicle_parameter(id, "carFollowModel.ccsa").unwrap(),
        ));
    }
    b.get_simulation(simulation::TIME);
    expected.push(Value::Double(c.simulation_time().unwrap()));
    let replies = c.execute(&b).unwrap();
    let expected: Vec<Answer> = expected.into_iter().map(Answer::Value).collect();
    assert_eq!(replies.answers(), expected.as_slice());
    // The CAV's ccsa is a real state string, "speed:acc:...".
    assert!(replies
        .value(cav_ccsa)
        .unwrap()
        .as_str()
        .unwrap()
        .contains(':'));
    // The leader of v1 (behind v0 on lane 0) is v0.
    assert_eq!(
        c.vehicle_leader("v1", 200.0).unwrap().map(|(id, _)| id),
        Some("v0".to_string())
    );
}

#[test]
fn sets_in_one_batch_with_the_step_act_like_separate_round_trips() {
    let w = world(2000.0, "");
    let mut batched = spawn(&w);
    let mut separate = spawn(&w);
    // v0 obeys setSpeed at once (no acceleration limits), so the last command shows.
    batched.set_speed_mode("v0", 0).unwrap();
    separate.set_speed_mode("v0", 0).unwrap();
    let mut b = Batch::new();
    for step in 0..30 {
        let speed = 10.0 + f64::from(step % 7);
        b.clear();
        b.simulation_step(0.0);
        b.set_vehicle_speed("v0", speed);
        b.slow_down("v1", 15.0, 1.0);
        b.set_vehicle_speed("c0", speed + 1.0);
        let replies = batched.execute(&b).unwrap();
        replies.check().unwrap();
        assert_eq!(replies.answers().len(), 4);
        separate.set_vehicle_speed("v0", speed).unwrap();
        separate.slow_down("v1", 15.0, 1.0).unwrap();
        separate.set_vehicle_speed("c0", speed + 1.0).unwrap();
        separate.step().unwrap();
    }
    for id in ["v0", "v1", "c0"] {
        assert_eq!(
            batched.vehicle_speed(id).unwrap(),
            separate.vehicle_speed(id).unwrap(),
            "{id}"
        );
        assert_eq!(
            batched.vehicle_lane_position(id).unwrap(),
            separate.vehicle_lane_position(id).unwrap(),
            "{id}"
        );
    }
    // setSpeed really acted: v0 was last told 10 + (29 % 7) = 11 m/s.
    assert!((batched.vehicle_speed("v0").unwrap() - 11.0).abs() < 1e-9);
}

#[test]
fn subscriptions_deliver_what_polling_gives() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let mut b = Batch::new();
    for id in ["v0", "v1", "c0"] {
        b.subscribe_vehicle(id, &STATE_VARS);
    }
    b.subscribe(
        cmd::SUBSCRIBE_VEHICLE_VARIABLE,
        "v1",
        &[
            (vehicle::LEADER, Some(Arg::Double(150.0))),
            (vehicle::LANE_ID, None),
            (vehicle::POSITION, None),
        ],
    );
    b.subscribe_simulation(&[
        simulation::TIME,
        simulation::DEPARTED_IDS,
        simulation::MIN_EXPECTED_NUMBER,
    ]);
    let replies = c.execute(&b).unwrap();
    replies.check().unwrap();
    match replies.get(0) {
        Some(Answer::Subscribed(r)) => assert_eq!(r.values.len(), STATE_VARS.len()),
        other => panic!("{other:?}"),
    }
    for _ in 0..25 {
        let step = c.step().unwrap().clone();
        // SUMO merges the two subscriptions of v1: it reports the state and the leader.
        for (id, vars) in step.vehicles() {
            for var in STATE_VARS {
                let polled = c.get(cmd::GET_VEHICLE_VARIABLE, var, id, None).unwrap();
                assert_eq!(vars.get(var), Some(&polled), "{id} 0x{var:02x}");
            }
        }
        let v1 = step.vehicle("v1").unwrap();
        let leader = v1
            .get(vehicle::LEADER)
            .and_then(Value::as_leader)
            .map(|(id, gap)| (id.to_string(), gap));
        assert_eq!(leader, c.vehicle_leader("v1", 150.0).unwrap());
        // A string variable comes back as the lane SUMO names (v1 drives on lane 0).
        assert_eq!(v1.str(vehicle::LANE_ID), Some("e_0"));
        assert_eq!(v1.str(vehicle::LEADER), None, "a leader is no string");
        assert_eq!(
            v1.position(vehicle::POSITION),
            Some(c.vehicle_position("v1").unwrap())
        );
        assert_eq!(v1.position(vehicle::LANE_ID), None);
        let sim = step.simulation().unwrap();
        assert_eq!(
            sim.f64(simulation::TIME),
            Some(c.simulation_time().unwrap())
        );
        assert_eq!(
            sim.i32(simulation::MIN_EXPECTED_NUMBER),
            Some(c.min_expected_number().unwrap())
        );
        assert_eq!(
            sim.string_list(simulation::DEPARTED_IDS)
                .map(<[String]>::to_vec),
            Some(c.departed_ids().unwrap())
        );
    }
    assert_eq!(c.step().unwrap().vehicles().count(), 3);
}

#[test]
fn context_subscription_with_lane_filter_matches_polling() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let mut b = Batch::new();
    b.subscribe_context(
        cmd::SUBSCRIBE_VEHICLE_CONTEXT,
        "c0",
        cmd::GET_VEHICLE_VARIABLE,
        100.0,
        &[(vehicle::SPEED, None), (vehicle::LANE_INDEX, None)],
    );
    b.add_context_filter(ContextFilter::Lanes(&[-1]));
    c.execute(&b).unwrap().check().unwrap();
    let step = c.step().unwrap().clone();
    let context = step.vehicle_context("c0").unwrap();
    assert_eq!(context.domain, cmd::GET_VEHICLE_VARIABLE);
    let ids: Vec<&str> = context.objects.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(
        ids,
        ["v0", "v1"],
        "only the vehicles on the lane to the right"
    );
    for (id, vars) in &context.objects {
        assert_eq!(vars.f64(vehicle::SPEED), Some(c.vehicle_speed(id).unwrap()));
        assert_eq!(vars.i32(vehicle::LANE_INDEX), Some(0));
    }
}

#[test]
fn cc_parameters_take_effect() {
    let w = world(5000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let mut b = Batch::new();
    b.set_vehicle_parameter("c0", "carFollowModel.ccac", "1"); // ACC
    b.set_vehicle_parameter("c0", "carFollowModel.ccds", "10"); // desired speed
    c.execute(&b).unwrap().check().unwrap();
    for _ in 0..200 {
        c.step().unwrap();
    }
    let speed = c.vehicle_speed("c0").unwrap();
    assert!(
        (speed - 10.0).abs() < 0.2,
        "c0 drives {speed} m/s, not the 10 m/s asked"
    );
    // The HDVs were not touched and still drive near their 20 m/s start or faster.
    assert!(c.vehicle_speed("v0").unwrap() > 15.0);
    // ccsa reads "speed:acc:u:x:y:time:vx:vy:angle"; its speed is c0's (6 significant digits).
    let ccsa = c.vehicle_parameter("c0", "carFollowModel.ccsa").unwrap();
    let reported: f64 = ccsa.split(':').next().unwrap().parse().unwrap();
    assert!((reported - speed).abs() < 1e-3, "{ccsa} vs {speed}");
    // A CC key on a vehicle of another model is silently empty (checked with SUMO 1.28).
    assert_eq!(
        c.vehicle_parameter("v0", "carFollowModel.ccsa").unwrap(),
        ""
    );
}

#[test]
fn forced_rear_end_collision_is_reported() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    c.subscribe_simulation(&[simulation::COLLISIONS, simulation::COLLIDING_IDS])
        .unwrap();
    // v1 (behind v0 on lane 0) drives into v0: no safety checks, no lane changes.
    let mut b = Batch::new();
    b.set_speed_mode("v1", 0);
    b.set_lane_change_mode("v1", 0);
    b.set_vehicle_speed("v1", 40.0);
    c.execute(&b).unwrap().check().unwrap();
    let mut found = None;
    for _ in 0..100 {
        let step = c.step().unwrap();
        let sim = step.simulation().unwrap();
        let list = sim
            .get(simulation::COLLISIONS)
            .and_then(Value::as_collisions)
            .unwrap();
        if !list.is_empty() {
            let mut colliding = sim.string_list(simulation::COLLIDING_IDS).unwrap().to_vec();
            colliding.sort();
            found = Some((list.to_vec(), colliding));
            break;
        }
    }
    let (list, colliding) = found.expect("no collision within 10 s");
    assert_eq!(list.len(), 1);
    assert_eq!(
        (list[0].collider.as_str(), list[0].victim.as_str()),
        ("v1", "v0")
    );
    assert_eq!(list[0].lane, "e_0");
    assert_eq!(list[0].collider_speed, 40.0);
    assert_eq!(colliding, ["v0", "v1"]);
    // collision.action remove: both are gone.
    let mut ids = c.vehicle_ids().unwrap();
    ids.sort();
    assert_eq!(ids, ["c0"]);
}

#[test]
fn refused_commands_do_not_spoil_the_rest_of_the_batch() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let mut b = Batch::new();
    let bad = b.set_vehicle_speed("no-such-vehicle", 3.0);
    let good = b.get_vehicle(vehicle::SPEED, "v0");
    let bad_get = b.get_vehicle(vehicle::SPEED, "ghost");
    // SUMO follows a refused subscription's status with a partial response: skipped.
    let bad_subscription = b.subscribe_vehicle("ghost", &[vehicle::SPEED]);
    let good_after = b.get_vehicle(vehicle::LANE_INDEX, "v0");
    let step = b.simulation_step(0.0);
    let replies = c.execute(&b).unwrap();
    match replies.get(bad) {
        Some(Answer::Failed(f)) => assert!(f.message.contains("no-such-vehicle"), "{}", f.message),
        other => panic!("{other:?}"),
    }
    assert!(replies.value(good).unwrap().as_f64().unwrap() > 0.0);
    assert!(matches!(replies.value(bad_get), Err(Error::Command(_))));
    match replies.get(bad_subscription) {
        Some(Answer::Failed(f)) => assert_eq!(f.command, cmd::SUBSCRIBE_VEHICLE_VARIABLE),
        other => panic!("{other:?}"),
    }
    assert_eq!(replies.value(good_after).unwrap(), &Value::Int(0));
    assert_eq!(replies.get(step), Some(&Answer::Stepped));
    assert!((c.simulation_time().unwrap() - 0.2).abs() < 1e-9);
}

#[test]
fn killed_sumo_gives_an_error_not_a_hang() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let pid = c.sumo_pid().unwrap();
    let status = std::process::Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    match c.step() {
        Err(Error::SumoExited { status, .. }) => assert!(status.contains("signal: 9"), "{status}"),
        other => panic!("expected SumoExited, got {other:?}"),
    }
    assert!(matches!(c.step(), Err(Error::Closed)));
}

#[test]
fn dropping_the_client_kills_and_reaps_sumo() {
    let w = world(2000.0, "");
    let c = spawn(&w);
    let pid = c.sumo_pid().unwrap();
    assert!(traci_common::process_exists(pid));
    drop(c);
    assert!(
        !traci_common::process_exists(pid),
        "SUMO {pid} is still there"
    );
}

#[test]
fn a_panic_while_connected_leaves_no_sumo_behind() {
    let w = world(2000.0, "");
    let pid = std::sync::Mutex::new(None);
    let result = std::panic::catch_unwind(|| {
        let mut c = spawn(&w);
        *pid.lock().unwrap() = c.sumo_pid();
        c.step().unwrap();
        panic!("test panic with SUMO running");
    });
    assert!(result.is_err());
    let pid = pid.lock().unwrap().unwrap();
    assert!(
        !traci_common::process_exists(pid),
        "SUMO {pid} is still there"
    );
}

#[test]
fn a_bad_configuration_reports_sumo_exiting_with_its_log() {
    let w = world(2000.0, "");
    std::fs::write(
        &w.sumocfg,
        "<configuration><input><net-file value=\"missing.net.xml\"/></input></configuration>",
    )
    .unwrap();
    match Client::spawn(&config(&w)) {
        Err(Error::SumoExited { status, log_tail }) => {
            assert!(status.contains("exit status: 1"), "{status}");
            assert!(log_tail.contains("missing.net.xml"), "{log_tail}");
        }
        other => panic!("expected SumoExited, got {other:?}"),
    }
}

#[test]
fn edge_context_subscription_reports_every_vehicle_on_the_road() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.step().unwrap();
    let mut b = Batch::new();
    b.subscribe_context(
        cmd::SUBSCRIBE_EDGE_CONTEXT,
        "e",
        cmd::GET_VEHICLE_VARIABLE,
        10.0,
        &[(vehicle::SPEED, None), (vehicle::LANE_POSITION, None)],
    );
    c.execute(&b).unwrap().check().unwrap();
    for _ in 0..5 {
        let step = c.step().unwrap().clone();
        let context = step.context(cmd::SUBSCRIBE_EDGE_CONTEXT, "e").unwrap();
        let ids: Vec<&str> = context.objects.iter().map(|(id, _)| id.as_str()).collect();
        assert_eq!(ids, ["c0", "v0", "v1"]);
        for (id, vars) in &context.objects {
            assert_eq!(vars.f64(vehicle::SPEED), Some(c.vehicle_speed(id).unwrap()));
            assert_eq!(
                vars.f64(vehicle::LANE_POSITION),
                Some(c.vehicle_lane_position(id).unwrap())
            );
        }
    }
}

#[test]
fn a_multi_step_reports_the_departures_of_all_its_steps() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    c.subscribe_simulation(&[simulation::DEPARTED_IDS, simulation::ARRIVED_IDS])
        .unwrap();
    // Bare stepping to 0.5 s: five steps in one round trip.
    let mut b = Batch::new();
    b.simulation_step(0.5);
    let replies = c.execute(&b).unwrap();
    replies.check().unwrap();
    let mut departed = replies
        .step()
        .simulation()
        .and_then(|s| s.string_list(simulation::DEPARTED_IDS))
        .unwrap()
        .to_vec();
    departed.sort();
    // All three depart at 0 s, i.e. on the first of the five steps.
    assert_eq!(departed, ["c0", "v0", "v1"]);
    assert!((c.simulation_time().unwrap() - 0.5).abs() < 1e-9);
}

/// SUMO 1.28 quirk the world relies on knowing: a command sharing a message with a step
/// of more than one simulation step loses its answer (it is still carried out). If a
/// SUMO update changes this, the world's coarse windows can carry their commands along.
#[test]
fn commands_before_a_multi_step_lose_their_answers() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    let mut b = Batch::new();
    b.subscribe_simulation(&[simulation::DEPARTED_IDS]);
    b.simulation_step(0.5);
    let result = c.execute(&b).map(|_| ());
    assert!(
        matches!(
            &result,
            Err(Error::Decode(DecodeError {
                problem: Problem::UnexpectedCommand {
                    expected: cmd::SUBSCRIBE_SIM_VARIABLE,
                    found: cmd::SIMULATION_STEP
                },
                ..
            }))
        ),
        "{result:?}"
    );
}

/// The counterpart the world relies on: those unanswered commands are carried out before
/// the steps, and [`Batch::simulation_steps_unanswered`] decodes the reply.
#[test]
fn commands_before_a_multi_step_take_effect() {
    let w = world(2000.0, "");
    let mut c = spawn(&w);
    for _ in 0..10 {
        c.step().unwrap();
    }
    let mut b = Batch::new();
    b.set_speed_mode("v0", 0);
    let set = b.set_vehicle_speed("v0", 0.0);
    // Refused by SUMO, silently: the reply carries no answers to look at.
    b.set_vehicle_speed("no-such-vehicle", 1.0);
    b.simulation_steps_unanswered(1.5);
    let replies = c.execute(&b).unwrap();
    assert!(matches!(replies.get(set), Some(Answer::Unanswered)));
    assert!(matches!(replies.answers().last(), Some(Answer::Stepped)));
    assert!((c.simulation_time().unwrap() - 1.5).abs() < 1e-9);
    // Speed mode 0 and speed 0: stopped on the first of the five steps.
    assert_eq!(c.vehicle_speed("v0").unwrap(), 0.0);
}

const KILLED_CLIENT_CHILD: &str = "SIM_BRIDGE_KILLED_CLIENT_CHILD";

/// Child half of the `sumo_dies_with_a_killed_client_*` tests, run only by them (ignored
/// otherwise). It starts SUMO from a short-lived thread, as the episode prefetch does,
/// prints SUMO's pid and SIGKILLs its own process, so no destructor runs: once the client
/// is connected (`connected`), or while SUMO is still loading (`starting`). SUMO's log
/// goes into the scenario folder, which the parent keeps until it has seen SUMO die.
#[test]
#[ignore = "the child half of sumo_dies_with_a_killed_client_*"]
fn killed_client_child() {
    let mode = std::env::var_os(KILLED_CLIENT_CHILD).expect("run by its parent test");
    // The process dies without destructors: the parent removes the scenario directory.
    let (pid, dir) = if mode == "connected" {
        let w = world(2000.0, "");
        let mut config = config(&w);
        config.log_file = Some(w.dir.path().join("sumo.log"));
        let client =
            std::thread::scope(|s| s.spawn(|| Client::spawn(&config).unwrap()).join().unwrap());
        let pid = client.sumo_pid().unwrap();
        std::mem::forget(client);
        (pid, w.dir.keep())
    } else {
        // 100,000 vehicles to parse: SUMO loads for a while before it listens.
        let vehicles: String = (0..100_000)
            .map(|i| {
                format!(
                    "<vehicle id=\"x{i}\" type=\"hdv\" route=\"r\" depart=\"{}\"/>\n",
                    i / 10
                )
            })
            .collect();
        let w = world(2000.0, &vehicles);
        let mut config = config(&w);
        config.connect_timeout = std::time::Duration::from_secs(60);
        config.log_file = Some(w.dir.path().join("sumo.log"));
        std::thread::spawn(move || {
            let _ = Client::spawn(&config);
        });
        (wait_for_child_named("sumo"), w.dir.keep())
    };
    println!("dir {}", dir.display());
    println!("sumo-pid {pid}");
    use std::io::Write as _;
    std::io::stdout().flush().unwrap();
    // The process ends here, without running any destructor.
    use rustix::process::{getpid, kill_process, Signal};
    let _ = kill_process(getpid(), Signal::KILL);
    unreachable!("SIGKILL returned");
}

/// The pid of this process's first child called `name`, waiting up to 10 s for it.
fn wait_for_child_named(name: &str) -> u32 {
    let me = std::process::id().to_string();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
                continue;
            };
            let Some((head, rest)) = stat.rsplit_once(')') else {
                continue;
            };
            let comm = head.split_once('(').map_or("", |(_, c)| c);
            let ppid = rest.split_whitespace().nth(1).unwrap_or("");
            if comm == name && ppid == me {
                return entry.file_name().to_string_lossy().parse().unwrap();
            }
        }
        assert!(std::time::Instant::now() < deadline, "no {name} child");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

/// Kills a client child in `mode` and checks that its SUMO stops running.
fn sumo_dies_with_a_killed_client(mode: &str) {
    let output = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "killed_client_child", "--nocapture", "--ignored"])
        .env(KILLED_CLIENT_CHILD, mode)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    // SUMO's input files stay until it has been seen to die, so it cannot stop on its own
    // for want of a file (routes are read while it runs).
    let dir = stdout
        .lines()
        .find_map(|l| l.strip_prefix("dir "))
        .map(|d| std::path::PathBuf::from(d.trim()));
    let _cleanup = RemoveOnDrop(dir.clone());
    assert!(
        !output.status.success(),
        "the child was not killed: {stdout}"
    );
    let pid: u32 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("sumo-pid "))
        .unwrap_or_else(|| panic!("no SUMO pid in {stdout:?}"))
        .trim()
        .parse()
        .unwrap();
    // Gone, or a zombie waiting for whoever inherited it: either way no longer running.
    let running = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|stat| {
                let state = stat
                    .rsplit_once(')')?
                    .1
                    .split_whitespace()
                    .next()?
                    .to_owned();
                Some(state != "Z" && state != "X")
            })
            .unwrap_or(false)
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while running() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if running() {
        // Kill the leaked process, so the test leaves nothing behind.
        if let Some(leaked) = i32::try_from(pid)
            .ok()
            .and_then(rustix::process::Pid::from_raw)
        {
            let _ = rustix::process::kill_process(leaked, rustix::process::Signal::KILL);
        }
        panic!("SUMO {pid} outlived its killed client ({mode})");
    }
    // Killed, not failed: SUMO wrote no error into its log.
    let log = dir
        .map(|d| std::fs::read_to_string(d.join("sumo.log")).unwrap_or_default())
        .unwrap_or_default();
    assert!(
        !log.contains("Error"),
        "SUMO stopped with an error ({mode}):\n{log}"
    );
}

/// Removes a folder when dropped (also when the test fails).
struct RemoveOnDrop(Option<std::path::PathBuf>);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(dir) = &self.0 {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// SUMO quits by itself when its client's socket closes.
#[test]
fn sumo_dies_with_a_killed_client_once_connected() {
    sumo_dies_with_a_killed_client("connected");
}

/// Before the client connects only the parent-death signal can stop SUMO (it would wait
/// for a client forever).
#[test]
fn sumo_dies_with_a_killed_client_while_starting() {
    sumo_dies_with_a_killed_client("starting");
}
