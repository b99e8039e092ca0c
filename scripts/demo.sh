#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job on the bundled sample captures:
# raw captures in, one trim file (magnetometer + accelerometer + gyroscope), HTML reports, and the
# firmware exports out, all in ./demo-out.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
# Only the CLI: the tests and benchmarks are built by scripts/test.sh.
TRIMLAB_TARGETS=trimlab scripts/build.sh build Release
out=demo-out
mkdir -p "$out"
rm -f "$out/trim.json"
t=build/bin/trimlab
samples=datasets/samples

echo
echo "== 1. magnetometer: hard/soft-iron fit of a hand tumble ($samples/mag_tumble.csv)"
$t mag --input "$samples/mag_tumble.csv" --output "$out/trim.json" --report "$out/mag_report.html" \
  --device-id demo-board-01 --serial DEMO0001

echo
echo "== 2. accelerometer + gyroscope: multi-position calibration from raw counts ($samples/imu_poses.csv)"
$t imu --input "$samples/imu_poses.csv" --output "$out/trim.json" --report "$out/imu_report.html" \
  --device-id demo-board-01 --serial DEMO0001

echo
echo "== 3. firmware exports: C header and CRC-checked blob, then the blob checked against the trim"
$t export --trim "$out/trim.json" --format c-header --output "$out/trim.h"
$t export --trim "$out/trim.json" --format blob --output "$out/trim.bin"
$t verify --blob "$out/trim.bin" --trim "$out/trim.json"

echo
echo "demo outputs in $out/: trim.json, trim.h, trim.bin, mag_report.html, imu_report.html"
