//! The reply decoder never panics, whatever the bytes (property tests).

use proptest::prelude::*;
use sim_bridge::traci::ids::{cmd, simulation, vehicle};
use sim_bridge::traci::{Arg, Batch, Reader, Replies, Value};

/// Batches whose answers exercise every decoding path: status, get values of each
/// special layout, subscriptions, context subscriptions and the step.
fn batches() -> Vec<Batch> {
    let mut all = Vec::new();
    let mut b = Batch::new();
    b.simulation_step(0.0);
    all.push(b.clone());
    b.clear();
    b.get_version();
    b.set_vehicle_speed("v0", 1.0);
    b.get_vehicle(vehicle::POSITION, "v0");
    b.get_vehicle_leader("v0", 100.0);
    b.get(
        cmd::GET_VEHICLE_VARIABLE,
        vehicle::NEIGHBORS,
        "v0",
        Some(Arg::UByte(1)),
    );
    b.get_simulation(simulation::COLLISIONS);
    b.subscribe_vehicle("v0", &[vehicle::SPEED]);
    b.subscribe_context(
        cmd::SUBSCRIBE_VEHICLE_CONTEXT,
        "v0",
        cmd::GET_VEHICLE_VARIABLE,
        50.0,
        &[(vehicle::SPEED, None)],
    );
    b.simulation_step(0.0);
    all.push(b);
    all
}

/// A valid step reply with a vehicle and a context subscription, to mutate.
fn valid_step_reply() -> Vec<u8> {
    let mut v = vec![7, 2, 0, 0, 0, 0, 0, 0, 0, 0, 2];
    let body: &[u8] = &[
        0xe4, 0, 0, 0, 2, b'v', b'0', 1, 0x40, 0, 0x0b, 0x40, 0x29, 0, 0, 0, 0, 0, 0,
    ];
    v.push(0);
    v.extend(((body.len() + 5) as i32).to_be_bytes());
    v.extend(body);
    let body: &[u8] = &[
        0x94, 0, 0, 0, 2, b'v', b'0', 0xa4, 1, 0, 0, 0, 1, 0, 0, 0, 1, b'a', 0x40, 0, 0x0b, 0, 0,
        0, 0, 0, 0, 0, 0,
    ];
    v.push(0);
    v.extend(((body.len() + 5) as i32).to_be_bytes());
    v.extend(body);
    v
}

#[test]
fn the_mutation_seed_is_valid() {
    let mut b = Batch::new();
    b.simulation_step(0.0);
    let mut r = Replies::new();
    r.decode(&b, &valid_step_reply()).unwrap();
    assert_eq!(
        r.step().vehicle("v0").unwrap().f64(vehicle::SPEED),
        Some(12.5)
    );
    let ctx = r.step().vehicle_context("v0").unwrap();
    assert_eq!(ctx.objects.len(), 1);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let mut r = Replies::new();
        for batch in batches() {
            let _ = r.decode(&batch, &bytes);
        }
        let _ = Value::decode(&mut Reader::new(&bytes));
    }

    #[test]
    fn mutated_valid_replies_never_panic(
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in any::<usize>(),
    ) {
        let mut bytes = valid_step_reply();
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        let keep = cut % (bytes.len() + 1);
        bytes.truncate(keep);
        let mut b = Batch::new();
        b.simulation_step(0.0);
        let _ = Replies::new().decode(&b, &bytes);
    }
}
