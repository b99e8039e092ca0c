// trimlab simulate: files written, reproducibility, overrides and the exit-code contract.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::testing {
namespace {

TEST(SimulateCli, WritesACaptureAndItsTruth) {
  const std::string cap = TempPath("sim_mag.csv"), truth = TempPath("sim_mag.json");
  std::remove(cap.c_str());
  std::remove(truth.c_str());
  const CliResult r = RunCli("simulate --scenario mag-tumble --seed 7 --output " + cap +
                             " --truth " + truth + " --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Capture c;
  CsvReadOptions options;
  options.required_columns = {"t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"};
  const Status s = ReadCaptureCsv(cap, options, &c);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(c.num_samples(), 6000u);
  EXPECT_NEAR(c.SampleRateHz(), 100.0, 1e-6);
  const nlohmann::json j = nlohmann::json::parse(ReadText(truth));
  EXPECT_EQ(j["format"], "trimlab-sim-truth");
  EXPECT_EQ(j["seed"], 7);
  EXPECT_EQ(j["samples"], 6000);
  EXPECT_EQ(j["trim"]["format"], "trimlab-trim");
  EXPECT_TRUE(j["trim"].contains("magnetometer"));

  // The same scenario and seed give the same bytes; another seed does not.
  const std::string cap2 = TempPath("sim_mag2.csv");
  ASSERT_EQ(RunCli("simulate --scenario mag-tumble --seed 7 --output " + cap2 + " --quiet").exit_code, 0);
  EXPECT_EQ(ReadText(cap), ReadText(cap2));
  ASSERT_EQ(RunCli("simulate --scenario mag-tumble --seed 8 --output " + cap2 + " --quiet").exit_code, 0);
  EXPECT_NE(ReadText(cap), ReadText(cap2));
}

// The truth's "trim" is a complete trim document the calibration side accepts, for every
// scenario, and its bundle is the simulator's capture trim.
TEST(SimulateCli, TruthTrimIsAValidTrimDocument) {
  for (const auto& name : sim::ScenarioNames()) {
    sim::SimConfig config;
    ASSERT_TRUE(sim::ScenarioConfig(name, 3, &config).ok());
    config.motion.num_poses = 2;  // the trim does not depend on the motion's length
    config.motion.duration_s = std::min(config.motion.duration_s, 5.0);
    config.motion.initial_rest_s = std::min(config.motion.initial_rest_s, 1.0);
    Capture capture;
    sim::SimTruth truth;
    Status s = sim::Simulate(config, &capture, &truth);
    ASSERT_TRUE(s.ok()) << name << ": " << s.message();
    const nlohmann::json j = truth.ToJson();
    s = calib::ValidateTrim(j["trim"], name);
    EXPECT_TRUE(s.ok()) << s.message();
    TrimBundle<double> bundle;
    ASSERT_TRUE(calib::TrimBundleFromJson(j["trim"], name, &bundle).ok()) << name;
    if (config.accel.enabled) {
      EXPECT_EQ(bundle.accelerometer.matrix, sim::CaptureTrim(config.accel).matrix) << name;
      EXPECT_EQ(bundle.accelerometer.offset, sim::CaptureTrim(config.accel).offset) << name;
    }
    if (config.mag.enabled) {
      EXPECT_EQ(bundle.magnetometer.matrix, sim::CaptureTrim(config.mag).matrix) << name;
    }
  }
}

TEST(SimulateCli, DurationAndRateOverrides) {
  const std::string cap = TempPath("sim_static.csv");
  const CliResult r = RunCli("simulate --scenario static-long --duration 10 --rate 50 --output " +
                             cap + " --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Capture c;
  ASSERT_TRUE(ReadCaptureCsv(cap, {}, &c).ok());
  EXPECT_EQ(c.num_samples(), 500u);
  EXPECT_TRUE(c.Has("temp"));
  EXPECT_NEAR(c.SampleRateHz(), 50.0, 1e-6);
}

TEST(SimulateCli, BadUsageIsExitTwoAndWritesNothing) {
  const std::string cap = TempPath("sim_bad.csv");
  WriteText(cap, "keep me\n");
  CliResult r = RunCli("simulate --scenario no-such --output " + cap);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("imu-poses"), std::string::npos) << r.out;  // lists the scenarios
  EXPECT_EQ(ReadText(cap), "keep me\n");

  r = RunCli("simulate --scenario imu-poses --duration 10 --output " + cap);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("--duration"), std::string::npos) << r.out;
  r = RunCli("simulate --scenario static-long --rate -3 --output " + cap);
  EXPECT_EQ(r.exit_code, 2);
  for (const char* d : {"0", "0.0", "-0", "-5", "nan"}) {
    r = RunCli("simulate --scenario static-long --duration " + std::string(d) + " --output " + cap);
    EXPECT_EQ(r.exit_code, 2) << d << "\n" << r.out;
    EXPECT_NE(r.out.find("--duration must be a positive number"), std::string::npos) << r.out;
  }
  r = RunCli("simulate --output " + cap);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("--scenario"), std::string::npos) << r.out;
  r = RunCli("simulate --scenario mag-tumble");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("--output"), std::string::npos) << r.out;
  r = RunCli("simulate --scenario mag-tumble --output " + cap + " --truth /no/such/dir/t.json");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("/no/such/dir"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(cap), "keep me\n");
}

}  // namespace
}  // namespace trimlab::testing
