#!/usr/bin/env bash
# Checks pprnet as a library a user installs: `cmake --install` into a
# temporary prefix, then examples/detect_parts is built against it twice —
# with CMake (find_package(pprnet)) and with pkg-config (pprnet.pc) — and
# both builds detect the parts in a freshly generated bin (the installed
# `pprnet generate`, the installed washer model, the empty-bin crop). Fails
# unless both print the same detections, at least one.
#
#   scripts/check_install.sh                 uses ./build (scripts/setup.sh)
#   PPRNET_BUILD_DIR=dir scripts/check_install.sh
#   PPRNET_KEEP=1 ...                        keep the temporary folder
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BUILD=${PPRNET_BUILD_DIR:-build}
JOBS=${PPRNET_JOBS:-2}
[ -f "$BUILD/CMakeCache.txt" ] || { echo "check_install: no build in $BUILD; run scripts/setup.sh" >&2; exit 1; }

WORK=$(mktemp -d "${TMPDIR:-/tmp}/pprnet-check-install.XXXXXX")
if [ "${PPRNET_KEEP:-0}" = "1" ]; then
  echo "check_install: keeping $WORK"
else
  trap 'rm -rf "$WORK"' EXIT
fi
PREFIX=$WORK/prefix
step() { echo "check_install: $*"; }

step "installing $BUILD into $PREFIX"
cmake --install "$BUILD" --prefix "$PREFIX" > "$WORK/install.log"
for f in bin/pprnet include/pprnet/infer/detector.h share/pprnet/models/washer/model.ckpt; do
  [ -e "$PREFIX/$f" ] || { echo "check_install: $PREFIX/$f was not installed" >&2; exit 1; }
done
CONFIG=$(find "$PREFIX" -name pprnetConfig.cmake | head -1)
PC=$(find "$PREFIX" -name pprnet.pc | head -1)
[ -n "$CONFIG" ] && [ -n "$PC" ] || { echo "check_install: no pprnetConfig.cmake / pprnet.pc" >&2; exit 1; }
LIBDIR=$(dirname "$(dirname "$PC")")

step "building examples/detect_parts with find_package(pprnet)"
cmake -S examples/detect_parts -B "$WORK/example" -DCMAKE_PREFIX_PATH="$PREFIX" \
  -DCMAKE_BUILD_TYPE=Release > "$WORK/example-configure.log" ||
  { cat "$WORK/example-configure.log"; exit 1; }
cmake --build "$WORK/example" -j "$JOBS" > "$WORK/example-build.log" ||
  { cat "$WORK/example-build.log"; exit 1; }

step "building examples/detect_parts with pkg-config (pprnet.pc)"
export PKG_CONFIG_PATH="$(dirname "$PC")${PKG_CONFIG_PATH:+:$PKG_CONFIG_PATH}"
pkg-config --exists --print-errors pprnet
# shellcheck disable=SC2046
${CXX:-c++} -std=c++17 -O2 examples/detect_parts/main.cpp -o "$WORK/detect_parts_pc" \
  $(pkg-config --cflags --libs pprnet) -Wl,-rpath,"$LIBDIR"

step "generating a bin of washers with the installed CLI"
"$PREFIX/bin/pprnet" generate --part washer --pile bulk --out "$WORK/scenes" --scenes 8 \
  --max-instances 40 --seed 11 --threads 1 --force > "$WORK/generate.log" ||
  { cat "$WORK/generate.log"; exit 1; }
scene=$(ls "$WORK/scenes/depth" | sort | tail -1)
scene=${scene%.PNG}
cycle=${scene%_*}
ARGS=("$PREFIX/share/pprnet/models/washer/model.ckpt" "$WORK/scenes/depth/$scene.PNG"
      "$WORK/scenes/camera_params.txt" "$WORK/scenes/empty/$cycle.PNG")

step "detecting the parts of $scene"
"$WORK/example/detect_parts" "${ARGS[@]}" | tee "$WORK/cmake.out"
"$WORK/detect_parts_pc" "${ARGS[@]}" > "$WORK/pc.out"
n=$(grep -c '^detection ' "$WORK/cmake.out" || true)
[ "$n" -ge 1 ] || { echo "check_install: FAILED, no detection printed" >&2; exit 1; }
if ! diff <(grep '^detection ' "$WORK/cmake.out") <(grep '^detection ' "$WORK/pc.out") > /dev/null; then
  echo "check_install: FAILED, the pkg-config build printed other detections:" >&2
  cat "$WORK/pc.out" >&2
  exit 1
fi
truth=$(grep -o "\"segmentation_id\"" "$WORK/scenes/gt/$scene.json" | wc -l)
step "OK: $n detections ($truth parts in the bin), the same from the CMake and the pkg-config build"
