//! Round trips per second of the TraCI client against the real SUMO: a bare
//! `simulationStep` with 100 vehicles subscribed to 6 variables each (results decoded),
//! compared with the same step without subscriptions and with polling the same values
//! in one batched message.

#[path = "../tests/traci_common/mod.rs"]
mod traci_common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sim_bridge::traci::ids::vehicle;
use sim_bridge::traci::{Batch, Client};

const VARS: [u8; 6] = [
    vehicle::SPEED,
    vehicle::POSITION,
    vehicle::LANE_INDEX,
    vehicle::LANE_POSITION,
    vehicle::ACCELERATION,
    vehicle::LEADER,
];

/// 100 vehicles (50 HDVs on lane 0, 50 CC CAVs on lane 1) on a 200 km road, so that
/// none leaves during the benchmark.
fn hundred_vehicles() -> (traci_common::World, Vec<String>) {
    let mut lines = String::new();
    let mut ids = Vec::new();
    for i in 0..50 {
        let pos = 200 + 40 * i;
        lines += &format!(
            "<vehicle id=\"h{i}\" type=\"hdv\" route=\"r\" depart=\"0\" departLane=\"0\" departSpeed=\"25\" departPos=\"{pos}\"/>\n"
        );
        lines += &format!(
            "<vehicle id=\"a{i}\" type=\"cav\" route=\"r\" depart=\"0\" departLane=\"1\" departSpeed=\"30\" departPos=\"{}\"/>\n",
            pos + 10
        );
        ids.push(format!("h{i}"));
        ids.push(format!("a{i}"));
    }
    (traci_common::world(200_000.0, &lines), ids)
}

fn start(world: &traci_common::World) -> Client {
    let mut config = traci_common::config(world);
    config.no_warnings = true;
    let mut client = Client::spawn(&config).unwrap();
    client.step().unwrap();
    client
}

fn bench(c: &mut Criterion) {
    let (world, ids) = hundred_vehicles();
    let mut group = c.benchmark_group("traci_step");
    group.throughput(Throughput::Elements(1));

    let mut client = start(&world);
    group.bench_function("step_no_subscriptions", |b| {
        b.iter(|| client.step().unwrap().responses().len())
    });
    drop(client);

    let mut client = start(&world);
    let mut batch = Batch::new();
    for id in &ids {
        batch.subscribe(
            sim_bridge::traci::ids::cmd::SUBSCRIBE_VEHICLE_VARIABLE,
            id,
            &VARS.map(|v| {
                let param = (v == vehicle::LEADER).then_some(sim_bridge::traci::Arg::Double(200.0));
                (v, param)
            }),
        );
    }
    client.execute(&batch).unwrap().check().unwrap();
    group.bench_function("step_100_vehicles_subscribed", |b| {
        b.iter(|| {
            let step = client.step().unwrap();
            assert_eq!(step.responses().len(), 100);
            step.vehicles()
                .filter_map(|(_, v)| v.f64(vehicle::SPEED))
                .sum::<f64>()
        })
    });
    drop(client);

    let mut client = start(&world);
    let mut batch = Batch::new();
    for id in &ids {
        for var in VARS {
            if var == vehicle::LEADER {
                batch.get_vehicle_leader(id, 200.0);
            } else {
                batch.get_vehicle(var, id);
            }
        }
    }
    batch.simulation_step(0.0);
    group.bench_function("step_plus_600_gets_in_one_batch", |b| {
        b.iter(|| client.execute(&batch).unwrap().answers().len())
    });
    drop(client);
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
