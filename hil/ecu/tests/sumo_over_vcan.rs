//! SUMO drives the loop over a real bus: `train`'s car-in-the-loop run with the
//! controller as `pj-ecu` on `vcan0` (one ECU process per event) gives the events, the
//! decisions and the observations of the same run with the CAN node in process: the same
//! frames cross both. Where the kernel has no SocketCAN, the test runs its own binary inside
//! the VM of `hil/vm/vcan-vm.sh`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use controller::Baseline;
use join_env::car::frame_faults::FrameFaultSpec;
use join_env::car::socket::SocketSettings;
use join_env::car::{CarEvent, CarRun};
use join_env::{EnvConfig, ManeuverSettings};
use sim_bridge::scenario::LoadPair;
use sim_bridge::sil::SilConfig;

const INTERFACE: &str = "vcan0";
const EVENTS: usize = 2;

fn events(run: &mut CarRun<Baseline>) -> Vec<CarEvent> {
    let events = (0..EVENTS).map(|_| run.next_event().unwrap()).collect();
    run.close();
    events
}

fn config() -> EnvConfig {
    let mut config = EnvConfig {
        loads: LoadPair::new(2000, 2000),
        seed: 20_261_215,
        prefetch_episode: false,
        // The bus is what is compared, not the gap closing: events end 5 s after the
        // landing at the latest, which keeps the emulated run short.
        maneuver: ManeuverSettings {
            gap_closing_limit_s: 5.0,
            ..ManeuverSettings::DEFAULT
        },
        ..EnvConfig::default()
    };
    // Two events need minutes of traffic, not hours: less for the emulated SUMO to read.
    config.scenario.demand_duration_s = 900.0;
    config
}

#[test]
fn sumo_over_vcan_decides_as_the_bus_in_process() {
    if !Path::new("/sys/class/net").join(INTERFACE).exists() {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan-vm-sumo");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../vm/vcan-vm.sh");
        let status = Command::new("bash")
            .arg(&script)
            .arg("--out")
            .arg(&out)
            .arg("--")
            .arg(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "sumo_over_vcan_decides_as_the_bus_in_process",
                "--nocapture",
            ])
            .status()
            .unwrap();
        assert!(status.success(), "the test inside the VM failed: {status}");
        return;
    }
    // Inside the VM only the temp folder is writable.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("sumo-over-vcan.log");
    let mut over_vcan = CarRun::new(config(), SilConfig::DEFAULT, Baseline::default());
    over_vcan.set_socket(Some(SocketSettings {
        interface: INTERFACE.to_owned(),
        ecu: PathBuf::from(env!("CARGO_BIN_EXE_pj-ecu")),
        policy: "scripted".to_owned(),
        log: Some(log.clone()),
        deadline: Duration::from_secs(2),
    }));
    let on_bus = events(&mut over_vcan);
    let mut in_process = CarRun::new(config(), SilConfig::DEFAULT, Baseline::default());
    in_process.set_bus(true);
    let reference = events(&mut in_process);

    assert_eq!(
        on_bus, reference,
        "the same events, decisions and observations"
    );
    let socket = over_vcan.socket_counts();
    assert_eq!(socket.ecus_started, EVENTS as u64);
    assert_eq!(socket.deadline_misses, 0, "{socket:?}");
    assert!(socket.steps > 100, "{socket:?}");
    let lines = std::fs::read_to_string(&log).unwrap().lines().count() as u64;
    // Every step's frames and the two answers, in candump's format.
    assert!(
        lines > 10 * socket.steps,
        "{lines} log lines for {} steps",
        socket.steps
    );
    println!("sumo over vcan: {socket:?}");

    // Frame faults on the way to the ECU: the same injected faults (same seeds), the same
    // drops, the same events, over the real bus and in process.
    let faults: FrameFaultSpec = "drop=0.05,crc=0.02".parse().unwrap();
    let mut over_vcan = CarRun::new(config(), SilConfig::DEFAULT, Baseline::default());
    over_vcan.set_socket(Some(SocketSettings {
        interface: INTERFACE.to_owned(),
        ecu: PathBuf::from(env!("CARGO_BIN_EXE_pj-ecu")),
        policy: "scripted".to_owned(),
        log: None,
        deadline: Duration::from_secs(2),
    }));
    over_vcan.set_frame_faults(faults);
    let on_bus = events(&mut over_vcan);
    let mut in_process = CarRun::new(config(), SilConfig::DEFAULT, Baseline::default());
    in_process.set_bus(true);
    in_process.set_frame_faults(faults);
    let reference = events(&mut in_process);
    assert_eq!(on_bus, reference, "with frame faults");
    let (vcan_bus, process_bus) = (over_vcan.bus_counts(), in_process.bus_counts());
    assert_eq!(vcan_bus.injected, process_bus.injected);
    assert!(
        vcan_bus.injected.crc > 0 && vcan_bus.injected.dropped > 0,
        "{vcan_bus:?}"
    );
    assert_eq!(
        vcan_bus.dropped_by_ecu, process_bus.dropped_by_ecu,
        "the ECU's own count"
    );
    assert_eq!(over_vcan.socket_counts().deadline_misses, 0);
}
