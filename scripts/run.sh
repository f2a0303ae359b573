#!/usr/bin/env bash
# The main job (README quick start): installs SUMO if needed, then evaluates on the real
# SUMO the shipped PPO policy (models/ppo-ttc-veto.blob, run through the vehicle
# controller's own network) next to the rule-based baseline, both behind the safety shield
# the project recommends (`--shield substitute`: a refused action is replaced by a safer
# one), 20 events at each of four load pairs, and prints both tables and the two side by
# side. Results (CSV, markdown, JSON, SVG and PNG plots) land in out/eval/ppo-ttc-veto/ and
# out/eval/scripted/, the comparison in out/eval/compare/.
# Extra arguments go to both `train eval` runs; one that names --loads, --events or
# --shield replaces that default (e.g. `--events 100`, `--shield off` for the policies
# alone, `--loads all`). `--out DIR` moves the three folders under DIR instead of out/eval.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-sumo.sh

# The defaults, each only when the extra arguments do not give that flag: clap refuses a
# flag given twice.
DEFAULTS=()
default() { # FLAG VALUE
  local arg
  for arg in "${EXTRA[@]}"; do
    if [[ $arg == "$1" || $arg == "$1="* ]]; then
      return 0
    fi
  done
  DEFAULTS+=("$1" "$2")
}
# `--out` is the script's own: each run writes to its folder under it.
OUT=out/eval
EXTRA=()
while (($#)); do
  case $1 in
    --out)
      if (($# < 2)); then
        echo "scripts/run.sh: --out needs a folder" >&2
        exit 2
      fi
      OUT=$2
      shift 2
      ;;
    --out=*)
      OUT=${1#--out=}
      shift
      ;;
    *)
      EXTRA+=("$1")
      shift
      ;;
  esac
done
default --loads '500,500;500,2000;2000,500;2000,2000'
default --events 20
default --shield substitute

cargo build --release --locked -q -p train
echo "== shipped PPO policy (models/ppo-ttc-veto.blob; card: models/ppo-ttc-veto.md)"
./target/release/train eval --policy model:models/ppo-ttc-veto.blob \
  --out "$OUT/ppo-ttc-veto" "${DEFAULTS[@]}" "${EXTRA[@]}"
echo "== rule-based baseline"
./target/release/train eval --policy scripted \
  --out "$OUT/scripted" "${DEFAULTS[@]}" "${EXTRA[@]}"
echo "== side by side (figure: $OUT/compare/compare.png)"
./target/release/train compare "$OUT/ppo-ttc-veto" "$OUT/scripted" --out "$OUT/compare"
