// Convention converter: the same calibration in the conventions of other tools, and back where
// the convention carries enough information (docs/conventions.md, "Other tools' conventions").
//
//   trimlab   calibrated = matrix * (raw - offset)                                   (all sensors)
//   nxp       fBc = finvW * (fBs - fV), uT, fB field strength                        (magnetometer)
//   ardupilot mag = [[DIA,ODI..]] * COMPASS_SCALE * (raw + COMPASS_OFS), mGauss;
//             accel = (raw - INS_ACCOFFS) .* INS_ACCSCAL; gyro = raw - INS_GYROFFS    (SI)
//   px4       mag = S(SCALE, ODIAG) * (raw - CAL_MAG0_OFF), gauss;
//             accel = (raw - CAL_ACC0_OFF) .* CAL_ACC0_SCALE; gyro = raw - CAL_GYRO0_OFF
//   fusion    inertial = misalignment * ((raw - offset) .* sensitivity) in deg/s and g;
//             mag = softIronMatrix * (raw - hardIronOffset)
//   matlab    C = (D - b) * A with one sample per row (magcal), expmfs field strength
//
// What a convention cannot hold (a rotation in a symmetric matrix, misalignment in a diagonal
// scale, temperature terms, a gyroscope scale) is refused with the reason, unless `lossy` asks
// for the nearest representable calibration; the notes then say what was dropped and how much
// it can change a calibrated reading.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/status.h"

namespace trimlab::calib {

enum class Convention { kNxp, kArduPilot, kPx4, kFusion, kMatlab };

// "nxp", "ardupilot", "px4", "fusion", "matlab".
bool ParseConvention(const std::string& name, Convention* convention);
const char* ConventionName(Convention convention);
inline constexpr const char* kConventionNames = "nxp|ardupilot|px4|fusion|matlab";

struct ConvertToOptions {
  // Sensor sections to convert ("magnetometer"/"mag", "accelerometer"/"accel",
  // "gyroscope"/"gyro"); empty: every section the trim has that the convention can hold.
  std::vector<std::string> sensors;
  bool lossy = false;      // drop what the convention cannot hold instead of refusing
  double at_temp_c = NAN;  // evaluate temperature-dependent offsets at this temperature
};

struct ConvertFromOptions {
  TrimIdentity identity;   // device_id written into the trim (empty: "unidentified")
  std::string input_name;  // the file the text came from, for messages and provenance
  std::string created;     // ISO 8601 UTC time stamp; empty: now
};

// Writes the trim's sensor sections in `convention`'s own file format (a parameter file, a C
// fragment or a MATLAB script) to `text`.
Status ConvertTrimTo(const nlohmann::json& trim, const std::string& name, Convention convention,
                     const ConvertToOptions& options, std::string* text,
                     std::vector<std::string>* notes);

// Reads `text` in `convention`'s format (the formats ConvertTrimTo writes, plus the usual
// variants: ArduPilot "NAME,VALUE" or "NAME VALUE"; PX4 QGroundControl files or "param set";
// C declarations with or without struct prefixes) into a valid trim document.
Status ConvertTrimFrom(Convention convention, const std::string& text,
                       const ConvertFromOptions& options, nlohmann::json* trim,
                       std::vector<std::string>* notes);

}  // namespace trimlab::calib
