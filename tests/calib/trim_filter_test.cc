// Orientation-filter parameters in the trim container: the orientation_filter section of the
// trim JSON, blob section 0x0100 decoded by the device reader into OrientationFilterParams<float>
// with the exact floats of the JSON, the C header's trimlab_filter_params, verification to float
// precision, and the tables of the blob and of FILTER.json agreeing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "trimlab/calib/filter_params.h"
#include "trimlab/calib/trim_export.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;
using ParamsD = OrientationFilterParams<double>;

std::string TempPath(const std::string& name) {
  return trimlab::testing::TempPath("trim_filter_test_" + name);
}

// Tuned values, none of them a float and none at its default.
ParamsD Tuned() {
  ParamsD p;
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    double& v = p.*(kTrimBlobFilterParamMembers<double>[i]);
    v = v * 1.0123456789 + 1e-3 * (i + 1) / 3.0;
  }
  p.declination = -0.26179938779914941;  // -15 deg
  return p;
}

json TrimWithFilter(const ParamsD& p) {
  json t = NewTrim({"board-7", "S7"}, "2024-05-01T12:34:56Z");
  SensorTrim<double> mag;
  mag.present = true;
  mag.matrix = Eigen::Vector3d(1.02, 0.97, 1.01).asDiagonal();
  mag.offset = Eigen::Vector3d(12.345678901, -30.5, 4.25);
  t["magnetometer"] = SensorTrimToJson(mag);
  t["magnetometer"]["provenance"] = {{"pipeline", "mag"}, {"capture", "cap.csv"},
                                     {"model", "diagonal"}, {"options", json::object()},
                                     {"created", "2024-05-01T12:34:56Z"},
                                     {"tool_version", "0.1.0"}};
  t[kFilterSectionKey] = FilterSectionFromParams(p, "FILTER.json");
  return t;
}

uint32_t Bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}

TEST(TrimFilter, SectionValidatesLikeFilterJson) {
  const json t = TrimWithFilter(Tuned());
  ASSERT_TRUE(ValidateTrim(t, "T.json").ok()) << ValidateTrim(t, "T.json").message();
  EXPECT_EQ(t[kFilterSectionKey]["format"], kFilterFormat);
  EXPECT_EQ(t[kFilterSectionKey]["params"].size(), kTrimBlobFilterParamCount);
  EXPECT_EQ(t[kFilterSectionKey]["params"]["mag_noise"]["unit"], "uT");
  bool present = false;
  ParamsD back;
  ASSERT_TRUE(FilterParamsFromTrim(t, "T.json", &present, &back).ok());
  ASSERT_TRUE(present);
  EXPECT_EQ(back.mag_ref_tau, Tuned().mag_ref_tau);

  auto rejected = [&](std::function<void(json&)> edit, const std::string& needle) {
    json bad = t;
    edit(bad[kFilterSectionKey]);
    const Status s = ValidateTrim(bad, "T.json");
    EXPECT_FALSE(s.ok()) << needle;
    EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("T.json: orientation_filter"), std::string::npos) << s.message();
  };
  rejected([](json& f) { f["params"]["gyro_nosie_density"] = 1.0; }, "unknown parameter");
  rejected([](json& f) { f["params"]["mag_noise"]["unit"] = "G"; }, "unit must be \"uT\"");
  rejected([](json& f) { f["params"]["accel_noise"]["value"] = 0.0; }, "accel_noise: value 0 is outside its range [1e-06, 100] m/s^2");
  rejected([](json& f) { f["version"] = 2; }, "version");
  rejected([](json& f) { f.erase("provenance"); }, "missing field 'provenance'");
  rejected([](json& f) { f["provenance"].erase("source"); }, "missing field 'source'");
  // A bare number in the canonical unit and angles in degrees are FILTER.json rules too.
  json ok = t;
  ok[kFilterSectionKey]["params"]["accel_noise"] = 0.25;
  ok[kFilterSectionKey]["params"]["declination"] = {{"value", -15.0}, {"unit", "deg"}};
  EXPECT_TRUE(ValidateTrim(ok, "T.json").ok()) << ValidateTrim(ok, "T.json").message();
  // Without the section, the parameters are the defaults.
  json none = t;
  none.erase(kFilterSectionKey);
  ASSERT_TRUE(FilterParamsFromTrim(none, "T.json", &present, &back).ok());
  EXPECT_FALSE(present);
  EXPECT_EQ(back.accel_noise, ParamsD().accel_noise);
}

// JSON -> blob -> device reader: every filter parameter is the float nearest the JSON double,
// bit for bit, next to the sensor trims.
TEST(TrimFilter, BlobRoundTripGivesTheFloatsOfTheJson) {
  const ParamsD p = Tuned();
  const json t = TrimWithFilter(p);
  std::string blob;
  std::vector<std::string> notes;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, &notes).ok());
  EXPECT_TRUE(notes.empty()) << notes[0];
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  ASSERT_TRUE(c.has_filter_params);
  EXPECT_EQ(c.filter_param_count, kTrimBlobFilterParamCount);
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    const double want = p.*(kTrimBlobFilterParamMembers<double>[i]);
    const float got = c.filter_params.*(kTrimBlobFilterParamMembers<float>[i]);
    EXPECT_EQ(Bits(got), Bits(static_cast<float>(want))) << kTrimBlobFilterParamNames[i];
  }
  EXPECT_EQ(Bits(c.trims.magnetometer.offset(0)), Bits(12.345678901f));
  // 16 + identity (8 + 16 + 7 + 2, padded: 36) + magnetometer (60) + filter (8 + 4 + 25 * 4).
  EXPECT_EQ(blob.size(), 16u + 36 + 60 + 112);
}

TEST(TrimFilter, EverySingleByteCorruptionIsRejected) {
  std::string blob;
  ASSERT_TRUE(TrimToBlob(TrimWithFilter(Tuned()), "T.json", &blob, nullptr).ok());
  TrimBlobContents c;
  int accepted = 0;
  for (size_t i = 0; i < blob.size(); ++i) {
    for (int x : {0x01, 0x80, 0xFF, 0x5A}) {
      std::string b = blob;
      b[i] = static_cast<char>(b[i] ^ x);
      if (ReadBlob(b, "B", &c).ok()) ++accepted;
    }
  }
  EXPECT_EQ(accepted, 0);
}

// Values outside the table's ranges (which hold in float too) are refused naming the value and
// the range: one that would be 0 in float, one beyond the float range.
TEST(TrimFilter, ValuesThatLoseTheirRangeInFloatAreRefused) {
  ParamsD p = Tuned();
  p.accel_gate = 1e-50;  // positive in double, 0 in float
  std::string blob;
  Status s = TrimToBlob(TrimWithFilter(p), "T.json", &blob, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("orientation_filter: params.accel_gate: value 1e-50 is outside its "
                             "range [0.001, 1000000] m/s^2"),
            std::string::npos)
      << s.message();
  p = Tuned();
  p.mag_new_time = 1e39;
  s = TrimToBlob(TrimWithFilter(p), "T.json", &blob, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("mag_new_time: value 1e+39 is outside its range [0, 86400] s"),
            std::string::npos)
      << s.message();
  // An extra section cannot take the filter's id.
  s = TrimToBlob(TrimWithFilter(Tuned()), "T.json", &blob, nullptr,
                 {{kTrimBlobFilterParameters, "abcd"}});
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("0x0100"), std::string::npos) << s.message();
}

TEST(TrimFilter, VerifyComparesTheParameters) {
  const json t = TrimWithFilter(Tuned());
  std::string blob;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  std::vector<std::string> notes;
  Status s = VerifyBlobAgainstTrim(blob, "B.bin", t, "T.json", &notes);
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(notes.empty());
  // Two float ulps away on one parameter: named.
  json off = t;
  const float f = static_cast<float>(Tuned().rest_min_time);
  off[kFilterSectionKey]["params"]["rest_min_time"]["value"] =
      std::nextafter(std::nextafter(f, 100.0f), 100.0f);
  s = VerifyBlobAgainstTrim(blob, "B.bin", off, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("orientation_filter.rest_min_time: blob"), std::string::npos)
      << s.message();
  // Present on one side only.
  json none = t;
  none.erase(kFilterSectionKey);
  s = VerifyBlobAgainstTrim(blob, "B.bin", none, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("orientation_filter is in the blob but not in the trim"),
            std::string::npos)
      << s.message();
  std::string plain;
  ASSERT_TRUE(TrimToBlob(none, "T.json", &plain, nullptr).ok());
  s = VerifyBlobAgainstTrim(plain, "B.bin", t, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("orientation_filter is missing from the blob"), std::string::npos);
  // The description lists the section and, on request, the values.
  const std::string d = DescribeBlob(blob, true);
  EXPECT_NE(d.find("section 0x0100 filter parameters"), std::string::npos) << d;
  EXPECT_NE(d.find("body  104 bytes,  112 with header"), std::string::npos) << d;
  EXPECT_NE(d.find("25 parameters"), std::string::npos) << d;
  EXPECT_NE(d.find("mag_rejection_factor"), std::string::npos) << d;
  EXPECT_EQ(DescribeBlob(blob).find("mag_rejection_factor"), std::string::npos);
}

TEST(TrimFilter, SetFromFilterJsonIsReproducible) {
  const std::string path = TempPath("FILTER.json");
  ASSERT_TRUE(WriteFileAtomically(path, R"({"format": "trimlab-filter", "version": 1,
    "params": {"accel_noise": 0.45, "mag_dip_threshold": {"value": 12, "unit": "deg"}}})")
                  .ok());
  json a = TrimWithFilter(Tuned());
  json b = a;
  std::vector<std::string> notes;
  ASSERT_TRUE(SetTrimFilterParams(path, "T.json", &a, &notes).ok());
  ASSERT_EQ(notes.size(), 1u);  // it replaced a section with other values
  EXPECT_NE(notes[0].find("replaces the orientation_filter section of T.json (25 values differ"),
            std::string::npos)
      << notes[0];
  ASSERT_TRUE(SetTrimFilterParams(path, "T.json", &b, nullptr).ok());
  std::string ca, cb;
  ASSERT_TRUE(CanonicalTrimJson(a, "T", &ca).ok());
  ASSERT_TRUE(CanonicalTrimJson(b, "T", &cb).ok());
  EXPECT_EQ(ca, cb);  // no clock in the section: same inputs, same bytes, same trim id
  bool present;
  ParamsD p;
  ASSERT_TRUE(FilterParamsFromTrim(a, "T", &present, &p).ok());
  EXPECT_EQ(p.accel_noise, 0.45);
  EXPECT_DOUBLE_EQ(p.mag_dip_threshold, 12.0 * trimlab::kRadPerDeg);
  EXPECT_EQ(p.mag_noise, ParamsD().mag_noise);  // not in FILTER.json: the default
  EXPECT_EQ(a[kFilterSectionKey]["provenance"]["source"], path);
  // Merging the same values again says nothing.
  notes.clear();
  ASSERT_TRUE(SetTrimFilterParams(path, "T.json", &a, &notes).ok());
  EXPECT_TRUE(notes.empty());
  // A bad FILTER.json is an error naming it, and the trim is unchanged.
  ASSERT_TRUE(WriteFileAtomically(path, R"({"format": "trimlab-filter", "version": 1,
    "params": {"accel_noise": -1}})")
                  .ok());
  const json before = a;
  const Status s = SetTrimFilterParams(path, "T.json", &a, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  EXPECT_EQ(a, before);
}

// The blob's parameter ids cover FILTER.json's table with the same names and units, and the
// device reader's ranges accept and refuse exactly what the FILTER.json loader does: at the
// limits, just outside them, at 0 and at -1e-3.
TEST(TrimFilter, BlobTableAgreesWithFilterJson) {
  const auto& table = FilterParamTable();
  ASSERT_EQ(table.size(), kTrimBlobFilterParamCount)
      << "a filter parameter was added or removed: give it the next blob id in trim_blob.h";
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    const FilterParamInfo* info = nullptr;
    for (const auto& e : table) {
      if (std::string(e.name) == kTrimBlobFilterParamNames[i]) info = &e;
    }
    ASSERT_NE(info, nullptr) << kTrimBlobFilterParamNames[i];
    EXPECT_STREQ(info->unit, kTrimBlobFilterParamUnits[i]) << info->name;
    EXPECT_EQ(info->member, kTrimBlobFilterParamMembers<double>[i]) << info->name;
    const double lo = info->spec->min, hi = info->spec->max;
    for (double v : {0.0, -1e-3, lo, hi, std::nextafter(lo, -INFINITY), std::nextafter(hi, INFINITY),
                     lo * (1 - 1e-6) - 1e-300, hi * (1 + 1e-6) + 1e-300}) {
      json j = {{"format", kFilterFormat}, {"version", kFilterVersion},
                {"params", {{info->name, v}}}};
      ParamsD p;
      const bool json_ok = FilterParamsFromJson(j, "F", &p).ok();
      const bool float_ok = TrimBlobFilterParamValueOk(i, static_cast<float>(v));
      if (v >= lo && v <= hi) {
        EXPECT_TRUE(json_ok && float_ok) << info->name << " = " << v;
      } else if (static_cast<float>(v) != static_cast<float>(lo) &&
                 static_cast<float>(v) != static_cast<float>(hi)) {
        // (A double just outside a limit can round onto the float limit; the loader refuses it
        // in double, so it never reaches the float check.)
        EXPECT_EQ(json_ok, float_ok) << info->name << " = " << v;
        EXPECT_FALSE(json_ok) << info->name << " = " << v;
      } else {
        EXPECT_FALSE(json_ok) << info->name << " = " << v;
      }
    }
  }
}

// The C header's trimlab_filter_params holds the blob's floats: compiled with the system C
// compiler, its bits are printed and compared.
TEST(TrimFilter, CHeaderHoldsTheBlobParameters) {
  if (std::system("command -v cc >/dev/null 2>&1") != 0) {
    FAIL() << "no C compiler (cc) found: this check compiles the exported header";
  }
  const json t = TrimWithFilter(Tuned());
  std::string header, blob;
  ASSERT_TRUE(TrimToCHeader(t, "T.json", "board_trim", &header, nullptr).ok());
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  EXPECT_NE(header.find("float mag_rejection_factor;  /* 1 */"), std::string::npos) << header;
  const std::string dir = trimlab::testing::TempPath("trim_filter_test_c");
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  std::ofstream(dir + "/board_trim.h") << header;
  std::string main_c =
      "#include <stdio.h>\n#include <string.h>\n#include \"board_trim.h\"\n"
      "static void bits(float f) { unsigned u; memcpy(&u, &f, 4); printf(\"%08x\\n\", u); }\n"
      "int main(void) {\n  const trimlab_filter_params* p = &board_trim.orientation_filter;\n"
      "  printf(\"%d\\n\", p->present);\n";
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    main_c += std::string("  bits(p->") + kTrimBlobFilterParamNames[i] + ");\n";
  }
  main_c += "  return 0;\n}\n";
  std::ofstream(dir + "/main.c") << main_c;
  const std::string cmd = "cc -std=c99 -Wall -Wextra -Werror -pedantic -o " + dir + "/dump " + dir +
                          "/main.c && " + dir + "/dump > " + dir + "/out.txt";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << header;
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  std::ifstream in(dir + "/out.txt");
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "1");
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    char hex[16];
    std::snprintf(hex, sizeof(hex), "%08x", Bits(c.filter_params.*(kTrimBlobFilterParamMembers<float>[i])));
    ASSERT_TRUE(std::getline(in, line));
    EXPECT_EQ(line, hex) << kTrimBlobFilterParamNames[i];
  }
}

}  // namespace
}  // namespace trimlab::calib
