#!/usr/bin/env bash
# sortlast set-up: installs what is missing (Debian packages, the project's Python venv),
# configures and builds, then runs one job.
#   bash bootstrap.sh run    build, then render the default scene (EXR + PNG in out/),
#                            simulate the default experiment (out/default-TIMESTAMP/) and
#                            summarise it (experiments/summary.py: gains per node count, a plot)
#   bash bootstrap.sh test   build, then run every test: CTest, pytest in the venv, then the
#                            instrumented builds (the sanitize and tsan jobs below)
#   bash bootstrap.sh sanitize   ASan + UBSan build (build-asan, clang) of the CTest suite (all but
#                            the MPI ranks and four heavy renders: ASAN_SKIPPED below),
#                            with the libFuzzer harnesses' short runs (label fuzz, 4 s each)
#   bash bootstrap.sh tsan   ThreadSanitizer build (build-tsan) of the kernel tests but [cli] and
#                            six slow single-scene checks (TSAN_SKIPPED below): the
#                            threaded node renderer, threaded loopback ranks, multi-threaded renders
#   bash bootstrap.sh build  only install and build
#   bash bootstrap.sh wheel  build, then the wheel of `pip install .` (build-wheel/) installed
#                            into a clean venv, its `sortlast` command and module checked (part
#                            of the test job; the compiler cache makes it cheap after a build)
#   bash bootstrap.sh venv   the same as build (the venv is part of every job)
# The venv (.venv, requirements.txt) gets a .pth file pointing at the build tree's Python package
# (build/python), so `.venv/bin/python -c "import sortlast"` works after any job.
# Idempotent: a second call installs nothing and rebuilds only what changed.
set -euo pipefail
cd "$(dirname "$0")"
job=${1:-run}
BUILD=${SORTLAST_BUILD:-build}
ASAN_BUILD=${SORTLAST_ASAN_BUILD:-build-asan}
TSAN_BUILD=${SORTLAST_TSAN_BUILD:-build-tsan}
VENV=${SORTLAST_VENV:-.venv}
# Absolute forms: CMake's cache and the venv's .pth file hold absolute paths.
case "$BUILD" in /*) BUILD_ABS=$BUILD ;; *) BUILD_ABS=$PWD/$BUILD ;; esac
case "$VENV" in /*) VENV_ABS=$VENV ;; *) VENV_ABS=$PWD/$VENV ;; esac

# Debian packages the build, tests and data need (see README "Dependencies").
PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  libsimgrid-dev libboost-dev libglm-dev libopenexr-dev catch2 liblzo2-dev libpng-dev
  zlib1g-dev libarchive-dev libpugixml-dev libcli11-dev nlohmann-json3-dev
  python3 python3-venv python3-dev
  invesalius-examples
  # The MPI backend (sim/mpi: `mpirun ... sortlast run --backend mpi`) and its tests.
  libopenmpi-dev openmpi-bin
  # The emulated Gigabit cluster (experiments/netns_cluster.sh): ip netns, veth, bridge, tc tbf.
  iproute2
  # The instrumented builds (ASan, UBSan, TSan, libFuzzer) and their symbolized reports.
  clang-14 libclang-rt-14-dev llvm-14
  # The compiler cache the main build fills and the wheel's build (wheel job) reuses.
  ccache
  # pj_dump, the Paje reader the tests check `sortlast run --trace`'s traces with.
  pajeng
  # DICOM series (kernel/data/io/dicom.h): GDCM decodes the compressed transfer syntaxes too.
  libgdcm-dev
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

# The venv uses Debian's python3 explicitly: a pyenv shim on PATH must not win. Requirements are
# installed again only when requirements.txt changes (its hash is kept in the venv).
setup_venv() {
  local py=/usr/bin/python3 stamp="$VENV/.requirements.sha256" want
  if [ ! -x "$VENV/bin/python" ]; then
    echo "bootstrap: creating Python venv in $VENV"
    "$py" -m venv "$VENV"
  fi
  want=$(sha256sum requirements.txt | cut -d' ' -f1)
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "bootstrap: installing requirements.txt into $VENV"
    "$VENV/bin/pip" install -q --upgrade pip
    "$VENV/bin/pip" install -q -r requirements.txt
    echo "$want" >"$stamp"
  fi
}

# The compiler launcher of the main build and of the wheel's: ccache with its cache in the main
# build dir and paths relative to the tree (CCACHE_BASEDIR), so that the wheel's build dir, a
# sibling at the same depth, hits the objects the main build compiled.
compiler_launcher() {
  echo "/usr/bin/env;CCACHE_DIR=$BUILD_ABS/ccache;CCACHE_BASEDIR=$PWD;CCACHE_NOHASHDIR=1;ccache"
}

# Configures when there is no build yet, or when the build was configured with another Python
# than the venv's (e.g. before the venv existed): the Python module is built only for an
# interpreter that has pybind11.
build() {
  local venv_python="$VENV_ABS/bin/python" configure=0
  [ -f "$BUILD/build.ninja" ] || configure=1
  if [ -x "$venv_python" ] &&
    ! grep -qx "Python_EXECUTABLE:[A-Z]*=$venv_python" "$BUILD/CMakeCache.txt" 2>/dev/null; then
    configure=1
  fi
  grep -qx "SORTLAST_TEST_OPT:STRING=-O1" "$BUILD/CMakeCache.txt" 2>/dev/null || configure=1
  if [ "$configure" = 1 ]; then
    local python_arg=()
    [ -x "$venv_python" ] && python_arg=(-DPython_EXECUTABLE="$venv_python")
    # The build is for this machine: -march=native (SORTLAST_NATIVE) is part of the kernel's speed.
    # The tests' own sources at -O1 (SORTLAST_TEST_OPT): no timing depends on them, and -O3
    # takes half as long again to compile them.
    cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSORTLAST_NATIVE=ON \
      -DSORTLAST_TEST_OPT=-O1 \
      "-DCMAKE_C_COMPILER_LAUNCHER=$(compiler_launcher)" \
      "-DCMAKE_CXX_COMPILER_LAUNCHER=$(compiler_launcher)" "${python_arg[@]}"
  fi
  cmake --build "$BUILD" -j "$(nproc)"
}

# An instrumented build dir (cmake/sanitizers.cmake) with clang and line tables, for the host CPU
# like the main build (the AVX-512 paths run too); no Python module. The kernel at -O1 (every
# render runs its loops); the tests, the simulator and the command line at -O0
# (SORTLAST_TEST_OPT, SORTLAST_HOST_OPT), which halves their compile time, the larger part of
# the job. Extra CMake arguments select the sanitizers; the targets are given by name.
build_instrumented() {
  local dir=$1 targets=$2
  shift 2
  if [ ! -f "$dir/build.ninja" ] ||
    ! grep -qx "SORTLAST_HOST_OPT:STRING=-O0" "$dir/CMakeCache.txt" 2>/dev/null; then
    cmake -S . -B "$dir" -G Ninja -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
      -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -gline-tables-only" \
      -DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -DSORTLAST_TEST_OPT=-O0 -DSORTLAST_HOST_OPT=-O0 \
      -DSORTLAST_NATIVE=ON -DSORTLAST_PYTHON=OFF "$@"
  fi
  # shellcheck disable=SC2086 # the target list splits on spaces
  cmake --build "$dir" -j "$(nproc)" --target $targets
}

# ASan + UBSan over every CTest test, the fuzzers' short runs included (SORTLAST_FUZZ implies
# address,undefined and adds coverage). The runtimes' options are compiled in
# (tests/sanitizers/sanitizer_defaults.cpp); the symbolizer names lines.
# Not under ASan (CI time: they are the slowest there and run in the plain CTest job): the MPI
# ranks (label mpi; mpirun of instrumented ranks), and four heavy renders whose code the smaller
# render and simulator tests run under ASan too.
ASAN_SKIPPED="shipped platforms are calibrated|occlusion saves segments on a dense scene"
ASAN_SKIPPED+="|the scalar marcher renders the head CT|the Debian head CT renders"
# and the two journal tests that kill and resume whole runs (the CLI tests run the runner under
# ASan too).
ASAN_SKIPPED+="|a run killed after some configurations resumes|a resumed run with --timeline"
# and the 4096-node platforms' reproduction (10 s under ASan; the smaller shipped platforms run
# the same generator and comparison there).
ASAN_SKIPPED+="|the scaling study's 4096-node files reproduced"
# and two slow checks of geometry and image sizes (19 s and 13 s under ASan) whose code the
# other renders there run too.
ASAN_SKIPPED+="|node visibility order is front to back along every ray"
ASAN_SKIPPED+="|hard case: images of 1x1 and 1023x767 pixels"
# and four CLI runs of whole sweeps (60 s together under ASan) whose runner, merge, timeline and
# transport code the other CLI tests run under ASan too.
ASAN_SKIPPED+="|run with streamed bricks gives the resident run's rows and images"
ASAN_SKIPPED+="|merge refuses shards that do not make one finished sweep"
ASAN_SKIPPED+="|run --timeline writes one timeline per configuration"
ASAN_SKIPPED+="|the 8-bit transport costs image error that grows with the node count"
# and the 256^3 streamed-against-resident render (its 64^3 twin runs there).
ASAN_SKIPPED+="|streamed bricks render the resident image and counters at 256"
sanitize_tests() {
  # Without the MPI backend: its ranks do not run here (label mpi), so neither it nor its test
  # executable is compiled.
  build_instrumented "$ASAN_BUILD" all -DSORTLAST_FUZZ=ON -DSORTLAST_FUZZ_SECONDS=4 \
    -DSORTLAST_MPI=OFF
  ASAN_SYMBOLIZER_PATH=/usr/bin/llvm-symbolizer-14 \
    ctest --test-dir "$ASAN_BUILD" --output-on-failure -j "$(nproc)" -LE mpi -E "$ASAN_SKIPPED"
}

# ThreadSanitizer over the kernel's test executable: every render there runs on several
# threads, the node renderer's job and the threaded loopback ranks included. Not the [cli] tests
# (they start the executable, which would need the simulator built too; ASan covers them), and
# not the simulator: SimGrid switches actor stacks by hand, which TSan cannot follow.
# Not either (CI time: together half of the job's run): six slow single-scene checks whose
# threaded code (brick building, table building, the node renderer) the other renders run too,
# or that run no thread at all (the visibility order).
TSAN_SKIPPED=(
  "the scalar marcher renders the head CT and a supernova on every host"
  "the Debian head CT renders: neither empty nor saturated"
  "node visibility order is front to back along every ray"
  "table invariants hold over whole tables"
  "hard case: images of 1x1 and 1023x767 pixels"
  "steps from 1/64 voxel up to the ghost layer's limit: finite and seam-free"
  "streamed bricks render the resident image and counters at 256^3"
)
thread_tests() {
  # One source per object here (SORTLAST_UNITY=OFF): this build compiles every kernel and
  # kernel-test source alone, so that one relying on another's includes fails.
  build_instrumented "$TSAN_BUILD" sortlast_tests -DSORTLAST_SANITIZE=thread -DSORTLAST_MPI=OFF \
    -DSORTLAST_UNITY=OFF
  local exe="$TSAN_BUILD/tests/sortlast_tests" spec="~[cli]" name shard status=0
  for name in "${TSAN_SKIPPED[@]}"; do spec+=" ~\"$name\""; done
  # One process per core (most of a test's time is one thread), the cases dealt out in turn,
  # each shard one test spec of names joined by ',' (Catch2's OR) with ',', '[', ']' and '\'
  # escaped; each shard's report is printed after it ends.
  local shards pids=() shard_spec
  shards=$(nproc)
  # (Catch2 exits with the number of cases a listing found, hence the `|| true`.)
  { "$exe" --list-test-names-only "$spec" || true; } | sed '/^$/d' >"$TSAN_BUILD/tsan-cases.txt"
  local cases
  cases=$(wc -l <"$TSAN_BUILD/tsan-cases.txt")
  if ((cases == 0)); then
    echo "bootstrap: $exe lists no test case for $spec" >&2
    return 1
  fi
  ((shards <= cases)) || shards=$cases
  for ((shard = 0; shard < shards; shard++)); do
    shard_spec=$(awk -v n="$shards" -v k="$shard" '(NR - 1) % n == k' \
      "$TSAN_BUILD/tsan-cases.txt" | sed 's/[],[\\]/\\&/g' | paste -sd, -)
    TSAN_SYMBOLIZER_PATH=/usr/bin/llvm-symbolizer-14 "$exe" "$shard_spec" \
      >"$TSAN_BUILD/tsan-$shard.log" 2>&1 &
    pids+=($!)
  done
  for ((shard = 0; shard < shards; shard++)); do
    wait "${pids[$shard]}" || status=1
    cat "$TSAN_BUILD/tsan-$shard.log"
  done
  return "$status"
}

# Makes the build tree's package importable in the venv (rewritten only when it changes).
link_python_package() {
  [ -x "$VENV/bin/python" ] || return 0
  local site pth
  site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  pth="$site/sortlast-build.pth"
  if [ "$(cat "$pth" 2>/dev/null)" != "$BUILD_ABS/python" ]; then
    echo "$BUILD_ABS/python" >"$pth"
  fi
}

# `pip install .` as a user would, checked in a clean venv: the wheel is built by the project's
# venv (scikit-build-core, no build isolation: the same Python and pybind11 as the main build)
# in build-wheel/ (beside the main build: the same relative paths) with the main build's flags
# and compiler cache, so only what differs (one source, the links, the install) costs time; then
# a new venv (build-wheel/venv) installs it and runs its `sortlast`.
# The compilers are the main build's too: the Python build would pick sysconfig's
# x86_64-linux-gnu-g++, the same compiler under another name, which the cache does not match.
wheel_test() {
  local wheel_dir=${BUILD_ABS}-wheel venv=${BUILD_ABS}-wheel/venv cc cxx
  cc=$(sed -n 's/^CMAKE_C_COMPILER:FILEPATH=//p' "$BUILD/CMakeCache.txt")
  cxx=$(sed -n 's/^CMAKE_CXX_COMPILER:FILEPATH=//p' "$BUILD/CMakeCache.txt")
  rm -rf "$wheel_dir/dist" "$venv"
  # The launcher goes in through CMake's environment variables: a -C cmake.define value holding
  # the launcher's ';' list reached no cache entry. PYTHONCOERCECLOCALE=0: without a locale in
  # the environment (a bare CI machine) pip's Python would set LC_CTYPE=C.UTF-8 for the
  # compilers it starts (PEP 538), and ccache hashes LC_CTYPE: every object would miss the
  # main build's.
  CCACHE_DIR="$BUILD_ABS/ccache" ccache --zero-stats >/dev/null
  PYTHONCOERCECLOCALE=0 CCACHE_DIR="$BUILD_ABS/ccache" CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1 \
    CMAKE_C_COMPILER_LAUNCHER=ccache CMAKE_CXX_COMPILER_LAUNCHER=ccache \
    timed "the wheel's build" "$VENV/bin/pip" wheel . -q --no-deps --no-build-isolation -w "$wheel_dir/dist" \
    -C build-dir="$wheel_dir" -C cmake.define.SORTLAST_NATIVE=ON \
    -C cmake.define.SORTLAST_WERROR=ON -C "cmake.define.CMAKE_C_COMPILER=$cc" \
    -C "cmake.define.CMAKE_CXX_COMPILER=$cxx"
  # What the cache gave the wheel (CI's log shows it; the whole job is cheap only with hits).
  CCACHE_DIR="$BUILD_ABS/ccache" ccache --show-stats | grep -E 'Hits|Misses|calls' || true
  /usr/bin/python3 -m venv "$venv"
  timed "the wheel's install" "$venv/bin/pip" install -q "$wheel_dir"/dist/sortlast-*.whl
  SORTLAST_WHEEL_VENV="$venv" "$VENV/bin/python" -m pytest -q -p no:cacheprovider tests/wheel
}

# A results directory that no earlier run used: out/NAME-TIMESTAMP (a suffix if taken).
fresh_out_dir() {
  local dir
  dir="out/$1-$(date +%Y%m%d-%H%M%S)"
  local candidate=$dir n=1
  while [ -e "$candidate" ]; do
    candidate="$dir-$n"
    n=$((n + 1))
  done
  echo "$candidate"
}

# Runs a step and prints its wall time: CI's log then says where the time budget goes.
timed() {
  local label=$1 start=$SECONDS
  shift
  "$@"
  echo "bootstrap: $label took $((SECONDS - start)) s"
}

timed "installing packages" install_packages
# The instrumented jobs need neither the venv nor the main build.
case "$job" in
  sanitize) timed "the ASan job" sanitize_tests; exit 0 ;;
  tsan) timed "the TSan job" thread_tests; exit 0 ;;
esac
# The Python side (module, tests, tools in experiments/) needs the venv: every other job sets it up.
timed "the venv" setup_venv
timed "the build" build
link_python_package
case "$job" in
  build|venv) ;;
  wheel) wheel_test ;;
  run)
    SECONDS=0
    "$BUILD/sortlast" render experiments/scenes/default.xml --out-exr out/default.exr \
      --out-png out/default.png
    echo "bootstrap: default scene rendered in ${SECONDS}s: out/default.exr, out/default.png"
    SECONDS=0
    results=$(fresh_out_dir default)
    "$BUILD/sortlast" run experiments/default.xml --out "$results" --jobs "$(nproc)"
    echo "bootstrap: default experiment simulated in ${SECONDS}s; results in $results/"
    # One screen: speedup, occlusion's and compression's gain per node count, and the plot.
    "$VENV/bin/python" -m experiments.summary "$results"
    ;;
  test)
    timed CTest ctest --test-dir "$BUILD" --output-on-failure -j "$(nproc)"
    if [ ! -f "$BUILD/python/sortlast/__init__.py" ]; then
      echo "bootstrap: the Python module was not built (see the CMake output)" >&2
      exit 1
    fi
    # Two workers, a file at a time on one worker (its module fixtures run once); then the tests
    # that time a link, alone.
    SORTLAST_BUILD="$BUILD_ABS" timed pytest \
      "$VENV/bin/python" -m pytest -q -p no:cacheprovider -n "$(nproc)" --dist loadfile \
      -m "not alone" tests/python
    SORTLAST_BUILD="$BUILD_ABS" timed "pytest (alone)" \
      "$VENV/bin/python" -m pytest -q -p no:cacheprovider -m alone tests/python
    timed "the wheel job" wheel_test
    timed "the ASan job" sanitize_tests
    timed "the TSan job" thread_tests
    echo "bootstrap: the test job took $SECONDS s in all"
    ;;
  *) echo "usage: bash bootstrap.sh [run|test|build|venv|wheel|sanitize|tsan]" >&2; exit 2 ;;
esac
