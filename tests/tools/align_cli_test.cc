// trimlab align: a known mounting recovered through the CLI (with a trim), the quality gate
// (exit 1, only the report written unless --force), and exit 2 for degenerate, malformed or
// non-static poses without touching the outputs.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab::testing {
namespace {

constexpr double kDeg = trimlab::kDegPerRad;

struct AlignFiles {
  std::string capture, poses, trim;
  Quat<double> q_product_sensor;
};

// Six poses (+-x, +-y, +-z up in the product frame) of 2 s at 100 Hz separated by 1 s of motion.
// The accelerometer is raw: raw = M^-1 calibrated + offset, with the trim (M, offset) in `trim`.
// `moving_pose` >= 0 shakes that pose; `poses_text` replaces the generated POSES.csv.
AlignFiles MakeFiles(const std::string& tag, int moving_pose = -1) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> n01(0.0, 1.0);
  AlignFiles s;
  s.capture = TempPath("align_" + tag + "_cap.csv");
  s.poses = TempPath("align_" + tag + "_poses.csv");
  s.trim = TempPath("align_" + tag + "_trim.json");
  s.q_product_sensor =
      AngleAxisToQuat<double>(Eigen::Vector3d(0.2, 1.0, -0.4).normalized(), 12.0 / kDeg);
  const Mat3<double> r_sensor_product = QuatToRotationMatrix(s.q_product_sensor).transpose();
  SensorTrim<double> trim;
  trim.present = true;
  trim.matrix << 1.02, 0.004, -0.002, 0.0, 0.985, 0.003, 0.0, 0.0, 1.01;
  trim.offset = Eigen::Vector3d(0.35, -0.2, 0.5);  // m/s^2: ~3 deg of tilt if left uncorrected
  const Mat3<double> m_inv = trim.matrix.inverse();
  const Eigen::Vector3d ups[6] = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}, {-1, 0, 0}, {0, -1, 0}};
  std::vector<double> t, a[3];
  double time = 0.0;
  std::string poses = "start,end,ux,uy,uz\n";
  auto push = [&](const Eigen::Vector3d& calibrated) {
    const Eigen::Vector3d raw = m_inv * calibrated + trim.offset;
    t.push_back(time);
    for (int k = 0; k < 3; ++k) a[k].push_back(raw[k] + 0.02 * n01(rng));
    time += 0.01;
  };
  for (int p = 0; p < 6; ++p) {
    for (int i = 0; i < 100; ++i) {
      push(9.8 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized());
    }
    const double start = time;
    for (int i = 0; i < 200; ++i) {
      Eigen::Vector3d f = 9.80665 * (r_sensor_product * ups[p]);
      if (p == moving_pose) f += 1.5 * std::sin(0.2 * i) * Eigen::Vector3d(1, 1, 0);
      push(f);
    }
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%.6f,%.6f,%g,%g,%g\n", start + 0.1, time - 0.11, ups[p].x(),
                  ups[p].y(), ups[p].z());
    poses += buf;
  }
  Capture c;
  c.SetColumn("t", t);
  c.SetColumn("ax", a[0]);
  c.SetColumn("ay", a[1]);
  c.SetColumn("az", a[2]);
  EXPECT_TRUE(WriteCaptureCsv(s.capture, c).ok());
  WriteText(s.poses, poses);
  std::remove(s.trim.c_str());
  calib::TrimSectionInfo info;
  info.provenance.pipeline = "test";
  EXPECT_TRUE(calib::WriteTrimSection(s.trim, "accelerometer", calib::SensorTrimToJson(trim), info).ok());
  return s;
}

TEST(AlignCli, RecoversTheMountingWithATrimAndWritesJsonAndReport) {
  const AlignFiles s = MakeFiles("ok");
  const std::string out = TempPath("align_ok.json"), report = TempPath("align_ok.html");
  std::remove(out.c_str());
  std::remove(report.c_str());
  const CliResult r = RunCli("align --input " + s.capture + " --poses " + s.poses + " --trim " +
                             s.trim + " --output " + out + " --report " + report);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("R_product_sensor"), std::string::npos) << r.out;
  const nlohmann::json j = nlohmann::json::parse(ReadText(out));
  EXPECT_EQ(j["format"], "trimlab-align");
  ASSERT_EQ(j["rotation_matrix"].size(), 9u);
  ASSERT_EQ(j["quaternion"].size(), 4u);
  ASSERT_EQ(j["sigma_deg"].size(), 3u);
  ASSERT_EQ(j["poses"].size(), 6u);
  Quat<double> q;
  for (int k = 0; k < 4; ++k) q[k] = j["quaternion"][k].get<double>();
  Mat3<double> m;
  for (int k = 0; k < 9; ++k) m(k / 3, k % 3) = j["rotation_matrix"][k].get<double>();
  EXPECT_LT((QuatToRotationMatrix(q) - m).norm(), 1e-9);
  // Error within 4 sigma about each product axis, and small in absolute terms.
  const Eigen::Vector3d d =
      QuatToRotationVector<double>(QuatMultiply(s.q_product_sensor, QuatConjugate(q))) * kDeg;
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT(std::fabs(d[k]), 4 * j["sigma_deg"][k].get<double>()) << k;
  }
  EXPECT_LT(d.norm(), 0.05);
  for (const auto& p : j["poses"]) EXPECT_LT(p["up_residual_deg"].get<double>(), 0.05);
  EXPECT_EQ(j["inputs"]["trim"], s.trim);
  const std::string html = ReadText(report);
  EXPECT_NE(html.find("Mounting alignment"), std::string::npos);
  EXPECT_NE(html.find("Residual per pose"), std::string::npos);
}

TEST(AlignCli, QualityGateExitsOneAndWritesNothingUnlessForced) {
  // Without the trim the accelerometer offset tilts every up direction by up to ~3 deg.
  const AlignFiles s = MakeFiles("gate");
  const std::string out = TempPath("align_gate.json");
  std::remove(out.c_str());
  CliResult r = RunCli("align --input " + s.capture + " --poses " + s.poses + " --output " + out);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("quality check failed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("up residual"), std::string::npos) << r.out;
  EXPECT_FALSE(Exists(out));
  // A report asked for is written even so: it shows the failed check; ALIGN.json is not.
  const std::string report = TempPath("align_gate.html");
  std::remove(report.c_str());
  r = RunCli("align --input " + s.capture + " --poses " + s.poses + " --output " + out +
             " --report " + report);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_FALSE(Exists(out));
  ASSERT_TRUE(Exists(report));
  EXPECT_NE(ReadText(report).find("<html"), std::string::npos);
  std::remove(report.c_str());
  // A looser gate passes.
  r = RunCli("align --input " + s.capture + " --poses " + s.poses + " --output " + out +
             " --max-pose-residual 10 --max-align-sigma 10 --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_TRUE(Exists(out));
  std::remove(out.c_str());
  r = RunCli("align --input " + s.capture + " --poses " + s.poses + " --output " + out +
             " --force --quiet");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  ASSERT_TRUE(Exists(out));
  const nlohmann::json j = nlohmann::json::parse(ReadText(out));
  EXPECT_FALSE(j["quality"]["passed"].get<bool>());
}

TEST(AlignCli, NewFlagNamesOldAliasesAndTheCommandsOwnHelp) {
  const AlignFiles s = MakeFiles("names");
  const std::string out = TempPath("align_names.json"), old_out = TempPath("align_names_old.json");
  const std::string base = "align --input " + s.capture + " --poses " + s.poses;
  CliResult r = RunCli(base + " --output " + out +
                       " --max-pose-residual-deg 10 --max-align-sigma-deg 10 --loss cauchy --loss-scale 2");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.find("deprecated"), std::string::npos) << r.out;
  r = RunCli(base + " --output " + old_out +
             " --max-pose-residual 10 --max-align-sigma 10 --align-loss cauchy --loss-scale 2");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("--align-loss is deprecated"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--max-pose-residual is deprecated"), std::string::npos) << r.out;
  const nlohmann::json a = nlohmann::json::parse(ReadText(out));
  const nlohmann::json b = nlohmann::json::parse(ReadText(old_out));
  EXPECT_EQ(a["rotation_matrix"], b["rotation_matrix"]);
  EXPECT_EQ(a["solver"]["loss"], "cauchy");
  EXPECT_EQ(a["solver"]["loss_scale"], 2.0);
  // The checks are in ALIGN.json with value, limit and margin.
  ASSERT_TRUE(a["quality"]["checks"].is_array());
  ASSERT_GE(a["quality"]["checks"].size(), 3u);
  EXPECT_EQ(a["quality"]["checks"][0]["name"], "max_up_residual_deg");
  EXPECT_DOUBLE_EQ(a["quality"]["checks"][0]["limit"].get<double>(), 10.0);
  EXPECT_GT(a["quality"]["checks"][0]["margin"].get<double>(), 0.0);
  // The default loss of align is huber (not mag's cauchy), and --force speaks of align alone.
  const CliResult help = RunCli("align --help");
  EXPECT_NE(help.out.find("direction residuals (default: huber)"), std::string::npos) << help.out;
  const auto force = help.out.find("--force");
  ASSERT_NE(force, std::string::npos);
  const std::string force_text = help.out.substr(force, help.out.find("\n  --", force + 3) - force);
  EXPECT_NE(force_text.find("ALIGN.json"), std::string::npos) << force_text;
  EXPECT_EQ(force_text.find("mag"), std::string::npos) << force_text;
  EXPECT_EQ(force_text.find("imu"), std::string::npos) << force_text;
}

TEST(AlignCli, ZeroPoseSigmasAndBadLossesExitTwoWithoutWriting) {
  // A sigma of 0 once wrote non-finite numbers into ALIGN.json: refused, nothing written.
  const AlignFiles s = MakeFiles("sigma");
  const std::string out = TempPath("align_sigma.json");
  std::remove(out.c_str());
  const std::string base = "align --input " + s.capture + " --trim " + s.trim + " --poses " +
                           s.poses + " --output " + out;
  for (const std::string& bad :
       {std::string(" --pose-up-sigma 0"), std::string(" --pose-up-sigma-deg 0"),
        std::string(" --pose-field-sigma-deg 0"), std::string(" --pose-up-sigma-deg nan"),
        std::string(" --loss maybe"), std::string(" --loss-scale -2"),
        std::string(" --pose-up-sigma 0.1 --pose-up-sigma-deg 0.1")}) {
    const CliResult r = RunCli(base + bad);
    EXPECT_EQ(r.exit_code, 2) << bad << "\n" << r.out;
    EXPECT_FALSE(Exists(out)) << bad;
  }
}

TEST(AlignCli, DegenerateMalformedAndNonStaticPosesExitTwo) {
  const AlignFiles s = MakeFiles("bad");
  const std::string out = TempPath("align_bad.json");
  std::remove(out.c_str());
  const std::string base = "align --input " + s.capture + " --trim " + s.trim + " --output " + out;
  // Only +z and -z up: rotation about z unobservable.
  const std::string degenerate = TempPath("align_bad_degenerate.csv");
  WriteText(degenerate, "start,end,ux,uy,uz\n1.1,2.89,0,0,1\n10.1,11.89,0,0,-1\n");
  CliResult r = RunCli(base + " --poses " + degenerate);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("do not constrain all three axes"), std::string::npos) << r.out;
  // Malformed: a text field on line 3.
  const std::string malformed = TempPath("align_bad_malformed.csv");
  WriteText(malformed, "start,end,ux,uy,uz\n1.1,2.89,0,0,1\n4.1,5.89,one,0,0\n");
  r = RunCli(base + " --poses " + malformed);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(malformed + ":3: column 'ux': 'one' is not a number"), std::string::npos)
      << r.out;
  // Outside the capture.
  const std::string outside = TempPath("align_bad_outside.csv");
  WriteText(outside, "start,end,ux,uy,uz\n1.1,2.89,0,0,1\n4.1,5.89,1,0,0\n100,110,0,1,0\n");
  r = RunCli(base + " --poses " + outside);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(outside + ":4: pose 3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("outside the capture"), std::string::npos) << r.out;
  // Missing --poses.
  r = RunCli(base);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("--poses"), std::string::npos) << r.out;
  EXPECT_FALSE(Exists(out));
  // Non-static: pose 4 is shaken.
  const AlignFiles moving = MakeFiles("moving", 3);
  r = RunCli("align --input " + moving.capture + " --trim " + moving.trim + " --poses " +
             moving.poses + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(moving.poses + ":5: pose 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("not static"), std::string::npos) << r.out;
  EXPECT_FALSE(Exists(out));
}

}  // namespace
}  // namespace trimlab::testing
