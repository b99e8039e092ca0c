// trimlab imu: exit codes 0/1/2, merging into an existing trim (other sections kept), outputs
// untouched on failure (unless --force), the report, and option errors.
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::testing {
namespace {

// Simulated captures written once per test binary run.
std::string Capture(const std::string& name, int poses) {
  const std::string path = TempPath("imu_" + name + ".csv");
  sim::SimConfig config;
  EXPECT_TRUE(sim::ScenarioConfig("imu-poses-counts", 2, &config).ok());
  config.motion.num_poses = poses;
  config.motion.initial_rest_s = 30.0;
  trimlab::Capture capture;
  sim::SimTruth truth;
  EXPECT_TRUE(sim::Simulate(config, &capture, &truth).ok());
  EXPECT_TRUE(WriteCaptureCsv(path, capture).ok());
  return path;
}

const std::string& GoodCapture() {
  static const std::string path = Capture("good", 20);
  return path;
}

const std::string& FewPosesCapture() {
  static const std::string path = Capture("few", 5);
  return path;
}

nlohmann::json ReadJson(const std::string& path) {
  return nlohmann::json::parse(ReadText(path), nullptr, false);
}

TEST(ImuCli, CalibratesAndWritesBothSections) {
  const std::string out = TempPath("imu_trim_ok.json");
  const std::string report = TempPath("imu_report_ok.html");
  std::remove(out.c_str());
  std::remove(report.c_str());
  const CliResult r = RunCli("imu --input " + GoodCapture() + " --output " + out + " --report " +
                             report + " --accel-lsb-per-g 4096 --gyro-lsb-per-dps 65.5");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("static intervals  21"), std::string::npos) << r.out;
  nlohmann::json trim;
  ASSERT_TRUE(calib::LoadTrimFile(out, &trim).ok());
  ASSERT_TRUE(trim.contains("accelerometer"));
  ASSERT_TRUE(trim.contains("gyroscope"));
  EXPECT_EQ(trim["accelerometer"]["provenance"]["pipeline"], "imu");
  EXPECT_EQ(trim["accelerometer"]["raw_unit"], "counts");
  EXPECT_EQ(trim["accelerometer"]["calibrated_unit"], "m/s^2");
  EXPECT_EQ(trim["gyroscope"]["calibrated_unit"], "rad/s");
  EXPECT_FALSE(trim["accelerometer"].contains("unit"));
  EXPECT_TRUE(trim["gyroscope"]["parameters"].contains("misalignment_zy"));
  EXPECT_GT(trim["gyroscope"]["parameters"]["scale_x"]["sigma"].get<double>(), 0.0);
  TrimBundle<double> bundle;
  EXPECT_TRUE(calib::TrimBundleFromJson(trim, out, &bundle).ok());
  EXPECT_TRUE(bundle.accelerometer.present);
  const std::string html = ReadText(report);
  EXPECT_NE(html.find("Accelerometer and gyroscope calibration"), std::string::npos);
  EXPECT_NE(html.find("Detection sweep"), std::string::npos);
}

TEST(ImuCli, MergesIntoAnExistingTrimKeepingOtherSections) {
  const std::string out = TempPath("imu_trim_merge.json");
  std::remove(out.c_str());
  nlohmann::json mag = calib::SensorTrimToJson(SensorTrim<double>{});
  mag["matrix"] = {1.1, 0, 0, 0, 0.9, 0, 0, 0, 1.0};
  mag["offset"] = {12.0, -3.0, 40.0};
  ASSERT_TRUE(calib::WriteTrimSection(out, "magnetometer", mag).ok());
  const CliResult r = RunCli("imu --quiet --input " + GoodCapture() + " --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json trim = ReadJson(out);
  ASSERT_TRUE(trim.contains("magnetometer"));
  EXPECT_EQ(trim["magnetometer"]["offset"], mag["offset"]);
  EXPECT_TRUE(trim.contains("accelerometer"));
  EXPECT_TRUE(trim.contains("gyroscope"));
  // Running again replaces the imu sections and still keeps the magnetometer.
  const CliResult again =
      RunCli("imu --quiet --nogyro --input " + GoodCapture() + " --output " + out);
  ASSERT_EQ(again.exit_code, 0) << again.out;
  EXPECT_TRUE(ReadJson(out).contains("magnetometer"));
}

TEST(ImuCli, TooFewPosesExitsTwoAndLeavesTheOutputAlone) {
  const std::string out = TempPath("imu_trim_few.json");
  WriteText(out, "previous contents\n");
  const CliResult r = RunCli("imu --input " + FewPosesCapture() + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("at least 9 distinct poses"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "previous contents\n");
}

TEST(ImuCli, FailedGateExitsOneAndWritesOnlyWithForce) {
  const std::string out = TempPath("imu_trim_gate.json");
  const std::string report = TempPath("imu_report_gate.html");
  std::remove(out.c_str());
  std::remove(report.c_str());
  // A misalignment limit below the device's (up to 2 mrad) fails the gate.
  const std::string args = "imu --input " + GoodCapture() + " --output " + out + " --report " +
                           report + " --max-misalignment-deg 0.01";
  const CliResult r = RunCli(args);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("quality check failed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no trim written"), std::string::npos) << r.out;
  EXPECT_TRUE(ReadText(out).empty());
  EXPECT_FALSE(ReadText(report).empty());  // the report shows why
  std::remove(report.c_str());
  const CliResult forced = RunCli(args + " --force");
  EXPECT_EQ(forced.exit_code, 1) << forced.out;
  nlohmann::json trim;
  EXPECT_TRUE(calib::LoadTrimFile(out, &trim).ok());
  EXPECT_FALSE(ReadText(report).empty());
}

TEST(ImuCli, RefusesToOverwriteAFileThatIsNotATrim) {
  const std::string out = TempPath("imu_not_a_trim.json");
  WriteText(out, "{\"hello\": 1}\n");
  const CliResult r = RunCli("imu --quiet --input " + GoodCapture() + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("not a valid trim"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "{\"hello\": 1}\n");
}

TEST(ImuCli, OptionErrorsExitTwo) {
  const std::string out = TempPath("imu_trim_opts.json");
  std::remove(out.c_str());
  const std::string base = "imu --input " + GoodCapture() + " --output " + out;
  for (const std::string& bad :
       {std::string(" --robust-loss maybe"), std::string(" --raw-units furlongs"),
        std::string(" --gravity -1"), std::string(" --fixture /nonexistent/poses.csv"),
        std::string(" --rest-seconds 0"), std::string(" --no-such-flag 1"),
        std::string(" --loss maybe"), std::string(" --loss-scale -1"), std::string(" --rest-s 0"),
        // A window of a fraction of a sample wrote non-finite numbers once: refused.
        std::string(" --window-s 1e-9"), std::string(" --window-seconds 1e-9"),
        // Sensitivities no sensor has (they failed the gate with exit 1 once).
        std::string(" --accel-lsb-per-g 1e-300"), std::string(" --accel-lsb-per-g 1e300"),
        std::string(" --gyro-lsb-per-dps 1e-9"),
        // An old name and its new one together.
        std::string(" --rest-s 30 --rest-seconds 30")}) {
    const CliResult r = RunCli(base + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << "\n" << r.out;
    EXPECT_TRUE(ReadText(out).empty()) << bad;
  }
  const CliResult missing = RunCli("imu --input " + GoodCapture());
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.out.find("--output"), std::string::npos) << missing.out;
}

TEST(ImuCli, RestLongerThanTheCaptureSaysSo) {
  const std::string out = TempPath("imu_trim_rest.json");
  const CliResult r =
      RunCli("imu --input " + GoodCapture() + " --output " + out + " --rest-seconds 5000");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("rest period"), std::string::npos) << r.out;
  // The old name still works, with a deprecation note; the new one says the same.
  EXPECT_NE(r.out.find("--rest-seconds is deprecated"), std::string::npos) << r.out;
  const CliResult n = RunCli("imu --input " + GoodCapture() + " --output " + out + " --rest-s 5000");
  EXPECT_EQ(n.exit_code, 2) << n.out;
  EXPECT_NE(n.out.find("rest period"), std::string::npos) << n.out;
  EXPECT_EQ(n.out.find("deprecated"), std::string::npos) << n.out;
}

TEST(ImuCli, LossFlagsAndTheirOldNameGiveTheSameTrim) {
  const std::string a = TempPath("imu_loss_new.json"), b = TempPath("imu_loss_old.json");
  const std::string base = "imu --quiet --input " + GoodCapture() + " --device-id d1";
  const CliResult r1 = RunCli(base + " --output " + a + " --loss huber --loss-scale 4");
  ASSERT_EQ(r1.exit_code, 0) << r1.out;
  const CliResult r2 = RunCli(base + " --output " + b + " --robust-loss huber --loss-scale 4");
  ASSERT_EQ(r2.exit_code, 0) << r2.out;
  const nlohmann::json ja = ReadJson(a), jb = ReadJson(b);
  EXPECT_EQ(ja["accelerometer"]["matrix"], jb["accelerometer"]["matrix"]);
  EXPECT_EQ(ja["accelerometer"]["provenance"]["options"]["loss"], "huber");
  EXPECT_EQ(ja["accelerometer"]["provenance"]["options"]["loss_scale"], 4.0);
  // --help is the command's own: its loss default, and --force without other commands' words.
  const CliResult help = RunCli("imu --help");
  EXPECT_NE(help.out.find("robust loss on the whitened residuals of both sensors (default: none)"),
            std::string::npos)
      << help.out;
}

}  // namespace
}  // namespace trimlab::testing
