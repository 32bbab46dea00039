#!/usr/bin/env bash
# The whole test suite, as CI runs it: installs what is missing, then `cargo test --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh --test
export ICESIGHT_REQUIRE_CLIENTS=1 ICESIGHT_PYTHON="$PWD/.venv/bin/python"
cargo test --release --locked
