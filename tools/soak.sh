#!/usr/bin/env bash
# Soak of the device loop (issue 6): 2000 back-to-back measurements on small replayed lab scenes,
# resident memory at measurement 100 and at the last; fails above 1 MB of growth.
# Usage: bash tools/soak.sh [--measurements N] [--scale F] [--frames DIR] [--annotate]
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
RUST_LOG=${RUST_LOG:-warn} cargo run --release --locked --quiet -- soak "$@"
