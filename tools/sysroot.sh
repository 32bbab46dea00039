#!/usr/bin/env bash
# tools/sysroot.sh — build a foreign-architecture OpenCV sysroot from Debian .debs, without installing them.
#
# Usage: tools/sysroot.sh DEB_ARCH DEST      (DEB_ARCH: arm64 | armhf)
#
# Why not `apt-get install libopencv-dev:arm64`: on bookworm it does not co-install with the amd64
# libopencv-dev (gdal, armadillo, hdf4 ... are not Multi-Arch: same). Instead the arm64 *runtime*
# packages are downloaded with a private apt state (own package lists, empty dpkg status, so the host's
# dpkg database and architecture list are left untouched) and unpacked with `dpkg -x` into DEST/root.
# The host's headers serve for the binding generator (OpenCV 4.6 headers are architecture-independent
# except cvconfig, which lives under /usr/include/<triple>/opencv4 and is the same for our modules).
#
# Result:
#   DEST/root/        the unpacked root (qemu's -L prefix, and the -rpath-link folders)
#   DEST/links/       libopencv_X.so -> root/usr/lib/<triple>/libopencv_X.so.406 (runtime packages
#                     ship no unversioned links; the linker needs them for -lopencv_X)
#   DEST/.complete    written last; when present the sysroot is reused as is.
set -euo pipefail

arch=${1:?usage: sysroot.sh DEB_ARCH DEST}
dest=${2:?usage: sysroot.sh DEB_ARCH DEST}
case "$arch" in
  arm64) triple=aarch64-linux-gnu ;;
  armhf) triple=arm-linux-gnueabihf ;;
  *) echo "sysroot.sh: unsupported Debian architecture '$arch'" >&2; exit 2 ;;
esac

if [[ -f "$dest/.complete" ]]; then
  echo "sysroot: $dest is complete, reusing it (delete the folder to rebuild)"
  exit 0
fi

# OpenCV's soname suffix on bookworm: 406 (4.6). Keep in one place.
cv=406
# Runtime packages whose libraries we link (their dependencies come along), plus libstdc++ for the
# C++ shim the opencv crate compiles. Images are read by src/image through the png crate (pure
# Rust) and libjpeg-turbo built from source into the binary, so neither imgcodecs (GDAL,
# poppler, ...), the contrib package, libpng nor libturbojpeg is needed.
pkgs=(libopencv-core$cv libopencv-imgproc$cv libopencv-calib3d$cv libopencv-features2d$cv
      libopencv-flann$cv libstdc++6 libgcc-s1 libc6)

rm -rf "$dest"
mkdir -p "$dest"
dest=$(cd "$dest" && pwd)   # apt resolves relative Dir:: options against its own roots
state="$dest/apt"
mkdir -p "$state/lists/partial" "$state/archives/partial" "$dest/root" "$dest/links"
: > "$state/status"
aptopts=(-o "Dir::State::status=$state/status" -o "Dir::State::Lists=$state/lists"
         -o "Dir::Cache::archives=$state/archives" -o "Dir::Cache=$state/cache"
         -o "APT::Architecture=$arch" -o "APT::Architectures::=$arch"
         -o "Debug::NoLocking=1" -o "APT::Sandbox::User=root" -o "APT::Get::List-Cleanup=0")
mkdir -p "$state/cache"

t0=$(date +%s)
echo "sysroot: fetching $arch package lists (private apt state in $state)"
apt-get "${aptopts[@]}" -qq update
echo "sysroot: downloading $arch runtime packages"
apt-get "${aptopts[@]}" -qq --download-only -y --no-install-recommends install "${pkgs[@]}"

echo "sysroot: unpacking $(ls "$state"/archives/*.deb | wc -l) packages into $dest/root"
for deb in "$state"/archives/*.deb; do
  dpkg -x "$deb" "$dest/root"
done

# Documentation and translations are not needed to link or run; they are a good part of the size.
rm -rf "$dest/root/usr/share/doc" "$dest/root/usr/share/man" "$dest/root/usr/share/locale"

libdir="$dest/root/usr/lib/$triple"
# Debian selects the BLAS/LAPACK implementation with update-alternatives in postinst scripts, which
# `dpkg -x` does not run: make the links libopencv_core's DT_NEEDED entries resolve to.
for so in libblas.so.3 liblapack.so.3; do
  if [[ ! -e "$libdir/$so" ]]; then
    impl=$(find "$libdir" -mindepth 2 -maxdepth 2 -name "$so" | sort | head -n1)
    if [[ -z "$impl" ]]; then
      echo "sysroot: no implementation of $so under $libdir" >&2
      exit 1
    fi
    ln -sf "${impl#"$libdir"/}" "$libdir/$so"
  fi
done

n=0
for so in "$libdir"/libopencv_*.so.$cv; do
  base=$(basename "$so" ".$cv")
  ln -sf "../root/usr/lib/$triple/$(basename "$so")" "$dest/links/$base"   # relative: the folder may move
  n=$((n + 1))
done
if [[ $n -eq 0 ]]; then
  echo "sysroot: no libopencv_*.so.$cv found under $libdir" >&2
  exit 1
fi
# Every library the linked OpenCV modules need, transitively, must be in the root: otherwise the
# link fails late with undefined references (or the binary fails to start under qemu).
declare -A seen=()
queue=()
for m in core imgproc calib3d features2d flann; do queue+=("libopencv_$m.so.$cv"); done
missing=()
while [[ ${#queue[@]} -gt 0 ]]; do
  lib=${queue[0]}; queue=("${queue[@]:1}")
  [[ -n "${seen[$lib]:-}" ]] && continue
  seen[$lib]=1
  file=""
  for d in "$libdir" "$dest/root/lib/$triple" "$dest/root/usr/lib" "$dest/root/lib"; do
    [[ -e "$d/$lib" ]] && { file="$d/$lib"; break; }
  done
  if [[ -z "$file" ]]; then
    missing+=("$lib")
    continue
  fi
  while read -r dep; do queue+=("$dep"); done < <(readelf -d "$file" | sed -n 's/.*Shared library: \[\(.*\)\]/\1/p')
done
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "sysroot: libraries needed but not in the sysroot: ${missing[*]} (add their packages to pkgs)" >&2
  exit 1
fi
echo "sysroot: ${#seen[@]} libraries needed by the linked OpenCV modules, all present"

rm -rf "$state/archives" "$state/cache"   # the unpacked root is what we keep (~100 MB less)
touch "$dest/.complete"
echo "sysroot: $arch ready in $(( $(date +%s) - t0 )) s, $n OpenCV libraries, $(du -sh "$dest/root" | cut -f1)"
