#!/usr/bin/env bash
# Installs every Debian package pprnet needs (idempotent: quick when present),
# then configures and builds the project in Release.
#
#   scripts/setup.sh            install + build into ./build
#   PPRNET_SKIP_INSTALL=1 ...   build only
#   PPRNET_BUILD_DIR=dir ...    another build folder
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake pkg-config git python3
  libtorch-dev libopenblas0-openmp libgloo-dev
  libgoogle-perftools-dev
  libeigen3-dev
  libbullet-dev libbullet-extras-dev
  libembree-dev
  libassimp-dev
  libpng-dev zlib1g-dev
  libcli11-dev nlohmann-json3-dev libspdlog-dev libfmt-dev
  libnanoflann-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcpp-httplib-dev
  libopencv-dev libopencv-contrib-dev
)

if [ "${PPRNET_SKIP_INSTALL:-0}" != "1" ]; then
  missing=()
  for p in "${PACKAGES[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [ "$status" = "install ok installed" ] || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" = "0" ] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -q
    $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
  else
    echo "setup: all ${#PACKAGES[@]} packages present"
  fi
fi

BUILD_DIR=${PPRNET_BUILD_DIR:-build}
JOBS=${PPRNET_JOBS:-$(nproc)}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$JOBS"
echo "setup: built into $BUILD_DIR (binary: $BUILD_DIR/pprnet)"
