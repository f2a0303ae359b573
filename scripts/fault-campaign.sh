#!/usr/bin/env bash
# A fault campaign: the car's controller in the loop (train eval --runtime controller)
# under each message-fault setting, the same seeds and load pairs for all, then one table
# of outcomes, collisions and the controller's fallbacks per setting.
#
#   bash scripts/fault-campaign.sh [--policy P] [--loads L] [--events N] [--out DIR] [SETTING...]
#
# Defaults: the shipped PPO policy, load pairs (2000,2000) and (500,2000), 100 events per
# pair, settings `none`, `drop=0.1` and `delay=200`; results in out/faults/<setting>/
# (train eval's files) and out/faults/campaign.md.
set -euo pipefail
cd "$(dirname "$0")/.."
policy=model:models/ppo-ttc-veto.blob
loads='2000,2000;500,2000'
events=100
out=out/faults
settings=()
while [ $# -gt 0 ]; do
  case "$1" in
    --policy) policy=$2; shift 2 ;;
    --loads) loads=$2; shift 2 ;;
    --events) events=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) settings+=("$1"); shift ;;
  esac
done
[ ${#settings[@]} -gt 0 ] || settings=(none drop=0.1 delay=200)
bash scripts/setup-sumo.sh
cargo build --release --locked -q -p train
dirs=()
for s in "${settings[@]}"; do
  dir="$out/$(echo "$s" | tr ',=' '_-')"
  echo "== faults $s"
  ./target/release/train eval --policy "$policy" --loads "$loads" --events "$events" \
    --envs 2 --seed 20261215 --runtime controller --faults "$s" --out "$dir"
  dirs+=("$dir")
done
python3 - "$out/campaign.md" "${dirs[@]}" <<'PY'
import json, sys
rows = ["| faults | events | success | failure | joiner collisions, ours | other collisions, ours | SUMO's record: joiner during / after its event / all | abandoned | fault | fallback ticks (by reason) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
for d in sys.argv[2:]:
    s = json.load(open(f"{d}/summary.json"))
    total = {k: 0 for k in ["success", "failure", "collision", "abandoned", "fault"]}
    for load in s["loads"]:
        for k in total:
            total[k] += load["counts"][k]
    n = sum(total.values())
    car = s.get("car", {})
    fb = ", ".join(f"{k}: {v}" for k, v in sorted(car.get("fallback_ticks", {}).items(), key=lambda kv: -kv[1])) or "none"
    pct = lambda k: f"{100 * total[k] / n:.1f} %" if n else "-"
    w = s.get("world", {})
    sumo = " / ".join(str(w.get(k, "?")) for k in ["sumo_joiner_collisions", "sumo_after_collisions", "sumo_collisions"])
    rows.append(f"| {car.get('faults', '?')} | {n} | {pct('success')} | {pct('failure')} | {total['collision']} | {s['other_collisions']} | {sumo} | {pct('abandoned')} | {total['fault']} | {fb} |")
open(sys.argv[1], "w").write("\n".join(rows) + "\n")
print("\n".join(rows))
PY
echo "table in $out/campaign.md"
