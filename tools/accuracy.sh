#!/usr/bin/env bash
# Measurement accuracy on generated scenes with fixed seeds (and on ../shared/data/scenes when
# present): prints one line per scene with the error against truth.json.
#   bash tools/accuracy.sh [OUT_DIR]       (default target/accuracy)
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh >/dev/null
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/icesight"
out="${1:-target/accuracy}"
mkdir -p "$out"
gen() { local d="$out/$1"; shift; [ -f "$d/truth.json" ] || "$bin" synth "$d" "$@" >/dev/null; echo "$d"; }
scenes=(
  "$(gen lab-clean --seed 1)"
  "$(gen lab-pose --seed 3 --random-pose)"
  "$(gen lab-raw-dim --seed 2 --raw --random-pose --gain 0.6)"
  "$(gen lab-raw-pose --seed 7 --raw --random-pose)"
  "$(gen lab-blur --seed 5 --blur 1.5)"
  "$(gen lab-snow --seed 6 --snow 60)"
  "$(gen lab-lowlight --seed 4 --gain 0.25 --noise 6)"
  "$(gen lab-vertical --seed 8 --vertical)"
  "$(gen lab-vertical-raw-pose --seed 9 --vertical --random-pose --raw)"
  "$(gen field-clean --preset field --seed 1)"
  "$(gen field-raw-snow --preset field --seed 2 --random-pose --raw --snow 40)"
  "$(gen field-fog --preset field --seed 3 --fog 0.05)"
)
[ -d ../shared/data/scenes ] && for d in ../shared/data/scenes/*/; do scenes+=("${d%/}"); done
printf '%-26s %9s %8s %7s %8s %-9s %s\n' scene D_mm error_mm sigma distance_m quality reason
for d in "${scenes[@]}"; do
  "$bin" measure --json --calib "$d/calib.yml" "$d/left.png" "$d/right.png" | python3 -c '
import json, sys
m = json.load(sys.stdin); t = json.load(open(sys.argv[1] + "/truth.json"))["diameter_mm"]
d = m["diameter_mm"]
f = lambda v: "nan" if v is None else "%.3f" % v
print("%-26s %9s %8s %7s %8s %-9s %s" % (sys.argv[1].rstrip("/").split("/")[-1], f(d), f(None if d is None else d - t), f(m["diameter_sigma_mm"]), f(m["distance_m"]), m["quality"], m["reason"]))' "$d"
done
