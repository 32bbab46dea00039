#!/usr/bin/env bash
# The benchmark of issue 8: icesight's methods stage by stage against the floor and against the
# paper's chain in Python + OpenCV (benches/paper_chain.py, in .venv from PyPI), on the same
# generated pairs, in one run. Prints the tables and the ratios; writes target/bench/bench.json.
#   bash tools/bench.sh [LAB_PAIRS] [FIELD_PAIRS] [REPEAT]     (default 6 2 3)
set -euo pipefail
cd "$(dirname "$0")/.."
lab="${1:-6}" field="${2:-2}" repeat="${3:-3}"
bash tools/setup.sh --test >/dev/null
cargo build --release --locked --quiet
bin="${CARGO_TARGET_DIR:-target}/release/icesight"
out=target/bench
mkdir -p "$out"
py=.venv/bin/python   # made by tools/setup.sh --test
mapfile -t scenes < <("$bin" bench --scenes "$out/scenes" --lab "$lab" --field "$field" --scenes-only)
"$py" benches/paper_chain.py --json "$out/python.json" --threads 2 "${scenes[@]}"
"$bin" bench --scenes "$out/scenes" --lab "$lab" --field "$field" --repeat "$repeat" --threads 2 --anchor "$out/python.json" --json "$out/bench.json"
