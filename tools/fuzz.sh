#!/usr/bin/env bash
# Fuzz every target (or the ones named) for SECONDS each, one after the other, niced.
#
#   tools/fuzz.sh [SECONDS] [TARGET...]      # default: 30 s each, every target in fuzz/Cargo.toml
#
# Installs cargo-fuzz if missing. cargo-fuzz needs nightly features; RUSTC_BOOTSTRAP=1 lets the
# stable toolchain provide them. Seeds are read from fuzz/corpus/<target>/ (committed); what the
# fuzzer adds goes to fuzz/corpus-run/<target>/ and crashes to fuzz/artifacts/<target>/ (both
# ignored by git); the log of each run is fuzz/logs/<target>.log. Exits non-zero on the first
# target that finds a crash, a hang (-timeout) or runaway memory (-rss_limit_mb).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
secs=${1:-30}
[ $# -gt 0 ] && shift
export RUSTC_BOOTSTRAP=1
# A smaller ASan quarantine: the default 256 MB of freed memory held back would count against
# -rss_limit_mb and hide the real footprint.
export ASAN_OPTIONS=${ASAN_OPTIONS:-quarantine_size_mb=32}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
if [ $# -gt 0 ]; then targets=("$@"); else mapfile -t targets < <(cd fuzz && cargo fuzz list); fi
mkdir -p fuzz/logs
for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus-run/$t" "fuzz/artifacts/$t" "fuzz/corpus/$t"
    echo "== $t: ${secs} s" >&2
    # Targets on the whole library require the crate's `opencv` feature (see fuzz/Cargo.toml);
    # the capture-path ones build on icesight-frames alone.
    features=()
    if awk -v t="$t" '/^\[\[bin\]\]/{n=""} /^name *=/{gsub(/"/,"",$3); n=$3} /^required-features/ && n==t {f=1} END{exit !f}' fuzz/Cargo.toml; then
        features=(--features opencv)
    fi
    (cd fuzz && nice -n 10 cargo fuzz build "${features[@]}" "$t")
    set +e
    (cd fuzz && nice -n 10 cargo fuzz run "${features[@]}" "$t" "$root/fuzz/corpus-run/$t" "$root/fuzz/corpus/$t" -- \
        -max_total_time="$secs" -rss_limit_mb=512 -timeout=10 -print_final_stats=1 \
        -artifact_prefix="$root/fuzz/artifacts/$t/") > "fuzz/logs/$t.log" 2>&1
    status=$?
    set -e
    grep -E "^(#[0-9]+ +DONE|Done [0-9]+ runs|==[0-9]+==|SUMMARY|stat::number_of_executed_units|stat::peak_rss_mb)" "fuzz/logs/$t.log" >&2 || true
    if [ "$status" -ne 0 ]; then
        echo "== $t FAILED (exit $status): see fuzz/logs/$t.log and fuzz/artifacts/$t/" >&2
        exit "$status"
    fi
done
echo "== all targets ran ${secs} s without a finding" >&2
