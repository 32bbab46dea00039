#!/usr/bin/env bash
# Installs what building and testing icesight needs on Debian bookworm (idempotent; run as root).
#   tools/setup.sh          system packages for building
#   tools/setup.sh --test   plus the real Modbus clients used by the tests (mbpoll, pymodbus in .venv)
#                           and the Python + OpenCV paper chain's packages (benches/paper_chain.py)
set -euo pipefail
cd "$(dirname "$0")/.."
pkgs=(libopencv-dev cmake nasm clang libclang-dev pkg-config linux-libc-dev)
if [ "${1:-}" = "--test" ]; then pkgs+=(mbpoll socat python3-venv); fi
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust with rustup first" >&2; exit 1; }
if ! cargo clippy --version >/dev/null 2>&1; then
  # rustup's minimal profile leaves clippy out; tools/test.sh runs it.
  command -v rustup >/dev/null || { echo "setup: cargo clippy not found and no rustup to add it" >&2; exit 1; }
  echo "setup: adding the clippy component"
  rustup component add clippy
fi
if [ "${1:-}" = "--test" ]; then
  if ! .venv/bin/python -c 'import pymodbus, sys; sys.exit(0 if tuple(map(int, pymodbus.__version__.split(".")[:2])) >= (3, 10) else 1)' 2>/dev/null; then
    echo "setup: creating .venv with pymodbus"
    rm -rf .venv
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check 'pymodbus>=3.10,<4'
  fi
  if ! .venv/bin/python -c 'import cv2, pywt, numpy; cv2.ximgproc.guidedFilter' 2>/dev/null; then
    # The system OpenCV is 4.6 (Debian bookworm): the same version from PyPI, contrib for the
    # guided filter; its wheels are built against numpy 1.x.
    echo "setup: adding OpenCV 4.6, numpy and PyWavelets to .venv (benches/paper_chain.py)"
    .venv/bin/pip install --quiet --disable-pip-version-check 'opencv-contrib-python-headless==4.6.0.66' 'numpy<2' 'PyWavelets<1.7'
  fi
fi
