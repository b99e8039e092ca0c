#include "trimlab/calib/trim_export.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

#include "trimlab/calib/trim_file.h"

#include "json_text.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;

struct SensorSlot {
  const char* key;
  uint16_t id;
  SensorTrim<double> TrimBundle<double>::*member;
};
constexpr SensorSlot kSensors[] = {
    {"accelerometer", kTrimBlobAccelerometer, &TrimBundle<double>::accelerometer},
    {"gyroscope", kTrimBlobGyroscope, &TrimBundle<double>::gyroscope},
    {"magnetometer", kTrimBlobMagnetometer, &TrimBundle<double>::magnetometer},
};

Status Bad(const std::string& where, const std::string& what) {
  return Status::InvalidInput(where + ": " + what);
}

// Converts one value to float, refusing what a float cannot hold.
Status ToFloat(double v, const std::string& where, float* out) {
  if (!std::isfinite(v) || std::fabs(v) > static_cast<double>(FLT_MAX)) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.10g", v);
    return Bad(where, std::string("value ") + buf + " does not fit a float");
  }
  *out = static_cast<float>(v);
  return Status::Ok();
}

Status SensorToFloat(const SensorTrim<double>& d, const std::string& where, SensorTrim<float>* f) {
  SensorTrim<float> t;
  t.present = d.present;
  t.temp_order = d.temp_order;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      TRIMLAB_RETURN_IF_ERROR(ToFloat(d.matrix(r, c), where + ".matrix", &t.matrix(r, c)));
    }
    TRIMLAB_RETURN_IF_ERROR(ToFloat(d.offset(r), where + ".offset", &t.offset(r)));
    for (int k = 0; k < 2; ++k) {
      TRIMLAB_RETURN_IF_ERROR(
          ToFloat(d.temp_coeffs(r, k), where + ".temperature.coeffs", &t.temp_coeffs(r, k)));
    }
  }
  TRIMLAB_RETURN_IF_ERROR(ToFloat(d.temp_ref, where + ".temperature.ref_c", &t.temp_ref));
  *f = t;
  return Status::Ok();
}

// Everything the blob and the header carry, from a validated trim.
struct ExportData {
  TrimBundle<double> bundle;
  TrimBundle<float> floats;
  bool has_filter = false;  // the orientation_filter section
  OrientationFilterParams<double> filter;
  OrientationFilterParams<float> filter_floats;
  std::string device_id, serial, created;
  int64_t created_unix_s = 0;
  uint32_t trim_id = 0;
};

Status Prepare(const json& trim, const std::string& name, ExportData* out,
               std::vector<std::string>* notes, const char* target) {
  std::string canonical;
  TRIMLAB_RETURN_IF_ERROR(CanonicalTrimJson(trim, name, &canonical));
  ExportData d;
  TRIMLAB_RETURN_IF_ERROR(TrimBundleFromJson(trim, name, &d.bundle));
  SensorTrim<float>* floats[] = {&d.floats.accelerometer, &d.floats.gyroscope,
                                 &d.floats.magnetometer};
  for (int i = 0; i < 3; ++i) {
    TRIMLAB_RETURN_IF_ERROR(SensorToFloat(d.bundle.*(kSensors[i].member),
                                          name + ": " + kSensors[i].key, floats[i]));
  }
  TRIMLAB_RETURN_IF_ERROR(FilterParamsFromTrim(trim, name, &d.has_filter, &d.filter));
  if (d.has_filter) {
    for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
      const std::string where = name + ": " + kFilterSectionKey + ".params." +
                                kTrimBlobFilterParamNames[i];
      const double v = d.filter.*(kTrimBlobFilterParamMembers<double>[i]);
      float& f = d.filter_floats.*(kTrimBlobFilterParamMembers<float>[i]);
      TRIMLAB_RETURN_IF_ERROR(ToFloat(v, where, &f));
      if (!TrimBlobFilterParamValueOk(i, f)) {
        char buf[64];
        std::snprintf(buf, sizeof(buf), "%.10g", v);
        return Bad(where, std::string("value ") + buf + " becomes " + FormatFloatExact(f) +
                              " in float, which the filter cannot use");
      }
    }
  }
  d.device_id = trim["device_id"].get<std::string>();
  d.serial = trim.value("serial", "");
  d.created = trim["created"].get<std::string>();
  ParseTrimTimestamp(d.created, &d.created_unix_s);
  d.trim_id = TrimIdOf(canonical);
  if (notes != nullptr) {
    for (auto it = trim.begin(); it != trim.end(); ++it) {
      if (!IsTrimMetadataKey(it.key()) && !IsSensorSectionKey(it.key()) &&
          it.key() != kFilterSectionKey) {
        notes->push_back("section '" + PrintableForMessage(it.key()) + "' has no " + target +
                         " encoding yet and is not carried");
      }
    }
    if (d.device_id == kUnidentifiedDevice) {
      notes->push_back(std::string("device_id is \"") + kUnidentifiedDevice +
                       "\": the trim was written without --device-id");
    }
  }
  *out = std::move(d);
  return Status::Ok();
}

bool IsCIdentifier(const std::string& s) {
  if (s.empty() || s.size() > 63) return false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
    if (!alpha && !(i > 0 && c >= '0' && c <= '9')) return false;
  }
  return true;
}

// Words a header symbol cannot be: C (C99 to C23) and C++17 keywords and alternative tokens,
// the macros and names of the standard headers a firmware file is likely to include with the
// header, and what the header itself declares.
constexpr const char* kReservedSymbols[] = {
    // C keywords (C99, C11, C23)
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
    "union", "unsigned", "void", "volatile", "while", "alignas", "alignof", "bool", "constexpr",
    "false", "nullptr", "static_assert", "thread_local", "true", "typeof", "typeof_unqual",
    // C++17 keywords and alternative tokens not above
    "asm", "catch", "char16_t", "char32_t", "class", "const_cast", "decltype", "delete",
    "dynamic_cast", "explicit", "export", "friend", "mutable", "namespace", "new", "noexcept",
    "operator", "private", "protected", "public", "reinterpret_cast", "static_cast", "template",
    "this", "throw", "try", "typeid", "typename", "using", "virtual", "wchar_t", "and", "and_eq",
    "bitand", "bitor", "compl", "not", "not_eq", "or", "or_eq", "xor", "xor_eq",
    // C++20 keywords (a header outlives the standard it was compiled with)
    "char8_t", "concept", "consteval", "constinit", "co_await", "co_return", "co_yield",
    "requires",
    // standard macros and well-known names
    "main", "NULL", "EOF", "errno", "assert", "offsetof", "stdin", "stdout", "stderr", "complex",
    "imaginary", "noreturn", "I", "va_arg", "va_copy", "va_end", "va_start", "setjmp",
    // declared by the header itself
    "trimlab_trim", "trimlab_sensor_trim", "trimlab_filter_params"};

// Empty when `s` can name the header's static const struct, else why not.
std::string CSymbolProblem(const std::string& s) {
  if (!IsCIdentifier(s)) {
    return "is not a C identifier (1-63 letters, digits, _; not a digit first)";
  }
  if (s[0] == '_' || s.find("__") != std::string::npos) {
    return "is reserved to the compiler and the standard library (a leading _ or a double _)";
  }
  for (const char* r : kReservedSymbols) {
    if (s == r) return "is a C or C++ reserved word, a standard name or a type of the header";
  }
  if (s.rfind("TRIMLAB_", 0) == 0) return "is in the header's macro namespace (TRIMLAB_...)";
  return "";
}

std::string Upper(std::string s) {
  for (auto& c : s) {
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  }
  return s;
}

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "0x%08X", v);
  return buf;
}

std::string FilterInitializer(bool present, const OrientationFilterParams<float>& p) {
  std::ostringstream o;
  o << "    /* orientation_filter */ {\n        " << (present ? 1 : 0);
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    const float v = present ? p.*(kTrimBlobFilterParamMembers<float>[i]) : 0.0f;
    o << (i % 4 == 0 ? ",\n        " : ", ") << FormatFloatExact(v) << "f";
  }
  o << "}";
  return o.str();
}

std::string FilterStruct() {
  std::ostringstream o;
  o << "typedef struct {\n"
    << "  int present;  /* 0: no orientation_filter section, use the firmware's own defaults */\n";
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    o << "  float " << kTrimBlobFilterParamNames[i] << ";  /* " << kTrimBlobFilterParamUnits[i]
      << " */\n";
  }
  o << "} trimlab_filter_params;  /* the fields of OrientationFilterParams, same names */\n";
  return o.str();
}

std::string SensorInitializer(const SensorTrim<float>& t, const char* key) {
  auto f = [](float v) { return FormatFloatExact(v) + "f"; };
  std::ostringstream o;
  o << "    /* " << key << " */ {\n";
  o << "        " << (t.present ? 1 : 0) << ",\n        {";
  for (int r = 0; r < 3; ++r) {
    o << (r ? ", {" : "{");
    for (int c = 0; c < 3; ++c) o << (c ? ", " : "") << f(t.matrix(r, c));
    o << "}";
  }
  o << "},\n        {" << f(t.offset(0)) << ", " << f(t.offset(1)) << ", " << f(t.offset(2))
    << "},\n        " << t.temp_order << ", " << f(t.temp_ref) << ",\n        {";
  for (int r = 0; r < 3; ++r) {
    o << (r ? ", {" : "{") << f(t.temp_coeffs(r, 0)) << ", " << f(t.temp_coeffs(r, 1)) << "}";
  }
  o << "}}";
  return o.str();
}

const char* SectionName(uint16_t id) {
  switch (id) {
    case kTrimBlobAccelerometer: return "accelerometer";
    case kTrimBlobGyroscope: return "gyroscope";
    case kTrimBlobMagnetometer: return "magnetometer";
    case kTrimBlobDeviceIdentity: return "device identity";
    case kTrimBlobFilterParameters: return "filter parameters";
    case kTrimBlobClassifierModel: return "classifier model";
    default: return id >= 0x8000 ? "application-defined" : "unknown to this reader";
  }
}

// |blob - json| within half a float ulp of the value (what correct rounding guarantees).
bool SameToFloatPrecision(float blob, double want) {
  const double b = blob;
  const double tol = std::ldexp(std::fmax(std::fabs(want), std::fabs(b)), -24) + 1e-45;
  return std::fabs(b - want) <= tol;
}

void CompareSensor(const SensorTrim<float>& blob, const SensorTrim<double>& want, const char* key,
                   std::vector<std::string>* diffs) {
  if (blob.present != want.present) {
    diffs->push_back(std::string(key) + (want.present ? " is missing from the blob"
                                                      : " is in the blob but not in the trim"));
    return;
  }
  if (!want.present) return;
  auto check = [&](float b, double w, const std::string& what) {
    if (!SameToFloatPrecision(b, w)) {
      char buf[160];
      std::snprintf(buf, sizeof(buf), "%s.%s: blob %.9g, trim %.17g", key, what.c_str(), b, w);
      diffs->push_back(buf);
    }
  };
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      check(blob.matrix(r, c), want.matrix(r, c), "matrix[" + std::to_string(3 * r + c) + "]");
    }
    check(blob.offset(r), want.offset(r), "offset[" + std::to_string(r) + "]");
  }
  if (blob.temp_order != want.temp_order) {
    diffs->push_back(std::string(key) + ".temperature.order: blob " +
                     std::to_string(blob.temp_order) + ", trim " +
                     std::to_string(want.temp_order));
    return;
  }
  if (want.temp_order > 0) check(blob.temp_ref, want.temp_ref, "temperature.ref_c");
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < want.temp_order; ++k) {
      check(blob.temp_coeffs(r, k), want.temp_coeffs(r, k),
            "temperature.coeffs[" + std::to_string(r * want.temp_order + k) + "]");
    }
  }
}

void CompareFilter(const TrimBlobContents& blob, const ExportData& want,
                   std::vector<std::string>* diffs) {
  const std::string key = kFilterSectionKey;
  if (blob.has_filter_params != want.has_filter) {
    diffs->push_back(key + (want.has_filter ? " is missing from the blob"
                                            : " is in the blob but not in the trim"));
    return;
  }
  if (!want.has_filter) return;
  if (blob.filter_param_count != kTrimBlobFilterParamCount) {
    diffs->push_back(key + ": the blob holds " + std::to_string(blob.filter_param_count) +
                     " parameters, the trim " + std::to_string(kTrimBlobFilterParamCount));
  }
  const uint16_t n = std::min<uint16_t>(blob.filter_param_count, kTrimBlobFilterParamCount);
  for (uint16_t i = 0; i < n; ++i) {
    const float b = blob.filter_params.*(kTrimBlobFilterParamMembers<float>[i]);
    const double w = want.filter.*(kTrimBlobFilterParamMembers<double>[i]);
    if (!SameToFloatPrecision(b, w)) {
      char buf[160];
      std::snprintf(buf, sizeof(buf), "%s.%s: blob %.9g, trim %.17g", kFilterSectionKey,
                    kTrimBlobFilterParamNames[i], b, w);
      diffs->push_back(buf);
    }
  }
}

}  // namespace

std::string FormatFloatExact(float f) {
  char buf[48];
  if (std::isnan(f)) return "NAN";
  if (std::isinf(f)) return f > 0 ? "INFINITY" : "-INFINITY";
  for (int precision = 1; precision <= 9; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, static_cast<double>(f));
    if (std::strtof(buf, nullptr) == f && std::signbit(std::strtof(buf, nullptr)) == std::signbit(f)) {
      break;
    }
  }
  std::string s = buf;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

Status CanonicalTrimJson(const json& trim, const std::string& name, std::string* text) {
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(trim, name));
  *text = trim.dump(2) + "\n";
  return Status::Ok();
}

uint32_t TrimIdOf(const std::string& canonical_json) {
  return Crc32(reinterpret_cast<const uint8_t*>(canonical_json.data()), canonical_json.size());
}

Status TrimToBlob(const json& trim, const std::string& name, std::string* blob,
                  std::vector<std::string>* notes, const std::vector<BlobExtraSection>& extra) {
  ExportData d;
  TRIMLAB_RETURN_IF_ERROR(Prepare(trim, name, &d, notes, "blob"));
  TrimBlobIdentity id;
  id.device_id = d.device_id.c_str();
  id.device_id_size = static_cast<uint16_t>(d.device_id.size());
  id.serial = d.serial.empty() ? nullptr : d.serial.c_str();
  id.serial_size = static_cast<uint16_t>(d.serial.size());
  id.created_unix_s = d.created_unix_s;
  id.trim_id = d.trim_id;
  const SensorTrim<float>* sensors[] = {&d.floats.accelerometer, &d.floats.gyroscope,
                                        &d.floats.magnetometer};
  for (const BlobExtraSection& e : extra) {
    if (d.has_filter && e.id == kTrimBlobFilterParameters) {
      return Bad(name, std::string("has an ") + kFilterSectionKey +
                           " section, which is blob section 0x0100; an extra section cannot "
                           "use that id too");
    }
  }
  std::string bytes;
  for (int pass = 0; pass < 2; ++pass) {
    TrimBlobWriter w(pass == 0 ? nullptr : reinterpret_cast<uint8_t*>(&bytes[0]), bytes.size());
    w.AddIdentity(id);
    for (int i = 0; i < 3; ++i) {
      if (sensors[i]->present) w.AddSensor(kSensors[i].id, *sensors[i]);
    }
    if (d.has_filter) w.AddFilterParams(d.filter_floats);
    for (const BlobExtraSection& e : extra) {
      if (e.bytes.size() > 0xFFFFFFF0u) return Bad(name, "extra blob section is too large");
      w.AddSection(e.id, reinterpret_cast<const uint8_t*>(e.bytes.data()),
                   static_cast<uint32_t>(e.bytes.size()));
    }
    const size_t size = w.Finish();
    if (size == 0) {
      return Bad(name, "cannot be encoded as a blob (a duplicate or invalid extra section id)");
    }
    if (pass == 0) bytes.assign(size, '\0');
  }
  // Read it back as a device would: a trim whose float values make a matrix singular, for
  // example, fails here rather than on the device.
  TrimBlobContents check;
  TRIMLAB_RETURN_IF_ERROR(ReadBlob(bytes, name + " (as exported)", &check));
  *blob = std::move(bytes);
  return Status::Ok();
}

Status CheckCHeaderSymbol(const std::string& symbol) {
  const std::string problem = CSymbolProblem(symbol);
  if (problem.empty()) return Status::Ok();
  return Status::InvalidInput("symbol '" + PrintableForMessage(symbol) + "' " + problem);
}

Status TrimToCHeader(const json& trim, const std::string& name, const std::string& symbol,
                     std::string* header, std::vector<std::string>* notes) {
  TRIMLAB_RETURN_IF_ERROR(CheckCHeaderSymbol(symbol));
  ExportData d;
  TRIMLAB_RETURN_IF_ERROR(Prepare(trim, name, &d, notes, "C header"));
  const std::string guard = "TRIMLAB_TRIM_" + Upper(symbol) + "_H_";
  std::ostringstream o;
  o << "/* Trim for device \"" << d.device_id << "\"";
  if (!d.serial.empty()) o << " (serial \"" << d.serial << "\")";
  o << ", created " << d.created << ",\n"
    << " * exported by trimlab " << TrimToolVersion() << "; trim id " << Hex32(d.trim_id)
    << " (CRC-32 of the canonical JSON).\n"
    << " * Generated: regenerate with `trimlab export --format c-header` rather than editing.\n"
    << " *\n"
    << " *   calibrated = matrix * (raw - offset(temp))\n"
    << " *   offset(temp) = offset + temp_coeffs[i][0] * d + temp_coeffs[i][1] * d * d,\n"
    << " *   d = temp - temp_ref_c, using only the first temp_order coefficients.\n"
    << " *\n"
    << " * Each float is printed with the fewest digits that convert back to exactly the same\n"
    << " * float, so this header and the blob hold identical values (docs/trim-format.md). */\n"
    << "#ifndef " << guard << "\n#define " << guard << "\n\n"
    << "/* The types, revision 2 (revision 1 had no orientation_filter): headers of the same\n"
    << " * revision can be included together; mixing revisions fails to compile. */\n"
    << "#ifndef TRIMLAB_TRIM_TYPES_2_DEFINED\n#define TRIMLAB_TRIM_TYPES_2_DEFINED\n"
    << "typedef struct {\n"
    << "  int present;              /* 0: no trim for this sensor, use raw readings */\n"
    << "  float matrix[3][3];       /* row-major */\n"
    << "  float offset[3];          /* raw units */\n"
    << "  int temp_order;           /* 0, 1 or 2 temperature terms */\n"
    << "  float temp_ref_c;         /* degC */\n"
    << "  float temp_coeffs[3][2];  /* per axis: raw units per degC, per degC^2 */\n"
    << "} trimlab_sensor_trim;\n\n"
    << FilterStruct() << "\n"
    << "typedef struct {\n"
    << "  const char* device_id;\n"
    << "  const char* serial;       /* \"\" when none */\n"
    << "  const char* created;      /* ISO 8601 UTC */\n"
    << "  unsigned long trim_id;    /* CRC-32 of the canonical trim JSON */\n"
    << "  trimlab_sensor_trim accelerometer;\n"
    << "  trimlab_sensor_trim gyroscope;\n"
    << "  trimlab_sensor_trim magnetometer;\n"
    << "  trimlab_filter_params orientation_filter;\n"
    << "} trimlab_trim;\n"
    << "#endif /* TRIMLAB_TRIM_TYPES_2_DEFINED */\n\n"
    << "static const trimlab_trim " << symbol << " = {\n"
    << "    \"" << d.device_id << "\", \"" << d.serial << "\", \"" << d.created << "\", "
    << Hex32(d.trim_id) << "UL,\n"
    << SensorInitializer(d.floats.accelerometer, "accelerometer") << ",\n"
    << SensorInitializer(d.floats.gyroscope, "gyroscope") << ",\n"
    << SensorInitializer(d.floats.magnetometer, "magnetometer") << ",\n"
    << FilterInitializer(d.has_filter, d.filter_floats) << "};\n\n"
    << "#endif /* " << guard << " */\n";
  *header = o.str();
  return Status::Ok();
}

Status ReadBlob(const std::string& blob, const std::string& name, TrimBlobContents* contents) {
  const TrimBlobError e =
      ReadTrimBlob(reinterpret_cast<const uint8_t*>(blob.data()), blob.size(), contents);
  if (e != TrimBlobError::kOk) {
    return Bad(name, std::string("corrupt trim blob: ") + TrimBlobErrorMessage(e) + " (" +
                         std::to_string(blob.size()) + " bytes)");
  }
  return Status::Ok();
}

Status VerifyBlobAgainstTrim(const std::string& blob, const std::string& blob_name,
                             const json& trim, const std::string& trim_name,
                             std::vector<std::string>* notes) {
  TrimBlobContents c;
  TRIMLAB_RETURN_IF_ERROR(ReadBlob(blob, blob_name, &c));
  ExportData d;
  TRIMLAB_RETURN_IF_ERROR(Prepare(trim, trim_name, &d, nullptr, "blob"));
  std::vector<std::string> diffs;
  CompareSensor(c.trims.accelerometer, d.bundle.accelerometer, "accelerometer", &diffs);
  CompareSensor(c.trims.gyroscope, d.bundle.gyroscope, "gyroscope", &diffs);
  CompareSensor(c.trims.magnetometer, d.bundle.magnetometer, "magnetometer", &diffs);
  CompareFilter(c, d, &diffs);
  if (!c.has_identity) {
    diffs.push_back("the blob has no device identity section");
  } else {
    const std::string id(c.identity.device_id, c.identity.device_id_size);
    const std::string serial(c.identity.serial == nullptr ? "" : c.identity.serial,
                             c.identity.serial_size);
    if (id != d.device_id) diffs.push_back("device_id: blob '" + id + "', trim '" + d.device_id + "'");
    if (serial != d.serial) diffs.push_back("serial: blob '" + serial + "', trim '" + d.serial + "'");
    if (c.identity.created_unix_s != d.created_unix_s) {
      diffs.push_back("created: blob " + std::to_string(c.identity.created_unix_s) +
                      " s, trim " + d.created);
    }
    if (c.identity.trim_id != d.trim_id && notes != nullptr) {
      notes->push_back("trim id differs (blob " + Hex32(c.identity.trim_id) + ", trim " +
                       Hex32(d.trim_id) +
                       "): the JSON changed after export in fields the blob does not carry");
    }
  }
  if (!diffs.empty()) {
    std::string msg = "blob does not match " + trim_name + ":";
    for (size_t i = 0; i < diffs.size() && i < 8; ++i) msg += "\n  " + diffs[i];
    if (diffs.size() > 8) msg += "\n  ... and " + std::to_string(diffs.size() - 8) + " more";
    return Bad(blob_name, msg);
  }
  return Status::Ok();
}

std::string DescribeBlob(const std::string& blob, bool values) {
  TrimBlobContents c;
  if (!ReadBlob(blob, "blob", &c).ok()) return "corrupt blob\n";
  std::ostringstream o;
  o << "trim blob v" << kTrimBlobVersion << ", " << blob.size() << " bytes, " << c.section_count
    << " sections, CRC-32 " << Hex32(c.crc) << "\n";
  if (c.has_identity) {
    o << "  device " << std::string(c.identity.device_id, c.identity.device_id_size);
    if (c.identity.serial_size > 0) {
      o << ", serial " << std::string(c.identity.serial, c.identity.serial_size);
    }
    o << ", created " << c.identity.created_unix_s << " (unix s), trim id "
      << Hex32(c.identity.trim_id) << "\n";
  }
  const auto* data = reinterpret_cast<const uint8_t*>(blob.data());
  size_t pos = kTrimBlobHeaderSize;
  while (pos + kTrimBlobSectionHeaderSize <= blob.size() - kTrimBlobCrcSize) {
    const uint16_t id = blob_detail::LoadU16(data + pos);
    const uint32_t body = blob_detail::LoadU32(data + pos + 4);
    char line[128];
    std::snprintf(line, sizeof(line), "  section 0x%04X %-22s body %4u bytes, %4u with header\n",
                  id, SectionName(id), body,
                  static_cast<unsigned>(kTrimBlobSectionHeaderSize + blob_detail::Pad4(body)));
    o << line;
    if (id >= kTrimBlobAccelerometer && id <= kTrimBlobMagnetometer) {
      const SensorTrim<float>& t = id == kTrimBlobAccelerometer ? c.trims.accelerometer
                                   : id == kTrimBlobGyroscope   ? c.trims.gyroscope
                                                                : c.trims.magnetometer;
      o << "    temperature order " << t.temp_order << "\n";
    } else if (id == kTrimBlobFilterParameters) {
      o << "    " << c.filter_param_count << " parameters";
      if (c.filter_param_count > kTrimBlobFilterParamCount) {
        o << " (" << c.filter_param_count - kTrimBlobFilterParamCount
          << " beyond the ones this trimlab knows, skipped)";
      }
      o << "\n";
      const uint16_t n = std::min<uint16_t>(c.filter_param_count, kTrimBlobFilterParamCount);
      for (uint16_t i = 0; values && i < n; ++i) {
        std::snprintf(line, sizeof(line), "      %-26s %-14s %s\n", kTrimBlobFilterParamNames[i],
                      FormatFloatExact(c.filter_params.*(kTrimBlobFilterParamMembers<float>[i]))
                          .c_str(),
                      kTrimBlobFilterParamUnits[i]);
        o << line;
      }
    }
    pos += kTrimBlobSectionHeaderSize + blob_detail::Pad4(body);
  }
  return o.str();
}

}  // namespace trimlab::calib
