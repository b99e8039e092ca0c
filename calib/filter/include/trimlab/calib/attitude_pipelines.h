// Per-sample attitude pipelines (pipeline.h) over a capture, the runtime estimators of
// estimators/ecompass.h and estimators/virtual_gyro.h: `trimlab ecompass` and `trimlab
// virtual-gyro` parse flags into the options, call these and write the CSV text.
#pragma once

#include <string>

#include "trimlab/calib/pipeline.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"

namespace trimlab::calib {

struct EcompassResult : PipelineResult {
  // t (when the capture has it), heading_<order>_deg, pitch_<order>_deg, roll_<order>_deg,
  // dip_deg, valid (1, or 0 where the heading is undefined and written 0).
  Capture angles;
  size_t invalid_samples = 0;
};

// Needs ax ay az and mx my mz; kInvalidInput naming `capture.source` otherwise.
Status RunEcompass(const Capture& capture, EcompassResult* result);
// The CSV: comment lines on the angles (`source` names the capture), then result.angles.
std::string EcompassCsvText(const EcompassResult& result, const std::string& source);

struct VirtualGyroOptions {
  double rate_cutoff_hz = 5.0;  // first-order low-pass of the rate; 0: none
  bool small_angle = false;     // vee((dR - dR^T) / 2) / dt instead of the exact log map
};

struct VirtualGyroResult : PipelineResult {
  Capture rates;                 // t, wx wy wz (rad/s, sensor frame); row t ends the difference
  size_t skipped_samples = 0;    // samples without an attitude (accelerometer, field parallel)
};

// kInvalidInput for a negative or non-finite cutoff (RunVirtualGyro checks it too).
Status CheckVirtualGyroOptions(const VirtualGyroOptions& options);
// Needs t, ax ay az, mx my mz and two samples with an attitude; a negative or non-finite cutoff
// is kInvalidInput. A note in result->notes when the cutoff is at or above Nyquist.
Status RunVirtualGyro(const Capture& capture, const VirtualGyroOptions& options,
                      VirtualGyroResult* result);
std::string VirtualGyroCsvText(const VirtualGyroResult& result, const VirtualGyroOptions& options,
                               const std::string& source);

}  // namespace trimlab::calib
