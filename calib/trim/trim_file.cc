#include "trimlab/calib/trim_file.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <vector>

#include <sys/stat.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "trimlab/calib/filter_params.h"
#include "trimlab/datasets/atomic_file.h"

#include "json_text.h"

#ifndef TRIMLAB_VERSION
#define TRIMLAB_VERSION "unknown"
#endif

namespace trimlab::calib {
namespace {

using nlohmann::json;

constexpr const char* kSensorSections[] = {"accelerometer", "gyroscope", "magnetometer"};
constexpr const char* kMetadataKeys[] = {"format", "version", "device_id", "serial", "created",
                                         "tool_version"};
constexpr const char* kProvenanceStrings[] = {"pipeline", "capture", "model", "created",
                                              "tool_version"};
// Largest accepted condition number of a trim matrix (beyond it, the matrix is singular for all
// practical purposes and its inverse, the sensor model, is meaningless).
constexpr double kMaxCondition = 1e9;

Status Bad(const std::string& where, const std::string& what) {
  return Status::InvalidInput(where + ": " + what);
}

Status ReadNumbers(const json& j, const std::string& where, size_t count, double* out) {
  if (!j.is_array() || j.size() != count) {
    return Bad(where, "expected an array of " + std::to_string(count) + " numbers");
  }
  for (size_t i = 0; i < count; ++i) {
    if (!j[i].is_number()) return Bad(where, "element " + std::to_string(i) + " is not a number");
    out[i] = j[i].get<double>();
    if (!std::isfinite(out[i])) return Bad(where, "element " + std::to_string(i) + " is not finite");
  }
  return Status::Ok();
}

// Device ids and serials: 1..64 printable ASCII characters without quotes or backslashes (they
// are embedded in C headers and the blob as they are), no leading or trailing space.
Status CheckDeviceString(const std::string& s, const std::string& where) {
  if (s.empty() || s.size() > static_cast<size_t>(kMaxDeviceStringLength)) {
    return Bad(where, "must have 1 to " + std::to_string(kMaxDeviceStringLength) +
                          " characters (has " + std::to_string(s.size()) + ")");
  }
  for (unsigned char c : s) {
    if (c < 0x20 || c > 0x7E || c == '"' || c == '\\') {
      return Bad(where, "may hold printable ASCII only, without quotes or backslashes");
    }
  }
  if (s.front() == ' ' || s.back() == ' ') return Bad(where, "must not start or end with a space");
  return Status::Ok();
}

Status CheckDeviceString(const json& j, const std::string& where) {
  if (!j.is_string()) return Bad(where, "must be a string");
  return CheckDeviceString(j.get<std::string>(), where);
}

Status CheckTimestamp(const json& j, const std::string& where) {
  int64_t t;
  if (!j.is_string() || !ParseTrimTimestamp(j.get<std::string>(), &t)) {
    return Bad(where, "must be a UTC time stamp \"YYYY-MM-DDTHH:MM:SSZ\"");
  }
  return Status::Ok();
}

Status CheckNonEmptyString(const json& parent, const char* key, const std::string& where) {
  if (!parent.contains(key)) return Bad(where, std::string("missing field '") + key + "'");
  const json& v = parent[key];
  if (!v.is_string() || v.get<std::string>().empty()) {
    return Bad(where + "." + key, "must be a non-empty string");
  }
  return Status::Ok();
}

// Every number anywhere in the document must be finite (an in-memory document can hold NaN,
// which JSON text cannot). `path` is the dotted path of `j` inside the document.
Status CheckAllFinite(const json& j, const std::string& name, const std::string& path) {
  if (j.is_number_float()) {
    if (!std::isfinite(j.get<double>())) return Bad(name + ": " + path, "is not a finite number");
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      TRIMLAB_RETURN_IF_ERROR(
          CheckAllFinite(it.value(), name,
                         (path.empty() ? "" : path + ".") + PrintableForMessage(it.key())));
    }
  } else if (j.is_array()) {
    for (size_t i = 0; i < j.size(); ++i) {
      TRIMLAB_RETURN_IF_ERROR(CheckAllFinite(j[i], name, path + "[" + std::to_string(i) + "]"));
    }
  }
  return Status::Ok();
}

Status CheckConditioned(const Eigen::Matrix3d& m, const std::string& where) {
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(m).singularValues();
  if (!(sv(2) > 0.0) || sv(0) / sv(2) > kMaxCondition) {
    return Bad(where, "is singular (condition number " +
                          (sv(2) > 0.0 ? std::to_string(sv(0) / sv(2)) : std::string("infinite")) +
                          ")");
  }
  return Status::Ok();
}

// The magnetometer matrix is a soft-iron correction W (symmetric positive definite) or, in joint
// magnetometer-accelerometer mode, R * W with R a rotation. Every such product has det > 0, and
// its soft-iron factor (M^T M)^(1/2) is then positive definite. A symmetric matrix is taken as
// W itself and must have positive eigenvalues (a symmetric matrix with two negative eigenvalues
// has det > 0 but is no soft-iron correction).
Status CheckSoftIron(const Eigen::Matrix3d& m, const std::string& where) {
  const double scale = m.cwiseAbs().maxCoeff();
  const bool symmetric = (m - m.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale;
  if (symmetric) {
    const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(m).eigenvalues();
    if (!(ev(0) > 0.0)) {
      char buf[160];
      std::snprintf(buf, sizeof(buf),
                    "is not positive definite (eigenvalues %.6g, %.6g, %.6g): a soft-iron "
                    "correction must have positive eigenvalues",
                    ev(0), ev(1), ev(2));
      return Bad(where, buf);
    }
  } else if (!(m.determinant() > 0.0)) {
    return Bad(where,
               "has det <= 0: it is no rotation times a positive-definite soft-iron matrix "
               "(an axis is mirrored)");
  }
  return Status::Ok();
}

// Earlier names of the unit fields and what they are now.
struct LegacyUnitName {
  const char* old_name;
  const char* new_name;
};
constexpr LegacyUnitName kLegacyUnitNames[] = {
    {"input_units", kRawUnitKey}, {"units", kCalibratedUnitKey}, {"unit", kCalibratedUnitKey}};

// raw_unit / calibrated_unit (and their earlier names): non-empty strings, no two names of one
// field with different values.
Status CheckUnits(const json& section, const std::string& where) {
  for (const char* key : {kRawUnitKey, kCalibratedUnitKey, "input_units", "units", "unit"}) {
    if (section.contains(key) &&
        (!section[key].is_string() || section[key].get<std::string>().empty())) {
      return Bad(where + "." + key, "must be a non-empty string (a unit such as \"uT\")");
    }
  }
  for (const char* field : {kRawUnitKey, kCalibratedUnitKey}) {
    const char* first = section.contains(field) ? field : nullptr;
    for (const auto& l : kLegacyUnitNames) {
      if (std::string(l.new_name) != field || !section.contains(l.old_name)) continue;
      if (first == nullptr) {
        first = l.old_name;
      } else if (section[first] != section[l.old_name]) {
        return Bad(where, std::string("'") + l.old_name + "' (an earlier name of '" + field +
                              "') is \"" +
                              PrintableForMessage(section[l.old_name].get<std::string>()) +
                              "\" but '" + first + "' is \"" +
                              PrintableForMessage(section[first].get<std::string>()) + "\"");
      }
    }
  }
  return Status::Ok();
}

Status CheckProvenance(const json& section, const std::string& where) {
  if (!section.contains("provenance")) return Bad(where, "missing field 'provenance'");
  const json& p = section["provenance"];
  const std::string pw = where + ".provenance";
  if (!p.is_object()) return Bad(pw, "must be an object");
  for (const char* key : kProvenanceStrings) {
    TRIMLAB_RETURN_IF_ERROR(CheckNonEmptyString(p, key, pw));
  }
  TRIMLAB_RETURN_IF_ERROR(CheckTimestamp(p["created"], pw + ".created"));
  if (!p.contains("options")) return Bad(pw, "missing field 'options'");
  if (!p["options"].is_object()) return Bad(pw + ".options", "must be an object");
  return Status::Ok();
}

constexpr const char* kFilterPipeline = "filter-params";

// The orientation_filter section: the FILTER.json rules (format, version, known names, units,
// value ranges) and its provenance.
Status CheckFilterSection(const json& section, const std::string& where) {
  OrientationFilterParams<double> params;
  TRIMLAB_RETURN_IF_ERROR(FilterParamsFromJson(section, where, &params));
  if (!section.contains("provenance")) return Bad(where, "missing field 'provenance'");
  const json& p = section["provenance"];
  const std::string pw = where + ".provenance";
  if (!p.is_object()) return Bad(pw, "must be an object");
  for (const char* key : {"pipeline", "source", "tool_version"}) {
    TRIMLAB_RETURN_IF_ERROR(CheckNonEmptyString(p, key, pw));
  }
  return Status::Ok();
}

std::string PipelineForKey(const std::string& key) {
  if (key == "magnetometer") return "mag";
  if (key == "accelerometer" || key == "gyroscope") return "imu";
  return key;
}

// Tracks object keys while parsing to refuse duplicates (nlohmann keeps the last silently).

}  // namespace

bool IsTrimMetadataKey(const std::string& key) {
  for (const char* k : kMetadataKeys) {
    if (key == k) return true;
  }
  return false;
}

bool IsSensorSectionKey(const std::string& key) {
  for (const char* k : kSensorSections) {
    if (key == k) return true;
  }
  return false;
}

const char* TrimToolVersion() { return TRIMLAB_VERSION; }

std::string TrimTimestampNow() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

bool ParseTrimTimestamp(const std::string& s, int64_t* unix_seconds) {
  // YYYY-MM-DDTHH:MM:SS[.f+]Z
  if (s.size() < 20) return false;
  auto digits = [&](size_t at, size_t n, int* v) {
    *v = 0;
    for (size_t i = at; i < at + n; ++i) {
      if (s[i] < '0' || s[i] > '9') return false;
      *v = *v * 10 + (s[i] - '0');
    }
    return true;
  };
  int y, mo, d, h, mi, se;
  if (!digits(0, 4, &y) || s[4] != '-' || !digits(5, 2, &mo) || s[7] != '-' ||
      !digits(8, 2, &d) || s[10] != 'T' || !digits(11, 2, &h) || s[13] != ':' ||
      !digits(14, 2, &mi) || s[16] != ':' || !digits(17, 2, &se)) {
    return false;
  }
  size_t at = 19;
  if (s[at] == '.') {
    ++at;
    const size_t first = at;
    while (at < s.size() && s[at] >= '0' && s[at] <= '9') ++at;
    if (at == first) return false;
  }
  if (at + 1 != s.size() || s[at] != 'Z') return false;
  static const int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
  if (y < 1970 || mo < 1 || mo > 12 || d < 1 || d > kDays[mo - 1] + (mo == 2 && leap ? 1 : 0) ||
      h > 23 || mi > 59 || se > 60) {
    return false;
  }
  // Days since 1970-01-01 in the proleptic Gregorian calendar, counting years from March so
  // the leap day falls at the end of a year.
  const int yy = mo <= 2 ? y - 1 : y;
  const int era = yy / 400;
  const int yoe = yy - era * 400;
  const int mp = (mo + 9) % 12;
  const int doy = (153 * mp + 2) / 5 + d - 1;
  const int doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  const int64_t days = static_cast<int64_t>(era) * 146097 + doe - 719468;
  *unix_seconds = days * 86400 + h * 3600 + mi * 60 + se;
  return true;
}

json NewTrim(const TrimIdentity& identity, const std::string& created) {
  json j = {{"format", kTrimFormat},
            {"version", kTrimVersion},
            {"device_id", identity.device_id.empty() ? kUnidentifiedDevice : identity.device_id},
            {"created", created.empty() ? TrimTimestampNow() : created},
            {"tool_version", TrimToolVersion()}};
  if (!identity.serial.empty()) j["serial"] = identity.serial;
  return j;
}

json SensorTrimToJson(const SensorTrim<double>& trim) {
  json j;
  json m = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.push_back(trim.matrix(r, c));
  j["matrix"] = m;
  j["offset"] = {trim.offset.x(), trim.offset.y(), trim.offset.z()};
  if (trim.temp_order > 0) {
    json coeffs = json::array();
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < trim.temp_order; ++k) coeffs.push_back(trim.temp_coeffs(r, k));
    j["temperature"] = {{"order", trim.temp_order}, {"ref_c", trim.temp_ref}, {"coeffs", coeffs}};
  }
  return j;
}

Status SensorTrimFromJson(const json& section, const std::string& where, SensorTrim<double>* trim) {
  if (!section.is_object()) return Bad(where, "must be an object");
  if (!section.contains("matrix")) return Bad(where, "missing field 'matrix'");
  if (!section.contains("offset")) return Bad(where, "missing field 'offset'");
  double m[9], o[3];
  TRIMLAB_RETURN_IF_ERROR(ReadNumbers(section["matrix"], where + ".matrix", 9, m));
  TRIMLAB_RETURN_IF_ERROR(ReadNumbers(section["offset"], where + ".offset", 3, o));
  SensorTrim<double> t;
  t.present = true;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t.matrix(r, c) = m[3 * r + c];
  t.offset = Eigen::Vector3d(o[0], o[1], o[2]);
  TRIMLAB_RETURN_IF_ERROR(CheckConditioned(t.matrix, where + ".matrix"));
  if (section.contains("temperature")) {
    const json& tj = section["temperature"];
    const std::string tw = where + ".temperature";
    if (!tj.is_object() || !tj.contains("order") || !tj["order"].is_number_integer()) {
      return Bad(tw, "needs an integer 'order'");
    }
    // Compared as the integer the JSON holds: a narrowing read would take 2^32 for 0.
    const json& oj = tj["order"];
    const bool in_range = oj.is_number_unsigned()
                              ? oj.get<uint64_t>() <= 2
                              : oj.get<int64_t>() >= 0 && oj.get<int64_t>() <= 2;
    if (!in_range) return Bad(tw + ".order", "must be 0, 1 or 2 (is " + oj.dump() + ")");
    const int order = static_cast<int>(oj.get<int64_t>());
    if (!tj.contains("ref_c") || !tj["ref_c"].is_number()) return Bad(tw, "needs a number 'ref_c'");
    double coeffs[6] = {0, 0, 0, 0, 0, 0};
    if (order > 0) {
      if (!tj.contains("coeffs")) return Bad(tw, "missing field 'coeffs'");
      TRIMLAB_RETURN_IF_ERROR(ReadNumbers(tj["coeffs"], tw + ".coeffs", 3 * order, coeffs));
    }
    t.temp_order = order;
    t.temp_ref = tj["ref_c"].get<double>();
    if (!std::isfinite(t.temp_ref)) return Bad(tw + ".ref_c", "is not finite");
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < order; ++k) t.temp_coeffs(r, k) = coeffs[r * order + k];
  }
  *trim = t;
  return Status::Ok();
}

namespace {

Status CheckFormatAndVersion(const json& trim, const std::string& name) {
  if (!trim.is_object()) return Bad(name, "a trim file must hold a JSON object");
  if (!trim.contains("format") || trim["format"] != kTrimFormat) {
    return Bad(name, std::string("not a trim file (\"format\" must be \"") + kTrimFormat + "\")");
  }
  if (!trim.contains("version") || !trim["version"].is_number_integer()) {
    return Bad(name, "missing integer \"version\"");
  }
  const auto version = trim["version"].get<int64_t>();
  if (version != kTrimVersion) {
    return Bad(name, "trim format version " + std::to_string(version) +
                         " is not supported (this trimlab reads version " +
                         std::to_string(kTrimVersion) + ")");
  }
  return Status::Ok();
}

}  // namespace

Status ValidateTrim(const json& trim, const std::string& name) {
  TRIMLAB_RETURN_IF_ERROR(CheckFormatAndVersion(trim, name));
  TRIMLAB_RETURN_IF_ERROR(CheckAllFinite(trim, name, ""));
  if (!trim.contains("device_id")) return Bad(name, "missing field 'device_id'");
  TRIMLAB_RETURN_IF_ERROR(CheckDeviceString(trim["device_id"], name + ": device_id"));
  if (trim.contains("serial")) {
    TRIMLAB_RETURN_IF_ERROR(CheckDeviceString(trim["serial"], name + ": serial"));
  }
  if (!trim.contains("created")) return Bad(name, "missing field 'created'");
  TRIMLAB_RETURN_IF_ERROR(CheckTimestamp(trim["created"], name + ": created"));
  TRIMLAB_RETURN_IF_ERROR(CheckNonEmptyString(trim, "tool_version", name));
  for (auto it = trim.begin(); it != trim.end(); ++it) {
    if (IsTrimMetadataKey(it.key())) continue;
    const std::string where = name + ": " + PrintableForMessage(it.key());
    if (!it.value().is_object()) return Bad(where, "a section must be an object");
    if (it.key() == kFilterSectionKey) {
      TRIMLAB_RETURN_IF_ERROR(CheckFilterSection(it.value(), where));
      continue;
    }
    if (!IsSensorSectionKey(it.key())) continue;  // sections of later issues check themselves
    SensorTrim<double> t;
    TRIMLAB_RETURN_IF_ERROR(SensorTrimFromJson(it.value(), where, &t));
    TRIMLAB_RETURN_IF_ERROR(CheckUnits(it.value(), where));
    if (it.key() == "magnetometer") {
      TRIMLAB_RETURN_IF_ERROR(CheckSoftIron(t.matrix, where + ".matrix"));
    }
    TRIMLAB_RETURN_IF_ERROR(CheckProvenance(it.value(), where));
  }
  return Status::Ok();
}

Status ParseTrimText(const std::string& text, const std::string& name, json* trim) {
  json j;
  TRIMLAB_RETURN_IF_ERROR(ParseJsonText(text, name, &j));
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(j, name));
  TRIMLAB_RETURN_IF_ERROR(UpgradeTrimUnitNames(&j, name));
  *trim = std::move(j);
  return Status::Ok();
}

Status LoadTrimFile(const std::string& path, json* trim) {
  std::string text;
  TRIMLAB_RETURN_IF_ERROR(ReadFileToString(path, &text));
  return ParseTrimText(text, path, trim);
}

Status WriteTrimFile(const std::string& path, const json& trim) {
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(trim, path).WithPrefix("refusing to write an invalid trim"));
  return WriteFileAtomically(path, trim.dump(2) + "\n");
}

Status CheckTrimIdentity(const TrimIdentity& identity, const std::string& device_id_name,
                         const std::string& serial_name) {
  if (!identity.device_id.empty()) {
    TRIMLAB_RETURN_IF_ERROR(CheckDeviceString(identity.device_id, device_id_name));
    if (identity.device_id == kUnidentifiedDevice) {
      return Bad(device_id_name, std::string("'") + kUnidentifiedDevice +
                                     "' is reserved for trims written without a device id");
    }
  }
  if (!identity.serial.empty()) {
    TRIMLAB_RETURN_IF_ERROR(CheckDeviceString(identity.serial, serial_name));
  }
  return Status::Ok();
}

namespace {

std::string DescribeIdentity(const std::string& device_id, const std::string& serial) {
  std::string d = device_id.empty() ? std::string() : "device '" + device_id + "'";
  if (!serial.empty()) d += (d.empty() ? "serial '" : " (serial '") + serial + (d.empty() ? "'" : "')");
  return d;
}

// MergeTrimIdentity; `existing` is false for a document just made for a new file (no notes about
// adopting or replacing then).
Status MergeIdentity(const TrimIdentity& want, bool replace, const std::string& path,
                     const std::string& what, bool existing, json* trim,
                     std::vector<std::string>* notes) {
  TRIMLAB_RETURN_IF_ERROR(CheckTrimIdentity(want));
  const std::string have_id = (*trim)["device_id"].get<std::string>();
  const std::string have_serial =
      trim->contains("serial") ? (*trim)["serial"].get<std::string>() : std::string();
  const bool unidentified = have_id == kUnidentifiedDevice;
  const bool id_differs = !want.device_id.empty() && !unidentified && have_id != want.device_id;
  const bool serial_differs =
      !want.serial.empty() && !have_serial.empty() && have_serial != want.serial;
  auto note = [&](const std::string& n) {
    if (notes != nullptr) notes->push_back(n);
  };
  if (id_differs || serial_differs) {
    const std::string have = DescribeIdentity(have_id, have_serial);
    const std::string given = DescribeIdentity(want.device_id, want.serial);
    if (!replace) {
      return Bad(path, "belongs to " + have + "; refusing to write " + what + " for " + given +
                           " (the file is left as it was: write to another file, or re-assign "
                           "this one with --force)");
    }
    note(path + " belonged to " + have + " and is re-assigned to " + given +
         " (--force): sections already in it were made for " + have);
  } else if (existing && unidentified && !want.device_id.empty()) {
    note(path + std::string(" was \"") + kUnidentifiedDevice + "\": it now belongs to device '" +
         want.device_id + "', with the sections already in it");
  }
  if (!want.device_id.empty()) (*trim)["device_id"] = want.device_id;
  if (!want.serial.empty()) (*trim)["serial"] = want.serial;
  if (want.device_id.empty()) {
    const std::string now = (*trim)["device_id"].get<std::string>();
    if (now == kUnidentifiedDevice) {
      note("no --device-id given: " + path + " is \"" + kUnidentifiedDevice +
           "\" (name the device with --device-id, optionally --serial)");
    } else {
      note("no --device-id given: " + path + " keeps device '" + now + "'");
    }
  }
  return Status::Ok();
}

bool PathExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

// Reads the trim to merge into: the existing file (which must be a valid trim), or a new
// document when there is none.
Status ReadTrimForMerge(const std::string& path, const std::string& created, json* trim,
                        bool* existing) {
  *existing = PathExists(path);
  if (!*existing) {
    *trim = NewTrim({}, created);
    return Status::Ok();
  }
  std::string text;
  TRIMLAB_RETURN_IF_ERROR(ReadFileToString(path, &text).WithPrefix(
      "refusing to overwrite an existing trim file that cannot be read"));
  return ParseTrimText(text, path, trim)
      .WithPrefix("refusing to overwrite an existing file that is not a valid trim");
}

std::string SectionList(const json& sections) {
  std::string what;
  size_t i = 0;
  for (auto it = sections.begin(); it != sections.end(); ++it, ++i) {
    if (i > 0) what += i + 1 == sections.size() ? " and " : ", ";
    what += PrintableForMessage(it.key());
  }
  return "the " + what + (sections.size() == 1 ? " section" : " sections");
}

}  // namespace

Status MergeTrimIdentity(const TrimIdentity& identity, bool replace, const std::string& path,
                         const std::string& what, json* trim, std::vector<std::string>* notes) {
  return MergeIdentity(identity, replace, path, what, /*existing=*/true, trim, notes);
}

Status CheckTrimWriteIdentity(const std::string& path, const std::string& what,
                              const TrimSectionInfo& info, std::vector<std::string>* notes) {
  json trim;
  bool existing = false;
  // A file that is no valid trim is refused by the write itself (after the job, whose own errors
  // come first); only the identity is checked ahead.
  if (!ReadTrimForMerge(path, TrimTimestampNow(), &trim, &existing).ok()) return Status::Ok();
  return MergeIdentity(info.identity, info.replace_identity, path, what, existing, &trim, notes);
}

Status CheckTrimReplaceIdentity(const std::string& path, const TrimIdentity& identity,
                                bool replace, std::vector<std::string>* notes) {
  TRIMLAB_RETURN_IF_ERROR(CheckTrimIdentity(identity));
  json trim;
  bool existing = false;
  if (!ReadTrimForMerge(path, TrimTimestampNow(), &trim, &existing).ok() || !existing) {
    return Status::Ok();
  }
  const std::string have_id = trim["device_id"].get<std::string>();
  const std::string have_serial = trim.value("serial", "");
  const std::string new_id = identity.device_id.empty() ? kUnidentifiedDevice : identity.device_id;
  const bool differs = have_id != kUnidentifiedDevice &&
                       (have_id != new_id || (!identity.serial.empty() && !have_serial.empty() &&
                                              have_serial != identity.serial));
  if (!differs) return Status::Ok();
  const std::string have = DescribeIdentity(have_id, have_serial);
  const std::string given = identity.device_id.empty()
                                ? std::string("no device (no --device-id given)")
                                : DescribeIdentity(identity.device_id, identity.serial);
  if (!replace) {
    return Bad(path, "belongs to " + have + "; refusing to replace it with a trim for " + given +
                         " (the file is left as it was: write to another file, give the "
                         "file's --device-id, or replace it with --force)");
  }
  if (notes != nullptr) {
    notes->push_back(path + " belonged to " + have + " and is replaced by a trim for " + given +
                     " (--force)");
  }
  return Status::Ok();
}

Status WriteTrimSections(const std::string& path, const json& sections,
                         const TrimSectionInfo& info, std::vector<std::string>* notes) {
  if (!sections.is_object() || sections.empty()) {
    return Bad(path, "no sections to write");
  }
  for (auto it = sections.begin(); it != sections.end(); ++it) {
    if (it.key().empty() || IsTrimMetadataKey(it.key())) {
      return Bad(path, "'" + PrintableForMessage(it.key()) + "' cannot be a section name");
    }
    if (!it.value().is_object()) {
      return Bad(path + ": " + PrintableForMessage(it.key()), "a section must be an object");
    }
  }
  const std::string created = info.created.empty() ? TrimTimestampNow() : info.created;
  FileLock lock;  // held across read, merge and rename: concurrent merges keep every section
  TRIMLAB_RETURN_IF_ERROR(lock.Acquire(path));
  json trim;
  bool existing = false;
  TRIMLAB_RETURN_IF_ERROR(ReadTrimForMerge(path, created, &trim, &existing));
  std::vector<std::string> local;
  TRIMLAB_RETURN_IF_ERROR(MergeIdentity(info.identity, info.replace_identity, path,
                                        SectionList(sections), existing, &trim, &local));
  const TrimProvenance& p = info.provenance;
  for (auto it = sections.begin(); it != sections.end(); ++it) {
    json s = it.value();
    s["provenance"] = {{"pipeline", p.pipeline.empty() ? PipelineForKey(it.key()) : p.pipeline},
                       {"capture", p.capture.empty() ? kUnrecorded : p.capture},
                       {"model", p.model.empty() ? kUnrecorded : p.model},
                       {"options", p.options.is_object() ? p.options : json::object()},
                       {"created", created},
                       {"tool_version", TrimToolVersion()}};
    trim[it.key()] = s;
  }
  trim["tool_version"] = TrimToolVersion();
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(trim, path).WithPrefix("refusing to write an invalid trim"));
  std::vector<OutputFile> files = {{path, trim.dump(2) + "\n"}};
  files.insert(files.end(), info.companions.begin(), info.companions.end());
  TRIMLAB_RETURN_IF_ERROR(WriteFilesAtomically(files));
  if (notes != nullptr) notes->insert(notes->end(), local.begin(), local.end());
  return Status::Ok();
}

Status WriteTrimSection(const std::string& path, const std::string& key, const json& section,
                        const TrimSectionInfo& info, std::vector<std::string>* notes) {
  if (key.empty() || IsTrimMetadataKey(key)) {
    return Bad(path, "'" + PrintableForMessage(key) + "' cannot be a section name");
  }
  return WriteTrimSections(path, json{{key, section}}, info, notes);
}

Status WriteTrimSection(const std::string& path, const std::string& key, const json& section) {
  TrimSectionInfo info;
  if (section.is_object() && section.contains("provenance") && section["provenance"].is_object()) {
    const json& p = section["provenance"];
    auto str = [&](const char* k) {
      return p.contains(k) && p[k].is_string() ? p[k].get<std::string>() : std::string();
    };
    info.provenance.pipeline = str("pipeline");
    info.provenance.capture = str("capture");
    info.provenance.model = str("model");
    if (p.contains("options") && p["options"].is_object()) info.provenance.options = p["options"];
  }
  if (info.provenance.model.empty() && section.is_object() && section.contains("model") &&
      section["model"].is_string()) {
    info.provenance.model = section["model"].get<std::string>();
  }
  return WriteTrimSection(path, key, section, info);
}

void SensorSectionUnits(const json& section, std::string* raw_unit,
                        std::string* calibrated_unit) {
  auto get = [&](const char* field) {
    if (section.contains(field) && section[field].is_string()) {
      return section[field].get<std::string>();
    }
    for (const auto& l : kLegacyUnitNames) {
      if (std::string(l.new_name) == field && section.contains(l.old_name) &&
          section[l.old_name].is_string()) {
        return section[l.old_name].get<std::string>();
      }
    }
    return std::string();
  };
  if (!section.is_object()) {
    *raw_unit = *calibrated_unit = "";
    return;
  }
  *raw_unit = get(kRawUnitKey);
  *calibrated_unit = get(kCalibratedUnitKey);
}

Status UpgradeTrimUnitNames(json* trim, const std::string& name) {
  if (!trim->is_object()) return Status::Ok();
  for (const char* key : kSensorSections) {
    if (!trim->contains(key) || !(*trim)[key].is_object()) continue;
    json& section = (*trim)[key];
    TRIMLAB_RETURN_IF_ERROR(CheckUnits(section, name + ": " + key));
    std::string raw, cal;
    SensorSectionUnits(section, &raw, &cal);
    for (const auto& l : kLegacyUnitNames) section.erase(l.old_name);
    if (!raw.empty()) section[kRawUnitKey] = raw;
    if (!cal.empty()) section[kCalibratedUnitKey] = cal;
  }
  return Status::Ok();
}

json FilterSectionFromParams(const OrientationFilterParams<double>& params,
                             const std::string& source) {
  json s = FilterParamsToJson(params);
  s["provenance"] = {{"pipeline", kFilterPipeline},
                     {"source", source.empty() ? kUnrecorded : source},
                     {"tool_version", TrimToolVersion()}};
  return s;
}

Status FilterParamsFromTrim(const json& trim, const std::string& name, bool* present,
                            OrientationFilterParams<double>* params) {
  *params = OrientationFilterParams<double>();
  *present = trim.is_object() && trim.contains(kFilterSectionKey);
  if (!*present) return Status::Ok();
  return FilterParamsFromJson(trim[kFilterSectionKey], name + ": " + kFilterSectionKey, params);
}

Status SetTrimFilterParams(const std::string& filter_path, const std::string& trim_name,
                           json* trim, std::vector<std::string>* notes) {
  OrientationFilterParams<double> params;
  TRIMLAB_RETURN_IF_ERROR(LoadFilterParams(filter_path, &params));
  bool had = false;
  OrientationFilterParams<double> old;
  TRIMLAB_RETURN_IF_ERROR(FilterParamsFromTrim(*trim, trim_name, &had, &old));
  if (had && notes != nullptr) {
    std::string changed;
    int n = 0;
    for (const auto& e : FilterParamTable()) {
      if (old.*(e.member) != params.*(e.member)) {
        if (n < 3) changed += std::string(n ? ", " : "") + e.name;
        ++n;
      }
    }
    if (n > 0) {
      notes->push_back(filter_path + " replaces the " + kFilterSectionKey + " section of " +
                       trim_name + " (" + std::to_string(n) + " value" + (n > 1 ? "s" : "") +
                       " differ: " + changed + (n > 3 ? ", ..." : "") + ")");
    }
  }
  (*trim)[kFilterSectionKey] = FilterSectionFromParams(params, filter_path);
  return ValidateTrim(*trim, trim_name + " with " + filter_path);
}

Status TrimBundleFromJson(const json& trim, const std::string& name, TrimBundle<double>* bundle) {
  TRIMLAB_RETURN_IF_ERROR(CheckFormatAndVersion(trim, name));
  TrimBundle<double> b;
  SensorTrim<double>* slots[] = {&b.accelerometer, &b.gyroscope, &b.magnetometer};
  for (int i = 0; i < 3; ++i) {
    if (trim.contains(kSensorSections[i])) {
      TRIMLAB_RETURN_IF_ERROR(
          SensorTrimFromJson(trim[kSensorSections[i]], name + ": " + kSensorSections[i], slots[i]));
    }
  }
  *bundle = b;
  return Status::Ok();
}

}  // namespace trimlab::calib
