// trimlab mag through the real binary: exit codes 0/1/2, atomic outputs (CSV faults and refusals
// leave an existing output untouched, quality failures write nothing unless --force), section
// merging, units, absolute field strength.
#include <cstdio>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::testing {
namespace {

// A simulated tumble (or another mag scenario) written as CSV; returns its path.
std::string SimulatedCapture(const std::string& scenario, uint64_t seed, double duration_s,
                             sim::SimConfig* config_out = nullptr) {
  sim::SimConfig config;
  EXPECT_TRUE(sim::ScenarioConfig(scenario, seed, &config).ok());
  config.motion.duration_s = duration_s;
  Capture capture;
  sim::SimTruth truth;
  EXPECT_TRUE(sim::Simulate(config, &capture, &truth).ok());
  const std::string path = TempPath("mag_" + scenario + "_" + std::to_string(seed) + ".csv");
  EXPECT_TRUE(WriteCaptureCsv(path, capture).ok());
  if (config_out) *config_out = config;
  return path;
}

nlohmann::json LoadTrim(const std::string& path) {
  nlohmann::json j;
  const Status s = calib::LoadTrimFile(path, &j);
  EXPECT_TRUE(s.ok()) << s.message();
  return j;
}

TEST(MagCli, CalibratesATumbleAndWritesTrimAndReport) {
  sim::SimConfig config;
  const std::string cap = SimulatedCapture("mag-tumble", 21, 40.0, &config);
  const std::string out = TempPath("mag_ok.json"), rep = TempPath("mag_ok.html");
  std::remove(out.c_str());
  std::remove(rep.c_str());
  const CliResult r = RunCli("mag --input " + cap + " --output " + out + " --report " + rep);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json trim = LoadTrim(out);
  ASSERT_TRUE(trim.contains("magnetometer"));
  const nlohmann::json& m = trim["magnetometer"];
  EXPECT_EQ(m["model"], "ellipsoid");
  EXPECT_EQ(m["matrix"].size(), 9u);
  EXPECT_NEAR(m["field_strength"].get<double>(), config.field_ut, 0.5);
  EXPECT_TRUE(m.contains("dip_angle"));  // the tumble pauses: joint alignment ran
  EXPECT_NEAR(m["dip_angle"].get<double>(), config.dip_deg, 1.0);
  EXPECT_EQ(m["provenance"]["pipeline"], "mag");
  const std::string html = ReadText(rep);
  EXPECT_NE(html.find("<html"), std::string::npos);
  EXPECT_NE(html.find("Magnetometer calibration"), std::string::npos);
}

TEST(MagCli, GaussCaptureWithoutOtherColumnsWorksAsGiven) {
  // The layout of the sunsided HMC5883L files: t,mx,my,mz in gauss.
  sim::SimConfig config;
  ASSERT_TRUE(sim::ScenarioConfig("mag-tumble", 22, &config).ok());
  config.motion.duration_s = 30.0;
  Capture full;
  sim::SimTruth truth;
  ASSERT_TRUE(sim::Simulate(config, &full, &truth).ok());
  std::string csv = "t,mx,my,mz\n";
  for (size_t i = 0; i < full.num_samples(); ++i) {
    char row[160];
    std::snprintf(row, sizeof(row), "%.6f,%.7f,%.7f,%.7f\n", full.Column("t")[i],
                  full.Column("mx")[i] / 100.0, full.Column("my")[i] / 100.0,
                  full.Column("mz")[i] / 100.0);
    csv += row;
  }
  const std::string cap = TempPath("mag_gauss.csv"), out = TempPath("mag_gauss.json");
  WriteText(cap, csv);
  std::remove(out.c_str());
  const CliResult r = RunCli("mag --input " + cap + " --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("gauss"), std::string::npos) << r.out;
  const nlohmann::json trim = LoadTrim(out);
  EXPECT_EQ(trim["magnetometer"]["calibrated_unit"], "gauss");
  EXPECT_EQ(trim["magnetometer"]["raw_unit"], "gauss");
  EXPECT_FALSE(trim["magnetometer"].contains("units"));
  EXPECT_NEAR(trim["magnetometer"]["field_strength"].get<double>(), config.field_ut / 100.0, 0.005);
}

TEST(MagCli, CsvFaultsExitTwoAndLeaveTheOutputUntouched) {
  const std::string out = TempPath("mag_keep.json");
  const std::string keep = "{\"not\": \"touched\"}\n";
  const std::string good_header = "t,mx,my,mz\n";
  const std::string faults[] = {
      "",                                                   // empty file
      good_header,                                          // header without rows
      "t,mx,my\n0,1,2\n1,2,3\n",                            // missing mz
      good_header + "0,1,2,3\n1,2,3\n",                     // wrong field count
      good_header + "0,1,2,3\n1,abc,3,4\n",                 // not a number
      good_header + "0,1,2,3\n1,nan,3,4\n",                 // NaN
      good_header + "0,1,2,3\n0,2,3,4\n",                   // time does not increase
      good_header + "0,1,2,3\n1,2,3,4",                     // truncated last line
  };
  int k = 0;
  for (const std::string& text : faults) {
    WriteText(out, keep);
    const std::string cap = TempPath("mag_fault_" + std::to_string(k++) + ".csv");
    WriteText(cap, text);
    const CliResult r = RunCli("mag --input " + cap + " --output " + out);
    EXPECT_EQ(r.exit_code, 2) << "fault " << k - 1 << ": " << r.out;
    EXPECT_NE(r.out.find("error"), std::string::npos) << r.out;
    EXPECT_EQ(ReadText(out), keep) << "fault " << k - 1;
  }
  WriteText(out, keep);
  const CliResult missing = RunCli("mag --input " + TempPath("no_such_capture.csv") + " --output " + out);
  EXPECT_EQ(missing.exit_code, 2) << missing.out;
  EXPECT_EQ(ReadText(out), keep);
}

TEST(MagCli, DegenerateCapturesExitTwoNamingTheMissingMotion) {
  const std::string out = TempPath("mag_degenerate.json");
  const std::string keep = "{\"not\": \"touched\"}\n";
  WriteText(out, keep);
  const std::string planar = SimulatedCapture("mag-planar", 23, 20.0);
  CliResult r = RunCli("mag --input " + planar + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("plane"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), keep);

  const std::string few = TempPath("mag_few.csv");
  WriteText(few, "mx,my,mz\n1,2,3\n4,5,6\n7,8,10\n");
  r = RunCli("mag --input " + few + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("only 3"), std::string::npos) << r.out;

  std::string same = "mx,my,mz\n";
  for (int i = 0; i < 50; ++i) same += "12.5,-3,40\n";
  const std::string identical = TempPath("mag_identical.csv");
  WriteText(identical, same);
  r = RunCli("mag --input " + identical + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("identical"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), keep);
}

TEST(MagCli, QualityFailureWritesOnlyTheReportUnlessForced) {
  const std::string cap = SimulatedCapture("mag-tumble", 24, 30.0);
  const std::string out = TempPath("mag_gate.json"), rep = TempPath("mag_gate.html");
  std::remove(out.c_str());
  std::remove(rep.c_str());
  // The noise is 0.3 uT on 25-65 uT: a 0.05 % fit-error limit cannot be met.
  CliResult r = RunCli("mag --input " + cap + " --output " + out + " --report " + rep +
                       " --max-fit-error 0.05");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("quality check failed"), std::string::npos) << r.out;
  EXPECT_FALSE(Exists(out));
  // The report is written: it shows the failed check.
  ASSERT_TRUE(Exists(rep));
  EXPECT_NE(ReadText(rep).find("fit error"), std::string::npos);
  std::remove(rep.c_str());
  r = RunCli("mag --input " + cap + " --output " + out + " --max-fit-error 0.05");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("nothing written"), std::string::npos) << r.out;
  EXPECT_FALSE(Exists(out));
  r = RunCli("mag --input " + cap + " --output " + out + " --report " + rep +
             " --max-fit-error 0.05 --force");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_TRUE(Exists(rep));
  const nlohmann::json trim = LoadTrim(out);
  EXPECT_EQ(trim["magnetometer"]["passed"], false);
}

TEST(MagCli, MergesIntoAnExistingTrimAndHonoursOptions) {
  const std::string cap = SimulatedCapture("mag-tumble", 25, 30.0);
  const std::string out = TempPath("mag_merge.json");
  std::remove(out.c_str());
  nlohmann::json accel = calib::SensorTrimToJson(SensorTrim<double>());
  calib::TrimSectionInfo info;
  info.provenance.pipeline = "imu";
  info.provenance.capture = "bench";
  info.provenance.model = "test";
  ASSERT_TRUE(calib::WriteTrimSection(out, "accelerometer", accel, info).ok());
  // A sphere fit cannot absorb the scenario's soft iron (fit error of several %): the gate fails...
  CliResult r = RunCli("mag --input " + cap + " --output " + out +
                       " --model hard_iron --loss huber --field-strength 50 --nojoint");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("fit error"), std::string::npos) << r.out;
  EXPECT_FALSE(LoadTrim(out).contains("magnetometer"));
  // ...unless its threshold is raised.
  r = RunCli("mag --input " + cap + " --output " + out +
             " --model hard_iron --loss huber --field-strength 50 --nojoint --max-fit-error 50");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json trim = LoadTrim(out);
  EXPECT_TRUE(trim.contains("accelerometer"));
  EXPECT_EQ(trim["magnetometer"]["model"], "hard_iron");
  EXPECT_FALSE(trim["magnetometer"].contains("dip_angle"));
  EXPECT_DOUBLE_EQ(trim["magnetometer"]["field_strength"].get<double>(), 50.0);
  EXPECT_EQ(trim["magnetometer"]["calibrated_unit"], "uT");
}

TEST(MagCli, MergesAnEllipsoidFitBesideAnotherSection) {
  const std::string cap = SimulatedCapture("mag-tumble", 26, 30.0);
  const std::string out = TempPath("mag_merge2.json");
  std::remove(out.c_str());
  calib::TrimSectionInfo info;
  info.provenance.pipeline = "imu";
  info.provenance.capture = "bench";
  info.provenance.model = "test";
  ASSERT_TRUE(calib::WriteTrimSection(out, "gyroscope", calib::SensorTrimToJson(SensorTrim<double>()),
                                      info)
                  .ok());
  const CliResult r = RunCli("mag --input " + cap + " --output " + out + " --field-strength 50");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json trim = LoadTrim(out);
  EXPECT_TRUE(trim.contains("gyroscope"));
  EXPECT_EQ(trim["magnetometer"]["model"], "ellipsoid");
  EXPECT_DOUBLE_EQ(trim["magnetometer"]["field_strength"].get<double>(), 50.0);
  EXPECT_EQ(trim["magnetometer"]["calibrated_unit"], "uT");
}

TEST(MagCli, BadOptionsExitTwo) {
  const std::string cap = SimulatedCapture("mag-tumble", 27, 10.0);
  const std::string out = TempPath("mag_opts.json");
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --model sphere").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --loss l2").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --field-strength -3").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --max-axis-ratio 0.5").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap).exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --no-such-flag").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output /no/such/dir/trim.json").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --loss-scale -1").exit_code, 2);
  EXPECT_EQ(RunCli("mag --input " + cap + " --output " + out + " --loss-scale nan").exit_code, 2);
}

// --loss-scale is taken (and recorded with --loss in the provenance); a corrupted reading of 9e6
// in the capture is set aside with a note instead of refusing the capture as a line.
TEST(MagCli, LossScaleAndAGrossOutlier) {
  const std::string cap = SimulatedCapture("mag-tumble", 28, 20.0);
  std::string text = ReadText(cap);
  // Replace the magnetometer of the 100th data row by a gross outlier.
  size_t at = 0;
  for (int line = 0; line < 101; ++line) at = text.find('\n', at) + 1;
  const size_t end = text.find('\n', at);
  std::string row = text.substr(at, end - at);
  for (int k = 0; k < 3; ++k) row = row.substr(0, row.rfind(','));
  text = text.substr(0, at) + row + ",9e6,12,-3" + text.substr(end);
  const std::string bad = TempPath("mag_gross.csv");
  {
    FILE* f = std::fopen(bad.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs(text.c_str(), f);
    std::fclose(f);
  }
  const std::string out = TempPath("mag_gross.json");
  std::remove(out.c_str());
  const CliResult r = RunCli("mag --input " + bad + " --output " + out + " --loss huber --loss-scale 4");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("gross outlier"), std::string::npos) << r.out;
  const nlohmann::json m = LoadTrim(out)["magnetometer"];
  EXPECT_EQ(m["provenance"]["options"]["loss"], "huber");
  EXPECT_EQ(m["provenance"]["options"]["loss_scale"], 4.0);
  EXPECT_GE(m["rejected"].get<int>(), 1);
}

}  // namespace
}  // namespace trimlab::testing
