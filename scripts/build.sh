#!/usr/bin/env bash
# Configures and builds trimlab: scripts/build.sh [BUILD_DIR] [BUILD_TYPE] [extra cmake args...]
# Release, Ninja, ccache, warnings as errors. Used by demo.sh, test.sh and .ci/run.
# TRIMLAB_TARGETS="a b" builds only those targets (the demo builds just the CLI); default: all.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-build}
type=${2:-Release}
shift $(( $# > 2 ? 2 : $# ))
jobs=${TRIMLAB_JOBS:-$(nproc)}
# Paths inside the checkout reach ccache relative to it, so another clone of the same sources
# (CI's fresh one) hits the same cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$(pwd)}"
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE="$type" -DCMAKE_CXX_COMPILER_LAUNCHER=ccache \
      -DTRIMLAB_WERROR=ON "$@" > "$dir.configure.log" 2>&1 || { cat "$dir.configure.log"; exit 1; }
targets=()
for t in ${TRIMLAB_TARGETS:-}; do targets+=(--target "$t"); done
cmake --build "$dir" -j "$jobs" "${targets[@]}"
