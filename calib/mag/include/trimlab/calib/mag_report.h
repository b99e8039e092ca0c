// The magnetometer calibration report, built with the one report module (trimlab/calib/report.h).
#pragma once

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/report.h"
#include "trimlab/datasets/capture.h"

namespace trimlab::calib {

// Raw and calibrated samples in three projections with the fitted ellipse (the outline of the
// fitted ellipsoid) and the circle of radius B, the residual histogram with the Gaussian the noise
// estimate predicts, the coverage map of calibrated directions, and the numbers: model and
// candidates, trim with 1-sigma values, fit error, coverage, predicted direction and heading error,
// alignment, notes, warnings and failed quality checks.
Report BuildMagReport(const Capture& capture, const MagResult& result);

}  // namespace trimlab::calib
