// Convention converter: round trips for every convention, and each emitted calibration applied
// with the target tool's own equation (written here from its source, docs/conventions.md) gives
// the same calibrated reading as trimlab. Round trips alone would miss a sign or a transpose
// made the same way in both directions; the independent equations do not.
#include "trimlab/calib/trim_convert.h"
#include "trimlab/estimators/types.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Geometry>

namespace trimlab::calib {
namespace {

using nlohmann::json;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

json Prov() {
  return {{"pipeline", "mag"}, {"capture", "cap.csv"}, {"model", "ellipsoid"},
          {"options", json::object()}, {"created", "2024-05-01T12:34:56Z"},
          {"tool_version", "0.1.0"}};
}

json MatJson(const Mat3& m) {
  json a = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(m(r, c));
  return a;
}

// Soft iron: symmetric positive definite, det ~1. Accelerometer: T*K with upper-triangular T.
// Gyroscope: general (unit-diagonal T times K).
Mat3 SoftIron() {
  Mat3 w;
  w << 1.04, 0.021, -0.013, 0.021, 0.97, 0.034, -0.013, 0.034, 0.99;
  return w;
}
Mat3 AccelTK() {
  Mat3 m;
  m << 1.012, 0.0021, -0.0013, 0, 0.991, 0.0032, 0, 0, 1.004;
  return m;
}
Mat3 GyroTK() {
  Mat3 m;
  m << 1.002, 0.0011, -0.0023, -0.0012, 0.998, 0.0031, 0.0021, -0.0032, 1.001;
  return m;
}

json TrimWith(const Mat3& mag, const Mat3& accel, const Mat3& gyro) {
  json t = NewTrim({"dev-1", ""}, "2024-05-01T12:34:56Z");
  t["magnetometer"] = {{"matrix", MatJson(mag)}, {"offset", {12.5, -30.25, 4.125}},
                       {"field_strength", 48.5}, {"calibrated_unit", "uT"}, {"provenance", Prov()}};
  t["accelerometer"] = {{"matrix", MatJson(accel)}, {"offset", {0.11, -0.23, 0.052}},
                        {"provenance", Prov()}};
  t["gyroscope"] = {{"matrix", MatJson(gyro)}, {"offset", {0.0123, -0.0045, 0.0031}},
                    {"provenance", Prov()}};
  return t;
}

json DiagonalTrim() {
  return TrimWith(SoftIron(), Mat3(AccelTK().diagonal().asDiagonal()), Mat3::Identity());
}

SensorTrim<double> Sensor(const json& t, const char* key) {
  SensorTrim<double> s;
  EXPECT_TRUE(SensorTrimFromJson(t[key], key, &s).ok());
  return s;
}

std::vector<Vec3> RawSamples() {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 30.0);
  std::vector<Vec3> v;
  for (int i = 0; i < 20; ++i) v.emplace_back(n(rng), n(rng), n(rng));
  return v;
}

void ExpectNear(const Vec3& a, const Vec3& b, double rel, const std::string& what) {
  EXPECT_LE((a - b).norm(), rel * (1.0 + b.norm())) << what << "\n" << a.transpose() << "\n"
                                                    << b.transpose();
}

// name -> value from "NAME,VALUE" or QGroundControl "1\t1\tNAME\tVALUE\t9" lines.
std::map<std::string, double> Params(const std::string& text) {
  std::map<std::string, double> p;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    char name[64];
    double v;
    int a, b, type;
    if (std::sscanf(line.c_str(), "%d\t%d\t%63s\t%lf\t%d", &a, &b, name, &v, &type) == 5 ||
        std::sscanf(line.c_str(), "%63[^,],%lf", name, &v) == 2) {
      p[name] = v;
    }
  }
  return p;
}

// The numbers in "NAME = {a, b, ...};" of a C fragment.
std::vector<double> CInit(const std::string& text, const std::string& name) {
  std::vector<double> out;
  const size_t at = text.find(name + " = {");
  if (at == std::string::npos) return out;
  std::string body = text.substr(at + name.size() + 4, text.find('}', at) - at - name.size() - 4);
  for (auto& ch : body) {
    if (ch == ',' || ch == 'f') ch = ' ';
  }
  std::istringstream in(body);
  double v;
  while (in >> v) out.push_back(v);
  return out;
}

void RoundTrip(Convention c, const json& trim, const std::vector<std::string>& keys) {
  std::string text;
  std::vector<std::string> notes;
  ASSERT_TRUE(ConvertTrimTo(trim, "T.json", c, {}, &text, &notes).ok())
      << ConvertTrimTo(trim, "T.json", c, {}, &text, &notes).message();
  json back;
  ConvertFromOptions from;
  from.identity = {"dev-1", ""};
  from.input_name = "X";
  const Status s = ConvertTrimFrom(c, text, from, &back, &notes);
  ASSERT_TRUE(s.ok()) << s.message() << "\n" << text;
  for (const std::string& key : keys) {
    ASSERT_TRUE(back.contains(key)) << key << "\n" << text;
    const SensorTrim<double> a = Sensor(trim, key.c_str()), b = Sensor(back, key.c_str());
    EXPECT_LE((a.matrix - b.matrix).cwiseAbs().maxCoeff(), 1e-12) << key << "\n" << text;
    EXPECT_LE((a.offset - b.offset).cwiseAbs().maxCoeff(), 1e-12 * (1 + a.offset.norm())) << key;
    EXPECT_EQ(back[key]["provenance"]["pipeline"], "convert");
  }
  for (auto it = back.begin(); it != back.end(); ++it) {
    if (IsSensorSectionKey(it.key())) {
      EXPECT_NE(std::find(keys.begin(), keys.end(), it.key()), keys.end()) << it.key();
    }
  }
}

TEST(TrimConvert, Names) {
  Convention c;
  for (const char* n : {"nxp", "ardupilot", "px4", "fusion", "matlab"}) {
    ASSERT_TRUE(ParseConvention(n, &c));
    EXPECT_STREQ(ConventionName(c), n);
  }
  EXPECT_FALSE(ParseConvention("NXP", &c));
}

TEST(TrimConvert, RoundTripsForEveryConvention) {
  const json full = TrimWith(SoftIron(), AccelTK(), GyroTK());
  RoundTrip(Convention::kNxp, full, {"magnetometer"});
  RoundTrip(Convention::kMatlab, full, {"magnetometer"});
  RoundTrip(Convention::kFusion, full, {"magnetometer", "accelerometer", "gyroscope"});
  RoundTrip(Convention::kArduPilot, DiagonalTrim(), {"magnetometer", "accelerometer", "gyroscope"});
  RoundTrip(Convention::kPx4, DiagonalTrim(), {"magnetometer", "accelerometer", "gyroscope"});
  // A rotated magnetometer (joint mode, R * W) survives the conventions with a full matrix.
  const Mat3 rw = Eigen::AngleAxisd(0.2, Vec3(0.3, -0.5, 0.8).normalized()).toRotationMatrix() *
                  SoftIron();
  const json rotated = TrimWith(rw, AccelTK(), GyroTK());
  RoundTrip(Convention::kNxp, rotated, {"magnetometer"});
  RoundTrip(Convention::kMatlab, rotated, {"magnetometer"});
  RoundTrip(Convention::kFusion, rotated, {"magnetometer", "accelerometer", "gyroscope"});
}

TEST(TrimConvert, ArduPilotAppliesLikeCorrectField) {
  const json t = DiagonalTrim();
  std::string text;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kArduPilot, {}, &text, nullptr).ok());
  auto p = Params(text);
  const SensorTrim<double> mag = Sensor(t, "magnetometer"), acc = Sensor(t, "accelerometer"),
                           gyr = Sensor(t, "gyroscope");
  Mat3 mat;
  mat << p["COMPASS_DIA_X"], p["COMPASS_ODI_X"], p["COMPASS_ODI_Y"], p["COMPASS_ODI_X"],
      p["COMPASS_DIA_Y"], p["COMPASS_ODI_Z"], p["COMPASS_ODI_Y"], p["COMPASS_ODI_Z"],
      p["COMPASS_DIA_Z"];
  const Vec3 ofs(p["COMPASS_OFS_X"], p["COMPASS_OFS_Y"], p["COMPASS_OFS_Z"]);
  for (const Vec3& raw_ut : RawSamples()) {
    // AP_Compass_Backend::correct_field on milligauss: mag += ofs; mag *= scale; mag = mat * mag.
    Vec3 m = raw_ut * 10.0;
    m += ofs;
    m *= p["COMPASS_SCALE"];
    m = mat * m;
    ExpectNear(m / 10.0, mag.Apply(raw_ut), 1e-12, "compass");
    // AP_InertialSensor_Backend::_rotate_and_correct_accel: accel -= offset; accel *= scale.
    Vec3 a = raw_ut / 3.0;
    const Vec3 want = acc.Apply(a);
    a -= Vec3(p["INS_ACCOFFS_X"], p["INS_ACCOFFS_Y"], p["INS_ACCOFFS_Z"]);
    a = a.cwiseProduct(Vec3(p["INS_ACCSCAL_X"], p["INS_ACCSCAL_Y"], p["INS_ACCSCAL_Z"]));
    ExpectNear(a, want, 1e-12, "accel");
    const Vec3 g = raw_ut / 30.0;
    ExpectNear(g - Vec3(p["INS_GYROFFS_X"], p["INS_GYROFFS_Y"], p["INS_GYROFFS_Z"]), gyr.Apply(g),
               1e-12, "gyro");
  }
}

TEST(TrimConvert, Px4AppliesLikeSensorCalibration) {
  const json t = DiagonalTrim();
  std::string text;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kPx4, {}, &text, nullptr).ok());
  auto p = Params(text);
  const SensorTrim<double> mag = Sensor(t, "magnetometer"), acc = Sensor(t, "accelerometer");
  // Magnetometer::Correct: _scale * (data - _offset), gauss; set_offdiagonal fills (0,1),(0,2),(1,2).
  Mat3 s;
  s << p["CAL_MAG0_XSCALE"], p["CAL_MAG0_XODIAG"], p["CAL_MAG0_YODIAG"], p["CAL_MAG0_XODIAG"],
      p["CAL_MAG0_YSCALE"], p["CAL_MAG0_ZODIAG"], p["CAL_MAG0_YODIAG"], p["CAL_MAG0_ZODIAG"],
      p["CAL_MAG0_ZSCALE"];
  const Vec3 off(p["CAL_MAG0_XOFF"], p["CAL_MAG0_YOFF"], p["CAL_MAG0_ZOFF"]);
  for (const Vec3& raw_ut : RawSamples()) {
    ExpectNear(100.0 * (s * (raw_ut / 100.0 - off)), mag.Apply(raw_ut), 1e-12, "mag");
    // Accelerometer::Correct: (data - _offset).emult(_scale).
    const Vec3 a = raw_ut / 3.0;
    ExpectNear((a - Vec3(p["CAL_ACC0_XOFF"], p["CAL_ACC0_YOFF"], p["CAL_ACC0_ZOFF"]))
                   .cwiseProduct(Vec3(p["CAL_ACC0_XSCALE"], p["CAL_ACC0_YSCALE"], p["CAL_ACC0_ZSCALE"])),
               acc.Apply(a), 1e-12, "accel");
  }
  EXPECT_NE(text.find("1\t1\tCAL_GYRO0_XOFF\t0.0123\t9"), std::string::npos) << text;
}

TEST(TrimConvert, NxpAppliesLikeInvertMagCal) {
  const Mat3 rw = Eigen::AngleAxisd(0.1, Vec3::UnitZ()).toRotationMatrix() * SoftIron();
  const json t = TrimWith(rw, AccelTK(), GyroTK());
  std::string text;
  std::vector<std::string> notes;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kNxp, {}, &text, &notes).ok());
  Vec3 v;
  Mat3 w;
  std::istringstream in(text);
  std::string line;
  int i, j;
  double x;
  while (std::getline(in, line)) {
    if (std::sscanf(line.c_str(), "fV[%d] = %lf", &i, &x) == 2) v(i) = x;
    if (std::sscanf(line.c_str(), "finvW[%d][%d] = %lf", &i, &j, &x) == 3) w(i, j) = x;
  }
  const SensorTrim<double> mag = Sensor(t, "magnetometer");
  // fInvertMagCal: fBc = finvW * (fBs - fV).
  for (const Vec3& raw : RawSamples()) ExpectNear(w * (raw - v), mag.Apply(raw), 1e-12, "nxp");
  EXPECT_NE(text.find("fB = 48.5f;"), std::string::npos) << text;
  // The accelerometer and gyroscope have no place in NXP's magnetic calibration: said, not hidden.
  ASSERT_EQ(notes.size(), 2u);
  EXPECT_NE(notes[0].find("accelerometer"), std::string::npos);
}

TEST(TrimConvert, FusionAppliesLikeFusionCalibration) {
  const json t = TrimWith(SoftIron(), AccelTK(), GyroTK());
  std::string text;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kFusion, {}, &text, nullptr).ok());
  auto mat = [&](const std::string& n) {
    const auto v = CInit(text, n);
    EXPECT_EQ(v.size(), 9u) << n << text;
    Mat3 m;
    m << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];  // FusionMatrix is row-major
    return m;
  };
  auto vec = [&](const std::string& n) {
    const auto v = CInit(text, n);
    EXPECT_EQ(v.size(), 3u) << n;
    return Vec3(v[0], v[1], v[2]);
  };
  const SensorTrim<double> mag = Sensor(t, "magnetometer"), acc = Sensor(t, "accelerometer"),
                           gyr = Sensor(t, "gyroscope");
  const double deg = trimlab::kDegPerRad;
  for (const Vec3& raw : RawSamples()) {
    // FusionCalibrationInertial: misalignment * ((uncalibrated - offset) .* sensitivity).
    const Vec3 g = mat("gyroscopeMisalignment") *
                   (raw - vec("gyroscopeOffset")).cwiseProduct(vec("gyroscopeSensitivity"));
    ExpectNear(g, deg * gyr.Apply(raw), 1e-12, "gyro deg/s");
    const Vec3 a = mat("accelerometerMisalignment") *
                   (raw - vec("accelerometerOffset")).cwiseProduct(vec("accelerometerSensitivity"));
    ExpectNear(a, acc.Apply(raw) / 9.80665, 1e-12, "accel g");
    // FusionCalibrationMagnetic: softIronMatrix * (uncalibrated - hardIronOffset).
    ExpectNear(mat("softIronMatrix") * (raw - vec("hardIronOffset")), mag.Apply(raw), 1e-12, "mag");
  }
  // Fusion's misalignment has a unit diagonal here: the scales go to the sensitivity.
  EXPECT_NEAR(mat("accelerometerMisalignment")(1, 1), 1.0, 1e-15);
}

TEST(TrimConvert, MatlabAppliesLikeMagcalRows) {
  const Mat3 rw = Eigen::AngleAxisd(-0.3, Vec3::UnitX()).toRotationMatrix() * SoftIron();
  const json t = TrimWith(rw, AccelTK(), GyroTK());
  std::string text;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kMatlab, {}, &text, nullptr).ok());
  // Evaluate "A = [..; ..; ..];" and "b = [...]" by hand.
  std::string a_text = text.substr(text.find("A = [") + 5);
  a_text = a_text.substr(0, a_text.find(']'));
  for (auto& ch : a_text) ch = ch == ';' ? ' ' : ch;
  std::istringstream ain(a_text);
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> a;
  for (int k = 0; k < 9; ++k) ain >> a.data()[k];
  std::string b_text = text.substr(text.find("b = [") + 5);
  std::istringstream bin(b_text.substr(0, b_text.find(']')));
  Eigen::RowVector3d b;
  bin >> b(0) >> b(1) >> b(2);
  const SensorTrim<double> mag = Sensor(t, "magnetometer");
  for (const Vec3& raw : RawSamples()) {
    const Eigen::RowVector3d c = (raw.transpose() - b) * a;  // C = (D - b) * A
    ExpectNear(c.transpose(), mag.Apply(raw), 1e-12, "matlab");
  }
  EXPECT_NE(text.find("expmfs = 48.5;"), std::string::npos);
}

TEST(TrimConvert, RefusesWhatAConventionCannotHoldUnlessLossy) {
  const Mat3 rw = Eigen::AngleAxisd(0.05, Vec3::UnitZ()).toRotationMatrix() * SoftIron();
  const json t = TrimWith(rw, AccelTK(), GyroTK());
  std::string text;
  std::vector<std::string> notes;
  Status s = ConvertTrimTo(t, "T", Convention::kArduPilot, {{"mag"}}, &text, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("rotation of 2.86 deg"), std::string::npos) << s.message();
  ConvertToOptions lossy;
  lossy.lossy = true;
  lossy.sensors = {"magnetometer"};
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kArduPilot, lossy, &text, &notes).ok());
  json back;
  ASSERT_TRUE(ConvertTrimFrom(Convention::kArduPilot, text, {}, &back, nullptr).ok());
  // Lossy keeps the soft-iron factor W of R * W.
  EXPECT_LE((Sensor(back, "magnetometer").matrix - SoftIron()).cwiseAbs().maxCoeff(), 1e-12);

  s = ConvertTrimTo(t, "T", Convention::kPx4, {{"accel"}}, &text, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("misalignment"), std::string::npos) << s.message();
  s = ConvertTrimTo(t, "T", Convention::kPx4, {{"gyro"}}, &text, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("offset only"), std::string::npos) << s.message();
  notes.clear();
  lossy.sensors = {"gyro", "accel"};
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kPx4, lossy, &text, &notes).ok());
  EXPECT_EQ(notes.size(), 3u);  // accel misalignment, gyro scale, CAL_*_ID reminder

  // Sensors a convention has no place for: an error when asked for, a note otherwise.
  s = ConvertTrimTo(t, "T", Convention::kMatlab, {{"accel"}}, &text, &notes);
  EXPECT_FALSE(s.ok());
  EXPECT_FALSE(ConvertTrimTo(t, "T", Convention::kMatlab, {{"barometer"}}, &text, &notes).ok());
}

TEST(TrimConvert, TemperatureTermsNeedATemperature) {
  json t = DiagonalTrim();
  t["gyroscope"]["temperature"] = {{"order", 1}, {"ref_c", 25.0}, {"coeffs", {0.001, 0.002, 0.003}}};
  std::string text;
  std::vector<std::string> notes;
  Status s = ConvertTrimTo(t, "T", Convention::kArduPilot, {}, &text, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--at-temp"), std::string::npos);
  ConvertToOptions at;
  at.at_temp_c = 35.0;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kArduPilot, at, &text, &notes).ok());
  auto p = Params(text);
  EXPECT_NEAR(p["INS_GYROFFS_X"], 0.0123 + 0.01, 1e-15);
  EXPECT_NEAR(p["INS_GYROFFS_Z"], 0.0031 + 0.03, 1e-15);
}

TEST(TrimConvert, UnitsMatter) {
  json t = DiagonalTrim();
  t["magnetometer"]["calibrated_unit"] = "gauss";
  std::string text;
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kPx4, {{"mag"}}, &text, nullptr).ok());
  EXPECT_NEAR(Params(text)["CAL_MAG0_XOFF"], 12.5, 1e-12);  // already gauss
  ASSERT_TRUE(ConvertTrimTo(t, "T", Convention::kArduPilot, {{"mag"}}, &text, nullptr).ok());
  EXPECT_NEAR(Params(text)["COMPASS_OFS_X"], -12500.0, 1e-9);  // gauss -> mGauss, negated
  t["magnetometer"]["calibrated_unit"] = "counts";
  const Status s = ConvertTrimTo(t, "T", Convention::kNxp, {}, &text, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("'counts'"), std::string::npos);
  EXPECT_TRUE(ConvertTrimTo(t, "T", Convention::kMatlab, {}, &text, nullptr).ok());
  // Raw readings in gauss calibrated to uT (a --field-strength fit): the matrix carries the
  // unit change, which the converter takes out again.
  json mixed = DiagonalTrim();
  mixed["magnetometer"]["raw_unit"] = "gauss";
  mixed["magnetometer"]["calibrated_unit"] = "uT";
  mixed["magnetometer"]["matrix"] = MatJson(100.0 * SoftIron());
  mixed["magnetometer"]["offset"] = {0.125, -0.3, 0.04};
  ASSERT_TRUE(ConvertTrimTo(mixed, "T", Convention::kArduPilot, {{"mag"}}, &text, nullptr).ok());
  auto ap = Params(text);
  EXPECT_NEAR(ap["COMPASS_DIA_X"], SoftIron()(0, 0), 1e-12);
  EXPECT_NEAR(ap["COMPASS_OFS_Y"], 300.0, 1e-9);
  ASSERT_TRUE(ConvertTrimTo(mixed, "T", Convention::kNxp, {}, &text, nullptr).ok());
  EXPECT_NE(text.find("fV[0] = 12.5f;"), std::string::npos) << text;
  mixed["magnetometer"]["raw_unit"] = "counts";
  EXPECT_FALSE(ConvertTrimTo(mixed, "T", Convention::kPx4, {{"mag"}}, &text, nullptr).ok());
  // An accelerometer trim of raw counts cannot become ArduPilot's INS_ACCSCAL: by its recorded
  // raw unit, or (unrecorded) by the scale range.
  json raw_counts = DiagonalTrim();
  raw_counts["accelerometer"]["raw_unit"] = "counts";
  const Status q = ConvertTrimTo(raw_counts, "T", Convention::kPx4, {{"accel"}}, &text, nullptr);
  ASSERT_FALSE(q.ok());
  EXPECT_NE(q.message().find("raw readings in 'counts'"), std::string::npos) << q.message();
  EXPECT_TRUE(ConvertTrimTo(raw_counts, "T", Convention::kFusion, {{"accel"}}, &text, nullptr).ok());
  json counts = DiagonalTrim();
  counts["accelerometer"]["matrix"] = {0.0006, 0, 0, 0, 0.0006, 0, 0, 0, 0.0006};
  const Status r = ConvertTrimTo(counts, "T", Convention::kArduPilot, {{"accel"}}, &text, nullptr);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.message().find("INS_ACCSCAL_X = 0.0006 is outside ArduPilot's range 0.8..1.2"),
            std::string::npos)
      << r.message();
}

TEST(TrimConvert, ReadsTheUsualFileVariants) {
  ConvertFromOptions o;
  o.input_name = "in.param";
  json t;
  // MAVProxy "NAME VALUE" with comments and unrelated parameters.
  ASSERT_TRUE(ConvertTrimFrom(Convention::kArduPilot,
                              "# saved\nCOMPASS_OFS_X 100\nCOMPASS_OFS_Y -50\nCOMPASS_OFS_Z 25\n"
                              "ARMING_CHECK 1\nCOMPASS_DIA_X 0\nCOMPASS_DIA_Y 0\nCOMPASS_DIA_Z 0\n",
                              o, &t, nullptr)
                  .ok());
  SensorTrim<double> m = Sensor(t, "magnetometer");
  EXPECT_EQ(m.matrix, Mat3::Identity());  // all-zero DIA means no soft-iron correction
  EXPECT_EQ(m.offset, Vec3(-10.0, 5.0, -2.5));
  EXPECT_EQ(t["device_id"], kUnidentifiedDevice);
  EXPECT_EQ(t["magnetometer"]["provenance"]["capture"], "in.param");
  // PX4 "param set" lines.
  ASSERT_TRUE(ConvertTrimFrom(Convention::kPx4,
                              "param set CAL_GYRO0_XOFF 0.01\nparam set CAL_GYRO0_YOFF 0.02\n"
                              "param set CAL_GYRO0_ZOFF 0.03\n",
                              o, &t, nullptr)
                  .ok());
  EXPECT_EQ(Sensor(t, "gyroscope").offset, Vec3(0.01, 0.02, 0.03));
  // NXP assignments with a struct prefix.
  std::string nxp = "thisMagCal.fV[0] = 1.5f; thisMagCal.fV[1] = 2; thisMagCal.fV[2] = 3;\n";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      nxp += "pthisMagCal->finvW[" + std::to_string(r) + "][" + std::to_string(c) + "] = " +
             (r == c ? "1.0F" : "0") + ";\n";
  nxp += "thisMagCal.fFitErrorpc = 3.5;\n";
  std::vector<std::string> notes;
  ASSERT_TRUE(ConvertTrimFrom(Convention::kNxp, nxp, o, &t, &notes).ok());
  EXPECT_EQ(Sensor(t, "magnetometer").offset, Vec3(1.5, 2, 3));
  ASSERT_FALSE(notes.empty());
  EXPECT_NE(notes.back().find("fFitErrorpc"), std::string::npos);
  // MATLAB with a column b, commas and comments.
  ASSERT_TRUE(ConvertTrimFrom(Convention::kMatlab,
                              "% from magcal\nA = [1.1, 0, 0\n 0, 0.9, 0\n 0, 0, 1];\n"
                              "b = [1; 2; 3]; % offsets\nexpmfs = 47\n",
                              o, &t, nullptr)
                  .ok());
  EXPECT_EQ(Sensor(t, "magnetometer").offset, Vec3(1, 2, 3));
  EXPECT_EQ(t["magnetometer"]["field_strength"], 47.0);
}

TEST(TrimConvert, MalformedInputsNameTheLine) {
  ConvertFromOptions o;
  o.input_name = "in.param";
  json t;
  Status s = ConvertTrimFrom(Convention::kArduPilot, "COMPASS_OFS_X,1\nCOMPASS_OFS_X,2\n", o, &t, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("in.param:2: COMPASS_OFS_X appears twice (first on line 1)"),
            std::string::npos)
      << s.message();
  s = ConvertTrimFrom(Convention::kArduPilot, "COMPASS_OFS_X,abc\n", o, &t, nullptr);
  EXPECT_NE(s.message().find("in.param:1: value 'abc'"), std::string::npos) << s.message();
  s = ConvertTrimFrom(Convention::kArduPilot, "COMPASS_OFS_X,1\nCOMPASS_OFS_Y,1\n", o, &t, nullptr);
  EXPECT_NE(s.message().find("only 2 of COMPASS_OFS_X"), std::string::npos) << s.message();
  s = ConvertTrimFrom(Convention::kArduPilot, "ARMING_CHECK,1\n", o, &t, nullptr);
  EXPECT_NE(s.message().find("holds no calibration"), std::string::npos) << s.message();
  s = ConvertTrimFrom(Convention::kPx4,
                      "CAL_MAG0_XOFF 0\nCAL_MAG0_YOFF 0\nCAL_MAG0_ZOFF 0\nCAL_MAG0_ROT 2\n", o, &t,
                      nullptr);
  EXPECT_NE(s.message().find("in.param:4: CAL_MAG0_ROT = 2"), std::string::npos) << s.message();
  s = ConvertTrimFrom(Convention::kMatlab, "A = [1 0; 0 1];\nb = [0 0 0];\n", o, &t, nullptr);
  EXPECT_NE(s.message().find("3-by-3"), std::string::npos) << s.message();
  s = ConvertTrimFrom(Convention::kFusion, "const FusionMatrix softIronMatrix = {1, 0, 0};\n"
                                           "const FusionVector hardIronOffset = {0, 0, 0};\n",
                      o, &t, nullptr);
  EXPECT_NE(s.message().find("in.param:1: softIronMatrix needs 9 numbers, has 3"), std::string::npos)
      << s.message();
  s = ConvertTrimFrom(Convention::kNxp, "fV[0] = 1;\n", o, &t, nullptr);
  EXPECT_NE(s.message().find("needs all of fV"), std::string::npos) << s.message();
  // Imported values still pass the loader: a mirrored soft-iron matrix is refused.
  s = ConvertTrimFrom(Convention::kMatlab, "A = [-1 0 0; 0 -1 0; 0 0 1];\nb = [0 0 0];\n", o, &t,
                      nullptr);
  EXPECT_NE(s.message().find("not positive definite"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace trimlab::calib
