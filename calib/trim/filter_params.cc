#include "trimlab/calib/filter_params.h"

#include <cmath>

#include "trimlab/datasets/atomic_file.h"

#include "json_text.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;
using P = OrientationFilterParams<double>;

constexpr double kDegToRad = 0.017453292519943295;

// "rad..." units also accept "deg..." with the value converted.
bool UnitFactor(const std::string& canonical, const std::string& given, double* factor) {
  if (given == canonical) {
    *factor = 1.0;
    return true;
  }
  if (canonical.rfind("rad", 0) == 0 && given == "deg" + canonical.substr(3)) {
    *factor = kDegToRad;
    return true;
  }
  return false;
}

}  // namespace

const std::vector<FilterParamInfo>& FilterParamTable() {
  static const std::vector<FilterParamInfo> kTable = {
      {"gyro_noise_density", "rad/s/sqrt(Hz)", &P::gyro_noise_density},
      {"gyro_rate_noise", "sqrt(s)", &P::gyro_rate_noise},
      {"gyro_bias_random_walk", "rad/s^2/sqrt(Hz)", &P::gyro_bias_random_walk},
      {"gyro_bias_sigma_init", "rad/s", &P::gyro_bias_sigma_init},
      {"gyro_bias_max", "rad/s", &P::gyro_bias_max},
      {"accel_noise", "m/s^2", &P::accel_noise},
      {"accel_filter_tau", "s", &P::accel_filter_tau},
      {"accel_gate", "m/s^2", &P::accel_gate},
      {"gravity", "m/s^2", &P::gravity},
      {"mag_noise", "uT", &P::mag_noise},
      {"declination", "rad", &P::declination},
      {"rest_gyro_threshold", "rad/s", &P::rest_gyro_threshold},
      {"rest_accel_threshold", "m/s^2", &P::rest_accel_threshold},
      {"rest_filter_tau", "s", &P::rest_filter_tau},
      {"rest_min_time", "s", &P::rest_min_time},
      {"mag_norm_threshold", "1", &P::mag_norm_threshold},
      {"mag_dip_threshold", "rad", &P::mag_dip_threshold},
      {"mag_current_tau", "s", &P::mag_current_tau},
      {"mag_ref_tau", "s", &P::mag_ref_tau},
      {"mag_new_time", "s", &P::mag_new_time},
      {"mag_new_first_time", "s", &P::mag_new_first_time},
      {"mag_new_min_gyro", "rad/s", &P::mag_new_min_gyro},
      {"mag_min_undisturbed_time", "s", &P::mag_min_undisturbed_time},
      {"mag_max_rejection_time", "s", &P::mag_max_rejection_time},
      {"mag_rejection_factor", "1", &P::mag_rejection_factor},
  };
  return kTable;
}

Status FilterParamsFromJson(const json& j, const std::string& name, P* params) {
  if (!j.is_object()) return Status::InvalidInput(name + ": expected a JSON object");
  if (!j.contains("format") || j["format"] != kFilterFormat) {
    return Status::InvalidInput(name + ": not a filter parameter file (\"format\" must be \"" +
                                kFilterFormat + "\")");
  }
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"] != kFilterVersion) {
    return Status::InvalidInput(name + ": unsupported \"version\" (this build reads version " +
                                std::to_string(kFilterVersion) + ")");
  }
  if (!j.contains("params")) return Status::Ok();
  const json& ps = j["params"];
  if (!ps.is_object()) return Status::InvalidInput(name + ": \"params\" must be an object");
  P out = *params;
  for (auto it = ps.begin(); it != ps.end(); ++it) {
    const FilterParamInfo* info = nullptr;
    for (const auto& e : FilterParamTable()) {
      if (it.key() == e.name) info = &e;
    }
    const std::string where = name + ": params." + it.key();
    if (info == nullptr) return Status::InvalidInput(where + ": unknown parameter");
    double value = 0.0, factor = 1.0;
    if (it.value().is_number()) {
      value = it.value().get<double>();
    } else if (it.value().is_object() && it.value().contains("value") &&
               it.value()["value"].is_number()) {
      value = it.value()["value"].get<double>();
      if (it.value().contains("unit")) {
        if (!it.value()["unit"].is_string() ||
            !UnitFactor(info->unit, it.value()["unit"].get<std::string>(), &factor)) {
          return Status::InvalidInput(where + ": unit must be \"" + std::string(info->unit) + "\"");
        }
      }
    } else {
      return Status::InvalidInput(where + ": expected a number or {\"value\", \"unit\"}");
    }
    value *= factor;
    if (!std::isfinite(value)) return Status::InvalidInput(where + ": not finite");
    out.*(info->member) = value;
  }
  // Values the filter divides by or takes roots of.
  const struct {
    const char* name;
    double value;
    bool positive;  // > 0, else >= 0
  } checks[] = {{"gyro_noise_density", out.gyro_noise_density, true},
                {"gyro_rate_noise", out.gyro_rate_noise, false},
                {"gyro_bias_random_walk", out.gyro_bias_random_walk, false},
                {"accel_noise", out.accel_noise, true},
                {"accel_filter_tau", out.accel_filter_tau, false},
                {"accel_gate", out.accel_gate, true},
                {"gravity", out.gravity, true},
                {"mag_noise", out.mag_noise, true},
                {"rest_filter_tau", out.rest_filter_tau, false},
                {"mag_current_tau", out.mag_current_tau, false},
                {"mag_ref_tau", out.mag_ref_tau, false},
                {"mag_rejection_factor", out.mag_rejection_factor, true}};
  for (const auto& c : checks) {
    if (c.positive ? !(c.value > 0.0) : !(c.value >= 0.0)) {
      return Status::InvalidInput(name + ": params." + c.name + " must be " +
                                  (c.positive ? "> 0" : ">= 0"));
    }
  }
  *params = out;
  return Status::Ok();
}

json FilterParamsToJson(const P& params) {
  json ps = json::object();
  for (const auto& e : FilterParamTable()) {
    ps[e.name] = {{"value", params.*(e.member)}, {"unit", e.unit}};
  }
  return json{{"format", kFilterFormat}, {"version", kFilterVersion}, {"params", ps}};
}

Status LoadFilterParams(const std::string& path, P* params) {
  std::string text;
  TRIMLAB_RETURN_IF_ERROR(ReadFileToString(path, &text));
  json j;
  TRIMLAB_RETURN_IF_ERROR(ParseJsonText(text, path, &j));
  return FilterParamsFromJson(j, path, params);
}

Status WriteFilterParams(const std::string& path, const P& params) {
  return WriteFileAtomically(path, FilterParamsToJson(params).dump(2) + "\n");
}

}  // namespace trimlab::calib
