// Magnetometer calibration: simulated round trips within noise-derived tolerances, partial
// coverage, outliers with a robust loss, degenerate captures refused with the missing motion named,
// units, the quality gate, the joint magnetometer-accelerometer alignment, trim section, report.
#include "trimlab/calib/mag_calibration.h"

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "trimlab/calib/mag_report.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/sim/simulator.h"
#include "common/temp_dir.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

constexpr double kDeg = trimlab::kDegPerRad;
constexpr double kNoise = 0.3;  // uT per sample in the mag-* scenarios

Capture Simulate(const std::string& scenario, uint64_t seed, sim::SimTruth* truth,
                 const std::function<void(sim::SimConfig*)>& adjust = {}) {
  sim::SimConfig config;
  EXPECT_TRUE(sim::ScenarioConfig(scenario, seed, &config).ok());
  config.motion.duration_s = 60.0;  // 6000 samples, 10 rest pauses
  if (adjust) adjust(&config);
  Capture capture;
  const Status s = sim::Simulate(config, &capture, truth);
  EXPECT_TRUE(s.ok()) << s.message();
  capture.source = scenario + " seed " + std::to_string(seed);
  return capture;
}

Capture FromPoints(const std::vector<Eigen::Vector3d>& pts, const std::string& unit = "") {
  Capture c;
  std::vector<double> x, y, z;
  for (const auto& p : pts) {
    x.push_back(p(0));
    y.push_back(p(1));
    z.push_back(p(2));
  }
  c.SetColumn("mx", x, unit);
  c.SetColumn("my", y, unit);
  c.SetColumn("mz", z, unit);
  c.source = "points";
  return c;
}

Eigen::Matrix3d RandomSoftIron(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> e(std::log(0.8), std::log(1.25));
  std::normal_distribution<double> n01;
  Eigen::Vector3d ev(std::exp(e(*rng)), std::exp(e(*rng)), std::exp(e(*rng)));
  ev /= std::cbrt(ev.prod());
  const Eigen::Matrix3d r =
      Eigen::Quaterniond(n01(*rng), n01(*rng), n01(*rng), n01(*rng)).normalized().toRotationMatrix();
  return r * ev.asDiagonal() * r.transpose();
}

// Points on the true ellipsoid for field directions drawn uniformly within `cap_deg` of +z.
std::vector<Eigen::Vector3d> EllipsoidPoints(const MagParams& truth, int n, double noise,
                                             double cap_deg, std::mt19937_64* rng) {
  std::normal_distribution<double> n01;
  std::uniform_real_distribution<double> uni(0, 1);
  const double zmin = std::cos(cap_deg / kDeg);
  std::vector<Eigen::Vector3d> out;
  const Eigen::Matrix3d w_inv = truth.matrix.inverse();
  while (static_cast<int>(out.size()) < n) {
    const double z = zmin + (1 - zmin) * uni(*rng);
    const double phi = 2 * trimlab::kPi * uni(*rng);
    const double r = std::sqrt(std::max(0.0, 1 - z * z));
    const Eigen::Vector3d u(r * std::cos(phi), r * std::sin(phi), z);
    out.push_back(truth.offset + truth.field * (w_inv * u) +
                  noise * Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)));
  }
  return out;
}

// |estimate - truth| per offset axis within 4 reported sigmas, and those sigmas plausible: for
// directions spread over the sphere each axis has about 3 sigma^2 / N of variance.
void ExpectOffsetWithinSigma(const MagResult& r, const Eigen::Vector3d& v_true, double noise,
                             double spread_factor) {
  const double expected = noise * std::sqrt(3.0 / r.samples);
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT(std::fabs(r.trim.offset(k) - v_true(k)), 4.0 * r.sigma_offset(k) + 1e-9)
        << "axis " << k << " sigma " << r.sigma_offset(k);
    EXPECT_GT(r.sigma_offset(k), 0.5 * expected);
    EXPECT_LT(r.sigma_offset(k), spread_factor * expected);
  }
}

// ---- closed-form fits ---------------------------------------------------------------------------

TEST(MagAlgebraic, EllipsoidFitIsExactOnNoiseFreePoints) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 5; ++trial) {
    MagParams truth;
    truth.matrix = RandomSoftIron(&rng);
    truth.offset = Eigen::Vector3d(30, -12, 25) * (trial - 2) / 2.0;
    truth.field = 25 + 10 * trial;
    MagParams fit;
    ASSERT_TRUE(FitEllipsoidAlgebraic(EllipsoidPoints(truth, 50, 0, 180, &rng), &fit).ok());
    EXPECT_LT((fit.offset - truth.offset).norm(), 1e-8 * truth.field);
    EXPECT_LT((fit.matrix - truth.matrix).norm(), 1e-9);
    EXPECT_NEAR(fit.field, truth.field, 1e-8 * truth.field);
    EXPECT_NEAR(fit.matrix.determinant(), 1.0, 1e-12);
  }
}

TEST(MagAlgebraic, SphereAndDiagonalFitsAreExactOnTheirShapes) {
  std::mt19937_64 rng(2);
  MagParams sphere;
  sphere.offset = Eigen::Vector3d(-20, 5, 33);
  sphere.field = 47;
  MagParams fit;
  ASSERT_TRUE(FitSphereAlgebraic(EllipsoidPoints(sphere, 30, 0, 180, &rng), &fit).ok());
  EXPECT_LT((fit.offset - sphere.offset).norm(), 1e-9);
  EXPECT_NEAR(fit.field, 47, 1e-9);
  MagParams diag = sphere;
  diag.matrix = Eigen::Vector3d(0.85, 1.2, 1.0 / (0.85 * 1.2)).asDiagonal();
  ASSERT_TRUE(FitDiagonalAlgebraic(EllipsoidPoints(diag, 30, 0, 180, &rng), &fit).ok());
  EXPECT_LT((fit.offset - diag.offset).norm(), 1e-8);
  EXPECT_LT((fit.matrix - diag.matrix).norm(), 1e-10);
}

TEST(MagAlgebraic, RefusesTooFewAndIdenticalPoints) {
  std::vector<Eigen::Vector3d> few(5, Eigen::Vector3d(1, 2, 3));
  MagParams p;
  EXPECT_FALSE(FitEllipsoidAlgebraic(few, &p).ok());
  std::vector<Eigen::Vector3d> same(50, Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(FitEllipsoidAlgebraic(same, &p).ok());
  EXPECT_FALSE(FitSphereAlgebraic(same, &p).ok());
}

// ---- refinement ----------------------------------------------------------------------------------

// The ML fit on a hemisphere lands within the covariance's sigmas of the truth: averaged over
// trials, the normalised squared offset error is near its dimension (3).
TEST(MagRefine, HemisphereErrorsMatchTheCovariance) {
  std::mt19937_64 rng(3);
  double nees_ml = 0;
  const int trials = 30;
  for (int t = 0; t < trials; ++t) {
    MagParams truth;
    truth.matrix = RandomSoftIron(&rng);
    truth.offset = Eigen::Vector3d(20, -35, 10);
    truth.field = 45;
    const auto pts = EllipsoidPoints(truth, 300, kNoise, 90, &rng);
    MagFit fit;
    MagRefineOptions o;
    ASSERT_TRUE(FitMagModel(pts, MagModel::kEllipsoid, o, &fit).ok());
    ASSERT_TRUE(fit.has_covariance);
    const Eigen::Matrix3d cv = fit.covariance.block<3, 3>(0, 0);
    const Eigen::Vector3d e_ml = fit.params.offset - truth.offset;
    nees_ml += e_ml.dot(cv.inverse() * e_ml);
    EXPECT_NEAR(fit.noise_sigma, kNoise, 0.15 * kNoise);
  }
  nees_ml /= trials;
  // Mean of a chi-square with 3 degrees of freedom over 30 trials: 3 +- 0.45 (1 sigma).
  EXPECT_GT(nees_ml, 1.7);
  EXPECT_LT(nees_ml, 4.6);
}

TEST(MagRefine, PredictedDirectionErrorMatchesMonteCarlo) {
  std::mt19937_64 rng(4);
  MagParams truth;
  truth.matrix = RandomSoftIron(&rng);
  truth.offset = Eigen::Vector3d(-10, 15, 30);
  truth.field = 40;
  const int trials = 40;
  double predicted = 0, actual_ss = 0;
  std::vector<Eigen::Vector3d> probe;
  std::normal_distribution<double> n01;
  for (int k = 0; k < 200; ++k) probe.push_back(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized());
  for (int t = 0; t < trials; ++t) {
    const auto pts = EllipsoidPoints(truth, 120, 1.0, 120, &rng);
    MagFit fit;
    ASSERT_TRUE(FitMagModel(pts, MagModel::kEllipsoid, MagRefineOptions(), &fit).ok());
    predicted += PredictMagDirectionError(fit.params, fit.covariance).rms_deg / trials;
    for (const auto& u : probe) {
      const Eigen::Vector3d m = truth.offset + truth.field * (truth.matrix.inverse() * u);
      const Eigen::Vector3d c = (fit.params.matrix * (m - fit.params.offset)).normalized();
      const double ang = std::acos(std::min(1.0, c.dot(u))) * kDeg;
      actual_ss += ang * ang / (trials * probe.size());
    }
  }
  const double actual = std::sqrt(actual_ss);
  EXPECT_GT(actual, 0.75 * predicted);
  EXPECT_LT(actual, 1.3 * predicted);
}

// ---- pipeline round trips ------------------------------------------------------------------------

TEST(MagPipeline, TumbleRoundTripRecoversTrimWithinNoise) {
  for (uint64_t seed : {1, 2}) {
    sim::SimTruth truth;
    const Capture cap = Simulate("mag-tumble", seed, &truth);
    MagOptions o;
    o.joint_alignment = false;
    MagResult r;
    const Status s = CalibrateMagnetometer(cap, o, &r);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_EQ(r.model, MagModel::kEllipsoid);
    EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();
    const SensorTrim<double>& tt = truth.config.mag.trim;
    ExpectOffsetWithinSigma(r, tt.offset, kNoise, 3.0);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        EXPECT_LT(std::fabs(r.trim.matrix(i, j) - tt.matrix(i, j)), 4.0 * r.sigma_matrix(i, j) + 1e-9);
      }
    }
    EXPECT_LT(std::fabs(r.field_strength - truth.config.field_ut), 4.0 * r.sigma_field);
    EXPECT_NEAR(r.fit.noise_sigma, kNoise, 0.1 * kNoise);
    EXPECT_NEAR(r.fit_error_percent, 100 * kNoise / truth.config.field_ut,
                20 * kNoise / truth.config.field_ut);
    EXPECT_EQ(r.input_units, "uT");
    EXPECT_GT(r.coverage.bin_share, 0.9);
    EXPECT_LT(r.coverage.largest_empty_cap_deg, 30);
    EXPECT_GT(r.direction_error.rms_deg, 0);
    EXPECT_LT(r.direction_error.rms_deg, 0.2);
    EXPECT_LE(r.rejected, 2);
  }
}

TEST(MagPipeline, AbsoluteFieldStrengthGivesTheTrueMatrix) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-tumble", 3, &truth);
  MagOptions o;
  o.joint_alignment = false;
  o.field_strength_ut = truth.config.field_ut;
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_EQ(r.output_units, "uT");
  EXPECT_DOUBLE_EQ(r.field_strength, truth.config.field_ut);
  // The scale is now absolute: matrix = s W with s = F / B, within its (larger) sigma.
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_LT(std::fabs(r.trim.matrix(i, j) - truth.config.mag.trim.matrix(i, j)),
                4.0 * r.sigma_matrix(i, j) + 1e-9);
  // Applying the trim puts the samples on the sphere of the given radius.
  const Triad m = cap.GetTriad('m');
  double ss = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    const double e = r.trim.Apply(m[i]).norm() - truth.config.field_ut;
    ss += e * e;
  }
  EXPECT_LT(std::sqrt(ss / m.size()), 2 * kNoise);
}

TEST(MagPipeline, HemisphereStillSupportsTheEllipsoid) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-hemisphere", 4, &truth);
  MagOptions o;
  o.joint_alignment = false;
  MagResult r;
  const Status s = CalibrateMagnetometer(cap, o, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.model, MagModel::kEllipsoid);
  // On a hemisphere the offset along its axis trades off against B: far more variance than 3/N.
  ExpectOffsetWithinSigma(r, truth.config.mag.trim.offset, kNoise, 30.0);
  EXPECT_NEAR(r.coverage.bin_share, 0.5, 0.12);
  EXPECT_NEAR(r.coverage.largest_empty_cap_deg, 90, 12);
}

TEST(MagPipeline, RobustLossRejectsOutliers) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-outliers", 5, &truth);
  int disturbed = 0;
  for (uint8_t d : truth.disturbed) disturbed += d;
  ASSERT_GT(disturbed, 50);
  MagOptions o;
  o.joint_alignment = false;
  o.model = MagModel::kEllipsoid;
  MagResult robust, plain;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &robust).ok());
  o.refine.loss = RobustLoss::None();
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &plain).ok());
  const Eigen::Vector3d v = truth.config.mag.trim.offset;
  ExpectOffsetWithinSigma(robust, v, kNoise, 3.0);
  // Most spikes are rejected; a few nearly tangential ones stay within the noise.
  EXPECT_GT(robust.rejected, 0.75 * disturbed);
  EXPECT_LE(robust.rejected, disturbed + 3);
  // Every rejected sample is a true disturbance but for a few noise tails.
  int false_rejects = 0;
  for (size_t i = 0; i < truth.disturbed.size(); ++i) {
    false_rejects += robust.fit.rejected_mask[i] && !truth.disturbed[i];
  }
  EXPECT_LE(false_rejects, 3);
  EXPECT_NEAR(robust.fit.noise_sigma, kNoise, 0.15 * kNoise);
  EXPECT_GT((plain.trim.offset - v).norm(), 3 * (robust.trim.offset - v).norm());
}

TEST(MagPipeline, AutoPicksASimplerModelWhenDataAreASphere) {
  // A sphere is a special ellipsoid: auto still fits the richest supported model and finds W = I.
  std::mt19937_64 rng(6);
  MagParams truth;
  truth.offset = Eigen::Vector3d(3, 2, 1);
  truth.field = 50;
  const Capture cap = FromPoints(EllipsoidPoints(truth, 400, kNoise, 180, &rng));
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, MagOptions(), &r).ok());
  EXPECT_EQ(r.model, MagModel::kEllipsoid);
  EXPECT_LT((r.fit.params.matrix - Eigen::Matrix3d::Identity()).norm(), 0.02);
  // Explicit simpler models fit too, and hard iron recovers the offset within its sigma.
  MagOptions o;
  o.model = MagModel::kHardIron;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_EQ(r.model, MagModel::kHardIron);
  EXPECT_EQ(r.trim.matrix, Eigen::Matrix3d::Identity());
  ExpectOffsetWithinSigma(r, truth.offset, kNoise, 3.0);
  o.model = MagModel::kDiagonal;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_EQ(r.model, MagModel::kDiagonal);
  EXPECT_EQ(r.trim.matrix(0, 1), 0.0);
}

TEST(MagPipeline, AutoFallsBackWhenTheEllipsoidIsNotSupported) {
  // Directions within a 35 degree cap: the sphere's centre is still determined, W is not.
  std::mt19937_64 rng(7);
  MagParams truth;
  truth.offset = Eigen::Vector3d(10, 0, -5);
  truth.field = 50;
  const Capture cap = FromPoints(EllipsoidPoints(truth, 1000, kNoise, 35, &rng));
  MagOptions o;
  MagResult r;
  o.max_support_direction_error_deg = 1.0;
  const Status s = CalibrateMagnetometer(cap, o, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_NE(r.model, MagModel::kEllipsoid);
  ASSERT_FALSE(r.candidates.empty());
  EXPECT_FALSE(r.candidates.front().supported);
  // Asked for the ellipsoid explicitly, the capture is refused naming what is missing.
  o.model = MagModel::kEllipsoid;
  const Status refused = CalibrateMagnetometer(cap, o, &r);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidInput);
  EXPECT_NE(refused.message().find("cannot support the ellipsoid model"), std::string::npos)
      << refused.message();
  EXPECT_NE(refused.message().find("rotate the device"), std::string::npos);
  // The gate fails the too-small coverage of the model it did pick.
  EXPECT_FALSE(r.passed());
}

// ---- degenerate captures --------------------------------------------------------------------------

TEST(MagDegenerate, PlanarMotionIsRefusedNamingTheTilt) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-planar", 8, &truth);
  MagResult r;
  const Status s = CalibrateMagnetometer(cap, MagOptions(), &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("plane"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("tilt"), std::string::npos) << s.message();
}

TEST(MagDegenerate, TooFewCollinearAndIdenticalAreRefused) {
  MagResult r;
  std::mt19937_64 rng(9);
  MagParams truth;
  truth.field = 50;
  const Status few = CalibrateMagnetometer(FromPoints(EllipsoidPoints(truth, 8, kNoise, 180, &rng)),
                                           MagOptions(), &r);
  EXPECT_EQ(few.code(), StatusCode::kInvalidInput);
  EXPECT_NE(few.message().find("only 8"), std::string::npos) << few.message();

  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 100; ++i) line.push_back(Eigen::Vector3d(1, 2, 2) * (0.3 * i));
  const Status collinear = CalibrateMagnetometer(FromPoints(line), MagOptions(), &r);
  EXPECT_EQ(collinear.code(), StatusCode::kInvalidInput);
  EXPECT_NE(collinear.message().find("line"), std::string::npos) << collinear.message();

  const Status same = CalibrateMagnetometer(
      FromPoints(std::vector<Eigen::Vector3d>(100, Eigen::Vector3d(20, -3, 40))), MagOptions(), &r);
  EXPECT_EQ(same.code(), StatusCode::kInvalidInput);
  EXPECT_NE(same.message().find("identical"), std::string::npos) << same.message();

  const Status few_for_ellipsoid = [&] {
    MagOptions o;
    o.model = MagModel::kEllipsoid;
    return CalibrateMagnetometer(FromPoints(EllipsoidPoints(truth, 20, kNoise, 180, &rng)), o, &r);
  }();
  EXPECT_EQ(few_for_ellipsoid.code(), StatusCode::kInvalidInput);
  EXPECT_NE(few_for_ellipsoid.message().find("at least 25"), std::string::npos)
      << few_for_ellipsoid.message();
}

TEST(MagDegenerate, MissingMagnetometerColumnsAreInvalidInput) {
  Capture c;
  c.SetColumn("ax", {1, 2, 3});
  MagResult r;
  EXPECT_EQ(CalibrateMagnetometer(c, MagOptions(), &r).code(), StatusCode::kInvalidInput);
}

// ---- units and gate -------------------------------------------------------------------------------

TEST(MagUnits, GaussAndCountsAreCalibratedAsGivenWithANote) {
  std::mt19937_64 rng(10);
  MagParams truth;
  truth.matrix = RandomSoftIron(&rng);
  truth.offset = Eigen::Vector3d(0.1, -0.2, 0.05);
  truth.field = 0.5;  // gauss
  MagResult r;
  const Capture gauss = FromPoints(EllipsoidPoints(truth, 800, 0.003, 180, &rng));
  ASSERT_TRUE(CalibrateMagnetometer(gauss, MagOptions(), &r).ok());
  EXPECT_EQ(r.input_units, "gauss");
  EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();
  bool noted = false;
  for (const auto& n : r.notes) noted |= n.find("gauss") != std::string::npos;
  EXPECT_TRUE(noted);
  EXPECT_NEAR(r.field_strength, 0.5, 0.005);

  std::vector<Eigen::Vector3d> counts = EllipsoidPoints(truth, 800, 0.003, 180, &rng);
  for (auto& p : counts) p = (p * 1090.0).array().round().matrix();  // HMC5883L LSB/gauss
  ASSERT_TRUE(CalibrateMagnetometer(FromPoints(counts), MagOptions(), &r).ok());
  EXPECT_EQ(r.input_units, "counts");
  EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();

  ASSERT_TRUE(CalibrateMagnetometer(FromPoints(counts, "counts"), MagOptions(), &r).ok());
  EXPECT_EQ(r.input_units, "counts");
}

TEST(MagGate, ImplausibleFieldInMicroteslaFailsTheGate) {
  std::mt19937_64 rng(11);
  MagParams truth;
  truth.field = 110;  // uT: a strong nearby magnet, not the earth's field
  const Capture cap = FromPoints(EllipsoidPoints(truth, 600, kNoise, 180, &rng));
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, MagOptions(), &r).ok());
  EXPECT_FALSE(r.passed());
  const Status q = MagQualityStatus(r);
  EXPECT_EQ(q.code(), StatusCode::kQualityFailed);
  EXPECT_NE(q.message().find("geomagnetic range"), std::string::npos) << q.message();
  // Thresholds are configurable.
  MagOptions o;
  o.gate.max_field_ut = 120;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();
  o.gate.max_fit_error_percent = 0.05;  // below the noise (0.27 %)
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_FALSE(r.passed());
}

// The axis ratio of W is measured (the truth's within noise) and a ratio beyond the limit fails
// the gate naming it.
TEST(MagGate, SoftIronAxisRatioIsMeasuredAndGated) {
  std::mt19937_64 rng(13);
  MagParams truth;
  truth.field = 45;
  truth.offset = Eigen::Vector3d(12, -30, 8);
  const Eigen::Vector3d ev(1.3, 1.0, 1.0 / 1.3);  // axis ratio 1.69, det 1
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  truth.matrix = rot * ev.asDiagonal() * rot.transpose();
  const Capture cap = FromPoints(EllipsoidPoints(truth, 800, kNoise, 180, &rng));
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, MagOptions(), &r).ok());
  EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();
  EXPECT_NEAR(r.axis_ratio, 1.69, 0.02);
  MagOptions o;
  o.gate.max_axis_ratio = 1.5;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_FALSE(r.passed());
  EXPECT_NE(MagQualityStatus(r).message().find("axis ratio"), std::string::npos)
      << MagQualityStatus(r).message();
}

// ---- joint alignment -----------------------------------------------------------------------------

TEST(MagJoint, RecoversTheMagnetometerToAccelerometerRotation) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-tumble", 12, &truth, [](sim::SimConfig* c) {
    c->accel.trim = SensorTrim<double>();  // an ideal accelerometer: only its noise remains
    c->q_accel_mag = Eigen::Quaterniond(Eigen::AngleAxisd(0.07, Eigen::Vector3d(1, -2, 0.5).normalized()));
  });
  MagResult r;
  const Status s = CalibrateMagnetometer(cap, MagOptions(), &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(r.alignment.estimated) << r.alignment.note;
  EXPECT_GE(r.alignment.rest_poses, 6);
  const double err_deg =
      Eigen::AngleAxisd(r.alignment.q_accel_mag * truth.config.q_accel_mag.conjugate()).angle() * kDeg;
  EXPECT_LT(err_deg, 4.0 * r.alignment.sigma_rotation_deg + 0.02) << r.alignment.note;
  EXPECT_LT(r.alignment.sigma_rotation_deg, 0.5);
  EXPECT_NEAR(r.alignment.dip_deg, truth.config.dip_deg, 4.0 * r.alignment.sigma_dip_deg + 0.02);
  // matrix = R * W: calibrated readings are in the accelerometer frame.
  const Eigen::Matrix3d expected = truth.config.q_accel_mag.toRotationMatrix() *
                                   truth.config.mag.trim.matrix *
                                   (r.field_strength / truth.config.field_ut);
  EXPECT_LT((r.trim.matrix - expected).norm(), 0.02);
  const nlohmann::json j = MagTrimSection(r);
  EXPECT_TRUE(j.contains("dip_angle"));
}

TEST(MagJoint, CaptureWithoutRestPosesSaysWhy) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-tumble", 13, &truth, [](sim::SimConfig* c) {
    c->motion.pause_every_s = 0.0;
    c->motion.initial_rest_s = 0.0;
  });
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, MagOptions(), &r).ok());
  EXPECT_FALSE(r.alignment.estimated);
  EXPECT_NE(r.alignment.note.find("rest poses"), std::string::npos) << r.alignment.note;
  EXPECT_FALSE(MagTrimSection(r).contains("dip_angle"));
}

// ---- coverage ------------------------------------------------------------------------------------

TEST(MagCoverage, EqualAreaBinsAreEqual) {
  for (int count : {12, 48, 200}) {
    const EqualAreaSphereBins bins(count);
    std::vector<int> hits(count, 0);
    std::mt19937_64 rng(count);
    std::normal_distribution<double> n01;
    const int n = 200000;
    for (int i = 0; i < n; ++i) {
      const int k = bins.Index(Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized());
      ASSERT_GE(k, 0);
      ASSERT_LT(k, count);
      ++hits[k];
    }
    const double mean = static_cast<double>(n) / count;
    for (int k = 0; k < count; ++k) EXPECT_NEAR(hits[k], mean, 5 * std::sqrt(mean)) << "bin " << k;
  }
}

TEST(MagCoverage, HemisphereAndFullSphere) {
  std::mt19937_64 rng(14);
  std::normal_distribution<double> n01;
  std::vector<Eigen::Vector3d> full, half;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    full.push_back(u);
    if (u.z() > 0) half.push_back(u);
  }
  const MagCoverage f = ComputeMagCoverage(full);
  EXPECT_GT(f.bin_share, 0.97);
  EXPECT_LT(f.largest_empty_cap_deg, 8);
  const MagCoverage h = ComputeMagCoverage(half);
  // Bins straddling the equator count as visited: a little more than half.
  EXPECT_GT(h.bin_share, 0.48);
  EXPECT_LT(h.bin_share, 0.62);
  EXPECT_NEAR(h.largest_empty_cap_deg, 90, 3);
  EXPECT_LT(h.empty_cap_center.z(), -0.99);
}

// ---- outputs --------------------------------------------------------------------------------------

TEST(MagOutputs, TrimSectionIsAValidTrimAndTheReportHasItsPlots) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-tumble", 15, &truth);
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, MagOptions(), &r).ok());
  const nlohmann::json section = MagTrimSection(r);
  for (const char* key : {"model", "matrix", "offset", "field_strength", "fit_error_percent",
                          "residual_rms", "coverage", "sigma", "samples", "rejected"}) {
    EXPECT_TRUE(section.contains(key)) << key;
  }
  SensorTrim<double> back;
  ASSERT_TRUE(SensorTrimFromJson(section, "magnetometer", &back).ok());
  EXPECT_LT((back.matrix - r.trim.matrix).norm(), 1e-15);
  const std::string path = trimlab::testing::TempPath("mag_calibration_test_trim.json");
  std::remove(path.c_str());
  TrimSectionInfo info;
  info.provenance.pipeline = "mag";
  info.provenance.capture = cap.source;
  info.provenance.model = MagModelName(r.model);
  const Status written = WriteTrimSection(path, "magnetometer", section, info);
  ASSERT_TRUE(written.ok()) << written.message();
  nlohmann::json loaded;
  const Status valid = LoadTrimFile(path, &loaded);
  EXPECT_TRUE(valid.ok()) << valid.message();
  EXPECT_EQ(loaded["magnetometer"]["model"], MagModelName(r.model));
  std::remove(path.c_str());

  const Report report = BuildMagReport(cap, r);
  EXPECT_GE(report.plot_count(), 8u);  // 3 raw + 3 calibrated projections, histogram, coverage
  const std::string html = report.ToHtml();
  EXPECT_NE(html.find("ellipsoid"), std::string::npos);
  EXPECT_NE(html.find("coverage"), std::string::npos);
}

// One reading of 9e6 among normal ones is set aside as a gross outlier (noted, counted as
// rejected, marked in the per-sample mask at its row) instead of making the capture look like a
// line; the fit is the one without it.
TEST(MagGrossOutliers, AReadingOfNineMillionIsSetAsideNotALine) {
  std::mt19937_64 rng(71);
  MagParams truth;
  truth.field = 48;
  truth.offset = Eigen::Vector3d(10, -20, 5);
  truth.matrix = RandomSoftIron(&rng);
  std::vector<Eigen::Vector3d> pts = EllipsoidPoints(truth, 800, kNoise, 180, &rng);
  MagResult clean;
  ASSERT_TRUE(CalibrateMagnetometer(FromPoints(pts), MagOptions(), &clean).ok());
  const size_t row = 321;
  pts[row] = Eigen::Vector3d(9e6, 12, -3);
  MagResult r;
  const Status s = CalibrateMagnetometer(FromPoints(pts), MagOptions(), &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.gross_outliers, 1);
  EXPECT_GE(r.rejected, 1);
  EXPECT_EQ(r.samples, 800);
  ASSERT_EQ(r.fit.rejected_mask.size(), pts.size());
  ASSERT_EQ(r.fit.residuals.size(), pts.size());
  EXPECT_EQ(r.fit.rejected_mask[row], 1);
  EXPECT_GT(r.fit.residuals[row], 1e6);
  bool noted = false;
  for (const auto& n : r.notes) noted |= n.find("gross outlier") != std::string::npos;
  EXPECT_TRUE(noted);
  EXPECT_TRUE(r.passed()) << MagQualityStatus(r).message();
  // The other 799 readings give the clean fit's parameters to well within their uncertainty.
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(r.trim.offset(k), clean.trim.offset(k), 0.5 * clean.sigma_offset(k) + 1e-9);
  }
  EXPECT_NEAR(r.field_strength, clean.field_strength, 0.05);
  // Turned off, the same capture is refused as before (the outlier dominates the scatter).
  MagOptions off;
  off.gross_outlier_factor = 0;
  EXPECT_EQ(CalibrateMagnetometer(FromPoints(pts), off, &r).code(), StatusCode::kInvalidInput);
}

// The result follows the pipeline contract: Ok with the checks as data, each with its limit and
// unit, failed ones named in the gate status, and the trim sections keyed by name.
TEST(MagContract, ChecksCarryValueLimitAndOutcome) {
  std::mt19937_64 rng(73);
  MagParams truth;
  truth.field = 45;
  const Capture cap = FromPoints(EllipsoidPoints(truth, 600, kNoise, 180, &rng));
  MagOptions o;
  o.gate.max_fit_error_percent = 0.05;  // below the noise
  MagResult r;
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &r).ok());
  EXPECT_FALSE(r.passed());
  const Check* fit = r.checks.Find("fit_error_percent");
  ASSERT_NE(fit, nullptr);
  EXPECT_FALSE(fit->passed);
  EXPECT_DOUBLE_EQ(fit->limit, 0.05);
  EXPECT_DOUBLE_EQ(fit->value, r.fit_error_percent);
  EXPECT_EQ(fit->unit, "%");
  EXPECT_LT(fit->margin(), 0);
  for (const char* name : {"converged", "coverage_percent", "empty_cap_deg", "direction_error_deg",
                           "axis_ratio", "rejected_percent", "field_strength_low_ut",
                           "field_strength_high_ut"}) {
    const Check* c = r.checks.Find(name);
    ASSERT_NE(c, nullptr) << name;
    EXPECT_TRUE(c->passed) << name;
    EXPECT_GE(c->margin(), 0) << name;
  }
  const Status q = GateStatus(r, "mag");
  EXPECT_EQ(q.code(), StatusCode::kQualityFailed);
  EXPECT_NE(q.message().find("fit_error_percent"), std::string::npos) << q.message();
  EXPECT_EQ(GateExitCode(r), 1);
  const nlohmann::json sections = MagTrimSections(r);
  ASSERT_EQ(sections.size(), 1u);
  EXPECT_EQ(sections["magnetometer"], MagTrimSection(r));
  // The report opens with the verdict and the checks table.
  const std::string html = BuildMagReport(cap, r).ToHtml();
  const size_t checks_at = html.find("Quality checks");
  ASSERT_NE(checks_at, std::string::npos);
  EXPECT_LT(checks_at, html.find("Raw readings"));
  EXPECT_NE(html.find("fit_error_percent"), std::string::npos);
  EXPECT_NE(html.find("margin"), std::string::npos);
}

// --loss-scale: the scale (noise sigmas) of the robust loss changes the fit's weights; 0 is the
// pipeline's default of 3 sigmas.
TEST(MagLossScale, ZeroIsTheDefaultAndAScaleChangesTheFit) {
  sim::SimTruth truth;
  const Capture cap = Simulate("mag-outliers", 61, &truth);
  MagOptions o;
  o.joint_alignment = false;
  o.model = MagModel::kEllipsoid;
  MagResult zero, three, wide;
  o.refine.loss = RobustLoss::Cauchy(0);
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &zero).ok());
  o.refine.loss = RobustLoss::Cauchy(kDefaultMagLossScale);
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &three).ok());
  o.refine.loss = RobustLoss::Cauchy(30);
  ASSERT_TRUE(CalibrateMagnetometer(cap, o, &wide).ok());
  EXPECT_EQ((zero.fit.params.offset - three.fit.params.offset).norm(), 0.0);
  EXPECT_GT((wide.fit.params.offset - three.fit.params.offset).norm(), 1e-6);
}

}  // namespace
}  // namespace trimlab::calib
