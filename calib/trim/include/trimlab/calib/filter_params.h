// FILTER.json: the orientation filter's parameters by name, each with its unit
// (docs/filters.md, "Parameters"):
//
//   {"format": "trimlab-filter", "version": 1,
//    "params": {"gyro_noise_density": {"value": 0.002, "unit": "rad/s/sqrt(Hz)"},
//               "accel_noise": 0.3, ...}}
//
// A parameter is either an object {"value", "unit"} whose unit must be the listed one (or, for
// angles, the same with "deg" in place of "rad") or a bare number in the listed unit. Parameters
// not in the file keep their defaults; an unknown name is an error, so a typo never passes.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trimlab/datasets/status.h"
#include "trimlab/estimators/orientation_filter.h"

namespace trimlab::calib {

inline constexpr const char* kFilterFormat = "trimlab-filter";
inline constexpr int kFilterVersion = 1;

struct FilterParamInfo {
  const char* name;
  const char* unit;  // canonical (SI, radians)
  double OrientationFilterParams<double>::*member;
  const OrientationFilterParamSpec* spec;  // the row of the parameter table (range, default, ...)
};
// Every parameter with its unit, in blob id order (the rows of the parameter table,
// estimators/orientation_filter_params.h).
const std::vector<FilterParamInfo>& FilterParamTable();

// The range check FILTER.json and the trim loader apply: InvalidInput naming `where` (for
// example "FILTER.json: params.accel_noise"), the value and the range when `value` is not finite
// or outside the parameter's range.
Status CheckFilterParamValue(const FilterParamInfo& info, double value, const std::string& where);

// The documentation tables, generated from the parameter table: docs/filters.md's "Parameters"
// (name, unit, default, range, meaning) and docs/trim-format.md's parameter ids (id, name, unit,
// range). Markdown, one row per parameter, with the header rows.
std::string FilterParamDocTable();
std::string FilterParamBlobIdDocTable();

// Reads parameters from a FILTER.json document onto `params` (which holds the starting values,
// normally the defaults). `name` stands for the file in messages.
Status FilterParamsFromJson(const nlohmann::json& j, const std::string& name,
                            OrientationFilterParams<double>* params);
nlohmann::json FilterParamsToJson(const OrientationFilterParams<double>& params);

Status LoadFilterParams(const std::string& path, OrientationFilterParams<double>* params);
Status WriteFilterParams(const std::string& path, const OrientationFilterParams<double>& params);

}  // namespace trimlab::calib
