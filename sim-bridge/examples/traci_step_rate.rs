//! Prints, as one JSON line, simulation steps per second through the TraCI client with
//! 103 vehicles on the road (100 placed here plus the test world's 3), 100 of them
//! observed: bare steps; steps delivering per-vehicle subscriptions (one and five
//! simulation steps per round trip, with and without the leader); one edge context
//! subscription; steps plus the same values as gets in the step's message; and steps plus
//! per-value polling (one round trip per value, what a naive client does). Also the share
//! of wall time the client process itself spent on a CPU.
//!
//! `cargo run --release -p sim-bridge --example traci_step_rate [steps]`

#[path = "../tests/traci_common/mod.rs"]
mod traci_common;

use std::time::Instant;

use sim_bridge::traci::ids::{cmd, vehicle};
use sim_bridge::traci::{Arg, Batch, Client};

const PLAIN_VARS: [u8; 5] = [
    vehicle::SPEED,
    vehicle::POSITION,
    vehicle::LANE_INDEX,
    vehicle::LANE_POSITION,
    vehicle::ACCELERATION,
];

fn main() {
    let steps: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    let mut lines = String::new();
    let mut ids = Vec::new();
    for i in 0..50 {
        let pos = 200 + 40 * i;
        lines += &format!("<vehicle id=\"h{i}\" type=\"hdv\" route=\"r\" depart=\"0\" departLane=\"0\" departSpeed=\"25\" departPos=\"{pos}\"/>\n");
        lines += &format!("<vehicle id=\"a{i}\" type=\"cav\" route=\"r\" depart=\"0\" departLane=\"1\" departSpeed=\"30\" departPos=\"{}\"/>\n", pos + 10);
        ids.push(format!("h{i}"));
        ids.push(format!("a{i}"));
    }
    let world = traci_common::world(200_000.0, &lines);
    let start = || {
        let mut config = traci_common::config(&world);
        config.no_warnings = true;
        let mut client = Client::spawn(&config).unwrap();
        client.step().unwrap();
        client
    };
    let rate = |client: &mut Client, batch: &Batch, n: u32| {
        let t = Instant::now();
        for _ in 0..n {
            client.execute(batch).unwrap();
        }
        f64::from(n) / t.elapsed().as_secs_f64()
    };
    let mut step_only = Batch::new();
    step_only.simulation_step(0.0);

    let mut c = start();
    let bare = rate(&mut c, &step_only, steps);
    drop(c);

    let mut c = start();
    let mut subscribe = Batch::new();
    for id in &ids {
        subscribe.subscribe_vehicle(id, &PLAIN_VARS);
    }
    c.execute(&subscribe).unwrap().check().unwrap();
    let sumo_stat = format!("/proc/{}/stat", c.sumo_pid().unwrap());
    let cpu_before = cpu_seconds("/proc/self/stat");
    let sumo_before = cpu_seconds(&sumo_stat);
    let wall = Instant::now();
    let subscribed = rate(&mut c, &step_only, steps);
    // Share of the wall time this process (the client: encode, syscalls, decode) was on a CPU.
    let wall_s = wall.elapsed().as_secs_f64();
    let client_cpu_share = (cpu_seconds("/proc/self/stat") - cpu_before) / wall_s;
    let sumo_cpu_share = (cpu_seconds(&sumo_stat) - sumo_before) / wall_s;
    assert_eq!(c.step_results().vehicles().count(), 100);
    // The same subscriptions, 5 simulation steps per round trip (a step to an absolute
    // target time): SUMO evaluates the subscriptions once per round trip.
    let mut time = c.simulation_time().unwrap();
    let five_steps = (steps / 5).max(1);
    let t = Instant::now();
    let mut five = Batch::new();
    for _ in 0..five_steps {
        time += 0.5;
        five.clear();
        five.simulation_step(time);
        c.execute(&five).unwrap();
    }
    let subscribed_5_per_trip = f64::from(five_steps * 5) / t.elapsed().as_secs_f64();
    drop(c);

    let mut c = start();
    let mut subscribe = Batch::new();
    for id in &ids {
        let vars: Vec<(u8, Option<Arg>)> = PLAIN_VARS
            .iter()
            .map(|&v| (v, None))
            .chain([(vehicle::LEADER, Some(Arg::Double(200.0)))])
            .collect();
        subscribe.subscribe(cmd::SUBSCRIBE_VEHICLE_VARIABLE, id, &vars);
    }
    c.execute(&subscribe).unwrap().check().unwrap();
    let subscribed_leader = rate(&mut c, &step_only, steps);
    drop(c);

    // All vehicles on the edge in one context subscription (edge domain 0x8a; range 10 m
    // around the edge shape: with range 0 SUMO returned only 39 of the 103, checked).
    let mut c = start();
    let mut subscribe = Batch::new();
    let vars: Vec<(u8, Option<Arg>)> = PLAIN_VARS.iter().map(|&v| (v, None)).collect();
    subscribe.subscribe_context(
        cmd::SUBSCRIBE_EDGE_CONTEXT,
        "e",
        cmd::GET_VEHICLE_VARIABLE,
        10.0,
        &vars,
    );
    c.execute(&subscribe).unwrap().check().unwrap();
    let edge_context = rate(&mut c, &step_only, steps);
    let seen = c
        .step_results()
        .context(cmd::SUBSCRIBE_EDGE_CONTEXT, "e")
        .unwrap()
        .objects
        .len();
    assert_eq!(
        seen,
        ids.len() + 3,
        "the 100 plus the world's own 3 vehicles"
    );
    drop(c);

    let mut c = start();
    let mut gets = Batch::new();
    for id in &ids {
        for var in PLAIN_VARS {
            gets.get_vehicle(var, id);
        }
    }
    gets.simulation_step(0.0);
    let batched_gets = rate(&mut c, &gets, steps);
    drop(c);

    let mut c = start();
    let polling_steps = (steps / 20).max(10);
    let t = Instant::now();
    for _ in 0..polling_steps {
        for id in &ids {
            for var in PLAIN_VARS {
                c.get(cmd::GET_VEHICLE_VARIABLE, var, id, None).unwrap();
            }
        }
        c.step().unwrap();
    }
    let polled = f64::from(polling_steps) / t.elapsed().as_secs_f64();
    drop(c);

    println!(
        "{{\"vehicles_on_road\":103,\"vehicles_subscribed\":100,\"steps\":{steps},\"steps_per_s\":{{\"bare_step\":{bare:.0},\"step_with_100_subscriptions_5_vars\":{subscribed:.0},\"sim_steps_with_100_subscriptions_5_vars_5_steps_per_round_trip\":{subscribed_5_per_trip:.0},\"step_with_100_subscriptions_5_vars_plus_leader\":{subscribed_leader:.0},\"step_with_edge_context_subscription_5_vars\":{edge_context:.0},\"step_plus_500_gets_one_message\":{batched_gets:.0},\"step_plus_500_gets_separate_round_trips\":{polled:.1}}},\"cpu_share_of_wall_time_with_subscriptions\":{{\"client\":{client_cpu_share:.3},\"sumo\":{sumo_cpu_share:.3}}}}}"
    );
}

/// User + system CPU time of a process, from its /proc stat file (100 ticks per second).
fn cpu_seconds(stat_path: &str) -> f64 {
    let stat = std::fs::read_to_string(stat_path).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    let ticks = fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap();
    ticks as f64 / 100.0
}
