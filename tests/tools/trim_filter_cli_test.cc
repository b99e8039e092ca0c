// Filter parameters through export and verify: --filter-params puts FILTER.json into the blob
// (section 0x0100) and the C header, verify checks them, and the same parameters kept in the
// trim file itself give the identical blob.
#include <string>

#include <gtest/gtest.h>

#include "cli_util.h"

namespace trimlab::testing {
namespace {

const char kTrim[] = R"({
  "format": "trimlab-trim", "version": 1, "device_id": "board-7", "serial": "S7",
  "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0",
  "magnetometer": {
    "matrix": [1.04, 0.021, -0.013, 0.021, 0.97, 0.034, -0.013, 0.034, 0.99],
    "offset": [12.5, -30.25, 4.125], "field_strength": 48.5,
    "provenance": {"pipeline": "mag", "capture": "cap.csv", "model": "ellipsoid",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}}
})";

const char kFilter[] = R"({"format": "trimlab-filter", "version": 1,
  "params": {"accel_noise": 0.45, "mag_noise": {"value": 3.3, "unit": "uT"},
             "declination": {"value": -15, "unit": "deg"}}})";

class FilterCli : public ::testing::Test {
 protected:
  void SetUp() override {
    trim_ = TempPath("filter_trim.json");
    filter_ = TempPath("filter_FILTER.json");
    WriteText(trim_, kTrim);
    WriteText(filter_, kFilter);
  }
  std::string trim_, filter_;
};

TEST_F(FilterCli, ExportCarriesTheParametersAndVerifyChecksThem) {
  const std::string blob = TempPath("filter.bin");
  CliResult r = RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
                       " --format blob --output " + blob + " --verbose");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("section 0x0100 filter parameters"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("accel_noise                0.45"), std::string::npos) << r.out;
  // Against the trim with the same FILTER.json: match. Against the trim alone: the blob has a
  // section the trim does not.
  r = RunCli("verify --blob " + blob + " --trim " + trim_ + " --filter-params " + filter_);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("with " + filter_ + " to float precision"), std::string::npos) << r.out;
  r = RunCli("verify --blob " + blob + " --trim " + trim_);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("orientation_filter is in the blob but not in the trim"), std::string::npos)
      << r.out;
  // Other parameter values: the differing one is named.
  const std::string other = TempPath("filter_other.json");
  WriteText(other, R"({"format": "trimlab-filter", "version": 1,
    "params": {"accel_noise": 0.46, "mag_noise": 3.3, "declination": {"value": -15, "unit": "deg"}}})");
  r = RunCli("verify --blob " + blob + " --trim " + trim_ + " --filter-params " + other);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("orientation_filter.accel_noise: blob 0.449999988"), std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("orientation_filter.mag_noise"), std::string::npos) << r.out;
  EXPECT_EQ(RunCli("verify --blob " + blob + " --filter-params " + filter_).exit_code, 2);

  // The C header carries them too.
  const std::string header = TempPath("filter.h");
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
                   " --format c-header --output " + header)
                .exit_code,
            0);
  const std::string h = ReadText(header);
  EXPECT_NE(h.find("trimlab_filter_params orientation_filter;"), std::string::npos);
  EXPECT_NE(h.find("/* orientation_filter */ {\n        1,"), std::string::npos) << h;
}

// One container: the parameters kept in the trim file export to the same bytes as the
// parameters given at export time.
TEST_F(FilterCli, ParametersKeptInTheTrimFileGiveTheSameBlob) {
  const std::string first = TempPath("filter_first.bin"), second = TempPath("filter_second.bin");
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
                   " --format blob --output " + first)
                .exit_code,
            0);
  // Store the section in a trim file (the output may not be the input: that is refused and the
  // input left as it was).
  const std::string kept = TempPath("filter_kept.json"), before = ReadText(trim_);
  CliResult r = RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
                       " --format json --output " + trim_);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_EQ(ReadText(trim_), before);
  r = RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
             " --format json --output " + kept);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(ReadText(kept).find("\"orientation_filter\""), std::string::npos);
  r = RunCli("export --trim " + kept + " --format blob --output " + second);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(ReadText(first), ReadText(second));
  r = RunCli("verify --blob " + second + " --trim " + kept);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.find("trim id differs"), std::string::npos) << r.out;
}

TEST_F(FilterCli, BadFilterJsonIsExit2AndWritesNothing) {
  const std::string out = TempPath("filter_keep.bin");
  WriteText(out, "keep me");
  const std::string bad = TempPath("filter_bad.json");
  WriteText(bad, R"({"format": "trimlab-filter", "version": 1, "params": {"acel_noise": 0.4}})");
  CliResult r = RunCli("export --trim " + trim_ + " --filter-params " + bad +
                       " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(bad + ": params.acel_noise: unknown parameter"), std::string::npos) << r.out;
  r = RunCli("export --trim " + trim_ + " --filter-params " + TempPath("no_such_filter.json") +
             " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  // A value a float would turn into one the filter cannot use is outside the range.
  WriteText(bad, R"({"format": "trimlab-filter", "version": 1, "params": {"accel_gate": 1e-60}})");
  r = RunCli("export --trim " + trim_ + " --filter-params " + bad + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("accel_gate: value 1e-60 is outside its range"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "keep me");
}

// A parameter outside its range (gyro_noise_density 1e300 once made fuse write NaN on every row
// with exit 0) is refused by fuse, export and verify: exit 2 naming the value and the range,
// nothing written.
TEST_F(FilterCli, OutOfRangeParametersAreRefusedEverywhere) {
  const std::string huge = TempPath("filter_huge.json");
  WriteText(huge, R"({"format": "trimlab-filter", "version": 1,
    "params": {"gyro_noise_density": 1e300}})");
  const std::string needle =
      huge + ": params.gyro_noise_density: value 1e+300 is outside its range [1e-09, 1] "
             "rad/s/sqrt(Hz)";
  std::string cap = "t,ax,ay,az,gx,gy,gz\n";
  for (int i = 0; i < 200; ++i) cap += std::to_string(0.01 * i) + ",0,0,9.80665,0.001,0,0\n";
  const std::string capture = TempPath("filter_huge.csv");
  WriteText(capture, cap);
  const std::string out = TempPath("filter_huge_out.csv");
  CliResult r = RunCli("fuse --input " + capture + " --filter imu --filter-params " + huge +
                       " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "");
  // The same capture with the defaults runs (the refusal is the parameter's).
  r = RunCli("fuse --input " + capture + " --filter imu --output " + out);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(ReadText(out).find("nan"), std::string::npos);
  const std::string blob = TempPath("filter_huge.bin");
  r = RunCli("export --trim " + trim_ + " --filter-params " + huge + " --format blob --output " +
             blob);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --filter-params " + filter_ +
                   " --format blob --output " + blob).exit_code, 0);
  r = RunCli("verify --blob " + blob + " --trim " + trim_ + " --filter-params " + huge);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
}

}  // namespace
}  // namespace trimlab::testing
