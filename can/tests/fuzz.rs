//! A million random and mangled frames through the decoder, the receive checks and the
//! ECU node: nothing panics, and every frame is either taken or dropped with a count.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can::e2e::{self, Protected};
use can::frames;
use can::rx::{RxChecks, BRIDGE_RX, ECU_RX};
use can::signals::{decode_command, decode_input, decode_status};
use can::{Ecu, Frame, JoinAssignment, JoinRequest, Transmitter};
use controller::{Baseline, Controller, ControllerConfig, Message, VehicleState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FRAMES: usize = 1_000_000;

fn ids() -> [u16; 10] {
    [
        <frames::SimClock as Protected>::ID.as_raw(),
        <frames::EgoState as Protected>::ID.as_raw(),
        <frames::ObjectPm as Protected>::ID.as_raw(),
        <frames::ObjectFm as Protected>::ID.as_raw(),
        <frames::ObjectPp as Protected>::ID.as_raw(),
        <frames::ObjectFp as Protected>::ID.as_raw(),
        <frames::V2vBeacon as Protected>::ID.as_raw(),
        <frames::JoinCommand as Protected>::ID.as_raw(),
        <frames::ControlCommand as Protected>::ID.as_raw(),
        <frames::ControllerStatus as Protected>::ID.as_raw(),
    ]
}

fn size_of(id: u16) -> usize {
    ECU_RX
        .iter()
        .chain(BRIDGE_RX.iter())
        .find(|r| r.id.as_raw() == id)
        .map_or(8, |r| r.len)
}

/// A random frame: mostly a DBC id with its length, random bytes, and often a right CRC
/// (so that random values reach the decoder and the controller) and a plausible counter.
fn random_frame(
    rng: &mut ChaCha8Rng,
    valid: &[Frame],
    tx: &mut (Transmitter<8>, Transmitter<2>),
) -> Frame {
    let ids = ids();
    match rng.gen_range(0..10) {
        // A good frame with one to three bits flipped.
        0..=1 if !valid.is_empty() => {
            let f = valid[rng.gen_range(0..valid.len())];
            let mut data = f.data().to_vec();
            for _ in 0..rng.gen_range(1..=3) {
                let bit = rng.gen_range(0..data.len() * 8);
                data[bit / 8] ^= 1 << (bit % 8);
            }
            Frame::new(u32::from(f.raw_id()), &data).unwrap()
        }
        // Random payload, right length, the next counter, right CRC: random signal values.
        2..=7 => {
            let id = ids[rng.gen_range(0..ids.len())];
            let mut data = vec![0u8; size_of(id)];
            rng.fill(&mut data[..]);
            let sid = embedded_can::StandardId::new(id).unwrap();
            match tx.0.counter(sid).or_else(|| tx.1.counter(sid)) {
                Some(c) => e2e::reprotect(sid, &mut data, c),
                None => data[0] = e2e::crc(sid, &data),
            }
            Frame::new(u32::from(id), &data).unwrap()
        }
        // Anything: any id, any length up to 16.
        _ => {
            let id = if rng.gen_bool(0.5) {
                u32::from(ids[rng.gen_range(0..ids.len())])
            } else {
                rng.gen_range(0..=0x7ff)
            };
            let mut data = vec![0u8; rng.gen_range(0..=16)];
            rng.fill(&mut data[..]);
            Frame::new(id, &data).unwrap()
        }
    }
}

#[test]
fn a_million_random_frames_never_panic_and_are_all_accounted_for() {
    let mut rng = ChaCha8Rng::seed_from_u64(20261217);
    let mut ecu = Ecu::new(Controller::new(
        ControllerConfig::DEFAULT,
        Baseline::default(),
    ));
    let mut bridge_rx = RxChecks::new(&BRIDGE_RX);
    let mut tx = Transmitter::new(&ECU_RX);
    let mut fuzz_tx = (Transmitter::new(&ECU_RX), Transmitter::new(&BRIDGE_RX));
    let assignment = JoinAssignment {
        request: JoinRequest::Join(7),
        number: 1,
    };
    let mut valid = Vec::new();
    let (mut taken, mut ticks, mut bridge_taken) = (0u64, 0u64, 0u64);
    for i in 0..FRAMES {
        if i % 1000 == 0 {
            let t = (i / 1000) as u32 * 100;
            let ego = Message::EgoState {
                time_ms: 0,
                state: VehicleState::car(1000.0, 25.0, 0),
            };
            valid = tx.cycle(&[ego], &assignment, t).unwrap().to_vec();
        }
        let frame = random_frame(&mut rng, &valid, &mut fuzz_tx);
        let before = ecu.rx().dropped().total();
        let counts_before = ecu.counts();
        if ecu.receive(&frame).is_some() {
            ticks += 1;
        }
        let dropped = ecu.rx().dropped().total() > before;
        if !dropped {
            taken += 1;
            // A taken frame is decoded (or counted as undecodable).
            assert!(
                decode_input(&frame).is_ok()
                    || ecu.counts().undecodable > counts_before.undecodable
            );
        }
        // The bridge's side of the codec on the same frames.
        let now = (i / 1000) as u64 * 100;
        if bridge_rx.check(now, &frame).is_ok() {
            bridge_taken += 1;
            let _ = decode_command(&frame);
            let _ = decode_status(&frame);
        }
    }
    let dropped = u64::from(ecu.rx().dropped().total());
    assert_eq!(taken + dropped, FRAMES as u64);
    // The mix reaches every path: frames taken, ticks run, frames dropped.
    assert!(
        taken > 10_000 && ticks > 1_000 && dropped > 100_000,
        "{taken} {ticks} {dropped}"
    );
    assert!(bridge_taken > 1_000, "{bridge_taken}");
}
