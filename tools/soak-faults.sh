#!/usr/bin/env bash
# Soak with faults (issue 9): `icesight run` on replayed pairs for SECONDS (default 600), one
# measurement a second, 32 Modbus clients polling on loopback, a settings write every 3 s, the
# camera lost and back, a corrupt frame, a pair with no conductor, and SIGKILL + restart with a
# torn settings.bin.tmp. Prints measurements, responses, errors by kind, restarts survived,
# settings lost (must be 0) and resident memory at start and end; fails if a setting was lost.
#
#   tools/soak-faults.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-600}
ICESIGHT_SOAK_S="$secs" RUST_LOG=${RUST_LOG:-warn} \
    cargo test --release --locked --test tests soak_faults::soak_with_faults -- --ignored --nocapture --test-threads=1
