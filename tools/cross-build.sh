#!/usr/bin/env bash
# tools/cross-build.sh — the Docker-free ARM build of icesight, proven under qemu-user.
#
#   tools/cross-build.sh                 # aarch64 release binary + `icesight --help` under qemu
#   tools/cross-build.sh --measure       # + `icesight measure --json` vs the host build (±0.01 mm)
#   tools/cross-build.sh --test          # + the pure modules' unit tests, built for and run on aarch64
#   tools/cross-build.sh --target armv7-unknown-linux-gnueabihf   # 32-bit ARM (armhf sysroot)
#
# Other options: --no-install (skip apt/rustup; CI images that already have them), -h/--help.
# Environment:   ICESIGHT_MEASURE_ARGS  arguments of the measure run
#                                       (default: "measure --json --calib fixtures/lab-1/calib.yml
#                                        fixtures/lab-1/left.png fixtures/lab-1/right.png")
#                ICESIGHT_TEST_FILTERS  unit-test filters for --test
#                                       (default: "alarm modbus::map calib stereo::camera settings board")
#
# Idempotent: packages already present are not reinstalled, the sysroot under
# target/sysroot-<debarch>/ is reused when complete, cargo builds incrementally. The target triple's
# own folder (target/<triple>/) keeps the ARM artefacts apart from the host's target/release/.
#
# Why a sysroot and not `apt-get install libopencv-dev:arm64`: on Debian bookworm the arm64 -dev
# package does not co-install with the amd64 one (gdal, armadillo, hdf4 are not Multi-Arch: same).
# tools/sysroot.sh unpacks the arm64 runtime .debs instead; the host's OpenCV headers serve the
# binding generator (same 4.6 headers). cross.toml is the Docker (cross-rs) equivalent of this file.
set -euo pipefail

cd "$(dirname "$0")/.."
root=$(pwd)

target=aarch64-unknown-linux-gnu
do_install=1
do_measure=0
do_test=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --measure) do_measure=1 ;;
    --test) do_test=1 ;;
    --no-install) do_install=0 ;;
    --target) target=${2:?--target needs a triple}; shift ;;
    --target=*) target=${1#--target=} ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "cross-build: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done

case "$target" in
  aarch64-unknown-linux-gnu)
    debarch=arm64; gnu=aarch64-linux-gnu; qemu=qemu-aarch64-static ;;
  armv7-unknown-linux-gnueabihf)
    debarch=armhf; gnu=arm-linux-gnueabihf; qemu=qemu-arm-static ;;
  *) echo "cross-build: unsupported target '$target'" >&2; exit 2 ;;
esac

step() { printf '\n== %s\n' "$*"; }
now() { date +%s; }
t_start=$(now)
# Build output: cargo's own choice (CARGO_TARGET_DIR when set, else target/).
tdir=${CARGO_TARGET_DIR:-target}

# ---------------------------------------------------------------------------------------------
# 1. Tools. apt packages only when one is missing (apt-get needs root; say so instead of failing
#    halfway through).
if [[ $do_install -eq 1 ]]; then
  step "tools"
  need=(gcc-$gnu g++-$gnu qemu-user-static libopencv-dev clang libclang-dev pkg-config linux-libc-dev)
  missing=()
  for p in "${need[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  if [[ ${#missing[@]} -gt 0 ]]; then
    sudo=""
    [[ $(id -u) -ne 0 ]] && sudo=sudo
    echo "installing: ${missing[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    echo "apt packages present"
  fi
  if ! rustup target list --installed | grep -qx "$target"; then
    rustup target add "$target"
  else
    echo "rust target $target present"
  fi
fi

# ---------------------------------------------------------------------------------------------
# 2. The OpenCV sysroot (cached).
step "sysroot ($debarch)"
sysroot="$root/target/sysroot-$debarch"
t0=$(now)
tools/sysroot.sh "$debarch" "$sysroot"
t_sysroot=$(( $(now) - t0 ))
R="$sysroot/root"

# ---------------------------------------------------------------------------------------------
# 3. The environment the opencv crate's build script and the linker need. All three OPENCV_*
#    variables must be set, or the build script probes pkg-config (which would find the host's).
host_multiarch=$(gcc -print-multiarch 2>/dev/null || echo x86_64-linux-gnu)
T=$(echo "$target" | tr 'a-z-' 'A-Z_')
t_=$(echo "$target" | tr '-' '_')
# Passed only to the target's cargo commands (`with_cross_env cargo ...`), never exported: the
# opencv build script reruns when these change, and the host build in target/release (shared with
# everyone working in this checkout) must keep seeing the host's OpenCV.
cross_env=(
  "OPENCV_INCLUDE_PATHS=/usr/include/opencv4,/usr/include/$host_multiarch/opencv4"
  "OPENCV_LINK_PATHS=$sysroot/links"
  "OPENCV_LINK_LIBS=opencv_calib3d,opencv_features2d,opencv_flann,opencv_imgproc,opencv_core"
  "CARGO_TARGET_${T}_LINKER=$gnu-gcc"
  "CC_${t_}=$gnu-gcc"
  "CXX_${t_}=$gnu-g++"
  # -rpath-link lets the linker resolve the OpenCV libraries' own dependencies in the sysroot;
  # R/usr/lib too (armadillo, hdf5 and friends live there, not in the multiarch folder).
  "CARGO_TARGET_${T}_RUSTFLAGS=-C link-arg=-Wl,-rpath-link,$R/usr/lib/$gnu:$R/lib/$gnu:$R/usr/lib"
)
with_cross_env() { env "${cross_env[@]}" "$@"; }
# Under qemu-user OpenCV's parallel backend hangs on its first parallel call: the application
# reads this and calls opencv::core::set_num_threads(0). Harmless for the host run.
export ICESIGHT_OPENCV_THREADS=0
run_arm() { QEMU_LD_PREFIX="$R" "$qemu" -L "$R" "$@"; }

# ---------------------------------------------------------------------------------------------
# 4. The release build.
step "cargo build --release --target $target"
t0=$(now)
with_cross_env cargo build --release --target "$target"
t_build=$(( $(now) - t0 ))
bin="$tdir/$target/release/icesight"
size=$(stat -c %s "$bin")
stripped=$(mktemp)
"$gnu-strip" -o "$stripped" "$bin"
size_stripped=$(stat -c %s "$stripped")
rm -f "$stripped"
file "$bin" 2>/dev/null || true

# ---------------------------------------------------------------------------------------------
# 5. Proof under emulation. First every shared library the binary needs must resolve inside the
#    sysroot (the dynamic loader's --list, run under qemu), then the binary itself.
step "$qemu: shared libraries"
interp=$("$gnu-readelf" -l "$bin" | sed -n 's/.*program interpreter: \(.*\)]/\1/p')
libs=$(run_arm "$R$interp" --list "$bin")
if grep -q "not found" <<<"$libs"; then
  echo "$libs" >&2
  echo "FAIL: libraries missing from the sysroot" >&2
  exit 1
fi
n_libs=$(grep -c '=>' <<<"$libs" || true)
opencv_libs=$("$gnu-readelf" -d "$bin" | grep -o 'libopencv_[a-z0-9_]*' | sort -u | tr '\n' ' ')
echo "$n_libs libraries resolve; OpenCV linked directly: ${opencv_libs:-none}"

step "$qemu: icesight --help"
help=$(run_arm "$bin" --help)
echo "$help"

measure_result="skipped"
if [[ $do_measure -eq 1 ]]; then
  step "measure: aarch64 (qemu) vs host"
  if ! grep -Eq '^[[:space:]]+measure([[:space:]]|$)' <<<"$help"; then
    echo "skipped: this build's \`icesight --help\` lists no 'measure' subcommand yet"
    measure_result="skipped (no measure subcommand)"
  else
    read -r -a margs <<<"${ICESIGHT_MEASURE_ARGS:-measure --json --calib fixtures/lab-1/calib.yml fixtures/lab-1/left.png fixtures/lab-1/right.png}"
    # The host build shares target/release with everyone else; cargo's lock serialises it, and
    # the cross variables are not in this environment.
    cargo build --release
    host_json=$("$tdir/release/icesight" "${margs[@]}")
    arm_json=$(run_arm "$bin" "${margs[@]}")
    # The first "diameter_mm" anywhere in the JSON (object or array of objects, nested or not).
    extract='
import json, sys
def find(v):
    if isinstance(v, dict):
        if isinstance(v.get("diameter_mm"), (int, float)): return v["diameter_mm"]
        v = list(v.values())
    if isinstance(v, list):
        for x in v:
            r = find(x)
            if r is not None: return r
    return None
text = sys.stdin.read().strip()
try: docs = [json.loads(text)]
except ValueError: docs = [json.loads(l) for l in text.splitlines() if l.strip().startswith(("{", "["))]
d = find(docs)
if d is None: sys.exit("no numeric diameter_mm in the output")
print(d)'
    d_host=$(python3 -c "$extract" <<<"$host_json")
    d_arm=$(python3 -c "$extract" <<<"$arm_json")
    if python3 -c "import sys; sys.exit(0 if abs($d_host - $d_arm) <= 0.01 else 1)"; then
      measure_result="ok: host $d_host mm, $target $d_arm mm (|Δ| ≤ 0.01 mm)"
      echo "$measure_result"
    else
      echo "FAIL: host $d_host mm, $target $d_arm mm differ by more than 0.01 mm" >&2
      exit 1
    fi
  fi
fi

test_result="skipped"
if [[ $do_test -eq 1 ]]; then
  step "unit tests of the pure modules, $target under $qemu"
  t0=$(now)
  # --message-format=json names the test executable; the human-readable output goes to stderr.
  exe=$(with_cross_env cargo test --release --target "$target" --lib --no-run --message-format=json \
        | python3 -c '
import json, sys
for line in sys.stdin:
    try: m = json.loads(line)
    except ValueError: continue
    if m.get("reason") == "compiler-artifact" and m.get("profile", {}).get("test") and m.get("executable"):
        print(m["executable"])')
  t_test_build=$(( $(now) - t0 ))
  if [[ -z "$exe" ]]; then
    echo "cargo test --no-run named no test executable" >&2
    exit 1
  fi
  read -r -a filters <<<"${ICESIGHT_TEST_FILTERS:-alarm modbus::map calib stereo::camera settings board}"
  out=$(run_arm "$exe" "${filters[@]}" 2>&1) || { echo "$out"; echo "FAIL: unit tests under $qemu" >&2; exit 1; }
  echo "$out" | tail -n 25
  test_result="$(grep -E '^test result:' <<<"$out" | tail -n1) (build ${t_test_build} s)"
fi

# ---------------------------------------------------------------------------------------------
step "summary ($target)"
printf '%-22s %s\n' \
  "sysroot" "target/sysroot-$debarch (${t_sysroot} s this run)" \
  "build" "${t_build} s" \
  "binary" "$bin: $size bytes ($((size / 1024)) KiB), stripped $size_stripped bytes ($((size_stripped / 1024)) KiB)" \
  "libraries" "$n_libs resolve in the sysroot (OpenCV: ${opencv_libs:-none})" \
  "qemu --help" "ok" \
  "measure" "$measure_result" \
  "unit tests" "$test_result" \
  "total" "$(( $(now) - t_start )) s"
