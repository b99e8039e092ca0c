// Wahba on Ceres (covariance against the analytic one, robust loss, Monte Carlo consistency) and
// the mounting alignment (known rotation recovered from simulated poses within the predicted
// sigma; degenerate, non-static and out-of-capture poses refused with their line; the POSES.csv
// reader itself: tests/datasets/poses_test.cc).
#include "trimlab/calib/alignment.h"

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using datasets::ParsePosesCsv;

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;

Eigen::Vector3d RandomUnit(std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  return Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
}

// A measured direction: the true sensor-frame direction with isotropic angular noise sigma
// (per axis perpendicular to it).
Eigen::Vector3d Perturb(const Eigen::Vector3d& u, double sigma, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  Eigen::Vector3d n(n01(*rng), n01(*rng), n01(*rng));
  n -= u * u.dot(n);
  return (u + sigma * n).normalized();
}

// Error of an estimate as a rotation vector about sensor axes: q_true = q_est (x) Exp(delta).
Eigen::Vector3d SensorError(const Quat<double>& q_est, const Quat<double>& q_true) {
  return QuatToRotationVector<double>(QuatMultiply(QuatConjugate(q_est), q_true));
}

std::vector<DirectionPair> NoisyPairs(const Quat<double>& q_ref_sensor, int n, std::mt19937_64* rng,
                                      double sigma_min, double sigma_max) {
  std::uniform_real_distribution<double> us(sigma_min, sigma_max);
  const Mat3<double> r = QuatToRotationMatrix(q_ref_sensor);
  std::vector<DirectionPair> pairs;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d e = RandomUnit(rng);
    const double sigma = us(*rng);
    pairs.push_back({Perturb(r.transpose() * e, sigma, rng) * 3.0, e * 0.5, sigma});
  }
  return pairs;
}

TEST(SolveWahbaCeres, CovarianceMatchesTheAnalyticInformationInverse) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 5; ++trial) {
    const Quat<double> q_true = AngleAxisToQuat<double>(RandomUnit(&rng), 0.7 * trial);
    const auto pairs = NoisyPairs(q_true, 4 + 5 * trial, &rng, 1e-3, 2e-2);
    WahbaCeresOptions options;
    options.loss = RobustLoss::None();
    WahbaCeresResult r;
    ASSERT_TRUE(SolveWahbaCeres(pairs, options, &r).ok());
    ASSERT_TRUE(r.covariance_ok);
    EXPECT_TRUE(r.observable);
    // [sum w (I - b b^T)]^-1, b = R^T e at the solution, written out here.
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (const auto& p : pairs) {
      const Eigen::Vector3d b = r.r_ref_sensor.transpose() * p.v_reference.normalized();
      info += (Eigen::Matrix3d::Identity() - b * b.transpose()) / (p.sigma_rad * p.sigma_rad);
    }
    const Eigen::Matrix3d analytic = info.inverse();
    EXPECT_LT((r.covariance_sensor - analytic).norm(), 1e-6 * analytic.norm()) << trial;
    EXPECT_LT((r.covariance_analytic - analytic).norm(), 1e-6 * analytic.norm()) << trial;
    const Eigen::Matrix3d ref = r.r_ref_sensor * analytic * r.r_ref_sensor.transpose();
    EXPECT_LT((r.covariance_ref - ref).norm(), 1e-6 * ref.norm()) << trial;
    // Without a loss the optimum is the closed form's.
    EXPECT_LT(QuatAngularDistance<double>(r.q_ref_sensor, r.q_initial), 1e-10);
    EXPECT_NEAR(r.final_cost, 0.5 * r.chi2, 1e-9 * (1 + r.chi2));
    for (double w : r.loss_weight) EXPECT_EQ(w, 1.0);
  }
}

TEST(SolveWahbaCeres, ErrorsAreConsistentWithTheCovarianceOverAMonteCarloRun) {
  // NEES = delta^T P^-1 delta is chi-square with 3 dof: its mean over 300 runs lies within
  // 3 +- 3 sqrt(6 / 300) = 3 +- 0.42 with 99.7 % probability.
  std::mt19937_64 rng(2);
  double nees = 0.0;
  const int runs = 300;
  for (int run = 0; run < runs; ++run) {
    const Quat<double> q_true = AngleAxisToQuat<double>(RandomUnit(&rng), 3.0 * run / runs);
    const auto pairs = NoisyPairs(q_true, 6, &rng, 2e-3, 1e-2);
    WahbaCeresOptions options;
    options.loss = RobustLoss::Huber(5.0);  // inliers only: Huber is quadratic for them
    WahbaCeresResult r;
    ASSERT_TRUE(SolveWahbaCeres(pairs, options, &r).ok());
    ASSERT_TRUE(r.covariance_ok);
    const Eigen::Vector3d d = SensorError(r.q_ref_sensor, q_true);
    nees += d.dot(r.covariance_sensor.inverse() * d);
  }
  nees /= runs;
  EXPECT_GT(nees, 3.0 - 0.42);
  EXPECT_LT(nees, 3.0 + 0.42);
}

TEST(SolveWahbaCeres, RobustLossDownweightsAnOutlier) {
  std::mt19937_64 rng(3);
  const Quat<double> q_true = AngleAxisToQuat<double>(Eigen::Vector3d(1, -1, 2).normalized(), 1.2);
  auto pairs = NoisyPairs(q_true, 20, &rng, 2e-3, 2e-3);
  // One pair 20 deg off.
  pairs[7].v_sensor = QuatRotate<double>(AngleAxisToQuat<double>(RandomUnit(&rng), 20.0 / kDeg),
                                         pairs[7].v_sensor);
  WahbaCeresOptions plain, robust;
  plain.loss = RobustLoss::None();
  robust.loss = RobustLoss::Cauchy();
  WahbaCeresResult a, b;
  ASSERT_TRUE(SolveWahbaCeres(pairs, plain, &a).ok());
  ASSERT_TRUE(SolveWahbaCeres(pairs, robust, &b).ok());
  const double err_plain = SensorError(a.q_ref_sensor, q_true).norm();
  const double err_robust = SensorError(b.q_ref_sensor, q_true).norm();
  EXPECT_GT(err_plain, 10 * err_robust);
  // The robust error is of the order of the noise: sigma / sqrt(19 pairs) per axis.
  EXPECT_LT(err_robust, 5 * 2e-3 / std::sqrt(19.0) * std::sqrt(3.0));
  EXPECT_LT(b.loss_weight[7], 0.01);
  EXPECT_GT(b.loss_weight[6], 0.5);
  EXPECT_GT(b.residual_rad[7] * kDeg, 15.0);
}

TEST(SolveWahbaCeres, RefusesBadPairs) {
  WahbaCeresResult r;
  EXPECT_EQ(SolveWahbaCeres({}, {}, &r).code(), StatusCode::kInvalidInput);
  std::vector<DirectionPair> zero = {{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.01}};
  EXPECT_EQ(SolveWahbaCeres(zero, {}, &r).code(), StatusCode::kInvalidInput);
  std::vector<DirectionPair> bad_sigma = {{Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitZ(), 0.0}};
  EXPECT_EQ(SolveWahbaCeres(bad_sigma, {}, &r).code(), StatusCode::kInvalidInput);
}

// ---- mounting alignment -----------------------------------------------------------------------

struct SyntheticPose {
  Eigen::Vector3d up_product;
  Eigen::Vector3d field_product = Eigen::Vector3d::Zero();  // zero: no field column value
  bool moving = false;  // the device is shaken during the pose
};

// A capture at 100 Hz: for each pose 2 s of samples (accelerometer = R^T up * g + noise,
// magnetometer = R^T field * 50 + noise), separated by 1 s of motion; returns the POSES.csv text.
std::string SyntheticCapture(const Quat<double>& q_product_sensor,
                             const std::vector<SyntheticPose>& poses, double accel_noise,
                             std::mt19937_64* rng, Capture* capture, bool with_field_columns) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Mat3<double> r_sp = QuatToRotationMatrix(q_product_sensor).transpose();
  std::vector<double> t, a[3], m[3];
  std::string csv = with_field_columns ? "start,end,ux,uy,uz,mx,my,mz\n" : "start,end,ux,uy,uz\n";
  double time = 0.0;
  const double dt = 0.01;
  auto push = [&](const Eigen::Vector3d& acc, const Eigen::Vector3d& mag) {
    t.push_back(time);
    for (int k = 0; k < 3; ++k) {
      a[k].push_back(acc[k] + accel_noise * n01(*rng));
      m[k].push_back(mag[k] + 0.2 * n01(*rng));
    }
    time += dt;
  };
  for (const SyntheticPose& p : poses) {
    for (int i = 0; i < 100; ++i) push(RandomUnit(rng) * 9.8, RandomUnit(rng) * 50.0);  // motion
    const double start = time;
    const Eigen::Vector3d up_s = r_sp * p.up_product.normalized();
    const Eigen::Vector3d field = p.field_product.norm() > 0 ? p.field_product.normalized()
                                                             : Eigen::Vector3d(0, 1, 0);
    const Eigen::Vector3d field_s = r_sp * field;
    for (int i = 0; i < 200; ++i) {
      Eigen::Vector3d acc = up_s * 9.80665;
      if (p.moving) acc += 2.0 * std::sin(0.3 * i) * Eigen::Vector3d(1, 0.5, -0.2);
      push(acc, field_s * 50.0);
    }
    const double end = time - dt;
    char buf[256];
    std::snprintf(buf, sizeof(buf), "%.17g,%.17g,%.17g,%.17g,%.17g", start + 0.1, end - 0.1,
                  p.up_product.x(), p.up_product.y(), p.up_product.z());
    csv += buf;
    if (with_field_columns) {
      std::snprintf(buf, sizeof(buf), ",%.17g,%.17g,%.17g", p.field_product.x(),
                    p.field_product.y(), p.field_product.z());
      csv += buf;
    }
    csv += "\n";
  }
  for (int i = 0; i < 50; ++i) push(RandomUnit(rng) * 9.8, RandomUnit(rng) * 50.0);
  Capture c;
  c.source = "synthetic.csv";
  c.SetColumn("t", t);
  const char* an[] = {"ax", "ay", "az"};
  const char* mn[] = {"mx", "my", "mz"};
  for (int k = 0; k < 3; ++k) c.SetColumn(an[k], a[k]);
  for (int k = 0; k < 3; ++k) c.SetColumn(mn[k], m[k]);
  *capture = c;
  return csv;
}

AlignOptions NoiseOnlyOptions() {
  AlignOptions o;
  o.up_sigma_deg = 0.0;  // exact poses: the sigma comes from the accelerometer noise only
  o.field_sigma_deg = 0.0;
  return o;
}

TEST(AlignMounting, RecoversTheMountingFromSimulatedPosesWithinThePredictedSigma) {
  // The simulator's pose motion (random static poses joined by smooth rotations), accelerometer
  // noise only; the product frame is the sensor frame turned by a known rotation, and each pose's
  // up direction in the product frame comes from the true orientation.
  const Quat<double> q_product_sensor =
      AngleAxisToQuat<double>(Eigen::Vector3d(0.3, -1, 0.5).normalized(), 25.0 / kDeg);
  const Mat3<double> r_ps = QuatToRotationMatrix(q_product_sensor);
  double nees_sum = 0.0;
  const int seeds = 6;
  for (int seed = 1; seed <= seeds; ++seed) {
    sim::SimConfig config;
    config.seed = seed;
    config.motion.kind = sim::MotionKind::kPoses;
    config.motion.rate_hz = 100.0;
    config.motion.initial_rest_s = 2.0;
    config.motion.num_poses = 6;
    config.motion.pose_dwell_s = 2.0;
    config.accel.noise_density = 3e-3;  // m/s^2/sqrt(Hz): 0.03 m/s^2 per sample at 100 Hz
    config.gyro.enabled = false;
    config.mag.enabled = false;
    Capture capture;
    sim::SimTruth truth;
    ASSERT_TRUE(sim::Simulate(config, &capture, &truth).ok());
    ASSERT_GE(truth.static_intervals.size(), 6u);
    std::vector<AlignPose> poses;
    for (const auto& iv : truth.static_intervals) {
      AlignPose p;
      p.line = static_cast<int>(poses.size()) + 2;
      p.start_s = iv.first + 0.1;
      p.end_s = iv.second - 0.1;
      const size_t k = static_cast<size_t>(std::lround(0.5 * (iv.first + iv.second) * 100.0));
      const Eigen::Matrix3d r_es = truth.q_earth_sensor[k].toRotationMatrix();
      p.up = r_ps * r_es.transpose() * Eigen::Vector3d::UnitZ();
      poses.push_back(p);
    }
    AlignResult r;
    const Status s = AlignMounting(capture, poses, "POSES.csv", NoiseOnlyOptions(), &r);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(r.passed());
    // Error about product axes against the predicted covariance.
    const Eigen::Vector3d d = QuatToRotationVector<double>(
        QuatMultiply(q_product_sensor, QuatConjugate<double>(r.q_product_sensor)));
    const double nees = d.dot(r.covariance_product.inverse() * d);
    EXPECT_LT(nees, 16.27) << "seed " << seed;  // chi-square 3 dof, 99.9 %
    nees_sum += nees;
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::fabs(d[k]) * kDeg, 4 * r.sigma_deg[k]);
    // Noise-only sigmas are tiny: ~0.03 / 9.8 / sqrt(180) rad per pose.
    EXPECT_LT(r.sigma_deg.maxCoeff(), 0.05);
    EXPECT_GT(r.sigma_deg.minCoeff(), 1e-4);
    for (const auto& p : r.poses) EXPECT_LT(p.up_residual_deg, 5 * p.up_sigma_deg);
  }
  // Over 6 runs the mean NEES is chi-square(18) / 6: below 42.3 / 6 with 99.9 %.
  EXPECT_LT(nees_sum / seeds, 42.3 / 6);
}

TEST(AlignMounting, FieldDirectionsFixTheRotationAboutUp) {
  std::mt19937_64 rng(4);
  const Quat<double> q_ps = AngleAxisToQuat<double>(Eigen::Vector3d(1, 2, -1).normalized(), 0.4);
  std::vector<SyntheticPose> poses;
  const double dip = 60.0 / kDeg;
  for (int k = 0; k < 4; ++k) {
    // Flat on the table, turned by 90 deg each time: up is +z in every pose.
    const double h = k * kPi / 2;
    SyntheticPose p;
    p.up_product = Eigen::Vector3d::UnitZ();
    p.field_product = Eigen::Vector3d(std::sin(h) * std::cos(dip), std::cos(h) * std::cos(dip),
                                      -std::sin(dip));
    poses.push_back(p);
  }
  Capture capture;
  const std::string csv = SyntheticCapture(q_ps, poses, 0.02, &rng, &capture, true);
  std::vector<AlignPose> parsed;
  ASSERT_TRUE(ParsePosesCsv(csv, "POSES.csv", &parsed).ok());
  ASSERT_EQ(parsed.size(), 4u);
  EXPECT_TRUE(parsed[0].has_field);
  AlignResult r;
  const Status s = AlignMounting(capture, parsed, "POSES.csv", NoiseOnlyOptions(), &r);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.field_pairs, 4);
  const Eigen::Vector3d d = QuatToRotationVector<double>(
      QuatMultiply(q_ps, QuatConjugate<double>(r.q_product_sensor)));
  EXPECT_LT(d.dot(r.covariance_product.inverse() * d), 16.27);
  // The mag noise (0.2 uT of 50 uT over 180 samples) bounds the rotation about up.
  EXPECT_LT(d.norm() * kDeg, 0.05);
  // Without the field columns the same poses are degenerate.
  Capture capture2;
  const std::string csv2 = SyntheticCapture(q_ps, poses, 0.02, &rng, &capture2, false);
  ASSERT_TRUE(ParsePosesCsv(csv2, "POSES.csv", &parsed).ok());
  const Status refused = AlignMounting(capture2, parsed, "POSES.csv", NoiseOnlyOptions(), &r);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidInput);
  EXPECT_NE(refused.message().find("do not constrain all three axes"), std::string::npos)
      << refused.message();
  EXPECT_NE(refused.message().find("mx,my,mz"), std::string::npos) << refused.message();
}

TEST(AlignMounting, RefusesParallelAndAntiparallelUpDirections) {
  std::mt19937_64 rng(5);
  const Quat<double> q_ps = AngleAxisToQuat<double>(Eigen::Vector3d(0, 0, 1), 0.3);
  // Up, down and up tilted by 2 deg: one line within 5 deg.
  const std::vector<SyntheticPose> poses = {
      {Eigen::Vector3d(0, 0, 1)},
      {Eigen::Vector3d(0, 0, -1)},
      {Eigen::Vector3d(std::sin(2 / kDeg), 0, std::cos(2 / kDeg))}};
  Capture capture;
  const std::string csv = SyntheticCapture(q_ps, poses, 0.02, &rng, &capture, false);
  std::vector<AlignPose> parsed;
  ASSERT_TRUE(ParsePosesCsv(csv, "POSES.csv", &parsed).ok());
  AlignResult r;
  const Status s = AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("do not constrain all three axes"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("within 2 deg"), std::string::npos) << s.message();
  // Tilting the third pose by 30 deg makes it observable.
  std::vector<SyntheticPose> ok = poses;
  ok[2].up_product = Eigen::Vector3d(std::sin(30 / kDeg), 0, std::cos(30 / kDeg));
  const std::string csv_ok = SyntheticCapture(q_ps, ok, 0.02, &rng, &capture, false);
  ASSERT_TRUE(ParsePosesCsv(csv_ok, "POSES.csv", &parsed).ok());
  EXPECT_TRUE(AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &r).ok());
}

TEST(AlignMounting, RefusesANonStaticIntervalNamingItsLine) {
  std::mt19937_64 rng(6);
  const Quat<double> q_ps = QuatIdentity<double>();
  std::vector<SyntheticPose> poses = {{Eigen::Vector3d(0, 0, 1)},
                                      {Eigen::Vector3d(1, 0, 0)},
                                      {Eigen::Vector3d(0, 1, 0)}};
  poses[1].moving = true;
  Capture capture;
  // A comment line before the header shifts the rows: pose 2 is on line 4.
  const std::string csv = "# poses\n" + SyntheticCapture(q_ps, poses, 0.02, &rng, &capture, false);
  std::vector<AlignPose> parsed;
  ASSERT_TRUE(ParsePosesCsv(csv, "POSES.csv", &parsed).ok());
  EXPECT_EQ(parsed[1].line, 4);
  AlignResult r;
  const Status s = AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("POSES.csv:4: pose 2"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("not static"), std::string::npos) << s.message();
}

TEST(AlignMounting, RefusesIntervalsOutsideTheCaptureAndTooShort) {
  std::mt19937_64 rng(7);
  const std::vector<SyntheticPose> poses = {{Eigen::Vector3d(0, 0, 1)}, {Eigen::Vector3d(1, 0, 0)}};
  Capture capture;
  SyntheticCapture(QuatIdentity<double>(), poses, 0.02, &rng, &capture, false);
  const double t_end = capture.Column("t").back();
  std::vector<AlignPose> parsed;
  char text[256];
  std::snprintf(text, sizeof(text), "start,end,ux,uy,uz\n1.1,2.9,0,0,1\n%.9g,%.9g,1,0,0\n",
                t_end - 1.0, t_end + 5.0);
  ASSERT_TRUE(ParsePosesCsv(text, "P.csv", &parsed).ok());
  AlignResult r;
  Status s = AlignMounting(capture, parsed, "P.csv", AlignOptions(), &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("P.csv:3: pose 2"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("outside the capture"), std::string::npos) << s.message();
  ASSERT_TRUE(ParsePosesCsv("start,end,ux,uy,uz\n1.1,1.15,0,0,1\n4.1,5.9,1,0,0\n", "P.csv", &parsed).ok());
  s = AlignMounting(capture, parsed, "P.csv", AlignOptions(), &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("P.csv:2: pose 1"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("samples"), std::string::npos) << s.message();
}

TEST(AlignMounting, QualityGateNamesAPoseWithAWrongUpDirection) {
  std::mt19937_64 rng(8);
  const Quat<double> q_ps = AngleAxisToQuat<double>(Eigen::Vector3d(1, 0, 0), 0.2);
  std::vector<SyntheticPose> poses = {{Eigen::Vector3d(0, 0, 1)},  {Eigen::Vector3d(1, 0, 0)},
                                      {Eigen::Vector3d(0, 1, 0)},  {Eigen::Vector3d(0, 0, -1)},
                                      {Eigen::Vector3d(-1, 0, 0)}, {Eigen::Vector3d(0, -1, 0)}};
  Capture capture;
  std::string csv = SyntheticCapture(q_ps, poses, 0.02, &rng, &capture, false);
  std::vector<AlignPose> parsed;
  ASSERT_TRUE(ParsePosesCsv(csv, "POSES.csv", &parsed).ok());
  AlignResult good;
  ASSERT_TRUE(AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &good).ok());
  EXPECT_TRUE(good.passed());
  EXPECT_TRUE(AlignQualityStatus(good).ok());
  // The fixture's pose 3 is really tilted by 6 deg from what the table says.
  parsed[2].up = Eigen::Vector3d(0, std::cos(6 / kDeg), std::sin(6 / kDeg));
  AlignResult bad;
  ASSERT_TRUE(AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &bad).ok());
  EXPECT_FALSE(bad.passed());
  const Status q = AlignQualityStatus(bad);
  EXPECT_EQ(q.code(), StatusCode::kQualityFailed);
  EXPECT_NE(q.message().find("pose 3 (POSES.csv:4): up residual"), std::string::npos) << q.message();
  // The robust loss keeps the others close: the bad pose carries most of the residual.
  EXPECT_GT(bad.poses[2].up_residual_deg, 4.0);
  // The scatter inflates the covariance (chi2 / dof >> 1).
  EXPECT_GT(bad.covariance_scale, 10.0);
}

TEST(AlignMounting, JsonHoldsTheRotationQuaternionSigmasAndResiduals) {
  std::mt19937_64 rng(9);
  const Quat<double> q_ps = AngleAxisToQuat<double>(Eigen::Vector3d(0, 1, 1).normalized(), 1.0);
  const std::vector<SyntheticPose> poses = {{Eigen::Vector3d(0, 0, 1)},
                                            {Eigen::Vector3d(1, 0, 0)},
                                            {Eigen::Vector3d(0, 1, 1)}};
  Capture capture;
  const std::string csv = SyntheticCapture(q_ps, poses, 0.02, &rng, &capture, false);
  std::vector<AlignPose> parsed;
  ASSERT_TRUE(ParsePosesCsv(csv, "POSES.csv", &parsed).ok());
  AlignResult r;
  ASSERT_TRUE(AlignMounting(capture, parsed, "POSES.csv", AlignOptions(), &r).ok());
  const nlohmann::json j = AlignResultToJson(r, {{"capture", "CAP.csv"}});
  EXPECT_EQ(j["format"], "trimlab-align");
  ASSERT_EQ(j["rotation_matrix"].size(), 9u);
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col)
      EXPECT_DOUBLE_EQ(j["rotation_matrix"][3 * row + col].get<double>(), r.r_product_sensor(row, col));
  // The quaternion is the same rotation as the matrix, and close to the truth.
  Quat<double> q;
  for (int k = 0; k < 4; ++k) q[k] = j["quaternion"][k].get<double>();
  EXPECT_LT((QuatToRotationMatrix(q) - r.r_product_sensor).norm(), 1e-12);
  EXPECT_LT(QuatAngularDistance(q, q_ps) * kDeg, 0.5);
  ASSERT_EQ(j["sigma_deg"].size(), 3u);
  EXPECT_GT(j["sigma_deg"][0].get<double>(), 0.0);
  ASSERT_EQ(j["poses"].size(), 3u);
  EXPECT_EQ(j["poses"][1]["line"], 3);
  EXPECT_TRUE(j["poses"][1]["field_residual_deg"].is_null());
  EXPECT_GE(j["poses"][1]["up_residual_deg"].get<double>(), 0.0);
  EXPECT_EQ(j["inputs"]["capture"], "CAP.csv");
  const std::string html = BuildAlignReport("CAP.csv", "POSES.csv", r).ToHtml();
  EXPECT_NE(html.find("Residual per pose"), std::string::npos);
  // The report opens with the verdict and the checks (value, limit, margin).
  const auto checks = html.find("Quality checks");
  ASSERT_NE(checks, std::string::npos);
  EXPECT_LT(checks, html.find("Residual per pose"));
  EXPECT_NE(html.find("max_up_residual_deg"), std::string::npos);
  ASSERT_EQ(j["quality"]["checks"].size(), r.checks.items().size());
  EXPECT_EQ(j["quality"]["passed"].get<bool>(), r.passed());
}

}  // namespace
}  // namespace trimlab::calib
