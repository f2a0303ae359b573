#!/usr/bin/env bash
# Builds the firmware image and runs it on an emulated Cortex-M4F (QEMU's mps2-an386,
# semihosting for output and the exit code, -icount shift=0 so that SysTick counts
# instructions): it replays the recorded trace with the shipped model, prints each tick,
# and fails on any command that differs from the host's, bit for bit.
# tests/tests/firmware_qemu.rs runs it and compares its output with the host's.
# Installs the Debian package qemu-system-arm when missing (as root).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

fail() {
    echo "run-qemu: error: $*" >&2
    exit 1
}

if ! command -v qemu-system-arm >/dev/null; then
    [ "$(id -u)" = 0 ] || fail "qemu-system-arm is missing and installing it needs root"
    echo "run-qemu: installing qemu-system-arm"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-system-arm) >/dev/null \
        || fail "apt-get install qemu-system-arm failed"
fi
# Arguments go to cargo build (e.g. --features nalgebra).
cargo build --release --locked --target thumbv7em-none-eabihf "$@"
# A hung image must not hang CI: the replay takes a few seconds.
timeout 300 qemu-system-arm -machine mps2-an386 -nographic \
    -icount shift=0 -semihosting-config enable=on,target=native \
    -kernel target/thumbv7em-none-eabihf/release/hil-firmware
