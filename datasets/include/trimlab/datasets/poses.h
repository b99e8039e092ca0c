// POSES.csv: static poses with known directions, read by `trimlab align --poses` and
// `trimlab imu --fixture` (docs/conventions.md, "POSES.csv").
//
//   start,end,ux,uy,uz[,mx,my,mz]
//
// One row per pose, in time order: the interval [start, end] (s, on the capture's time axis) in
// which the sensor is held still, the direction the accelerometer reads at rest ("up") in the
// reference (product or fixture) frame, and optionally the magnetic field direction in that frame
// (0,0,0: none for that pose). Lengths do not matter. The strict capture CSV reader reads it (one
// header row, `#` comment and blank lines allowed); every error names "<file>:<line>".
// The old imu form without start,end (ux,uy,uz only) is still read when the caller allows it,
// with a deprecation note; it goes in the next release.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "trimlab/datasets/status.h"

namespace trimlab::datasets {

struct Pose {
  int line = 0;               // line in the file (1-based), for messages
  bool has_interval = true;  // false only for the old form without start,end
  double start_s = 0, end_s = 0;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // unit
  bool has_field = false;
  Eigen::Vector3d field = Eigen::Vector3d::Zero();  // unit, when has_field
};

struct PosesReadOptions {
  // Accept the old form without start,end (imu --fixture, for one release): a note is added.
  bool allow_without_interval = false;
};

// Parses POSES.csv text read from `name`. Errors (kInvalidInput, "<name>:<line>: ..."): an
// unknown column, only some of start,end or of mx,my,mz, start >= end, a zero or non-finite up
// direction, a field direction parallel to up (within 1 deg), no rows. `notes` (optional) gets the
// deprecation note of the old form.
Status ParsePosesCsv(const std::string& text, const std::string& name, std::vector<Pose>* poses,
                     const PosesReadOptions& options = {},
                     std::vector<std::string>* notes = nullptr);
Status ReadPosesCsv(const std::string& path, std::vector<Pose>* poses,
                    const PosesReadOptions& options = {},
                    std::vector<std::string>* notes = nullptr);

}  // namespace trimlab::datasets
