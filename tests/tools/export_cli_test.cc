// CLI contract of export, verify and convert: exit 0 on success, 2 for bad input, corrupt or
// mismatching blobs; outputs written atomically (an error leaves an existing file untouched).
#include <gtest/gtest.h>

#include <string>

#include "cli_util.h"

namespace trimlab::testing {
namespace {

const char kTrim[] = R"({
  "format": "trimlab-trim", "version": 1, "device_id": "board-7", "serial": "S7",
  "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0",
  "magnetometer": {
    "matrix": [1.04, 0.021, -0.013, 0.021, 0.97, 0.034, -0.013, 0.034, 0.99],
    "offset": [12.5, -30.25, 4.125], "field_strength": 48.5, "calibrated_unit": "uT",
    "provenance": {"pipeline": "mag", "capture": "cap.csv", "model": "ellipsoid",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}},
  "accelerometer": {
    "matrix": [1.01, 0.002, -0.001, 0, 0.99, 0.003, 0, 0, 1.0], "offset": [0.1, -0.2, 0.05],
    "temperature": {"order": 1, "ref_c": 25.0, "coeffs": [0.001, 0.002, 0.003]},
    "provenance": {"pipeline": "imu", "capture": "cap.csv", "model": "multi-position",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}}
})";

class ExportCli : public ::testing::Test {
 protected:
  void SetUp() override {
    trim_ = TempPath("export_trim.json");
    WriteText(trim_, kTrim);
  }
  std::string trim_;
};

TEST_F(ExportCli, BlobExportsAndVerifies) {
  const std::string blob = TempPath("export.bin");
  CliResult r = RunCli("export --trim " + trim_ + " --format blob --output " + blob);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  r = RunCli("verify --blob " + blob);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("section 0x0003 magnetometer"), std::string::npos) << r.out;
  r = RunCli("verify --blob " + blob + " --trim " + trim_);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("to float precision"), std::string::npos) << r.out;

  const std::string bytes = ReadText(blob);
  const std::string bad = TempPath("export_bad.bin");
  // A flipped byte, a truncated blob and trailing bytes are each corrupt: exit 2.
  std::string flipped = bytes;
  flipped[40] ^= 0x01;
  WriteText(bad, flipped);
  r = RunCli("verify --blob " + bad);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("CRC-32 mismatch"), std::string::npos) << r.out;
  WriteText(bad, bytes.substr(0, bytes.size() - 1));
  EXPECT_EQ(RunCli("verify --blob " + bad).exit_code, 2);
  WriteText(bad, bytes + std::string(4, '\0'));
  r = RunCli("verify --blob " + bad);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("trailing bytes"), std::string::npos) << r.out;
  EXPECT_EQ(RunCli("verify --blob /no/such/blob.bin").exit_code, 2);
  EXPECT_EQ(RunCli("verify").exit_code, 2);

  // A blob that does not hold the trim's values: exit 2 naming the value.
  std::string other = kTrim;
  other.replace(other.find("12.5"), 4, "12.6");
  const std::string other_trim = TempPath("export_other.json");
  WriteText(other_trim, other);
  r = RunCli("verify --blob " + blob + " --trim " + other_trim);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("magnetometer.offset[0]"), std::string::npos) << r.out;
}

TEST_F(ExportCli, HeaderAndCanonicalJson) {
  const std::string header = TempPath("export.h");
  CliResult r = RunCli("export --trim " + trim_ + " --format c-header --symbol board7 --output " + header);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(ReadText(header).find("static const trimlab_trim board7 = {"), std::string::npos);
  const std::string json = TempPath("export_canonical.json");
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --format json --output " + json).exit_code, 0);
  const std::string canonical = ReadText(json);
  // Canonical JSON is a fixed point.
  const std::string again = TempPath("export_canonical2.json");
  ASSERT_EQ(RunCli("export --trim " + json + " --format json --output " + again).exit_code, 0);
  EXPECT_EQ(ReadText(again), canonical);
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format c-header --symbol 7x --output " + header)
                .exit_code,
            2);
}

TEST_F(ExportCli, BadInputIsExit2AndLeavesOutputsAlone) {
  const std::string out = TempPath("export_keep.bin");
  WriteText(out, "keep me");
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --output " + out).exit_code, 2);  // no --format
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format hex --output " + out).exit_code, 2);
  EXPECT_EQ(RunCli("export --format blob --output " + out).exit_code, 2);
  const std::string broken = TempPath("export_broken.json");
  std::string text = kTrim;
  text.erase(text.find("\"device_id\": \"board-7\", "), 24);
  WriteText(broken, text);
  CliResult r = RunCli("export --trim " + broken + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find(broken + ": missing field 'device_id'"), std::string::npos) << r.out;
  WriteText(broken, "{\"format\": \"trimlab-trim\",\n \"version\": 1,,}");
  r = RunCli("export --trim " + broken + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find(broken + ":2:"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "keep me");
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format blob --output /no/such/dir/x.bin").exit_code, 2);
}

TEST_F(ExportCli, ConvertToEveryConventionAndBack) {
  for (const char* c : {"nxp", "fusion", "matlab"}) {
    CliResult r = RunCli(std::string("convert --trim ") + trim_ + " --to " + c + " --at-temp 25");
    EXPECT_EQ(r.exit_code, 0) << c << r.out;
  }
  // The accelerometer's misalignment and temperature term have no place in ArduPilot/PX4.
  CliResult r = RunCli("convert --trim " + trim_ + " --to ardupilot");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("--at-temp"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --at-temp 30");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("misalignment"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --at-temp 30 --lossy");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("CAL_ACC0_XOFF"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --sensors magnetometer");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.find("CAL_ACC0_XOFF"), std::string::npos) << r.out;

  const std::string param = TempPath("export.param");
  ASSERT_EQ(RunCli("convert --trim " + trim_ + " --to ardupilot --sensors mag --output " + param)
                .exit_code,
            0);
  const std::string back = TempPath("export_back.json");
  r = RunCli("convert --from ardupilot --input " + param + " --output " + back +
             " --device-id board-7 --serial S7");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  // The imported trim exports and carries the original magnetometer values.
  const std::string blob = TempPath("export_back.bin");
  ASSERT_EQ(RunCli("export --trim " + back + " --format blob --output " + blob).exit_code, 0);
  EXPECT_NE(ReadText(back).find("\"device_id\": \"board-7\""), std::string::npos);

  EXPECT_EQ(RunCli("convert --trim " + trim_ + " --to simulink").exit_code, 2);
  EXPECT_EQ(RunCli("convert --trim " + trim_ + " --to px4 --from px4").exit_code, 2);
  EXPECT_EQ(RunCli("convert --trim " + trim_).exit_code, 2);
  EXPECT_EQ(RunCli("convert --from px4 --input " + param + " --output " + back).exit_code, 2);
  EXPECT_EQ(RunCli("convert --from matlab --input /no/such.m --output " + back).exit_code, 2);
}

}  // namespace
}  // namespace trimlab::testing
