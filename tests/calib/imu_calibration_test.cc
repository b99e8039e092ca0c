// Accelerometer / gyroscope calibration: simulated round trips (SI and counts) recover every
// parameter within tolerances derived from the noise; temperature polynomials; the six-position
// fixture recovers a known fixture rotation; captures that cannot be calibrated (too few poses,
// no rest period, no rotation about one axis, clipped samples) are refused with a clear message.
#include "trimlab/calib/imu_calibration.h"

#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;
constexpr double kDeg = kPi / 180.0;
constexpr double kG = 9.80665;
// Per-sample noise of the imu-* scenarios (docs/simulator.md): accelerometer and gyroscope.
constexpr double kAccelNoise = 0.01;   // m/s^2
constexpr double kGyroNoise = 0.003;   // rad/s
// Estimates must fall within this many of their own 1-sigma values (the sigmas themselves are
// checked against noise-derived bounds, so a test cannot pass by inflating them).
constexpr double kSigmas = 4.5;

Capture Simulate(const std::string& scenario, uint64_t seed, sim::SimConfig* config_out,
                 const std::function<void(sim::SimConfig*)>& adjust = {}) {
  sim::SimConfig config;
  EXPECT_TRUE(sim::ScenarioConfig(scenario, seed, &config).ok());
  if (adjust) adjust(&config);
  Capture capture;
  sim::SimTruth truth;
  const Status s = sim::Simulate(config, &capture, &truth);
  EXPECT_TRUE(s.ok()) << s.message();
  capture.source = scenario + " seed " + std::to_string(seed);
  if (config_out != nullptr) *config_out = config;
  return capture;
}

// The true parameters in the estimate's layout: matrix = T * diag(scale) (T unit diagonal).
struct Truth {
  SensorTrim<double> trim;
  Eigen::Vector3d scale;
  Eigen::Matrix3d t;
};

Truth TruthOf(const sim::SensorErrorConfig& sensor) {
  Truth out;
  out.trim = sim::CaptureTrim(sensor);
  out.scale = out.trim.matrix.diagonal();
  out.t = out.trim.matrix * out.scale.cwiseInverse().asDiagonal();
  return out;
}

// The true value of a named parameter.
double TrueValue(const Truth& truth, const std::string& name) {
  const std::string axes = "xyz";
  if (name.rfind("offset_", 0) == 0 && name.size() == 8) {
    return truth.trim.offset[static_cast<int>(axes.find(name[7]))];
  }
  if (name.rfind("offset_", 0) == 0) {  // offset_x_c1
    const int axis = static_cast<int>(axes.find(name[7]));
    const int order = name.back() - '0';
    return truth.trim.temp_order >= order ? truth.trim.temp_coeffs(axis, order - 1) : 0.0;
  }
  if (name.rfind("scale_", 0) == 0) return truth.scale[static_cast<int>(axes.find(name[6]))];
  if (name.rfind("misalignment_", 0) == 0) {
    return truth.t(static_cast<int>(axes.find(name[13])), static_cast<int>(axes.find(name[14])));
  }
  ADD_FAILURE() << "unknown parameter " << name;
  return 0.0;
}

// Every named parameter within kSigmas of the truth; sigma below `bound(name)`.
void ExpectRecovered(const char* sensor, const std::vector<ImuParameter>& params,
                     const Truth& truth, const std::function<double(const std::string&)>& bound) {
  ASSERT_FALSE(params.empty()) << sensor;
  for (const auto& p : params) {
    const double t = TrueValue(truth, p.name);
    EXPECT_GT(p.sigma, 0.0) << sensor << " " << p.name;
    EXPECT_LE(p.sigma, bound(p.name)) << sensor << " " << p.name << " sigma too large";
    EXPECT_NEAR(p.value, t, kSigmas * p.sigma)
        << sensor << " " << p.name << " (error " << (p.value - t) / p.sigma << " sigma)";
  }
}

// A shorter imu-* capture (14 poses, 30 s rest) for tests whose point is not the accuracy of the
// full 36-pose capture (the suite also runs under ASan).
void Short(sim::SimConfig* c) {
  c->motion.num_poses = 14;
  c->motion.initial_rest_s = 30.0;
}

// Noise-derived bounds for the sigmas of an imu-* capture of `poses` poses (36 by default). One pose of n ~ 300 samples
// measures |a| to s_n = kAccelNoise / sqrt(n); the 9 accelerometer parameters share 36 such
// equations, so a scale is known to about (s_n / g) * sqrt(9 / 36) * (a geometry factor ~2) and a
// misalignment likewise in rad; an offset to s_n * sqrt(9 / 36) * 2. The gyroscope integrates
// kGyroNoise over ~2 s per motion: a direction error of kGyroNoise * dt * sqrt(200) per motion,
// about 35 motions, relative to rotations of ~1.8 rad for scales. The bias comes mostly from the
// ~190 s of static data. Bounds are 3x those estimates, in raw units per `lsb`.
std::function<double(const std::string&)> AccelBound(double lsb, int poses = 36) {
  const double sn = kAccelNoise / std::sqrt(300.0);
  const double rel = sn / kG * std::sqrt(9.0 / poses) * 2.0;
  return [=](const std::string& name) {
    if (name.rfind("offset_", 0) == 0) return 3.0 * sn * std::sqrt(9.0 / poses) * 2.0 / lsb;
    if (name.rfind("scale_", 0) == 0) return 3.0 * rel * lsb;
    return 3.0 * rel;  // misalignment
  };
}
std::function<double(const std::string&)> GyroBound(double lsb, int poses = 36) {
  const double per_motion = kGyroNoise * 0.01 * std::sqrt(200.0);
  const double rel = per_motion / 1.8 / std::sqrt((poses - 1) / 4.0) * 2.0;
  const double bias = kGyroNoise / std::sqrt((50.0 + 4.0 * poses) * 100.0);
  return [=](const std::string& name) {
    if (name.rfind("offset_", 0) == 0) return 3.0 * bias / lsb;
    if (name.rfind("scale_", 0) == 0) return 3.0 * rel * lsb;
    return 3.0 * rel;
  };
}

TEST(ImuCalibration, SiRoundTripRecoversEveryParameter) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses", 3, &config);
  ImuCalibrationOptions options;
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_FALSE(r.accel_counts);
  EXPECT_FALSE(r.gyro_counts);
  EXPECT_EQ(r.intervals.size(), 37u);  // the rest and 36 poses
  EXPECT_EQ(r.distinct_poses, 37);
  // The fits are consistent with the noise: chi-square per degree of freedom near 1.
  EXPECT_GT(r.accel_cost_per_dof, 0.4);
  EXPECT_LT(r.accel_cost_per_dof, 2.0);
  EXPECT_GT(r.gyro_cost_per_dof, 0.6);
  EXPECT_LT(r.gyro_cost_per_dof, 1.6);
  ExpectRecovered("accelerometer", r.accel_params, TruthOf(config.accel), AccelBound(1.0));
  ExpectRecovered("gyroscope", r.gyro_params, TruthOf(config.gyro), GyroBound(1.0));
  EXPECT_TRUE(r.passed());
  EXPECT_LT(r.accel_rms_after, r.accel_rms_before);
  EXPECT_LT(r.gyro_rms_after_deg, r.gyro_rms_before_deg);
}

TEST(ImuCalibration, CountsRoundTripRecoversEveryParameter) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses-counts", 3, &config);
  ImuCalibrationOptions options;
  options.accel_nominal_scale = kG / 4096.0;
  options.gyro_nominal_scale = kDeg / 65.5;
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(r.accel_counts);
  EXPECT_TRUE(r.gyro_counts);
  ExpectRecovered("accelerometer", r.accel_params, TruthOf(config.accel),
                  AccelBound(config.accel.lsb));
  ExpectRecovered("gyroscope", r.gyro_params, TruthOf(config.gyro), GyroBound(config.gyro.lsb));
  // Offsets near 32768 counts came out of the data alone.
  EXPECT_NEAR(r.accel.offset.x(), 32768.0, 200.0);
  EXPECT_TRUE(r.passed());
}

TEST(ImuCalibration, QuietIntegerSensorIsNotMistakenForMotion) {
  // Noise far below one count: most windows of the rest have zero variance, a few one count's
  // worth. The rounding noise (lsb^2 / 12) is the floor of every variance.
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses-counts", 3, &config, [](sim::SimConfig* c) {
    Short(c);
    c->accel.noise_density *= 0.05;
    c->gyro.noise_density *= 0.05;
  });
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.intervals.size(), 15u);
  // Quantisation limits the accuracy now: scales to a few lsb / g.
  const Truth ta = TruthOf(config.accel);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(r.accel_scale[k] / ta.scale[k], 1.0, 3e-4);
}

TEST(ImuCalibration, RobustLossOnCleanDataKeepsTheEstimate) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses", 3, &config, Short);
  ImuCalibrationOptions options;
  options.loss = RobustLoss::Cauchy();
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ExpectRecovered("accelerometer", r.accel_params, TruthOf(config.accel), AccelBound(1.0, 14));
  ExpectRecovered("gyroscope", r.gyro_params, TruthOf(config.gyro), GyroBound(1.0, 14));
}

TEST(ImuCalibration, TrimSectionsRoundTripAndFloatRuntimeMatches) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses-counts", 5, &config, Short);
  ImuCalibrationOptions options;
  ImuCalibrationResult r;
  ASSERT_TRUE(CalibrateImu(capture, options, &r).ok());
  SensorTrim<double> accel, gyro;
  ASSERT_TRUE(SensorTrimFromJson(AccelerometerSection(r, options), "accel", &accel).ok());
  ASSERT_TRUE(SensorTrimFromJson(GyroscopeSection(r, options), "gyro", &gyro).ok());
  EXPECT_TRUE(accel.matrix.isApprox(r.accel.matrix, 1e-15));
  EXPECT_TRUE(gyro.offset.isApprox(r.gyro.offset, 1e-15));
  // The firmware applies the same trim in float: equal to the double workbench to float precision.
  const Triad a = capture.GetTriad('a');
  const SensorTrim<float> accel_f = accel.cast<float>();
  double worst = 0.0;
  for (size_t i = 0; i < capture.num_samples(); i += 97) {
    const Eigen::Vector3d d = accel.Apply(a[i]);
    const Eigen::Vector3f f = accel_f.Apply(a[i].cast<float>());
    worst = std::max(worst, (f.cast<double>() - d).norm() / kG);
  }
  EXPECT_LT(worst, 1e-5);
}

TEST(ImuCalibration, TemperaturePolynomialsRecovered) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-temp-sweep", 7, &config);
  ImuCalibrationOptions options;
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(r.temperature_used);
  EXPECT_NEAR(r.temp_span_c, 40.0, 0.5);
  // The truth is quadratic in both sensors, with quadratic terms far above the noise.
  EXPECT_EQ(r.accel_temp_order, 2);
  EXPECT_EQ(r.gyro_temp_order, 2);
  const Truth ta = TruthOf(config.accel), tg = TruthOf(config.gyro);
  ExpectRecovered("accelerometer", r.accel_params, ta, [](const std::string& name) {
    return name.find("_c") != std::string::npos ? 1e-3 : AccelBound(1.0)(name);
  });
  ExpectRecovered("gyroscope", r.gyro_params, tg, [](const std::string& name) {
    return name.find("_c") != std::string::npos ? 1e-4 : GyroBound(1.0)(name);
  });
  // The runtime trim reproduces the true offsets across the sweep, within the 1-sigma bound that
  // follows from the parameters' sigmas (correlations ignored, so an upper bound).
  auto sigma_at = [](const std::vector<ImuParameter>& params, int axis, double d) {
    const std::string a(1, "xyz"[axis]);
    double s = 0.0;
    for (const auto& p : params) {
      if (p.name == "offset_" + a) s += p.sigma;
      if (p.name == "offset_" + a + "_c1") s += std::fabs(d) * p.sigma;
      if (p.name == "offset_" + a + "_c2") s += d * d * p.sigma;
    }
    return s;
  };
  for (double temp : {5.0, 15.0, 25.0, 35.0, 45.0}) {
    const double d = temp - r.temp_ref_c;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(r.accel.OffsetAt(temp)[k], ta.trim.OffsetAt(temp)[k],
                  kSigmas * sigma_at(r.accel_params, k, d))
          << temp;
      EXPECT_NEAR(r.gyro.OffsetAt(temp)[k], tg.trim.OffsetAt(temp)[k],
                  kSigmas * sigma_at(r.gyro_params, k, d))
          << temp;
    }
  }
}

TEST(ImuCalibration, TooFewPosesSaysFoundAndNeeded) {
  const Capture capture =
      Simulate("imu-poses", 3, nullptr, [](sim::SimConfig* c) { c->motion.num_poses = 5; });
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
  ASSERT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("found 6 at 2x"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("at least 9 distinct poses"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("record"), std::string::npos) << s.message();
}

TEST(ImuCalibration, NoRestPeriodIsRefused) {
  const Capture capture =
      Simulate("imu-poses", 3, nullptr, [](sim::SimConfig* c) { c->motion.initial_rest_s = 2.0; });
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
  ASSERT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("must be a rest period"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("--rest-s"), std::string::npos) << s.message();
}

TEST(ImuCalibration, ClippedGyroscopeIsRefused) {
  const Capture capture = Simulate("imu-poses-counts", 3, nullptr, [](sim::SimConfig* c) {
    Short(c);
    c->gyro.saturation = 1.0;  // rad/s: the turns reach ~3 rad/s
  });
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
  ASSERT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("gyroscope axis g"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("clipped"), std::string::npos) << s.message();
}

TEST(ImuCalibration, ClippedAccelerometerPoseIsRefused) {
  // A range below 1 g: every pose near an axis clips, in SI values and in counts.
  for (const char* scenario : {"imu-poses", "imu-poses-counts"}) {
    const Capture capture = Simulate(scenario, 3, nullptr, [](sim::SimConfig* c) {
      Short(c);
      c->accel.saturation = 0.8 * kG;
    });
    ImuCalibrationResult r;
    const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
    ASSERT_EQ(s.code(), StatusCode::kInvalidInput) << scenario;
    EXPECT_NE(s.message().find("accelerometer axis a"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("above 1 g"), std::string::npos) << s.message();
  }
}

// ---- captures from given poses (for motions the scenarios do not make)

struct PoseCapture {
  std::vector<Eigen::Quaterniond> q_earth_sensor;  // pose 0 is held for the rest period
  double rest_s = 30.0, dwell_s = 3.0, turn_s = 2.0, rate = 100.0;
  Eigen::Matrix3d accel_matrix = Eigen::Matrix3d::Identity();  // true trim, SI
  Eigen::Vector3d accel_offset = Eigen::Vector3d::Zero();
  Eigen::Matrix3d gyro_matrix = Eigen::Matrix3d::Identity();
  Eigen::Vector3d gyro_offset = Eigen::Vector3d::Zero();
  uint64_t seed = 1;
};

double MinJerk(double s) { return s * s * s * (10 - 15 * s + 6 * s * s); }
double MinJerkRate(double s) { return 30 * s * s * (1 - s) * (1 - s); }

// Rest, then for each next pose a minimum-jerk turn about the fixed body axis between the two
// orientations and a dwell; raw = matrix^-1 * true + offset + noise (imu-* noise levels).
Capture MakePoseCapture(const PoseCapture& spec) {
  std::mt19937_64 rng(spec.seed);
  std::normal_distribution<double> n01;
  auto noise = [&](double sigma) -> Eigen::Vector3d {
    return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * sigma;
  };
  std::vector<double> t, ax, ay, az, gx, gy, gz;
  const Eigen::Matrix3d a_inv = spec.accel_matrix.inverse(), g_inv = spec.gyro_matrix.inverse();
  double now = 0.0;
  auto emit = [&](const Eigen::Quaterniond& q, const Eigen::Vector3d& w) {
    const Eigen::Vector3d f = q.toRotationMatrix().transpose() * Eigen::Vector3d(0, 0, kG);
    const Eigen::Vector3d ra = a_inv * f + spec.accel_offset + noise(kAccelNoise);
    const Eigen::Vector3d rg = g_inv * w + spec.gyro_offset + noise(kGyroNoise);
    t.push_back(now);
    ax.push_back(ra.x());
    ay.push_back(ra.y());
    az.push_back(ra.z());
    gx.push_back(rg.x());
    gy.push_back(rg.y());
    gz.push_back(rg.z());
    now += 1.0 / spec.rate;
  };
  auto hold = [&](const Eigen::Quaterniond& q, double seconds) {
    const int n = static_cast<int>(std::lround(seconds * spec.rate));
    for (int i = 0; i < n; ++i) emit(q, Eigen::Vector3d::Zero());
  };
  hold(spec.q_earth_sensor[0], spec.rest_s);
  for (size_t k = 1; k < spec.q_earth_sensor.size(); ++k) {
    const Eigen::Quaterniond q0 = spec.q_earth_sensor[k - 1];
    const Eigen::AngleAxisd rel(q0.conjugate() * spec.q_earth_sensor[k]);
    const int n = static_cast<int>(std::lround(spec.turn_s * spec.rate));
    for (int i = 0; i < n; ++i) {
      const double s = static_cast<double>(i) / n;
      const Eigen::Quaterniond q =
          q0 * Eigen::Quaterniond(Eigen::AngleAxisd(rel.angle() * MinJerk(s), rel.axis()));
      emit(q, rel.axis() * rel.angle() * MinJerkRate(s) / spec.turn_s);
    }
    hold(spec.q_earth_sensor[k], spec.dwell_s);
  }
  Capture c;
  c.SetColumn("t", t);
  c.SetColumn("ax", ax);
  c.SetColumn("ay", ay);
  c.SetColumn("az", az);
  c.SetColumn("gx", gx);
  c.SetColumn("gy", gy);
  c.SetColumn("gz", gz);
  c.source = "pose capture";
  return c;
}

Eigen::Matrix3d UpperTrim(double kx, double ky, double kz, double t01, double t02, double t12) {
  Eigen::Matrix3d t = Eigen::Matrix3d::Identity();
  t(0, 1) = t01;
  t(0, 2) = t02;
  t(1, 2) = t12;
  return t * Eigen::Vector3d(kx, ky, kz).asDiagonal();
}

TEST(ImuCalibration, NoRotationAboutOneAxisIsRefused) {
  // Turns about the body x and y axes only: gravity still visits the whole sphere, but nothing
  // turns the sensor about its z axis, so the gyroscope's z scale is unobservable.
  PoseCapture spec;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> angle(60.0 * kDeg, 150.0 * kDeg);
  std::uniform_int_distribution<int> sign(0, 1);
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  spec.q_earth_sensor.push_back(q);
  for (int k = 0; k < 30; ++k) {
    const Eigen::Vector3d axis = k % 2 == 0 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    q = q * Eigen::Quaterniond(Eigen::AngleAxisd((sign(rng) ? 1 : -1) * angle(rng), axis));
    spec.q_earth_sensor.push_back(q);
  }
  const Capture capture = MakePoseCapture(spec);
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, ImuCalibrationOptions(), &r);
  ASSERT_EQ(s.code(), StatusCode::kInvalidInput) << s.message();
  EXPECT_NE(s.message().find("about its z axis"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("--nogyro"), std::string::npos) << s.message();
  // The accelerometer alone is fine.
  ImuCalibrationOptions accel_only;
  accel_only.fit_gyro = false;
  const Status a = CalibrateImu(capture, accel_only, &r);
  EXPECT_TRUE(a.ok()) << a.message();
  EXPECT_FALSE(r.gyro_fitted);
}

// The six fixture orientations: fixture axis +z, +x, +y, -z, -x, -y up, in that order (each
// turn is about one fixture axis, together all three).
std::vector<Eigen::Quaterniond> SixPositions() {
  using Eigen::AngleAxisd;
  using Eigen::Vector3d;
  return {Eigen::Quaterniond::Identity(),
          Eigen::Quaterniond(AngleAxisd(-kPi / 2, Vector3d::UnitY())),
          Eigen::Quaterniond(AngleAxisd(kPi / 2, Vector3d::UnitX())),
          Eigen::Quaterniond(AngleAxisd(kPi, Vector3d::UnitX())),
          Eigen::Quaterniond(AngleAxisd(kPi / 2, Vector3d::UnitY())),
          Eigen::Quaterniond(AngleAxisd(-kPi / 2, Vector3d::UnitX()))};
}

TEST(ImuCalibration, SixPositionFixtureRecoversTheFixtureRotation) {
  // The sensor sits in the fixture turned by 1.5 deg about a skew axis; the accelerometer has
  // scale errors and misalignments. Three equations per pose recover the full matrix including
  // that rotation, which the norm-only fit cannot see.
  const Eigen::Matrix3d r_fb =
      Eigen::AngleAxisd(1.5 * kDeg, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  PoseCapture spec;
  for (const auto& q_ef : SixPositions()) {
    spec.q_earth_sensor.push_back(q_ef * Eigen::Quaterniond(r_fb));
  }
  spec.accel_matrix = UpperTrim(1.02, 0.985, 1.01, 1.5e-3, -1e-3, 2e-3);
  spec.accel_offset = Eigen::Vector3d(0.15, -0.1, 0.2);
  const Capture capture = MakePoseCapture(spec);
  ImuCalibrationOptions options;
  options.fixture = ImuFixture::kSixPosition;
  options.fit_gyro = false;  // five turns do not pin the 9 gyroscope terms down
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(r.intervals.size(), 6u);
  ASSERT_EQ(r.fixture_params.size(), 3u);
  // Noise-derived scale: one pose of ~280 samples gives a direction to
  // kAccelNoise / (g sqrt(280)) ~ 6e-5 rad; six poses, 12 parameters.
  const double sigma_dir = kAccelNoise / (kG * std::sqrt(280.0));
  const Eigen::Vector3d err = Eigen::AngleAxisd(r.r_fixture_body.transpose() * r_fb).angle() *
                              Eigen::AngleAxisd(r.r_fixture_body.transpose() * r_fb).axis();
  for (int k = 0; k < 3; ++k) {
    const double sigma = r.fixture_params[k].sigma;
    EXPECT_GT(sigma, 0.2 * sigma_dir);
    EXPECT_LT(sigma, 4.0 * sigma_dir);
    EXPECT_LT(std::fabs(err[k]), kSigmas * sigma) << k;
  }
  // The full matrix, rotation included, and the offset.
  const Eigen::Matrix3d m_true = r_fb * spec.accel_matrix;
  EXPECT_LT((r.accel.matrix - m_true).cwiseAbs().maxCoeff(), 10 * sigma_dir);
  EXPECT_LT((r.accel.offset - spec.accel_offset).cwiseAbs().maxCoeff(), 10 * sigma_dir * kG);
  for (const auto& p : r.poses) EXPECT_LT(p.fixture_error_deg, 0.05);
}

TEST(ImuCalibration, PoseFileFixtureWithGyroscope) {
  // Twelve fixture poses (the six twice, the second round turned 90 deg about the vertical) given
  // as a pose list: the accelerometer against known directions, the gyroscope from 11 turns.
  const Eigen::Matrix3d r_fb =
      Eigen::AngleAxisd(-0.8 * kDeg, Eigen::Vector3d(0.3, 0.4, 1).normalized()).toRotationMatrix();
  PoseCapture spec;
  ImuCalibrationOptions options;
  options.fixture = ImuFixture::kPoseFile;
  const Eigen::Quaterniond turn(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()));
  for (int round = 0; round < 2; ++round) {
    for (const auto& q : SixPositions()) {
      const Eigen::Quaterniond q_ef = round == 0 ? q : turn * q;
      spec.q_earth_sensor.push_back(q_ef * Eigen::Quaterniond(r_fb));
      options.fixture_directions.push_back(q_ef.toRotationMatrix().transpose() *
                                           Eigen::Vector3d::UnitZ());
    }
  }
  spec.accel_matrix = UpperTrim(0.99, 1.015, 1.005, -1e-3, 2e-3, 5e-4);
  spec.gyro_matrix = Eigen::Matrix3d::Identity() * 1.01;
  spec.gyro_matrix(0, 1) = 2e-3;
  spec.gyro_offset = Eigen::Vector3d(0.01, -0.02, 0.005);
  const Capture capture = MakePoseCapture(spec);
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(r.gyro_fitted);
  const double sigma_dir = kAccelNoise / (kG * std::sqrt(280.0));
  EXPECT_LT(Eigen::AngleAxisd(r.r_fixture_body.transpose() * r_fb).angle(), 10 * sigma_dir);
  // Both trims come out in the fixture frame: the gyroscope matrix is R_fixture_body * Tg * Kg.
  const Eigen::Matrix3d g_true = r_fb * spec.gyro_matrix;
  EXPECT_LT((r.gyro.matrix - g_true).cwiseAbs().maxCoeff(), 2e-3);
  EXPECT_LT((r.gyro.offset - spec.gyro_offset).cwiseAbs().maxCoeff(), 2e-4);
  // With the poses' intervals (POSES.csv start,end) each detected interval must overlap its pose;
  // the intervals found are those times, so the same result comes back.
  ImuCalibrationOptions timed = options;
  for (const StaticInterval& iv : r.intervals) timed.fixture_intervals.emplace_back(iv.t_begin, iv.t_end);
  for (std::size_t k = 0; k < timed.fixture_directions.size(); ++k) timed.fixture_lines.push_back(int(k) + 2);
  timed.fixture_name = "POSES.csv";
  ImuCalibrationResult rt;
  ASSERT_TRUE(CalibrateImu(capture, timed, &rt).ok());
  EXPECT_TRUE(rt.gyro.matrix.isApprox(r.gyro.matrix, 1e-12));
  // Rows out of order: pose 3's interval is pose 4's; the error names its line.
  std::swap(timed.fixture_intervals[2], timed.fixture_intervals[3]);
  const Status swapped = CalibrateImu(capture, timed, &rt);
  ASSERT_EQ(swapped.code(), StatusCode::kInvalidInput);
  EXPECT_NE(swapped.message().find("POSES.csv:4: pose 3"), std::string::npos) << swapped.message();
  // A pose list of the wrong length is refused with both counts.
  options.fixture_directions.pop_back();
  const Status bad = CalibrateImu(capture, options, &r);
  ASSERT_EQ(bad.code(), StatusCode::kInvalidInput);
  EXPECT_NE(bad.message().find("pose file lists 11"), std::string::npos) << bad.message();
}

TEST(ImuCalibration, ResultsDoNotDependOnTheTimeOrigin) {
  // The same capture with its clock starting at -1000 s (and at +1e5 s) calibrates as at 0.
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses", 6, &config, Short);
  ImuCalibrationResult r0;
  ASSERT_TRUE(CalibrateImu(capture, ImuCalibrationOptions(), &r0).ok());
  for (const double origin : {-1000.0, 1e5}) {
    Capture shifted = capture;
    std::vector<double> t = capture.Column("t");
    const double t_first = t.front();
    for (double& x : t) x += origin - t_first;
    shifted.SetColumn("t", t);
    ImuCalibrationResult r;
    ASSERT_TRUE(CalibrateImu(shifted, ImuCalibrationOptions(), &r).ok()) << origin;
    ASSERT_EQ(r.intervals.size(), r0.intervals.size()) << origin;
    EXPECT_EQ(r.chosen_multiplier, r0.chosen_multiplier);
    for (std::size_t i = 0; i < r.intervals.size(); ++i) {
      EXPECT_EQ(r.intervals[i].begin, r0.intervals[i].begin) << origin << " interval " << i;
      EXPECT_EQ(r.intervals[i].end, r0.intervals[i].end) << origin << " interval " << i;
      EXPECT_NEAR(r.intervals[i].t_begin - origin, r0.intervals[i].t_begin - t_first, 1e-6);
    }
    // Only the rounding of t differs (1e-13 s at -1000 s, 1e-11 s at 1e5 s): parameters agree to
    // far below their sigmas.
    ASSERT_EQ(r.accel_params.size(), r0.accel_params.size());
    for (std::size_t k = 0; k < r.accel_params.size(); ++k) {
      EXPECT_NEAR(r.accel_params[k].value, r0.accel_params[k].value,
                  1e-6 * r0.accel_params[k].sigma + 1e-12)
          << origin << " " << r.accel_params[k].name;
    }
    ASSERT_EQ(r.gyro_params.size(), r0.gyro_params.size());
    for (std::size_t k = 0; k < r.gyro_params.size(); ++k) {
      EXPECT_NEAR(r.gyro_params[k].value, r0.gyro_params[k].value,
                  1e-3 * r0.gyro_params[k].sigma + 1e-12)
          << origin << " " << r.gyro_params[k].name;
    }
    EXPECT_EQ(r.passed(), r0.passed());
  }
}

TEST(ImuCalibration, RefusesAWindowOfTooFewSamples) {
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses", 3, &config, Short);
  ImuCalibrationOptions options;
  options.window_seconds = 1e-9;
  ImuCalibrationResult r;
  const Status s = CalibrateImu(capture, options, &r);
  ASSERT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("fewer than 5 samples"), std::string::npos) << s.message();
  options.loss = RobustLoss::Huber(-1.0);
  options.window_seconds = 1.0;
  EXPECT_EQ(CalibrateImu(capture, options, &r).code(), StatusCode::kInvalidInput);
}

TEST(ImuCalibration, GateRejectsImplausibleScale) {
  // SI data whose accelerometer reads 20 % high: a perfect fit, but outside +-10 % of nominal.
  sim::SimConfig config;
  const Capture capture = Simulate("imu-poses", 4, &config, [](sim::SimConfig* c) {
    Short(c);
    c->accel.trim.matrix *= 1.0 / 1.2;
  });
  ImuCalibrationResult r;
  // The fit ran: Ok, with the failed gate as data (the checks).
  ASSERT_TRUE(CalibrateImu(capture, ImuCalibrationOptions(), &r).ok());
  const Status s = GateStatus(r, capture.source);
  ASSERT_EQ(s.code(), StatusCode::kQualityFailed) << s.message();
  EXPECT_FALSE(r.passed());
  EXPECT_EQ(GateExitCode(r), 1);
  EXPECT_NE(s.message().find("accelerometer scale_"), std::string::npos) << s.message();
  const Check* scale = r.checks.Find("accelerometer_scale_x_error_percent");
  ASSERT_NE(scale, nullptr);
  EXPECT_FALSE(scale->passed);
  EXPECT_NEAR(scale->value, 100.0 * std::fabs(config.accel.trim.matrix(0, 0) - 1.0), 0.1);
  EXPECT_DOUBLE_EQ(scale->limit, 10.0);
  EXPECT_LT(scale->margin(), 0.0);
  // The report opens with the verdict and the checks, the failed one among them.
  const std::string html = BuildImuReport(capture, r, ImuCalibrationOptions()).ToHtml();
  const auto checks = html.find("Quality checks");
  ASSERT_NE(checks, std::string::npos);
  EXPECT_LT(checks, html.find("Static intervals"));
  EXPECT_NE(html.find("accelerometer_scale_x_error_percent"), std::string::npos);
  const std::string verdict = "FAILED " + std::to_string(r.checks.Failures().size()) + " of " +
                              std::to_string(r.checks.items().size()) + " quality checks";
  EXPECT_NE(html.find(verdict), std::string::npos);
  // The trim sections are there for --force to write.
  const nlohmann::json sections = ImuTrimSections(r, ImuCalibrationOptions());
  EXPECT_TRUE(sections.contains("accelerometer"));
  EXPECT_TRUE(sections.contains("gyroscope"));
  // The result is complete, so --force can still write it.
  EXPECT_TRUE(r.accel.present);
  EXPECT_NEAR(r.accel_scale.x(), config.accel.trim.matrix(0, 0), 1e-3);
}

}  // namespace
}  // namespace trimlab::calib
