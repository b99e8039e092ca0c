// The fuse pipeline (pipeline.h): the runtime orientation filter of
// estimators/orientation_filter.h run over a capture, one update per sample with dt from the t
// column, or with `offline` the forward-backward smoother of orientation_smoother.h over the
// whole log; plus the barometric altitude when the capture has p. `trimlab fuse` parses flags
// into FuseOptions, calls RunFuse and writes FuseCsvText(result).
#pragma once

#include <string>

#include "trimlab/calib/pipeline.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/euler.h"
#include "trimlab/estimators/orientation_filter.h"

namespace trimlab::calib {

struct FuseOptions {
  bool marg = true;      // use the magnetometer (9-axis); false: gyroscope + accelerometer
  bool offline = false;  // forward-backward smoothing over the whole log
  bool euler = true;     // add Euler angle columns in `euler_order`
  EulerOrder euler_order = EulerOrder::kZYX;
  OrientationFilterParams<double> params;
};

struct FuseResult : PipelineResult {
  // t, qw qx qy qz (sensor to ENU earth), gyro_bias_x/y/z (rad/s), flags, euler1/2/3_<order>_deg
  // (with options.euler), altitude_m (when the capture has p).
  Capture orientation;
  size_t invalid_samples = 0;       // flags with kOrientationInvalidInput
  size_t mag_rejected_samples = 0;  // flags with kOrientationMagRejected
};

// The capture needs t, ax ay az, gx gy gz (and mx my mz with options.marg) and at least two
// samples; kInvalidInput naming `capture.source` otherwise. No quality checks: Ok when it ran.
Status RunFuse(const Capture& capture, const FuseOptions& options, FuseResult* result);

// The CSV the tool writes: comment lines describing the columns (`source` names the capture),
// then result.orientation.
std::string FuseCsvText(const FuseResult& result, const FuseOptions& options,
                        const std::string& source);

}  // namespace trimlab::calib
