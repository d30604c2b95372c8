#!/usr/bin/env bash
# Flies the shipped orchard (02) with 3 to 10 UAVs and seeds 2 to 4 (24 fleets; starts
# left to the coordinator) and prints one line per mission: outcome, collisions, the
# smallest clearance and separation, simulated time. Safety figures of
# docs/BENCHMARKS.md; takes about 3 minutes on the 2-core machine.
# Usage: scripts/orchard-sweep.sh [path/to/agrifleet] [transport]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-target/release/agrifleet}")
transport=${2:-zenoh}
work=$(mktemp -d /tmp/orchard-sweep.XXXXXX)
trap 'rm -rf "$work"' EXIT
for seed in 2 3 4; do
  for n in 3 4 5 6 7 8 9 10; do
    f="$work/orchard-s$seed-n$n.toml"
    sed -e "s/^count = 3$/count = $n/" -e '/^starts = /d' -e "s/^seed = 2$/seed = $seed/" \
      -e "s/^name = \"small_orchard\"/name = \"orchard_s${seed}_n${n}\"/" \
      scenarios/files/02_small_orchard.toml >"$f"
    out=$(cd "$work" && "$bin" up "$f" --transport "$transport" --time-factor inf \
      --report "$work/r.json" --quiet 2>&1 || true)
    python3 - "$work/r.json" "$seed" "$n" <<'PY'
import json, sys
path, seed, n = sys.argv[1:]
try:
    r = json.load(open(path))
except Exception as e:
    print(f"seed {seed} n {n:>2}: no report ({e})"); sys.exit()
f = lambda v: "-" if v is None else f"{v:.2f}"
print(f"seed {seed} n {n:>2}: {r['outcome']:9} collisions {r['collisions']}  "
      f"clearance {f(r['min_clearance_m'])} (margin {r['margin_m']:.2f})  "
      f"separation {f(r['min_separation_m'])} (radius {r['separation_radius_m']:.2f})  "
      f"sim {r['sim_duration_s']:.1f} s")
PY
    rm -f "$work/r.json"
  done
done
