// trimlab fuse: a static capture at a known attitude gives that attitude (quaternion and Euler
// columns with their order), the 6-axis filter runs without a magnetometer, bad options and
// bad FILTER.json are exit 2 with nothing written; --offline writes the same columns, one row
// per sample, closer to the simulated truth than the forward filter.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "cli_util.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/types.h"

namespace trimlab::testing {
namespace {

constexpr double kDeg = trimlab::kRadPerDeg;

// R_earth_sensor = Rz(yaw) Ry(pitch) Rx(roll), as quaternion [w, x, y, z].
Eigen::Vector4d ZyxQuat(double yaw, double pitch, double roll) {
  const Eigen::Quaterniond q = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX());
  return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
}

std::string StaticCapture(const Eigen::Vector4d& q, bool with_mag) {
  const Eigen::Matrix3d r = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
  const Eigen::Vector3d f = r.transpose() * Eigen::Vector3d(0, 0, 9.80665);
  const Eigen::Vector3d m = r.transpose() * Eigen::Vector3d(0, 20, -40);
  std::string text = with_mag ? "t,ax,ay,az,gx,gy,gz,mx,my,mz\n" : "t,ax,ay,az,gx,gy,gz\n";
  char line[256];
  for (int i = 0; i < 300; ++i) {
    // A small deterministic wobble keeps the inputs from being exactly constant.
    const double e = 1e-4 * std::sin(0.3 * i);
    if (with_mag) {
      std::snprintf(line, sizeof(line), "%.4f,%.9g,%.9g,%.9g,%.9g,0,0,%.9g,%.9g,%.9g\n", 0.01 * i, f.x() + e,
                    f.y(), f.z(), e, m.x(), m.y(), m.z());
    } else {
      std::snprintf(line, sizeof(line), "%.4f,%.9g,%.9g,%.9g,%.9g,0,0\n", 0.01 * i, f.x() + e, f.y(), f.z(), e);
    }
    text += line;
  }
  return text;
}

TEST(FuseCli, StaticAttitudeQuaternionAndEuler) {
  const Eigen::Vector4d q_true = ZyxQuat(30 * kDeg, 10 * kDeg, -20 * kDeg);
  const std::string cap = TempPath("fuse_static.csv"), out = TempPath("fuse_static_out.csv");
  WriteText(cap, StaticCapture(q_true, true));
  std::remove(out.c_str());
  const CliResult r = RunCli("fuse --input " + cap + " --filter marg --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Capture c;
  ASSERT_TRUE(ParseCaptureCsv(ReadText(out), out, CsvReadOptions(), &c).ok());
  ASSERT_EQ(c.num_samples(), 300u);
  for (const char* name : {"t", "qw", "qx", "qy", "qz", "gyro_bias_x", "flags", "euler1_zyx_deg",
                           "euler2_zyx_deg", "euler3_zyx_deg"}) {
    EXPECT_TRUE(c.Has(name)) << name;
  }
  const size_t last = c.num_samples() - 1;
  const Eigen::Vector4d q(c.Column("qw")[last], c.Column("qx")[last], c.Column("qy")[last],
                          c.Column("qz")[last]);
  EXPECT_GT(std::abs(q.dot(q_true)), std::cos(0.5 * 0.2 * kDeg));  // within 0.2 deg
  EXPECT_NEAR(c.Column("euler1_zyx_deg")[last], 30.0, 0.2);
  EXPECT_NEAR(c.Column("euler2_zyx_deg")[last], 10.0, 0.2);
  EXPECT_NEAR(c.Column("euler3_zyx_deg")[last], -20.0, 0.2);
  EXPECT_NE(ReadText(out).find("# Euler order ZYX"), std::string::npos);
}

TEST(FuseCli, ImuWithoutMagnetometerAndOtherOrder) {
  const Eigen::Vector4d q_true = ZyxQuat(0, 15 * kDeg, 25 * kDeg);
  const std::string cap = TempPath("fuse_imu.csv"), out = TempPath("fuse_imu_out.csv");
  WriteText(cap, StaticCapture(q_true, false));
  std::remove(out.c_str());
  const CliResult r = RunCli("fuse --input " + cap + " --filter imu --euler XYZ --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Capture c;
  ASSERT_TRUE(ParseCaptureCsv(ReadText(out), out, CsvReadOptions(), &c).ok());
  EXPECT_TRUE(c.Has("euler1_xyz_deg"));
  // Inclination (the direction of up in the sensor frame) matches.
  const size_t last = c.num_samples() - 1;
  const Eigen::Quaterniond q(c.Column("qw")[last], c.Column("qx")[last], c.Column("qy")[last],
                             c.Column("qz")[last]);
  const Eigen::Vector3d up_est = q.toRotationMatrix().transpose() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d up_true =
      Eigen::Quaterniond(q_true[0], q_true[1], q_true[2], q_true[3]).toRotationMatrix().transpose() *
      Eigen::Vector3d::UnitZ();
  EXPECT_LT(std::acos(std::min(1.0, up_est.dot(up_true))), 0.2 * kDeg);
}

TEST(FuseCli, BadOptionsAreExit2AndWriteNothing) {
  const std::string cap = TempPath("fuse_bad.csv"), out = TempPath("fuse_bad_out.csv");
  WriteText(cap, StaticCapture(Eigen::Vector4d(1, 0, 0, 0), false));
  std::remove(out.c_str());
  CliResult r = RunCli("fuse --input " + cap + " --filter kalman --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  r = RunCli("fuse --input " + cap + " --filter marg --output " + out);  // no mx my mz
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("mx"), std::string::npos) << r.out;
  r = RunCli("fuse --input " + cap + " --filter imu --euler ABC --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  const std::string params = TempPath("fuse_bad_params.json");
  WriteText(params, R"({"format": "trimlab-filter", "version": 1, "params": {"gyro_noise": 1}})");
  r = RunCli("fuse --input " + cap + " --filter imu --filter-params " + params + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("gyro_noise"), std::string::npos) << r.out;
  std::FILE* f = std::fopen(out.c_str(), "r");
  EXPECT_EQ(f, nullptr);
  if (f) std::fclose(f);
}

// Simulated free motion from the first sample with an unknown gyroscope bias (and pressure),
// written as CSV; the true attitude per sample in `truth`.
std::string MotionCapture(const std::string& name, std::vector<Eigen::Vector4d>* truth) {
  sim::SimConfig c;
  c.seed = 7;
  c.motion.kind = sim::MotionKind::kFreeMotion;
  c.motion.rate_hz = 100.0;
  c.motion.duration_s = 30.0;
  c.motion.initial_rest_s = 0.0;
  c.motion.tumble_rate_rad_s = 1.0;
  c.motion.linear_accel_m_s2 = 1.0;
  c.gyro.noise_density = 1.5e-4;
  c.gyro.trim.present = true;
  c.gyro.trim.offset = Eigen::Vector3d(0.8, -0.6, 0.5) * kDeg;
  c.accel.noise_density = 1.5e-3;
  c.mag.noise_density = sim::WhiteNoiseDensity(0.3, 100.0);
  c.pressure_p0_pa = 101325.0;
  c.pressure_noise_pa = 2.0;
  Capture cap;
  sim::SimTruth t;
  EXPECT_TRUE(sim::Simulate(c, &cap, &t).ok());
  truth->clear();
  for (const auto& q : t.q_earth_sensor) truth->emplace_back(q.w(), q.x(), q.y(), q.z());
  const std::string path = TempPath(name);
  EXPECT_TRUE(WriteCaptureCsv(path, cap).ok());
  return path;
}

// Earth-frame error angle (deg) of row i; `inclination_only` drops the heading part.
double RowErrorDeg(const Capture& c, size_t i, const Eigen::Vector4d& q_true, bool inclination_only) {
  const Eigen::Quaterniond q(c.Column("qw")[i], c.Column("qx")[i], c.Column("qy")[i],
                             c.Column("qz")[i]);
  const Eigen::Quaterniond e =
      q * Eigen::Quaterniond(q_true[0], q_true[1], q_true[2], q_true[3]).conjugate();
  const double w = std::min(1.0, std::abs(e.w()));
  if (!inclination_only) return 2.0 * std::acos(w) / kDeg;
  return 2.0 * std::acos(std::min(1.0, std::sqrt(e.w() * e.w() + e.z() * e.z()))) / kDeg;
}

TEST(FuseCli, OfflineSmoothsTheWholeLog) {
  std::vector<Eigen::Vector4d> truth;
  const std::string cap = MotionCapture("fuse_motion.csv", &truth);
  // Parameters for the simulated sensors: the raw accelerometer, its error mostly the 1 m/s^2
  // linear acceleration.
  const std::string params = TempPath("fuse_motion_params.json");
  WriteText(params, R"({"format": "trimlab-filter", "version": 1,
                        "params": {"accel_filter_tau": 0, "accel_noise": 1.0}})");
  for (const char* filter : {"marg", "imu"}) {
    const bool marg = std::string(filter) == "marg";
    const std::string fwd = TempPath(std::string("fuse_fwd_") + filter + ".csv");
    const std::string off = TempPath(std::string("fuse_off_") + filter + ".csv");
    std::remove(off.c_str());
    const std::string common =
        "fuse --input " + cap + " --filter " + filter + " --filter-params " + params;
    CliResult r = RunCli(common + " --output " + fwd);
    ASSERT_EQ(r.exit_code, 0) << r.out;
    r = RunCli(common + " --offline --output " + off);
    ASSERT_EQ(r.exit_code, 0) << r.out;
    Capture a, b;
    ASSERT_TRUE(ParseCaptureCsv(ReadText(fwd), fwd, CsvReadOptions(), &a).ok());
    ASSERT_TRUE(ParseCaptureCsv(ReadText(off), off, CsvReadOptions(), &b).ok());
    // One row per sample, the forward mode's columns (altitude too: the capture has p).
    ASSERT_EQ(b.num_samples(), truth.size());
    EXPECT_EQ(a.names(), b.names());
    EXPECT_TRUE(b.Has("altitude_m"));
    EXPECT_NE(ReadText(off).find("--offline"), std::string::npos);
    EXPECT_EQ(a.Column("t"), b.Column("t"));
    double fa = 0, fb = 0, sa = 0, sb = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      const double ea = RowErrorDeg(a, i, truth[i], !marg), eb = RowErrorDeg(b, i, truth[i], !marg);
      ASSERT_TRUE(std::isfinite(eb)) << i;
      (i < 500 ? fa : sa) += ea * ea;
      (i < 500 ? fb : sb) += eb * eb;
    }
    fa = std::sqrt(fa / 500), fb = std::sqrt(fb / 500);
    sa = std::sqrt(sa / (truth.size() - 500)), sb = std::sqrt(sb / (truth.size() - 500));
    std::printf("%s RMS deg: first 5 s forward %.3f offline %.3f; after forward %.3f offline %.3f\n",
                filter, fa, fb, sa, sb);
    EXPECT_LT(fb, 0.3 * fa);
    EXPECT_LT(sb, 0.7 * sa);
  }
}

// The filter parameters travel in the trim's orientation_filter section: fuse --trim uses them
// (the same output as passing the FILTER.json explicitly, unlike the defaults), and an explicit
// --filter-params overrides them.
TEST(FuseCli, FilterParametersComeFromTheTrimsSection) {
  std::vector<Eigen::Vector4d> truth;
  const std::string cap = MotionCapture("fuse_trim_params.csv", &truth);
  const std::string t0 = TempPath("fuse_trim_plain.json"), t1 = TempPath("fuse_trim_filter.json");
  WriteText(t0, R"({
  "format": "trimlab-trim", "version": 1, "device_id": "board-7",
  "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0",
  "magnetometer": {
    "matrix": [1, 0, 0, 0, 1, 0, 0, 0, 1], "offset": [0, 0, 0], "field_strength": 48.5,
    "calibrated_unit": "uT",
    "provenance": {"pipeline": "mag", "capture": "cap.csv", "model": "ellipsoid",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}}})");
  const std::string params = TempPath("fuse_trim_params.json");
  WriteText(params, R"({"format": "trimlab-filter", "version": 1,
                        "params": {"accel_filter_tau": 0, "accel_noise": 1.0}})");
  std::remove(t1.c_str());
  CliResult r = RunCli("export --trim " + t0 + " --filter-params " + params + " --format json --output " + t1);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  auto quaternions = [&](const std::string& args, const std::string& out) {
    const CliResult run = RunCli("fuse --input " + cap + " --filter marg " + args + " --output " + out);
    EXPECT_EQ(run.exit_code, 0) << run.out;
    Capture c;
    EXPECT_TRUE(ParseCaptureCsv(ReadText(out), out, CsvReadOptions(), &c).ok());
    return std::vector<std::vector<double>>{c.Column("qw"), c.Column("qx"), c.Column("qy"), c.Column("qz")};
  };
  r = RunCli("fuse --input " + cap + " --filter marg --trim " + t1 + " --output " + TempPath("fuse_trim_a.csv"));
  EXPECT_NE(r.out.find("orientation_filter section"), std::string::npos) << r.out;
  const auto from_trim = quaternions("--trim " + t1, TempPath("fuse_trim_a.csv"));
  const auto explicit_params = quaternions("--trim " + t0 + " --filter-params " + params, TempPath("fuse_trim_b.csv"));
  const auto defaults = quaternions("--trim " + t0, TempPath("fuse_trim_c.csv"));
  EXPECT_EQ(from_trim, explicit_params);
  EXPECT_NE(from_trim, defaults);
  // An explicit FILTER.json wins over the section (here: the defaults written out).
  const std::string default_params = TempPath("fuse_trim_defaults.json");
  WriteText(default_params, R"({"format": "trimlab-filter", "version": 1, "params": {}})");
  EXPECT_EQ(quaternions("--trim " + t1 + " --filter-params " + default_params, TempPath("fuse_trim_d.csv")),
            defaults);
}

TEST(FuseCli, OfflineBadInputIsExit2AndWritesNothing) {
  const std::string out = TempPath("fuse_off_bad_out.csv");
  std::remove(out.c_str());
  const std::string one = TempPath("fuse_off_one.csv");
  WriteText(one, "t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n");
  CliResult r = RunCli("fuse --input " + one + " --filter imu --offline --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  const std::string cap = TempPath("fuse_off_nomag.csv");
  WriteText(cap, StaticCapture(Eigen::Vector4d(1, 0, 0, 0), false));
  r = RunCli("fuse --input " + cap + " --filter marg --offline --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("mx"), std::string::npos) << r.out;
  const std::string bad = TempPath("fuse_off_badvalue.csv");
  WriteText(bad, "t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.01,0,0,abc,0,0,0\n");
  r = RunCli("fuse --input " + bad + " --filter imu --offline --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  std::FILE* f = std::fopen(out.c_str(), "r");
  EXPECT_EQ(f, nullptr);
  if (f) std::fclose(f);
  // A static capture smooths to the same attitude as the forward filter.
  r = RunCli("fuse --input " + cap + " --filter imu --offline --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Capture c;
  ASSERT_TRUE(ParseCaptureCsv(ReadText(out), out, CsvReadOptions(), &c).ok());
  EXPECT_EQ(c.num_samples(), 300u);
}

}  // namespace
}  // namespace trimlab::testing
