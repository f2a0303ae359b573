#!/usr/bin/env bash
# The project's test command (README quick start, and what CI runs): installs what the
# tests need (firmware target, SUMO and PyTorch in the venv), then lints, builds the
# firmware and runs every test, the Python package's, the learners' with libtorch, then mutation-tests the
# controller lines changed since .ci/mutants-base (scripts/mutants.sh).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "==> toolchain and firmware target"
rustup show active-toolchain
rustup target add thumbv7em-none-eabihf >/dev/null

echo "==> SUMO"
bash scripts/setup-sumo.sh

echo "==> PyTorch (the train crate's training feature)"
bash scripts/setup-torch.sh

echo "==> format and lints"
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The nalgebra comparison (controller::mlp::nalgebra and its bench) is behind a feature.
cargo clippy -p controller --features nalgebra --all-targets --locked -- -D warnings

echo "==> controller for the ECU target (no_std)"
cargo build -p controller -p models --release --locked --target thumbv7em-none-eabihf
# Lints for the target too: the Cortex-M FPU kernel (controller/src/mlp/arm.rs) exists only there.
cargo clippy -p controller --release --locked --target thumbv7em-none-eabihf -- -D warnings
# The firmware image links the controller with its own panic handler (std leaks break it);
# with deny-panic it links only if no panic path is reachable.
(cd hil/firmware && cargo build --release --locked --target thumbv7em-none-eabihf \
  && cargo build --release --locked --target thumbv7em-none-eabihf --features deny-panic)
# The image runs on an emulated Cortex-M4F in the tests (tests/tests/firmware_qemu.rs:
# the recorded trace bit for bit the host's, its size, stack and instruction budgets).

echo "==> docs (broken intra-doc links fail)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked -q

echo "==> the Python package (platoon_join, built into the venv) and the reference tools"
# First: the workspace tests compare with rliable from the venv.
bash scripts/setup-python.sh

echo "==> tests"
# Among them the docs check (tests/tests/docs.rs): links, MDP.md citations, README commands.
cargo test --workspace --locked

echo "==> the Python package's tests on SUMO"
.venv/bin/python -m pytest -q python/tests -m "not training"

echo "==> learners (tch on the venv's libtorch): lints, unit tests, toy and SUMO runs"
bash scripts/cargo-training.sh clippy -p train --features training --all-targets --locked -- -D warnings
bash scripts/cargo-training.sh test -p train --features training --locked --lib --test learners --test learn_sumo --test study_sumo

echo "==> a study on a local Ray cluster (two worker nodes, a lost worker's trial resumed)"
# The binary the tests above built (target/training/debug/train).
PLATOON_TRAIN="$PWD/target/training/debug/train" .venv/bin/python -m pytest -q python/tests -m training

echo "==> mutation testing: controller mutants in the lines changed since .ci/mutants-base"
MUTANTS_JOBS=${MUTANTS_JOBS:-2} bash scripts/mutants.sh diff
