#!/usr/bin/env bash
# The whole test suite, as CI runs it: installs what is missing, `cargo clippy` with warnings as
# errors, then `cargo test --release`, both on the workspace (icesight and crates/frames). Clippy
# checks in the same release profile, so the build scripts (OpenCV's bindings, libjpeg-turbo)
# run once for both.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh --test
export ICESIGHT_REQUIRE_CLIENTS=1 ICESIGHT_PYTHON="$PWD/.venv/bin/python"
cargo clippy --workspace --all-targets --release --locked -- -D warnings
cargo test --workspace --release --locked
