#!/usr/bin/env bash
# sortlast set-up: installs what is missing (Debian packages, the project's Python venv),
# configures and builds, then runs one job.
#   bash bootstrap.sh run    build, then render the default scene (EXR + PNG in out/)
#   bash bootstrap.sh test   build, then run every test (CTest, pytest)
#   bash bootstrap.sh build  only install and build
#   bash bootstrap.sh venv   also create the Python venv (.venv) with requirements.txt
# Idempotent: a second call installs nothing and rebuilds only what changed.
set -euo pipefail
cd "$(dirname "$0")"
job=${1:-run}
BUILD=${SORTLAST_BUILD:-build}
VENV=${SORTLAST_VENV:-.venv}

# Debian packages the build, tests and data need (see README "Dependencies").
PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  libsimgrid-dev libboost-dev libglm-dev libopenexr-dev catch2 liblzo2-dev libpng-dev
  zlib1g-dev libarchive-dev libpugixml-dev libcli11-dev nlohmann-json3-dev
  python3 python3-venv python3-dev
  invesalius-examples
)

missing_packages() {
  local p
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || echo "$p"
  done
}

install_packages() {
  local missing
  missing=$(missing_packages)
  [ -z "$missing" ] && return 0
  echo "bootstrap: installing Debian packages:" $missing
  if [ "$(id -u)" -ne 0 ]; then
    echo "bootstrap: missing packages need root (apt-get install $missing)" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  # shellcheck disable=SC2086
  apt-get install -y -qq --no-install-recommends $missing >/dev/null
}

# The venv uses Debian's python3 explicitly: a pyenv shim on PATH must not win.
setup_venv() {
  local py=/usr/bin/python3
  if [ ! -x "$VENV/bin/python" ]; then
    echo "bootstrap: creating Python venv in $VENV"
    "$py" -m venv "$VENV"
  fi
  if ! "$VENV/bin/python" -c 'import numpy, pytest, pybind11' 2>/dev/null; then
    "$VENV/bin/pip" install -q --upgrade pip
    "$VENV/bin/pip" install -q -r requirements.txt
  fi
}

build() {
  local python_arg=()
  [ -x "$VENV/bin/python" ] && python_arg=(-DPython_EXECUTABLE="$PWD/$VENV/bin/python")
  if [ ! -f "$BUILD/build.ninja" ]; then
    # The build is for this machine: -march=native (SORTLAST_NATIVE) is part of the kernel's speed.
    cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSORTLAST_NATIVE=ON \
      "${python_arg[@]}"
  fi
  cmake --build "$BUILD" -j "$(nproc)"
}

install_packages
# Python is needed only by the Python tests and tools; a machine without them builds without PyPI.
if [ -d tests/python ] || [ "$job" = venv ]; then setup_venv; fi
build
case "$job" in
  build|venv) ;;
  run)
    SECONDS=0
    "$BUILD/sortlast" render experiments/scenes/default.xml --out-exr out/default.exr \
      --out-png out/default.png
    echo "bootstrap: default job finished in ${SECONDS}s; images in out/"
    ;;
  test)
    ctest --test-dir "$BUILD" --output-on-failure -j "$(nproc)"
    if [ -d tests/python ]; then
      PYTHONPATH="$PWD/$BUILD/python" "$VENV/bin/python" -m pytest -q tests/python
    fi
    ;;
  *) echo "usage: bash bootstrap.sh [run|test|build]" >&2; exit 2 ;;
esac
