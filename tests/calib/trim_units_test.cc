// One naming for the unit fields of every sensor section: raw_unit and calibrated_unit. Files
// written with the earlier names (magnetometer "input_units"/"units", accelerometer and
// gyroscope "unit") load with the new names; contradicting names are refused; the converter
// reads both.
#include <gtest/gtest.h>

#include <string>

#include "trimlab/calib/trim_convert.h"
#include "trimlab/calib/trim_file.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;

json Prov(const char* pipeline) {
  return {{"pipeline", pipeline}, {"capture", "cap.csv"}, {"model", "m"},
          {"options", json::object()}, {"created", "2024-05-01T12:34:56Z"},
          {"tool_version", "0.1.0"}};
}

// A trim as `trimlab mag` and `trimlab imu` wrote it before the names were unified.
json EarlierTrim() {
  json t = NewTrim({"board-7", ""}, "2024-05-01T12:34:56Z");
  t["magnetometer"] = {{"matrix", {100, 0, 0, 0, 100, 0, 0, 0, 100}},
                       {"offset", {0.125, -0.3, 0.04}},
                       {"input_units", "gauss"},
                       {"units", "uT"},
                       {"provenance", Prov("mag")}};
  t["accelerometer"] = {{"matrix", {0.0006, 0, 0, 0, 0.0006, 0, 0, 0, 0.0006}},
                        {"offset", {32768, 32768, 32768}},
                        {"raw_unit", "counts"},
                        {"unit", "m/s^2"},
                        {"provenance", Prov("imu")}};
  return t;
}

TEST(TrimUnits, EarlierNamesLoadWithTheNewNames) {
  json t;
  ASSERT_TRUE(ParseTrimText(EarlierTrim().dump(2), "T.json", &t).ok());
  const json& m = t["magnetometer"];
  EXPECT_EQ(m[kRawUnitKey], "gauss");
  EXPECT_EQ(m[kCalibratedUnitKey], "uT");
  EXPECT_FALSE(m.contains("units"));
  EXPECT_FALSE(m.contains("input_units"));
  EXPECT_EQ(t["accelerometer"][kRawUnitKey], "counts");
  EXPECT_EQ(t["accelerometer"][kCalibratedUnitKey], "m/s^2");
  EXPECT_FALSE(t["accelerometer"].contains("unit"));
  // Loading again is a fixed point.
  json again;
  ASSERT_TRUE(ParseTrimText(t.dump(2), "T.json", &again).ok());
  EXPECT_EQ(again, t);
  // Other sections are not touched (a FILTER.json parameter has its own "unit").
  std::string raw, cal;
  SensorSectionUnits(EarlierTrim()["magnetometer"], &raw, &cal);
  EXPECT_EQ(raw, "gauss");
  EXPECT_EQ(cal, "uT");
  SensorSectionUnits(json::object(), &raw, &cal);
  EXPECT_EQ(raw + cal, "");
}

TEST(TrimUnits, ContradictingOrEmptyUnitsAreRefused) {
  json t = EarlierTrim();
  t["magnetometer"][kCalibratedUnitKey] = "gauss";  // beside "units": "uT"
  Status s = ValidateTrim(t, "T.json");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("T.json: magnetometer: 'units' (an earlier name of "
                             "'calibrated_unit') is \"uT\" but 'calibrated_unit' is \"gauss\""),
            std::string::npos)
      << s.message();
  t = EarlierTrim();
  t["accelerometer"][kRawUnitKey] = "";
  s = ValidateTrim(t, "T.json");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("accelerometer.raw_unit: must be a non-empty string"),
            std::string::npos)
      << s.message();
  t = EarlierTrim();
  t["magnetometer"]["units"] = 3;
  EXPECT_FALSE(ValidateTrim(t, "T.json").ok());
  // The same value under both names is no contradiction.
  t = EarlierTrim();
  t["magnetometer"][kCalibratedUnitKey] = "uT";
  EXPECT_TRUE(ValidateTrim(t, "T.json").ok());
}

TEST(TrimUnits, ConverterReadsEitherNaming) {
  // gauss raw readings calibrated to uT by a factor-100 matrix: ArduPilot wants mGauss in and
  // the soft iron without the unit change, whichever naming the section uses.
  json earlier = EarlierTrim();
  earlier.erase("accelerometer");
  json loaded;
  ASSERT_TRUE(ParseTrimText(earlier.dump(), "T.json", &loaded).ok());
  for (const json& t : {earlier, loaded}) {
    std::string text;
    const Status s = ConvertTrimTo(t, "T", Convention::kArduPilot, {{"mag"}}, &text, nullptr);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_NE(text.find("COMPASS_DIA_X,1"), std::string::npos) << text;
    EXPECT_NE(text.find("COMPASS_OFS_X,-125\n"), std::string::npos) << text;
  }
}

}  // namespace
}  // namespace trimlab::calib
