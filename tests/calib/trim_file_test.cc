// Trim format v1: the loader rejects each malformed class with a message naming where; writing
// sections merges, keeps identity and refuses another device's file.
#include "trimlab/calib/trim_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;

json Provenance() {
  return {{"pipeline", "mag"},
          {"capture", "cap.csv"},
          {"model", "ellipsoid"},
          {"options", {{"loss", "huber"}}},
          {"created", "2024-05-01T12:34:56Z"},
          {"tool_version", "0.1.0"}};
}

// A valid v1 trim with all three sensor sections.
json ValidTrim() {
  json t = {{"format", "trimlab-trim"},
            {"version", 1},
            {"device_id", "imu-board-07"},
            {"serial", "SN0042"},
            {"created", "2024-05-01T12:34:56Z"},
            {"tool_version", "0.1.0"}};
  t["magnetometer"] = {{"matrix", {1.02, 0.01, -0.02, 0.01, 0.97, 0.03, -0.02, 0.03, 1.01}},
                       {"offset", {12.0, -30.5, 4.25}},
                       {"field_strength", 48.5},
                       {"provenance", Provenance()}};
  t["accelerometer"] = {{"matrix", {1.01, 0.002, -0.001, 0, 0.99, 0.003, 0, 0, 1.0}},
                        {"offset", {0.1, -0.2, 0.05}},
                        {"temperature", {{"order", 2}, {"ref_c", 25.0},
                                         {"coeffs", {1e-3, 1e-5, -2e-3, 0, 5e-4, -1e-6}}}},
                        {"provenance", Provenance()}};
  t["accelerometer"]["provenance"]["pipeline"] = "imu";
  t["gyroscope"] = {{"matrix", {1, 0, 0, 0, 1, 0, 0, 0, 1}},
                    {"offset", {0.01, 0.02, -0.03}},
                    {"provenance", Provenance()}};
  return t;
}

// Expects ValidateTrim to refuse `t` with a message containing `needle`.
void ExpectRejected(const json& t, const std::string& needle) {
  const Status s = ValidateTrim(t, "T.json");
  EXPECT_FALSE(s.ok()) << "accepted; expected an error about: " << needle;
  EXPECT_EQ(s.exit_code(), 2);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("T.json"), std::string::npos) << s.message();
}

json With(std::function<void(json&)> edit) {
  json t = ValidTrim();
  edit(t);
  return t;
}

TEST(TrimFile, ValidTrimAndNewTrimPass) {
  EXPECT_TRUE(ValidateTrim(ValidTrim(), "T.json").ok()) << ValidateTrim(ValidTrim(), "T").message();
  const json fresh = NewTrim();
  EXPECT_TRUE(ValidateTrim(fresh, "new").ok()) << ValidateTrim(fresh, "new").message();
  EXPECT_EQ(fresh["device_id"], kUnidentifiedDevice);
  EXPECT_EQ(fresh["tool_version"], TrimToolVersion());
  const json named = NewTrim({"dev-1", "S1"}, "2024-01-01T00:00:00Z");
  EXPECT_EQ(named["device_id"], "dev-1");
  EXPECT_EQ(named["serial"], "S1");
  EXPECT_EQ(named["created"], "2024-01-01T00:00:00Z");
  // Sections of later issues (filter parameters, models) are carried without sensor checks.
  EXPECT_TRUE(ValidateTrim(With([](json& t) { t["filter"] = {{"x", 1}}; }), "T").ok());
}

TEST(TrimFile, RejectsWrongContainer) {
  ExpectRejected(json::array(), "JSON object");
  ExpectRejected(With([](json& t) { t["format"] = "trimlab-filter"; }), "not a trim file");
  ExpectRejected(With([](json& t) { t.erase("format"); }), "not a trim file");
  ExpectRejected(With([](json& t) { t.erase("version"); }), "version");
  ExpectRejected(With([](json& t) { t["version"] = "1"; }), "version");
  ExpectRejected(With([](json& t) { t["version"] = 2; }), "version 2 is not supported");
  ExpectRejected(With([](json& t) { t["version"] = 0; }), "version 0 is not supported");
}

TEST(TrimFile, RejectsMissingOrBadIdentity) {
  ExpectRejected(With([](json& t) { t.erase("device_id"); }), "missing field 'device_id'");
  ExpectRejected(With([](json& t) { t["device_id"] = ""; }), "device_id: must have 1 to 64");
  ExpectRejected(With([](json& t) { t["device_id"] = std::string(65, 'a'); }), "has 65");
  ExpectRejected(With([](json& t) { t["device_id"] = 17; }), "device_id: must be a string");
  ExpectRejected(With([](json& t) { t["device_id"] = "a\tb"; }), "printable ASCII");
  ExpectRejected(With([](json& t) { t["device_id"] = "a\"b"; }), "without quotes");
  ExpectRejected(With([](json& t) { t["device_id"] = " ab"; }), "space");
  ExpectRejected(With([](json& t) { t["serial"] = "caf\xc3\xa9"; }), "serial");
  ExpectRejected(With([](json& t) { t.erase("created"); }), "missing field 'created'");
  ExpectRejected(With([](json& t) { t["created"] = "2024-05-01 12:34:56"; }), "created");
  ExpectRejected(With([](json& t) { t["created"] = "2024-02-30T00:00:00Z"; }), "created");
  ExpectRejected(With([](json& t) { t["created"] = "2024-05-01T12:34:56+02:00"; }), "created");
  ExpectRejected(With([](json& t) { t.erase("tool_version"); }), "missing field 'tool_version'");
  ExpectRejected(With([](json& t) { t["tool_version"] = ""; }), "tool_version");
}

TEST(TrimFile, RejectsNonFiniteNumbersAnywhere) {
  ExpectRejected(With([](json& t) { t["magnetometer"]["offset"][1] = NAN; }),
                 "magnetometer.offset[1]");
  ExpectRejected(With([](json& t) { t["magnetometer"]["field_strength"] = INFINITY; }),
                 "magnetometer.field_strength: is not a finite number");
  ExpectRejected(With([](json& t) { t["filter"] = {{"gain", {1.0, -INFINITY}}}; }),
                 "filter.gain[1]");
}

TEST(TrimFile, RejectsBadSensorSections) {
  ExpectRejected(With([](json& t) { t["gyroscope"] = json::array(); }), "gyroscope: a section must be an object");
  ExpectRejected(With([](json& t) { t["gyroscope"].erase("matrix"); }), "missing field 'matrix'");
  ExpectRejected(With([](json& t) { t["gyroscope"].erase("offset"); }), "missing field 'offset'");
  ExpectRejected(With([](json& t) { t["gyroscope"]["matrix"].erase(8); }), "array of 9 numbers");
  ExpectRejected(With([](json& t) { t["gyroscope"]["offset"][0] = "0.1"; }), "not a number");
  ExpectRejected(With([](json& t) { t["gyroscope"]["matrix"] = {1, 2, 3, 2, 4, 6, 0, 0, 1}; }),
                 "gyroscope.matrix: is singular");
  ExpectRejected(With([](json& t) { t["accelerometer"]["temperature"]["order"] = 3; }),
                 "must be 0, 1 or 2");
  ExpectRejected(With([](json& t) { t["accelerometer"]["temperature"]["coeffs"].erase(0); }),
                 "accelerometer.temperature.coeffs");
  ExpectRejected(With([](json& t) { t["accelerometer"]["temperature"].erase("ref_c"); }), "ref_c");
}

// An order is compared as the integer the JSON holds: 2^32 (which a 32-bit read takes for 0),
// 2^32 + 1, 2^63 - 1, 2^64 - 1 (unsigned) and -1 are refused, naming the value.
TEST(TrimFile, TemperatureOrderBeyondInt32IsRefused) {
  const json values[] = {json(4294967296LL), json(4294967297LL), json(9223372036854775807LL),
                         json(18446744073709551615ULL), json(-1), json(-4294967296LL)};
  for (const json& order : values) {
    ExpectRejected(With([&](json& t) { t["accelerometer"]["temperature"]["order"] = order; }),
                   "accelerometer.temperature.order: must be 0, 1 or 2 (is " + order.dump() + ")");
  }
  json text;
  ASSERT_FALSE(ParseTrimText(With([](json& t) {
                               t["accelerometer"]["temperature"]["order"] = 4294967296LL;
                             }).dump(),
                             "T.json", &text)
                   .ok());
}

// Section names come from the file: in messages they are escaped (no terminal control sequence
// gets through) and cut short (a 10 MB name gives a short message).
TEST(TrimFile, SectionNamesInMessagesAreEscapedAndShort) {
  const std::string evil = "\x1b]2;pwned\x07\x1b[2J\r" + std::string(10 << 20, 'n');
  const Status s = ValidateTrim(With([&](json& t) { t[evil] = 7; }), "T.json");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().find('\x1b'), std::string::npos);
  EXPECT_EQ(s.message().find('\r'), std::string::npos);
  EXPECT_NE(s.message().find("T.json: \\x1B]2;pwned\\x07\\x1B[2J\\x0Dnnn"), std::string::npos)
      << s.message().substr(0, 200);
  EXPECT_NE(s.message().find("... (" + std::to_string(evil.size()) + " bytes): a section must be an object"),
            std::string::npos)
      << s.message().substr(0, 200);
  EXPECT_LT(s.message().size(), 200u);
  // UTF-8 stays readable; C1 controls, bidirectional overrides and invalid bytes are escaped.
  const Status u = ValidateTrim(With([](json& t) {
                                  t["gyroscope"] = 1;
                                }),
                                "T.json");
  EXPECT_NE(u.message().find("T.json: gyroscope: a section must be an object"), std::string::npos);
  const std::string mixed = "temp\xC2\xB0" "C \xC2\x9B" "2J \xE2\x80\xAE" "evil \xFF";
  const Status m = ValidateTrim(With([&](json& t) { t[mixed] = 1; }), "T.json");
  EXPECT_NE(m.message().find("temp\xC2\xB0" "C \\u009B2J \\u202Eevil \\xFF: a section must be an object"),
            std::string::npos)
      << m.message();
}

TEST(TrimFile, RejectsNonPositiveDefiniteSoftIron) {
  // Symmetric with det > 0 but two negative eigenvalues: a 180-degree turn, no soft iron.
  ExpectRejected(With([](json& t) { t["magnetometer"]["matrix"] = {-1, 0, 0, 0, -1, 0, 0, 0, 1}; }),
                 "is not positive definite");
  ExpectRejected(With([](json& t) { t["magnetometer"]["matrix"] = {1, 0.2, 0, 0.2, -0.5, 0, 0, 0, 1}; }),
                 "is not positive definite");
  // Not symmetric and mirrored (det < 0).
  ExpectRejected(With([](json& t) { t["magnetometer"]["matrix"] = {0, 1, 0, 1, 0, 0.1, 0, 0, 1}; }),
                 "det <= 0");
  // Rotation times soft iron (joint magnetometer-accelerometer mode) is accepted.
  const double c = std::cos(0.3), s = std::sin(0.3);
  const json rw = With([&](json& t) {
    t["magnetometer"]["matrix"] = {c * 1.1, -s * 0.9, 0, s * 1.1, c * 0.9, 0, 0, 0, 1.0};
  });
  EXPECT_TRUE(ValidateTrim(rw, "T").ok()) << ValidateTrim(rw, "T").message();
  // The same matrix in the accelerometer is not held to the soft-iron rule.
  EXPECT_TRUE(ValidateTrim(With([](json& t) {
                             t["accelerometer"]["matrix"] = {-1, 0, 0, 0, -1, 0, 0, 0, 1};
                           }),
                           "T")
                  .ok());
}

TEST(TrimFile, RejectsMissingProvenance) {
  ExpectRejected(With([](json& t) { t["magnetometer"].erase("provenance"); }),
                 "magnetometer: missing field 'provenance'");
  for (const char* key : {"pipeline", "capture", "model", "created", "tool_version", "options"}) {
    ExpectRejected(With([&](json& t) { t["gyroscope"]["provenance"].erase(key); }),
                   std::string("missing field '") + key + "'");
  }
  ExpectRejected(With([](json& t) { t["gyroscope"]["provenance"]["options"] = 3; }),
                 "options: must be an object");
  ExpectRejected(With([](json& t) { t["gyroscope"]["provenance"]["created"] = "yesterday"; }),
                 "provenance.created");
}

TEST(TrimFile, TextErrorsNameLineAndColumn) {
  json out;
  Status s = ParseTrimText("{\n  \"format\": \"trimlab-trim\",\n  \"version\": 1,,\n}", "T.json", &out);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("T.json:3:"), std::string::npos) << s.message();
  s = ParseTrimText("{\"a\": 1e400}", "T.json", &out);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not valid JSON"), std::string::npos) << s.message();
  s = ParseTrimText(ValidTrim().dump() + " x", "T.json", &out);
  EXPECT_FALSE(s.ok());
  // Duplicate keys are refused instead of silently keeping the last.
  std::string text = ValidTrim().dump();
  text.insert(text.find("\"offset\":[12.0"), "\"offset\":[0,0,0],");
  s = ParseTrimText(text, "T.json", &out);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("duplicate key 'magnetometer.offset'"), std::string::npos)
      << s.message();
  EXPECT_TRUE(ParseTrimText(ValidTrim().dump(2), "T.json", &out).ok());
  EXPECT_EQ(out, ValidTrim());
}

TEST(TrimFile, Timestamps) {
  int64_t t = -1;
  ASSERT_TRUE(ParseTrimTimestamp("1970-01-01T00:00:00Z", &t));
  EXPECT_EQ(t, 0);
  ASSERT_TRUE(ParseTrimTimestamp("2000-03-01T00:00:00Z", &t));
  EXPECT_EQ(t, 951868800);
  ASSERT_TRUE(ParseTrimTimestamp("2024-02-29T12:00:00.250Z", &t));
  EXPECT_EQ(t, 1709208000);
  ASSERT_TRUE(ParseTrimTimestamp("2100-03-01T00:00:00Z", &t));
  EXPECT_EQ(t, 4107542400);
  for (const char* bad : {"2023-02-29T00:00:00Z", "2024-00-10T00:00:00Z", "2024-01-10T24:00:00Z",
                          "2024-01-10T00:00:00", "2024-01-10T00:00:00.Z", "1969-12-31T23:59:59Z",
                          "2024-1-10T00:00:00Z"}) {
    EXPECT_FALSE(ParseTrimTimestamp(bad, &t)) << bad;
  }
  ASSERT_TRUE(ParseTrimTimestamp(TrimTimestampNow(), &t));
  EXPECT_GT(t, 1700000000);
}

std::string TempPath(const std::string& name) {
  return trimlab::testing::TempPath("trim_file_test_" + name);
}

TEST(TrimFile, WriteSectionsMergeAndRecordProvenance) {
  const std::string path = TempPath("merge.json");
  std::remove(path.c_str());
  SensorTrim<double> mag;
  mag.present = true;
  mag.matrix = Eigen::Vector3d(1.1, 0.9, 1.0).asDiagonal();
  mag.offset = Eigen::Vector3d(1, 2, 3);
  json section = SensorTrimToJson(mag);
  section["model"] = "diagonal";
  TrimSectionInfo info;
  info.identity = {"dev-9", "S9"};
  info.provenance = {"mag", "cap.csv", "diagonal", {{"loss", "cauchy"}}};
  info.created = "2024-06-01T08:00:00Z";
  ASSERT_TRUE(WriteTrimSection(path, "magnetometer", section, info).ok());

  // The legacy three-argument call keeps the file's identity and marks what it did not record.
  SensorTrim<double> gyro;
  gyro.present = true;
  gyro.offset = Eigen::Vector3d(0.01, 0, 0);
  ASSERT_TRUE(WriteTrimSection(path, "gyroscope", SensorTrimToJson(gyro)).ok());

  json t;
  ASSERT_TRUE(LoadTrimFile(path, &t).ok());
  EXPECT_EQ(t["device_id"], "dev-9");
  EXPECT_EQ(t["serial"], "S9");
  EXPECT_EQ(t["created"], "2024-06-01T08:00:00Z");
  EXPECT_EQ(t["magnetometer"]["provenance"]["capture"], "cap.csv");
  EXPECT_EQ(t["magnetometer"]["provenance"]["options"]["loss"], "cauchy");
  EXPECT_EQ(t["magnetometer"]["provenance"]["created"], "2024-06-01T08:00:00Z");
  EXPECT_EQ(t["gyroscope"]["provenance"]["pipeline"], "imu");
  EXPECT_EQ(t["gyroscope"]["provenance"]["capture"], kUnrecorded);
  TrimBundle<double> b;
  ASSERT_TRUE(TrimBundleFromJson(t, path, &b).ok());
  EXPECT_TRUE(b.magnetometer.present && b.gyroscope.present && !b.accelerometer.present);
  EXPECT_DOUBLE_EQ(b.magnetometer.matrix(0, 0), 1.1);

  // Another device's section is refused and the file stays as it was.
  std::string before;
  ASSERT_TRUE(ReadFileToString(path, &before).ok());
  info.identity = {"dev-10", ""};
  const Status s = WriteTrimSection(path, "accelerometer", SensorTrimToJson(gyro), info);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("belongs to device 'dev-9'"), std::string::npos) << s.message();
  std::string after;
  ASSERT_TRUE(ReadFileToString(path, &after).ok());
  EXPECT_EQ(before, after);
}

// A merge into an existing file whose temperature order is out of range is refused and leaves
// the file alone.
TEST(TrimFile, MergeRefusesAFileWithABadTemperatureOrder) {
  const std::string path = trimlab::testing::TempPath("trim_file_bad_order.json");
  json t = ValidTrim();
  t["accelerometer"]["temperature"]["order"] = 4294967296LL;
  const std::string text = t.dump(2) + "\n";
  ASSERT_TRUE(WriteFileAtomically(path, text).ok());
  const Status s = WriteTrimSection(path, "gyroscope", ValidTrim()["gyroscope"]);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("temperature.order: must be 0, 1 or 2 (is 4294967296)"),
            std::string::npos)
      << s.message();
  std::string now;
  ASSERT_TRUE(ReadFileToString(path, &now).ok());
  EXPECT_EQ(now, text);
}

TEST(TrimFile, WriteRefusesInvalidSectionsAndForeignFiles) {
  const std::string path = TempPath("refuse.json");
  WriteFileAtomically(path, "{\"not\": \"a trim\"}\n").ok();
  SensorTrim<double> t;
  t.present = true;
  EXPECT_FALSE(WriteTrimSection(path, "gyroscope", SensorTrimToJson(t)).ok());
  std::string text;
  ASSERT_TRUE(ReadFileToString(path, &text).ok());
  EXPECT_EQ(text, "{\"not\": \"a trim\"}\n");
  std::remove(path.c_str());
  json bad = SensorTrimToJson(t);
  bad["offset"][0] = NAN;
  const Status s = WriteTrimSection(path, "gyroscope", bad);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("refusing to write an invalid trim"), std::string::npos) << s.message();
  EXPECT_FALSE(ReadFileToString(path, &text).ok());  // nothing written
  EXPECT_FALSE(WriteTrimSection(path, "version", SensorTrimToJson(t)).ok());
}

TEST(TrimFile, BundleReadsTrimsWithoutMetadata) {
  // The "trim" inside a simulator truth file carries sections only.
  json t = {{"format", "trimlab-trim"}, {"version", 1}};
  t["gyroscope"] = {{"matrix", {2, 0, 0, 0, 2, 0, 0, 0, 2}}, {"offset", {1, 2, 3}}};
  TrimBundle<double> b;
  ASSERT_TRUE(TrimBundleFromJson(t, "truth", &b).ok());
  EXPECT_TRUE(b.gyroscope.present);
  EXPECT_EQ(b.gyroscope.Apply(Eigen::Vector3d(2, 3, 4)), Eigen::Vector3d(2, 2, 2));
  t["version"] = 3;
  EXPECT_FALSE(TrimBundleFromJson(t, "truth", &b).ok());
}

}  // namespace
}  // namespace trimlab::calib
