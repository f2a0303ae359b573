//! The ECU program on a real SocketCAN bus: a bridge on `vcan0` sends each step's frames
//! of a kinematic scene (`can::demo`), `pj-ecu` answers with its command and status, the
//! scene carries the command out. Every answer is bit for bit the frames the same node
//! makes in process, none is late or dropped, and the loop's latency is printed as JSON
//! (`frames_per_s`, latency quantiles).
//!
//! Where the kernel has no SocketCAN (no `vcan0`), the test runs this same test binary
//! inside the QEMU VM of `hil/vm/vcan-vm.sh`, which has it.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use can::demo::{Scene, PLATOON, STEP_MS};
use can::rx::{RxChecks, BRIDGE_RX, ECU_RX};
use can::signals::{decode_command, decode_status};
use can::socket::Bus;
use can::{Ecu, Frame, JoinAssignment, JoinRequest, Transmitter};
use controller::{Baseline, Controller, ControllerConfig};

const INTERFACE: &str = "vcan0";
const STEPS: u64 = 300;
/// Generous: the VM emulates its CPU (TCG).
const DEADLINE: Duration = Duration::from_secs(2);

fn has_interface() -> bool {
    Path::new("/sys/class/net").join(INTERFACE).exists()
}

#[test]
fn the_ecu_on_vcan_answers_as_the_node_in_process() {
    if !has_interface() {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan-vm");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../vm/vcan-vm.sh");
        let exe = std::env::current_exe().unwrap();
        let status = Command::new("bash")
            .arg(&script)
            .arg("--out")
            .arg(&out)
            .arg("--")
            .arg(&exe)
            .args([
                "--exact",
                "the_ecu_on_vcan_answers_as_the_node_in_process",
                "--nocapture",
            ])
            .status()
            .unwrap();
        assert!(status.success(), "the test inside the VM failed: {status}");
        return;
    }

    let mut ecu = Command::new(env!("CARGO_BIN_EXE_pj-ecu"))
        .args(["--interface", INTERFACE, "--policy", "scripted"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut ecu_out = BufReader::new(ecu.stdout.take().unwrap());
    let mut line = String::new();
    ecu_out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready");

    let mut bus = Bus::open(INTERFACE).unwrap();
    let mut tx = Transmitter::new(&ECU_RX);
    let mut rx = RxChecks::new(&BRIDGE_RX);
    let mut reference = Ecu::new(Controller::new(
        ControllerConfig::DEFAULT,
        Baseline::default(),
    ));
    let mut scene = Scene::new();
    let assignment = JoinAssignment {
        request: JoinRequest::Join(PLATOON),
        number: 1,
    };
    let mut latencies = Vec::new();
    let mut frames_total = 0u64;
    let started = Instant::now();
    let mut lane_changes = 0;
    for step in 0..STEPS {
        let time_ms = step * STEP_MS;
        let frames = tx
            .cycle(&scene.messages(time_ms), &assignment, time_ms as u32)
            .unwrap();
        let sent = Instant::now();
        let mut expected = None;
        for f in &frames {
            bus.send(f).unwrap();
            if let Some(out) = reference.receive(f) {
                expected = out.frames;
            }
        }
        let (want_command, want_status) = expected.unwrap();
        let mut got: Vec<Frame> = Vec::new();
        while got.len() < 2 {
            let left = DEADLINE.saturating_sub(sent.elapsed());
            let Some(f) = bus.receive(left).unwrap() else {
                panic!("step {step}: the ECU's answer missed the {DEADLINE:?} deadline");
            };
            rx.check(time_ms, &f)
                .unwrap_or_else(|r| panic!("step {step}: {f} dropped: {r}"));
            got.push(f);
        }
        latencies.push(sent.elapsed());
        frames_total += frames.len() as u64 + 2;
        assert_eq!(got, vec![want_command, want_status], "step {step}");
        let command = decode_command(&got[0]).unwrap();
        decode_status(&got[1]).unwrap();
        lane_changes += usize::from(command.lane_change.is_some());
        scene.advance(&command);
    }
    let wall = started.elapsed();
    drop(ecu.stdin.take());
    let mut report = String::new();
    ecu_out.read_line(&mut report).unwrap();
    assert!(ecu.wait().unwrap().success());
    let report = report.strip_prefix("report ").expect("the report line");
    let report: serde_json::Value = serde_json::from_str(report).unwrap();
    assert_eq!(report["ticks"], STEPS, "{report}");
    assert!(
        report["dropped"]
            .as_object()
            .unwrap()
            .values()
            .all(|n| n == 0),
        "{report}"
    );
    assert!(
        lane_changes >= 1,
        "the scene's join gets to its lane change"
    );

    latencies.sort();
    let q = |p: f64| latencies[((latencies.len() - 1) as f64 * p) as usize].as_secs_f64() * 1e3;
    let bench = serde_json::json!({
        "steps": STEPS,
        "frames": frames_total,
        "frames_per_s": frames_total as f64 / wall.as_secs_f64(),
        "steps_per_s": STEPS as f64 / wall.as_secs_f64(),
        "latency_ms": {"median": q(0.5), "p99": q(0.99), "max": q(1.0)},
        "in_vm": std::env::var_os("PJ_IN_VM").is_some(),
    });
    println!("vcan loop: {bench}");
    let _ = std::io::stdout().flush();
}
