#!/usr/bin/env bash
# Installs trimlab's build and test dependencies from Debian packages.
# Idempotent: packages already present are skipped; apt-get runs only when something is missing.
# Usage: scripts/install-deps.sh [--tests | --all]
#   (none)   what the build and the demo need
#   --tests  also the compilers the test suite runs on exported C headers (C99, Cortex-M)
#   --all    also qemu, fuzzing, sanitizer and browser tools for the firmware, fuzz and report checks
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libceres-dev libsuitesparse-dev libgflags-dev libgoogle-glog-dev
  libgtest-dev libgmock-dev libbenchmark-dev nlohmann-json3-dev libhdf5-dev
)
if [[ "${1:-}" == "--tests" || "${1:-}" == "--all" ]]; then
  packages+=(gcc-arm-none-eabi libnewlib-arm-none-eabi)
fi
if [[ "${1:-}" == "--all" ]]; then
  packages+=(valgrind libstdc++-arm-none-eabi-newlib qemu-system-arm clang-14 libclang-rt-14-dev
             chromium)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

sudo=""
if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
# Refresh the package lists when they are missing or older than a day.
if [[ -z "$(find /var/lib/apt/lists -maxdepth 1 -name '*Packages*' -mtime -1 2>/dev/null | head -1)" ]]; then
  $sudo apt-get update -q
fi
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
