//! The trace the firmware replays on the emulated Cortex-M4F (`hil/firmware/run-qemu.sh`)
//! replays on the host too, with the shipped model: the host's commands today are the ones
//! recorded, so the firmware is compared with the current host. When the controller's
//! behaviour changes on purpose, record the trace again (hil/README.md has the command).

use controller::{blob, trace};

const TRACE: &[u8] = include_bytes!("../../hil/firmware/traces/ppo-ttc-veto-2000-2000.pjt");

#[test]
fn the_firmwares_trace_replays_on_the_host() {
    let (mlp, _) = blob::load(models::PPO_TTC_VETO.blob).unwrap();
    let replayed = trace::replay(TRACE, &mlp).unwrap();
    assert_eq!(
        replayed.first_difference, None,
        "re-record the trace: {replayed:?}"
    );
    assert_eq!(replayed.controllers, 1);
    assert!(
        replayed.ticks > 50 && replayed.messages > 1000,
        "{replayed:?}"
    );
}
