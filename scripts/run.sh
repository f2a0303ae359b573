#!/usr/bin/env bash
# The main job (README quick start): installs SUMO if needed, then runs a short evaluation
# of the rule-based joining policy on the real SUMO at four load pairs and prints the
# table. Results (CSV, markdown, JSON, SVG plot) land in out/eval/. Extra arguments go to
# `train eval` (e.g. `--events 100 --shield veto`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-sumo.sh
cargo run --release --locked -q -p train -- eval --policy scripted \
  --loads '500,500;500,2000;2000,500;2000,2000' --events 20 --out out/eval "$@"
