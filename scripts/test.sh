#!/usr/bin/env bash
# Installs what is missing, builds (Release) and runs the whole test suite through ctest, in random
# order with more jobs than cores (the tests own their files, so any order and -j pass). The
# accuracy programs (label "accuracy", Monte Carlo and real recordings) run with
# `ctest -L accuracy` in build/, not here.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --tests
scripts/build.sh build Release
cd build
jobs=${TRIMLAB_JOBS:-$(nproc)}
ctest --output-on-failure --schedule-random -j $((2 * jobs)) -LE accuracy
