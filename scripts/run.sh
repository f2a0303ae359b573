#!/usr/bin/env bash
# The main job (README quick start): installs SUMO if needed, then evaluates on the real
# SUMO, at four load pairs, the shipped PPO policy (models/ppo-ttc-veto.blob, run through the
# vehicle controller's own network) next to the rule-based baseline, and prints both
# tables and the two side by side. Results (CSV, markdown, JSON, SVG and PNG plots) land in
# out/eval/ppo-ttc-veto/ and out/eval/scripted/, the comparison in out/eval/compare/. Extra
# arguments go to both `train eval` runs (e.g. `--events 100 --shield veto`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-sumo.sh
LOADS='500,500;500,2000;2000,500;2000,2000'
cargo build --release --locked -q -p train
echo "== shipped PPO policy (models/ppo-ttc-veto.blob; card: models/ppo-ttc-veto.md)"
./target/release/train eval --policy model:models/ppo-ttc-veto.blob \
  --loads "$LOADS" --events 20 --out out/eval/ppo-ttc-veto "$@"
echo "== rule-based baseline"
./target/release/train eval --policy scripted \
  --loads "$LOADS" --events 20 --out out/eval/scripted "$@"
echo "== side by side (figure: out/eval/compare/compare.png)"
./target/release/train compare out/eval/ppo-ttc-veto out/eval/scripted --out out/eval/compare
