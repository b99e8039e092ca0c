// Trim files: the versioned JSON container for everything a device receives (docs/trim-format.md).
//
//   {"format": "trimlab-trim", "version": 1,
//    "device_id": "imu-board-07", "serial": "SN0042" (optional),
//    "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0",
//    "magnetometer": {..., "provenance": {...}}, "accelerometer": {...}, "gyroscope": {...},
//    "orientation_filter": {...}, ...}
//
// Each pipeline writes its own section; writing a section keeps the others already in the file
// (so `trimlab mag` then `trimlab imu` build one trim), and refuses a file of another device.
// Sensor sections share the fields "matrix" (3x3 row-major), "offset" (3) and optionally
// "temperature" {"order", "ref_c", "coeffs" (3 x order, row-major by axis)} with
// calibrated = matrix * (raw - offset(temp)), "raw_unit" and "calibrated_unit", and carry
// "provenance" {"pipeline", "capture", "model", "options", "created", "tool_version"}. The
// "orientation_filter" section holds the orientation-filter parameters (kFilterSectionKey).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/trim.h"

namespace trimlab {
template <typename T>
struct OrientationFilterParams;  // estimators/orientation_filter.h
}  // namespace trimlab

namespace trimlab::calib {

inline constexpr const char* kTrimFormat = "trimlab-trim";
inline constexpr int kTrimVersion = 1;
// The device_id written when the writer was not told one (docs/trim-format.md).
inline constexpr const char* kUnidentifiedDevice = "unidentified";
// The provenance value written when a pipeline did not record a field.
inline constexpr const char* kUnrecorded = "unrecorded";
inline constexpr int kMaxDeviceStringLength = 64;

// The orientation-filter section (docs/trim-format.md, "orientation_filter"): a FILTER.json
// document (calib/filter_params.h: "format", "version", "params" with every parameter as
// {"value", "unit"}) plus "provenance" {"pipeline": "filter-params", "source", "tool_version"}.
// It has no creation time, so that the same FILTER.json merged into the same trim always gives
// the same bytes (and the same trim id and blob).
inline constexpr const char* kFilterSectionKey = "orientation_filter";

// Top-level keys that are metadata, not sections.
bool IsTrimMetadataKey(const std::string& key);
// "accelerometer", "gyroscope", "magnetometer".
bool IsSensorSectionKey(const std::string& key);

// Which device a trim belongs to. An empty field means "not given": keep the file's (a new file
// gets device_id "unidentified" and no serial).
struct TrimIdentity {
  std::string device_id;
  std::string serial;  // optional
};

// How a section was made.
struct TrimProvenance {
  std::string pipeline;  // "mag", "imu", "convert", ...
  std::string capture;   // the input capture as given on the command line
  std::string model;     // the model fitted ("ellipsoid", "six-position", ...)
  nlohmann::json options = nlohmann::json::object();  // the options that shaped the result
};

struct TrimSectionInfo {
  TrimIdentity identity;
  // An existing file whose device_id or serial differs from `identity` is refused (the file is
  // left untouched); with replace_identity it is re-assigned to `identity` instead (with a note).
  bool replace_identity = false;
  TrimProvenance provenance;
  std::string created;  // ISO 8601 UTC time stamp; empty: now
  // Files written in the same all-or-nothing step as the trim (the job's HTML report): either
  // the trim and all of these are replaced, or none of them.
  std::vector<OutputFile> companions;
};

// Checks given identity strings (the device_id and serial rules of docs/trim-format.md); empty
// fields are "not given" and pass. Messages name the fields as `device_id_name`/`serial_name`.
Status CheckTrimIdentity(const TrimIdentity& identity, const std::string& device_id_name = "device_id",
                         const std::string& serial_name = "serial");

// Applies `identity` to the trim document `trim` read from `path` (docs/trim-format.md,
// "Device identity when writing"): a given field that matches, or fills an unidentified/absent
// one, is taken; one that differs is an InvalidInput naming the file and both identities, unless
// `replace` (then it is replaced, with a note). Fields not given keep the file's; a note says
// when the result is still unidentified. `what` names the section(s) being written, for messages.
Status MergeTrimIdentity(const TrimIdentity& identity, bool replace, const std::string& path,
                         const std::string& what, nlohmann::json* trim,
                         std::vector<std::string>* notes);

// The identity checks of MergeTrimIdentity for writing `what` with `info` into `path`, without
// writing. A missing file, and one that is no valid trim (the write itself refuses that), pass.
// Tools call it before a long calibration so that a refusal comes first.
Status CheckTrimWriteIdentity(const std::string& path, const std::string& what,
                              const TrimSectionInfo& info, std::vector<std::string>* notes);

// The identity check before replacing the whole file at `path` with a new trim for `identity`
// (an empty device_id: the new trim is "unidentified"), as `convert --from` does: an existing
// valid trim of a named device is replaced only by a trim of the same device (and serial, where
// both have one); anything else is an InvalidInput naming the file and both identities, unless
// `replace` (then a note says whose file was replaced). A missing file, an unidentified trim and
// a file that is no valid trim pass.
Status CheckTrimReplaceIdentity(const std::string& path, const TrimIdentity& identity,
                                bool replace, std::vector<std::string>* notes);

// Reads and validates a trim file: every check of ValidateTrim, plus JSON syntax (with line and
// column) and duplicate keys.
Status LoadTrimFile(const std::string& path, nlohmann::json* trim);
// Parses trim text (as read from `name`) and validates it.
Status ParseTrimText(const std::string& text, const std::string& name, nlohmann::json* trim);
// Validates a trim document in memory; `name` stands for the file in messages. Checks: format
// tag; version (unknown versions refused); device_id, serial, created, tool_version; every number
// anywhere finite; each sensor section's matrix/offset/temperature and provenance; the
// magnetometer soft-iron matrix positive definite (docs/trim-format.md, "Loader checks").
Status ValidateTrim(const nlohmann::json& trim, const std::string& name);

// An empty, valid trim document (format, version, identity, created now, tool version).
nlohmann::json NewTrim(const TrimIdentity& identity = {}, const std::string& created = "");

// Puts `section` under `key` in the trim at `path` (created when missing, other sections kept)
// and writes it atomically, after validating the result. An existing file that is not a valid
// trim, or that belongs to another device (MergeTrimIdentity), is an error and stays untouched.
// The section's "provenance" is set from `info` (with its creation time and this tool's
// version). Notes on the identity (unidentified, adopted, replaced) go to `notes` when given.
Status WriteTrimSection(const std::string& path, const std::string& key,
                        const nlohmann::json& section, const TrimSectionInfo& info,
                        std::vector<std::string>* notes = nullptr);
// As WriteTrimSection for several sections in one atomic write: `sections` is an object of
// key -> section, each given the same provenance.
Status WriteTrimSections(const std::string& path, const nlohmann::json& sections,
                         const TrimSectionInfo& info, std::vector<std::string>* notes = nullptr);
// As above with provenance taken from section["provenance"] when the pipeline put one there, and
// "unrecorded" for what it did not record; the device stays the file's, or "unidentified".
Status WriteTrimSection(const std::string& path, const std::string& key,
                        const nlohmann::json& section);
// Validates and writes a whole trim document atomically.
Status WriteTrimFile(const std::string& path, const nlohmann::json& trim);

// The runtime bundle of the sensor sections present. Checks the format tag, version and the
// sensor sections' numbers only (so it also reads the "trim" inside a simulator truth file).
Status TrimBundleFromJson(const nlohmann::json& trim, const std::string& name,
                          TrimBundle<double>* bundle);
// The JSON fields of one sensor trim ("matrix", "offset", "temperature").
nlohmann::json SensorTrimToJson(const SensorTrim<double>& trim);
Status SensorTrimFromJson(const nlohmann::json& section, const std::string& where,
                          SensorTrim<double>* trim);

// The orientation_filter section holding `params` (every parameter, canonical units), made from
// `source` (the FILTER.json path as given, for provenance).
nlohmann::json FilterSectionFromParams(const OrientationFilterParams<double>& params,
                                       const std::string& source);
// The parameters of the trim's orientation_filter section (parameters it does not list keep
// their defaults); *present is false, and *params the defaults, when the trim has none.
Status FilterParamsFromTrim(const nlohmann::json& trim, const std::string& name, bool* present,
                            OrientationFilterParams<double>* params);
// Reads FILTER.json at `filter_path` and puts it into `trim` as its orientation_filter section,
// replacing one already there (with a note when its values differ). `trim_name` names the trim.
Status SetTrimFilterParams(const std::string& filter_path, const std::string& trim_name,
                           nlohmann::json* trim, std::vector<std::string>* notes);

// Unit fields of a sensor section (docs/trim-format.md, "Sensor sections"): "raw_unit" (raw
// readings and offset) and "calibrated_unit" (what matrix * (raw - offset) gives).
inline constexpr const char* kRawUnitKey = "raw_unit";
inline constexpr const char* kCalibratedUnitKey = "calibrated_unit";
// The units of a sensor section ("" when not recorded); reads the names of files written before
// the names were unified ("input_units", "units", "unit") too.
void SensorSectionUnits(const nlohmann::json& section, std::string* raw_unit,
                        std::string* calibrated_unit);
// Renames those earlier unit fields of the sensor sections to raw_unit / calibrated_unit (done
// by ParseTrimText, so every loaded trim uses one naming). A section holding an earlier name
// beside the new one with another value is an error naming both.
Status UpgradeTrimUnitNames(nlohmann::json* trim, const std::string& name);

// "YYYY-MM-DDTHH:MM:SSZ" for the current time (UTC).
std::string TrimTimestampNow();
// Parses "YYYY-MM-DDTHH:MM:SS[.fraction]Z" (UTC) into seconds since 1970-01-01 (fraction dropped).
bool ParseTrimTimestamp(const std::string& text, int64_t* unix_seconds);
// The version string this build writes into "tool_version".
const char* TrimToolVersion();

}  // namespace trimlab::calib
