#!/usr/bin/env bash
# Renders the shipped icing events (fixtures/events/*.toml, the CI one aside) and RANDOM generated
# ones (seeds 1..RANDOM), replays each through the device loop on the virtual clock and scores
# them all: bash tools/events.sh [RANDOM] [OUT]   (default 10, target/events)
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-10}"
out="${2:-target/events}"
bin=target/release/icesight
cargo build --release --locked --quiet
mkdir -p "$out"
names=()
for f in fixtures/events/*.toml; do
  name="$(basename "$f" .toml)"
  [ "$name" = ci-short ] && continue
  [ -f "$out/frames/$name/event.toml" ] || "$bin" synth --sequence "$f" "$out/frames/$name" 2>/dev/null | tail -1
  names+=("$name")
done
for s in $(seq 1 "$n"); do
  name="random-$s"
  [ -f "$out/frames/$name/event.toml" ] || "$bin" synth --random-event "$s" "$out/frames/$name" 2>/dev/null | tail -1
  names+=("$name")
done
dirs=()
for name in "${names[@]}"; do
  "$bin" simulate --frames "$out/frames/$name" --calib "$out/frames/$name/calib.yml" --clock virtual --once \
    --modbus 127.0.0.1:0 --out "$out/runs/$name" > "$out/runs-$name.log" 2>&1 || { echo "simulate failed on $name (see $out/runs-$name.log)"; exit 1; }
  dirs+=("$out/runs/$name")
done
"$bin" eval --events "${dirs[@]}"
