#!/usr/bin/env bash
# deploy/install.sh: install icesight on a box (or into DESTDIR for a package).
#
#   sudo deploy/install.sh BINARY BOARD_TOML [CALIB_YML]
#   e.g. sudo deploy/install.sh target/aarch64-unknown-linux-gnu/release/icesight boards/rpi4-usb-sbs.toml
#
# Layout:  /usr/bin/icesight                        the binary
#          /etc/icesight/board.toml                 the board (not overwritten if present, unless FORCE=1)
#          /etc/icesight/calib.yml                  the calibration (only when given)
#          /var/lib/icesight/                       settings.bin, diagnostics/ (systemd StateDirectory)
#          /etc/systemd/system/icesight.service     the unit
#          /usr/share/doc/icesight/README.md        these steps
# Boards inherit base.toml: it is installed next to board.toml.
set -euo pipefail
bin=${1:?usage: install.sh BINARY BOARD_TOML [CALIB_YML]}
board=${2:?usage: install.sh BINARY BOARD_TOML [CALIB_YML]}
calib=${3:-}
here=$(cd "$(dirname "$0")" && pwd)
D=${DESTDIR:-}

install -D -m 0755 "$bin" "$D/usr/bin/icesight"
install -d -m 0755 "$D/etc/icesight"
install -m 0644 "$(dirname "$board")/base.toml" "$D/etc/icesight/base.toml"
if [[ -e "$D/etc/icesight/board.toml" && "${FORCE:-0}" != 1 ]]; then
  echo "keeping existing $D/etc/icesight/board.toml (FORCE=1 to replace)"
else
  install -m 0644 "$board" "$D/etc/icesight/board.toml"
fi
[[ -n "$calib" ]] && install -m 0644 "$calib" "$D/etc/icesight/calib.yml"
install -D -m 0644 "$here/icesight.service" "$D/etc/systemd/system/icesight.service"
install -D -m 0644 "$here/README.md" "$D/usr/share/doc/icesight/README.md"
if [[ -z "$D" ]] && command -v systemctl >/dev/null; then
  systemctl daemon-reload
  echo "installed; next: calibrate, then 'icesight check --board /etc/icesight/board.toml', then 'systemctl enable --now icesight'"
fi
