// trimlab ecompass: closed-form headings, pitch, roll and dip on a synthetic capture, the Euler
// order in the header, the trim applied, an invalid sample flagged, exit 2 without a magnetometer.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/ecompass.h"
#include "trimlab/estimators/types.h"

namespace trimlab::testing {
namespace {

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;

struct Case {
  Eigen::Vector3d accel, mag;
  double heading_deg, pitch_deg, roll_deg, dip_deg;  // expected
  bool valid;
};

// Hand-derived cases (earth ENU, field north and down by the dip, sensor y forward):
std::vector<Case> Cases() {
  const double dip = 60.0 / kDeg, g = 9.80665, b = 50.0;
  const double bh = b * std::cos(dip), bv = -b * std::sin(dip);
  std::vector<Case> cases;
  // Flat, facing north: the field is along +y and down.
  cases.push_back({{0, 0, g}, {0, bh, bv}, 0, 0, 0, 60, true});
  // Flat, the field's horizontal part along sensor +x: north is to the right, so the forward
  // axis points west (heading 270); along -x it points east (90); along -y south (180).
  cases.push_back({{0, 0, g}, {bh, 0, bv}, 270, 0, 0, 60, true});
  cases.push_back({{0, 0, g}, {-bh, 0, bv}, 90, 0, 0, 60, true});
  cases.push_back({{0, 0, g}, {0, -bh, bv}, 180, 0, 0, 60, true});
  // Facing north, nose up by 30 deg: up in the sensor frame is Rx(-30) z = (0, sin 30, cos 30);
  // the field (0, bh, bv) in the sensor frame is Rx(-30) (0, bh, bv).
  {
    const double p = 30.0 / kDeg;
    const Eigen::Vector3d up(0, std::sin(p), std::cos(p));
    const Eigen::Vector3d m(0, std::cos(p) * bh + std::sin(p) * bv, -std::sin(p) * bh + std::cos(p) * bv);
    cases.push_back({g * up, m, 0, 30, 0, 60, true});
  }
  // Facing east, right side down by 20 deg: R = Rz(-90) Ry(20); up_s = Ry(-20) z =
  // (-sin 20, 0, cos 20); the field in the level east-facing frame is (-bh, 0, bv) (north to the
  // left), then Ry(-20).
  {
    const double r = 20.0 / kDeg;
    const Eigen::Vector3d up(-std::sin(r), 0, std::cos(r));
    const Eigen::Vector3d lv(-bh, 0, bv);
    const Eigen::Vector3d m(std::cos(r) * lv.x() - std::sin(r) * lv.z(), lv.y(),
                            std::sin(r) * lv.x() + std::cos(r) * lv.z());
    cases.push_back({g * up, m, 90, 0, 20, 60, true});
  }
  // Field parallel to gravity: no heading.
  cases.push_back({{0, 0, g}, {0, 0, -b}, 0, 0, 0, 90, false});
  return cases;
}

TEST(EcompassCli, ClosedFormAnglesThroughATrim) {
  const auto cases = Cases();
  // Raw magnetometer = M^-1 true + hard iron; the trim undoes it.
  SensorTrim<double> trim;
  trim.present = true;
  trim.matrix << 1.05, 0.02, 0.0, 0.02, 0.97, 0.01, 0.0, 0.01, 1.0;
  trim.offset = Eigen::Vector3d(12.0, -30.0, 7.5);
  std::vector<double> t, a[3], m[3];
  for (size_t i = 0; i < cases.size(); ++i) {
    t.push_back(0.1 * i);
    const Eigen::Vector3d raw = trim.matrix.inverse() * cases[i].mag + trim.offset;
    for (int k = 0; k < 3; ++k) {
      a[k].push_back(cases[i].accel[k]);
      m[k].push_back(raw[k]);
    }
  }
  Capture c;
  c.SetColumn("t", t);
  c.SetColumn("ax", a[0]);
  c.SetColumn("ay", a[1]);
  c.SetColumn("az", a[2]);
  c.SetColumn("mx", m[0]);
  c.SetColumn("my", m[1]);
  c.SetColumn("mz", m[2]);
  const std::string cap = TempPath("ecompass_cap.csv"), trim_path = TempPath("ecompass_trim.json"),
                    out = TempPath("ecompass_out.csv");
  ASSERT_TRUE(WriteCaptureCsv(cap, c).ok());
  std::remove(trim_path.c_str());
  calib::TrimSectionInfo info;
  info.provenance.pipeline = "test";
  ASSERT_TRUE(calib::WriteTrimSection(trim_path, "magnetometer", calib::SensorTrimToJson(trim), info).ok());
  std::remove(out.c_str());
  const CliResult r = RunCli("ecompass --input " + cap + " --trim " + trim_path + " --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("1 without a heading"), std::string::npos) << r.out;
  const std::string text = ReadText(out);
  EXPECT_NE(text.find("t,heading_zxy_deg,pitch_zxy_deg,roll_zxy_deg,dip_deg,valid\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("intrinsic Euler order ZXY"), std::string::npos);
  Capture result;
  CsvReadOptions options;
  options.required_columns = {"t", "heading_zxy_deg", "pitch_zxy_deg", "roll_zxy_deg", "dip_deg",
                              "valid"};
  const Status s = ReadCaptureCsv(out, options, &result);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(result.num_samples(), cases.size());
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& e = cases[i];
    EXPECT_EQ(result.Column("valid")[i], e.valid ? 1.0 : 0.0) << i;
    EXPECT_NEAR(result.Column("pitch_zxy_deg")[i], e.pitch_deg, 1e-9) << i;
    EXPECT_NEAR(result.Column("roll_zxy_deg")[i], e.roll_deg, 1e-9) << i;
    EXPECT_NEAR(result.Column("dip_deg")[i], e.dip_deg, 1e-9) << i;
    if (!e.valid) continue;
    // Heading wraps at 360: compare on the circle.
    const double dh = std::remainder(result.Column("heading_zxy_deg")[i] - e.heading_deg, 360.0);
    EXPECT_NEAR(dh, 0.0, 1e-9) << i;
  }
  // The same capture without the trim: hard iron turns the headings.
  ASSERT_EQ(RunCli("ecompass --input " + cap + " --output " + out + " --quiet").exit_code, 0);
  ASSERT_TRUE(ReadCaptureCsv(out, options, &result).ok());
  EXPECT_GT(std::fabs(std::remainder(result.Column("heading_zxy_deg")[1] - 270.0, 360.0)), 5.0);
}

TEST(EcompassCli, WithoutMagnetometerColumnsExitsTwo) {
  const std::string cap = TempPath("ecompass_nomag.csv"), out = TempPath("ecompass_nomag_out.csv");
  WriteText(cap, "t,ax,ay,az\n0,0,0,9.8\n0.01,0,0,9.8\n");
  std::remove(out.c_str());
  const CliResult r = RunCli("ecompass --input " + cap + " --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("'mx'"), std::string::npos) << r.out;
  EXPECT_TRUE(ReadText(out).empty());
}

}  // namespace
}  // namespace trimlab::testing
