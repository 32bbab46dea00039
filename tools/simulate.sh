#!/usr/bin/env bash
# The main job on the embedded default board: the simulation mode on the bundled stored pairs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
cargo run --release --locked --quiet -- simulate --once "$@"
