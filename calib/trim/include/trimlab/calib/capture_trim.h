// Applying a trim file to a capture: the workbench side of estimators/trim.h, used by the jobs
// that need calibrated samples (align, ecompass, virtual-gyro).
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/trim.h"

namespace trimlab::calib {

// Reads a trim file with every loader check (LoadTrimFile) and returns its sensor sections.
Status LoadTrimBundle(const std::string& path, TrimBundle<double>* bundle);

// Replaces the ax ay az / gx gy gz / mx my mz columns by calibrated = matrix * (raw - offset(temp))
// for every sensor trim present in `bundle` (SensorTrim::Apply, the runtime code itself). A trim
// with temperature terms needs a `temp` column (kInvalidInput naming `trim_name` otherwise).
// Calibrated columns get the SI units (m/s^2, rad/s, uT). `notes` (optional) receives one line per
// sensor calibrated and per trim section the capture has no columns for.
Status ApplyTrimToCapture(const TrimBundle<double>& bundle, const std::string& trim_name,
                          Capture* capture, std::vector<std::string>* notes = nullptr);

}  // namespace trimlab::calib
