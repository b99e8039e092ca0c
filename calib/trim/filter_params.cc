#include "trimlab/calib/filter_params.h"

#include <cmath>
#include <cstdio>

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
  static const std::vector<FilterParamInfo> kTable = [] {
    std::vector<FilterParamInfo> t;
    for (uint16_t i = 0; i < kOrientationFilterParamCount; ++i) {
      const OrientationFilterParamSpec& spec = kOrientationFilterParamSpecs[i];
      t.push_back({spec.name, spec.unit, kOrientationFilterParamMembers<double>[i], &spec});
    }
    return t;
  }();
  return kTable;
}

namespace {

std::string Number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

// "[1e-09, 1] rad/s/sqrt(Hz)", with the degrees the table was written in for angles.
std::string RangeText(const OrientationFilterParamSpec& spec) {
  std::string r = "[" + Number(spec.min) + ", " + Number(spec.max) + "] " + spec.unit;
  if (spec.degrees) {
    r += std::string(" ([") + spec.min_text + ", " + spec.max_text + "] deg" +
         (spec.unit + 3) + ")";
  }
  return r;
}

const FilterParamInfo* FindParam(const std::string& name) {
  for (const auto& e : FilterParamTable()) {
    if (name == e.name) return &e;
  }
  return nullptr;
}

// One entry of "params": a bare number in the canonical unit or {"value", "unit"}, the value
// returned in the canonical unit.
Status ReadParamValue(const json& v, const FilterParamInfo& info, const std::string& where,
                      double* value) {
  double factor = 1.0;
  if (v.is_number()) {
    *value = v.get<double>();
  } else if (v.is_object() && v.contains("value") && v["value"].is_number()) {
    *value = v["value"].get<double>();
    if (v.contains("unit")) {
      if (!v["unit"].is_string() || !UnitFactor(info.unit, v["unit"].get<std::string>(), &factor)) {
        return Status::InvalidInput(where + ": unit must be \"" + std::string(info.unit) + "\"");
      }
    }
  } else {
    return Status::InvalidInput(where + ": expected a number or {\"value\", \"unit\"}");
  }
  *value *= factor;
  return Status::Ok();
}

Status CheckFormatAndVersion(const json& j, const std::string& name) {
  if (!j.is_object()) return Status::InvalidInput(name + ": expected a JSON object");
  if (!j.contains("format") || j["format"] != kFilterFormat) {
    return Status::InvalidInput(name + ": not a filter parameter file (\"format\" must be \"" +
                                kFilterFormat + "\")");
  }
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"] != kFilterVersion) {
    return Status::InvalidInput(name + ": unsupported \"version\" (this build reads version " +
                                std::to_string(kFilterVersion) + ")");
  }
  return Status::Ok();
}

}  // namespace

Status CheckFilterParamValue(const FilterParamInfo& info, double value, const std::string& where) {
  if (!std::isfinite(value)) return Status::InvalidInput(where + ": not finite");
  if (!(value >= info.spec->min && value <= info.spec->max)) {
    return Status::InvalidInput(where + ": value " + Number(value) + " is outside its range " +
                                RangeText(*info.spec));
  }
  return Status::Ok();
}

Status FilterParamsFromJson(const json& j, const std::string& name, P* params) {
  TRIMLAB_RETURN_IF_ERROR(CheckFormatAndVersion(j, name));
  if (!j.contains("params")) return Status::Ok();
  const json& ps = j["params"];
  if (!ps.is_object()) return Status::InvalidInput(name + ": \"params\" must be an object");
  P out = *params;
  for (auto it = ps.begin(); it != ps.end(); ++it) {
    const FilterParamInfo* info = FindParam(it.key());
    const std::string where = name + ": params." + PrintableForMessage(it.key());
    if (info == nullptr) return Status::InvalidInput(where + ": unknown parameter");
    double value = 0.0;
    TRIMLAB_RETURN_IF_ERROR(ReadParamValue(it.value(), *info, where, &value));
    TRIMLAB_RETURN_IF_ERROR(CheckFilterParamValue(*info, value, where));
    out.*(info->member) = value;
  }
  // The starting values too (the caller's, normally the defaults).
  for (const auto& e : FilterParamTable()) {
    TRIMLAB_RETURN_IF_ERROR(CheckFilterParamValue(e, out.*(e.member), name + ": params." + e.name));
  }
  *params = out;
  return Status::Ok();
}

std::string FilterParamDocTable() {
  std::string t = "| name | unit | default | range | meaning |\n|---|---|---|---|---|\n";
  for (const auto& e : FilterParamTable()) {
    const OrientationFilterParamSpec& s = *e.spec;
    const std::string deg = s.degrees ? std::string("°") + (s.unit + 3) : "";
    t += std::string("| ") + s.name + " | `" + s.unit + "` | " + s.default_text + deg + " | " +
         s.min_text + deg + " … " + s.max_text + deg + " | " + s.description + " |\n";
  }
  return t;
}

std::string FilterParamBlobIdDocTable() {
  std::string t = "| id | name | unit | range |\n|---|---|---|---|\n";
  for (const auto& e : FilterParamTable()) {
    const OrientationFilterParamSpec& s = *e.spec;
    const std::string deg = s.degrees ? std::string("°") + (s.unit + 3) : "";
    t += "| " + std::to_string(s.id) + " | `" + s.name + "` | `" + s.unit + "` | " + s.min_text +
         deg + " … " + s.max_text + deg + " |\n";
  }
  return t;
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
