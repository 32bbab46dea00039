#!/usr/bin/env bash
# Regenerates the bundled stereo pairs in fixtures/ with the project's own scene generator.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/icesight"
rm -rf fixtures && mkdir -p fixtures
"$bin" synth fixtures/lab-1 --preset lab --seed 1 --noise 1.5
"$bin" synth fixtures/lab-2-raw-dim --preset lab --seed 2 --raw --random-pose --gain 0.6 --noise 2
cat > fixtures/SOURCE <<'TXT'
Made by this project's scene generator (src/synth), with tools/regen-fixtures.sh:
  lab-1          icesight synth --preset lab --seed 1 --noise 1.5
  lab-2-raw-dim  icesight synth --preset lab --seed 2 --raw --random-pose --gain 0.6 --noise 2
Each folder: left.png, right.png (8-bit BGR), left_mask.png (conductor coverage), calib.yml
(OpenCV FileStorage, X_right = R X_left + T, metres) and truth.json (exact geometry).
TXT
du -sh fixtures
