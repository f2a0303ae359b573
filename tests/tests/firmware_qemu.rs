//! The firmware on an emulated Cortex-M4F (`hil/firmware/run-qemu.sh`: QEMU's
//! mps2-an386, `-icount shift=0`, semihosting) against the host, and its budgets.
//!
//! - Every tick the image prints (decision, state, reason, lane change, acceleration
//!   bits) is the host's tick for tick, from the same trace through the same controller
//!   and model, and every decision's 15 inputs and 6 network outputs are the host's bit
//!   for bit.
//! - The image's data and bss (GNU `size`) are the ones in `hil/firmware/budget.json`,
//!   its text within [`TEXT_CHECKOUT_SLACK`] bytes of the one there: a change of image
//!   size is made on purpose, by running this test with `BLESS_FIRMWARE=1`, which writes
//!   the measured sizes there.
//! - The stack high-water mark (stack painting) and the instructions per tick with and
//!   without a policy decision stay within the budgets of that file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use controller::trace::Replayer;
use controller::{blob, quant, Policy};
use serde_json::Value;

/// How far the image's text may lie from the blessed one without a change of source. The
/// firmware's workspace is `hil/firmware`, so cargo hashes the absolute path of the
/// `controller`, `can` and `models` crates into their symbol names, and LLVM's layout of
/// the one LTO unit follows the names: clones at different paths build texts a few bytes
/// apart (4 B between the paths measured, docs/TESTING.md). Eight words is far below any
/// change of code worth a look.
const TEXT_CHECKOUT_SLACK: u64 = 32;

const TRACE: &[u8] = include_bytes!("../../hil/firmware/traces/ppo-ttc-veto-2000-2000.pjt");

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../hil/firmware")
}

/// One output line: its first word and its `key=value` pairs.
struct Line {
    kind: String,
    fields: HashMap<String, String>,
}

impl Line {
    fn parse(text: &str) -> Option<Line> {
        let mut words = text.split_whitespace();
        let kind = words.next()?.to_string();
        let fields = words
            .filter_map(|w| w.split_once('='))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Some(Line { kind, fields })
    }

    fn get(&self, key: &str) -> &str {
        self.fields
            .get(key)
            .unwrap_or_else(|| panic!("`{}` line without `{key}`", self.kind))
    }

    fn number(&self, key: &str) -> u64 {
        let v = self.get(key);
        v.parse()
            .unwrap_or_else(|_| panic!("`{}` line: {key}={v} is not a number", self.kind))
    }
}

fn bits(list: &str) -> Vec<u32> {
    list.split(',')
        .map(|h| u32::from_str_radix(h, 16).unwrap_or_else(|_| panic!("not hex: {h}")))
        .collect()
}

fn bits_of(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

/// Runs the image; its lines, after checking that it exited with success.
fn run_firmware() -> Vec<Line> {
    let out = Command::new("bash")
        .arg(firmware_dir().join("run-qemu.sh"))
        .output()
        .expect("bash runs hil/firmware/run-qemu.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "the firmware failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout.lines().filter_map(Line::parse).collect()
}

/// text, data and bss of the image, from GNU `size` (Berkeley format).
fn image_size() -> [u64; 3] {
    let elf = firmware_dir().join("target/thumbv7em-none-eabihf/release/hil-firmware");
    let out = Command::new("size")
        .arg(&elf)
        .output()
        .expect("`size` runs (Debian package binutils)");
    assert!(out.status.success(), "size {}: {:?}", elf.display(), out);
    let text = String::from_utf8_lossy(&out.stdout);
    let numbers: Vec<u64> = text
        .lines()
        .nth(1)
        .unwrap_or_default()
        .split_whitespace()
        .take(3)
        .map(|n| n.parse().expect("size prints numbers"))
        .collect();
    numbers.try_into().expect("text, data and bss")
}

/// What one replay of the image measured.
struct Replay {
    ticks: u64,
    decisions: u64,
    /// Instructions of the costliest tick with a decision, and without one.
    decision_tick_max: u64,
    tick_max: u64,
    /// Instructions of one forward pass.
    forward: u64,
}

/// Checks the image's replay with lines of kind `{prefix}tick` and `{prefix}decision`
/// against the host's replay with `policy`, tick for tick and bit for bit; `outputs` is
/// the policy's raw outputs.
fn check_replay<P: Policy>(
    lines: &[Line],
    prefix: &str,
    policy: &P,
    outputs: impl Fn(&[f32; 15]) -> [f32; 6],
    per_count: u64,
) -> Replay {
    let kind = |k: &str| format!("{prefix}{k}");
    let (tick_kind, decision_kind) = (kind("tick"), kind("decision"));
    let mut firmware_ticks = lines.iter().filter(|l| l.kind == tick_kind);
    let mut firmware_decisions = lines.iter().filter(|l| l.kind == decision_kind);
    let one = |k: String| {
        lines
            .iter()
            .find(|l| l.kind == k)
            .unwrap_or_else(|| panic!("no `{k}` line"))
    };
    let mut host = Replayer::new(TRACE, policy).unwrap();
    let mut r = Replay {
        ticks: 0,
        decisions: 0,
        decision_tick_max: 0,
        tick_max: 0,
        forward: one(kind("policy")).number("forward_counts") * per_count,
    };
    while host.next_tick().unwrap() {
        let t = host.tick().unwrap();
        let f = firmware_ticks
            .next()
            .unwrap_or_else(|| panic!("{prefix}: the firmware stopped before tick {}", t.index));
        let c = &t.replayed;
        let expected = [
            ("index", t.index.to_string()),
            ("now_ms", t.now_ms.to_string()),
            (
                "decided",
                t.decided.map_or("-".to_string(), |a| a.index().to_string()),
            ),
            ("state", c.state.name().to_string()),
            ("reason", c.reason.code().to_string()),
            (
                "lane",
                c.lane_change.map_or("-".to_string(), |l| l.to_string()),
            ),
            (
                "acceleration",
                format!("{:#010x}", c.acceleration.to_bits()),
            ),
            ("match", u8::from(t.matches()).to_string()),
        ];
        for (key, value) in expected {
            assert_eq!(f.get(key), value, "{prefix}tick {}: {key}", t.index);
        }
        let instructions = f.number("counts") * per_count;
        if t.decided.is_some() {
            r.decision_tick_max = r.decision_tick_max.max(instructions);
            let d = firmware_decisions
                .next()
                .unwrap_or_else(|| panic!("{prefix}: no decision line for tick {}", t.index));
            assert_eq!(d.number("index"), t.index);
            let seen = host.last_decision().unwrap().observation;
            let observation = bits(d.get("observation"));
            assert_eq!(observation, bits_of(seen.as_array()), "tick {}", t.index);
            let expected = bits_of(&outputs(seen.as_array()));
            assert_eq!(bits(d.get("outputs")), expected, "{prefix}tick {}", t.index);
            r.decisions += 1;
        } else {
            r.tick_max = r.tick_max.max(instructions);
        }
        r.ticks += 1;
    }
    assert!(firmware_ticks.next().is_none(), "{prefix}: more ticks");
    assert!(
        firmware_decisions.next().is_none(),
        "{prefix}: more decisions"
    );
    assert_eq!(one(kind("replay")).number("ticks"), r.ticks);
    assert!(
        r.ticks > 50 && r.decisions > 10,
        "{prefix}: {} ticks, {} decisions",
        r.ticks,
        r.decisions
    );
    r
}

#[test]
fn the_firmware_decides_like_the_host_within_its_budgets() {
    let lines = run_firmware();
    let one = |kind: &'static str| {
        lines
            .iter()
            .find(|l| l.kind == kind)
            .unwrap_or_else(|| panic!("no `{kind}` line"))
    };

    // Instructions per SysTick count: 40 at mps2-an386's 25 MHz under -icount shift=0.
    let calibration = one("calibration");
    let per_count = calibration.number("instructions") / calibration.number("counts");
    assert_eq!(per_count, 40, "QEMU's SysTick is no longer 25 MHz of 1 GHz");

    // The host, tick for tick: the f32 model (which recorded the trace, so every
    // command is the recorded one) and its int8 variant.
    let (mlp, _) = blob::load(models::PPO_TTC_VETO.blob).unwrap();
    let f32_replay = check_replay(&lines, "", &mlp, |x| mlp.forward(x), per_count);
    assert_eq!(one("replay").get("first_difference"), "-");
    let (int8, _) = quant::load(models::PPO_TTC_VETO_INT8.blob).unwrap();
    let int8_replay = check_replay(&lines, "int8-", &int8, |x| int8.forward(x), per_count);
    let Replay {
        ticks,
        decisions,
        decision_tick_max,
        tick_max,
        forward,
    } = f32_replay;

    // Budgets.
    let budget_path = firmware_dir().join("budget.json");
    let mut budget: Value =
        serde_json::from_str(&std::fs::read_to_string(&budget_path).unwrap()).unwrap();
    let limit = |key: &str| {
        budget[key]
            .as_u64()
            .unwrap_or_else(|| panic!("budget.json: no {key}"))
    };
    let stack = one("stack");
    let stack_bytes = stack
        .number("replay_bytes")
        .max(stack.number("workload_bytes"));
    eprintln!(
        "firmware: {ticks} ticks, {decisions} decisions; instructions: decision tick max \
         {decision_tick_max}, other ticks max {tick_max}, forward pass {forward}; stack \
         {stack_bytes} bytes"
    );
    eprintln!(
        "firmware, int8: decision tick max {}, other ticks max {}, forward pass {}",
        int8_replay.decision_tick_max, int8_replay.tick_max, int8_replay.forward
    );
    assert!(
        int8_replay.forward <= limit("int8_forward_instructions_max"),
        "int8 forward {}",
        int8_replay.forward
    );
    assert!(
        stack_bytes <= limit("stack_bytes_max"),
        "stack {stack_bytes} B"
    );
    assert!(
        tick_max <= limit("tick_instructions_max"),
        "tick {tick_max}"
    );
    assert!(
        decision_tick_max <= limit("decision_tick_instructions_max"),
        "decision tick {decision_tick_max}"
    );
    assert!(
        forward <= limit("forward_instructions_max"),
        "forward {forward}"
    );

    let [text, data, bss] = image_size();
    eprintln!("firmware image: text {text}, data {data}, bss {bss} bytes");
    let measured = serde_json::json!({ "text": text, "data": data, "bss": bss });
    if std::env::var_os("BLESS_FIRMWARE").is_some() {
        budget["image"] = measured;
        let tmp = budget_path.with_extension("json.tmp");
        let body = serde_json::to_string_pretty(&budget).unwrap() + "\n";
        std::fs::write(&tmp, body).unwrap();
        std::fs::rename(&tmp, &budget_path).unwrap();
    } else {
        let blessed = |key: &str| {
            budget["image"][key]
                .as_u64()
                .unwrap_or_else(|| panic!("budget.json: no image.{key}"))
        };
        let bless = "if on purpose, run this test with BLESS_FIRMWARE=1 to write the new \
                     sizes into hil/firmware/budget.json";
        assert!(
            text.abs_diff(blessed("text")) <= TEXT_CHECKOUT_SLACK,
            "the firmware image's text changed size: {text} B, blessed {} B ({} B of \
             slack for the checkout's path): {bless}",
            blessed("text"),
            TEXT_CHECKOUT_SLACK
        );
        assert_eq!(
            [data, bss],
            [blessed("data"), blessed("bss")],
            "the firmware image's data or bss changed size: {bless}"
        );
    }
}
