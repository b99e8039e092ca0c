// Orientation filter on inline simulated motion (tests/estimators/orientation_motion.h): wrong
// start, gyroscope bias, magnet rejection and recovery, sample-rate change, float vs double,
// allocation-free updates, NEES consistency (Monte Carlo, chi-square band).
#include "trimlab/estimators/orientation_filter.h"

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "orientation_motion.h"
#include "trimlab/estimators/types.h"

namespace trimlab {
namespace {

using trimlab_test::AngleDeg;
using trimlab_test::MotionConfig;
using trimlab_test::MotionGenerator;
using trimlab_test::Sample;

constexpr double kDeg = trimlab::kRadPerDeg;

// Parameters matched to the generator's noise (white noise, no linear acceleration): the filter's
// model is then exact, apart from the accelerometer low-pass (off here).
OrientationFilterParams<double> MatchedParams(const MotionConfig& c) {
  OrientationFilterParams<double> p;
  p.gyro_noise_density = c.gyro_noise_density;
  p.gyro_rate_noise = 0.0;
  p.gyro_bias_random_walk = std::max(c.bias_random_walk, 1e-7);
  p.accel_noise = c.accel_noise_density * std::sqrt(c.rate_hz);
  p.accel_filter_tau = 0.0;
  p.accel_gate = 1e3;
  p.mag_noise = c.mag_noise_density * std::sqrt(c.rate_hz);
  return p;
}

TEST(OrientationFilter, AlignsFromFirstSampleAndTracks) {
  MotionConfig c;
  MotionGenerator gen(c);
  OrientationFilter<double> f(OrientationFilterParams<double>::Default(), gen.dt());
  Sample s = gen.Next();
  f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
  EXPECT_TRUE(f.flags() & kOrientationInitialised);
  // One sample of accelerometer and magnetometer noise: tilt sigma = accel noise / g, heading
  // sigma = mag noise / horizontal field (plus the tilt's leak through the dip); 4 sigma.
  const double sq = std::sqrt(c.rate_hz);
  const double tilt_sigma = c.accel_noise_density * sq / c.gravity;
  const double heading_sigma = c.mag_noise_density * sq / (c.field_ut * std::cos(c.dip_deg * kDeg)) +
                               tilt_sigma * std::tan(c.dip_deg * kDeg);
  EXPECT_LT(AngleDeg(f.quaternion(), s.q_true),
            4.0 * std::hypot(tilt_sigma, heading_sigma) / kDeg);
  double worst = 0;
  for (int i = 0; i < 6000; ++i) {
    s = gen.Next();
    f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
    worst = std::max(worst, AngleDeg(f.quaternion(), s.q_true));
  }
  EXPECT_LT(worst, 2.0);
}

TEST(OrientationFilter, ConvergesFromWrongStart) {
  MotionConfig c;
  c.seed = 3;
  MotionGenerator gen(c);
  OrientationFilter<double> f(OrientationFilterParams<double>::Default(), gen.dt());
  Sample s = gen.Next();
  f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
  // Knock the attitude 50 deg off (tilt and heading) and say so in the covariance.
  OrientationFilterState<double> st = f.state();
  st.q_earth_inertial =
      trimlab_test::QMul(trimlab_test::QExp(Eigen::Vector3d(0.5, -0.4, 0.6)), st.q_earth_inertial);
  st.covariance.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * 1.0;
  f.set_state(st);
  ASSERT_GT(AngleDeg(f.quaternion(), s.q_true), 45.0);
  for (int i = 0; i < 3000; ++i) {
    s = gen.Next();
    f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
  }
  EXPECT_LT(AngleDeg(f.quaternion(), s.q_true), 2.0);
  // The 6-axis filter converges in tilt (heading is unobservable).
  OrientationFilter<double> g(OrientationFilterParams<double>::Default(), gen.dt());
  s = gen.Next();
  g.UpdateImu(s.gyro, s.accel, gen.dt());
  st = g.state();
  st.q_earth_inertial = trimlab_test::QMul(trimlab_test::QExp(Eigen::Vector3d(0.7, 0.3, 0)),
                                           st.q_earth_inertial);
  st.covariance.topLeftCorner<2, 2>() = Eigen::Matrix2d::Identity() * 1.0;
  g.set_state(st);
  ASSERT_GT(trimlab_test::InclinationErrorDeg(g.quaternion(), s.q_true), 40.0);
  for (int i = 0; i < 3000; ++i) {
    s = gen.Next();
    g.UpdateImu(s.gyro, s.accel, gen.dt());
  }
  EXPECT_LT(trimlab_test::InclinationErrorDeg(g.quaternion(), s.q_true), 1.0);
}

TEST(OrientationFilter, EstimatesKnownGyroBias) {
  for (int mode = 0; mode < 2; ++mode) {  // 0: rest then motion, 1: motion only (no rest)
    MotionConfig c;
    c.seed = 5 + mode;
    c.rest_s = mode == 0 ? 10.0 : 0.0;
    c.bias = Eigen::Vector3d(0.8, -0.5, 0.3) * kDeg;
    MotionGenerator gen(c);
    OrientationFilter<double> f(OrientationFilterParams<double>::Default(), gen.dt());
    bool saw_rest = false;
    for (int i = 0; i < 9000; ++i) {
      const Sample s = gen.Next();
      f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
      if (mode == 0 && s.t < c.rest_s) saw_rest |= f.rest();
      if (mode == 0 && s.t > 9.5 && s.t < 10.0) {
        // At the end of the rest the bias is measured directly (gyro noise averaged over ~8 s).
        EXPECT_LT((f.gyro_bias() - c.bias).norm(), 0.02 * kDeg) << "t=" << s.t;
      }
    }
    if (mode == 0) {
      EXPECT_TRUE(saw_rest);
    }
    // Through motion (inclination and its cross-covariance with the bias): all three axes.
    EXPECT_LT((f.gyro_bias() - c.bias).norm(), 0.05 * kDeg) << "mode " << mode;
    // The reported uncertainty covers the error.
    const Eigen::Vector3d sigma = f.covariance().bottomRightCorner<3, 3>().diagonal().cwiseSqrt();
    EXPECT_TRUE(((f.gyro_bias() - c.bias).cwiseAbs().array() < 4.0 * sigma.array()).all());
  }
}

TEST(OrientationFilter, RejectsMagnetAndRecovers) {
  MotionConfig c;
  c.seed = 7;
  c.disturbance_ut = Eigen::Vector3d(25.0, -20.0, 10.0);
  c.disturbance_start = 30.0;
  c.disturbance_end = 45.0;
  MotionGenerator gen(c);
  OrientationFilter<double> f(OrientationFilterParams<double>::Default(), gen.dt());
  // The same motion without any magnetometer correction during the disturbance shows what the
  // filter must not follow: the disturbed field's heading.
  double worst_during = 0, worst_after = 0;
  bool flagged = false, rejected = false;
  for (int i = 0; i < 7000; ++i) {
    const Sample s = gen.Next();
    f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
    if (s.t > 20.0 && s.t < 29.0) {
      ASSERT_TRUE(f.flags() & kOrientationMagReference);
      EXPECT_FALSE(f.mag_disturbed()) << "t=" << s.t;
    }
    if (s.t > 30.5 && s.t < 45.0) {
      flagged |= (f.flags() & kOrientationMagDisturbed) != 0;
      rejected |= (f.flags() & kOrientationMagRejected) != 0;
      EXPECT_TRUE(f.mag_disturbed()) << "t=" << s.t;
      worst_during = std::max(worst_during, trimlab_test::HeadingErrorDeg(f.quaternion(), s.q_true));
    }
    if (s.t > 55.0) {
      EXPECT_FALSE(f.mag_disturbed()) << "t=" << s.t;
      worst_after = std::max(worst_after, AngleDeg(f.quaternion(), s.q_true));
    }
  }
  EXPECT_TRUE(flagged);
  EXPECT_TRUE(rejected);
  // The disturbance turns the field's heading by tens of degrees; the gyroscope holds it.
  EXPECT_LT(worst_during, 1.5);
  EXPECT_LT(worst_after, 1.5);
}

TEST(OrientationFilter, HandlesSampleRateChange) {
  MotionConfig c;
  c.seed = 11;
  MotionGenerator gen(c);
  OrientationFilter<double> f(OrientationFilterParams<double>::Default(), gen.dt());
  double worst = 0;
  for (int phase = 0; phase < 3; ++phase) {
    const double hz = phase == 0 ? 100.0 : phase == 1 ? 400.0 : 50.0;
    gen.set_rate(hz);
    for (int i = 0; i < static_cast<int>(20 * hz); ++i) {
      const Sample s = gen.Next();
      f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
      if (phase > 0 || s.t > 2.0) worst = std::max(worst, AngleDeg(f.quaternion(), s.q_true));
    }
    EXPECT_DOUBLE_EQ(f.coefficients().dt, 1.0 / hz);
  }
  EXPECT_LT(worst, 2.0);
}

// Float against double over 60 s with a rest (rest detection, bias update), linear acceleration
// and a magnetic disturbance (reference learning, rejection, recovery), so every discrete
// decision is exercised. Float rounds each strapdown step at about 2^-24 ~ 6e-8 rad; as a random
// walk over 6000 steps that is 6e-8 * sqrt(6000) ~ 5e-6 rad ~ 3e-4 deg, and the corrections keep
// both precisions on the same measurements. A decision taken one sample apart (a duration summed
// in float reaching its threshold a sample late) costs 0.05-0.3 deg for a while: the tolerance,
// 0.005 deg (about 15 times the rounding walk), tells the two apart.
TEST(OrientationFilter, FloatAgreesWithDouble) {
  MotionConfig c;
  c.seed = 13;
  c.rest_s = 3.0;
  c.linear_accel = 1.0;
  c.disturbance_ut = Eigen::Vector3d(20.0, -15.0, 5.0);
  c.disturbance_start = 30.0;
  c.disturbance_end = 35.0;
  MotionGenerator gen(c);
  OrientationFilter<double> fd(OrientationFilterParams<double>::Default(), gen.dt());
  OrientationFilter<float> ff(OrientationFilterParams<double>::Default().cast<float>(),
                              static_cast<float>(gen.dt()));
  double worst = 0, worst_bias = 0;
  uint32_t seen = 0;
  int flag_mismatches = 0;
  for (int i = 0; i < 6000; ++i) {
    const Sample s = gen.Next();
    fd.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
    ff.UpdateMarg(s.gyro.cast<float>(), s.accel.cast<float>(), s.mag.cast<float>(),
                  static_cast<float>(gen.dt()));
    worst = std::max(worst, AngleDeg(fd.quaternion(), ff.quaternion().cast<double>().normalized()));
    worst_bias = std::max(worst_bias, (fd.gyro_bias() - ff.gyro_bias().cast<double>()).norm());
    seen |= fd.flags();
    if (fd.flags() != ff.flags()) ++flag_mismatches;
  }
  EXPECT_TRUE(seen & kOrientationRest);
  EXPECT_TRUE(seen & kOrientationMagRejected);
  EXPECT_EQ(flag_mismatches, 0);       // every decision on the same sample
  EXPECT_LT(worst, 0.005);             // deg
  EXPECT_LT(worst_bias, 1e-4 * kDeg);  // rad/s
}

TEST(OrientationFilter, UpdateDoesNotAllocate) {
  MotionConfig c;
  c.rest_s = 3.0;  // exercise the rest (bias) update too
  c.disturbance_ut = Eigen::Vector3d(40, 0, 0);
  c.disturbance_start = 8.0;
  c.disturbance_end = 9.0;
  MotionGenerator gen(c);
  OrientationFilter<double> fd(OrientationFilterParams<double>::Default(), gen.dt());
  OrientationFilter<float> ff(OrientationFilterParams<float>::Default(), static_cast<float>(gen.dt()));
  uint32_t seen = 0;
  for (int i = 0; i < 1200; ++i) {
    const Sample s = gen.Next();
    const Eigen::Vector3f g = s.gyro.cast<float>(), a = s.accel.cast<float>(), m = s.mag.cast<float>();
    TRIMLAB_EXPECT_NO_MALLOC({
      fd.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
      fd.UpdateImu(s.gyro, s.accel, gen.dt());
      ff.UpdateMarg(g, a, m, static_cast<float>(gen.dt()));
    });
    seen |= fd.flags() | ff.flags();
  }
  EXPECT_TRUE(seen & kOrientationRest);
  EXPECT_TRUE(seen & kOrientationMagUsed);
}

TEST(OrientationFilter, OddInputBecomesAFlag) {
  OrientationFilter<double> f(OrientationFilterParams<double>::Default(), 0.01);
  const Eigen::Vector3d g(0.01, 0, 0), a(0, 0, 9.81), m(0, 20, -40);
  f.UpdateMarg(g, Eigen::Vector3d::Zero(), m, 0.01);  // zero accelerometer: not initialised
  EXPECT_TRUE(f.flags() & kOrientationInvalidInput);
  EXPECT_FALSE(f.flags() & kOrientationInitialised);
  f.UpdateMarg(g, a, m, 0.01);
  EXPECT_TRUE(f.flags() & kOrientationInitialised);
  f.UpdateMarg(Eigen::Vector3d(NAN, 0, 0), a, m, 0.01);
  EXPECT_TRUE(f.flags() & kOrientationInvalidInput);
  f.UpdateMarg(g, a, Eigen::Vector3d(INFINITY, 0, 0), 0.01);
  f.UpdateMarg(g, a, m, -1.0);
  EXPECT_TRUE(f.quaternion().allFinite());
  EXPECT_TRUE(f.covariance().allFinite());
  EXPECT_NEAR(f.quaternion().norm(), 1.0, 1e-9);
}

// NEES of the attitude error (3, earth frame) and of the gyroscope bias error (3) against the
// filter's covariance over 24 Monte Carlo runs with the model matched to the generator. Per
// checkpoint the sum over runs of a consistent filter's NEES is chi-square with 3 * 24 degrees of
// freedom; with 5 checkpoints and 2 blocks (10 tests) each test uses the two-sided 99.9% band, so
// a consistent filter fails with probability below 1% (Bonferroni), while a covariance off by a
// factor of two (mean NEES 1.5 or 6 instead of 3) falls outside the band [1.6, 4.9] every time.
// The 200-run figures with narrower bands: bench_filter_consistency (docs/filters.md).
TEST(OrientationFilter, NeesConsistentOnSimulatedMotion) {
  constexpr int kRuns = 24;
  constexpr int kCheckpoints = 5;  // t = 10, 15, 20, 25, 30 s
  constexpr int kTests = 2 * kCheckpoints;
  std::vector<double> nees_att(kCheckpoints, 0.0), nees_bias(kCheckpoints, 0.0);
  for (int run = 0; run < kRuns; ++run) {
    MotionConfig c;
    c.seed = 100 + run;
    c.bias_random_walk = 1e-4;
    c.bias = Eigen::Vector3d(0.3, -0.2, 0.1) * kDeg;
    MotionGenerator gen(c);
    OrientationFilterParams<double> p = MatchedParams(c);
    p.gyro_bias_sigma_init = 0.5 * kDeg;
    OrientationFilter<double> f(p, gen.dt());
    for (int i = 1; i <= 3000; ++i) {
      const Sample s = gen.Next();
      f.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
      if (i % 500 != 0 || i < 1000) continue;
      const int j = i / 500 - 2;
      const Eigen::Vector3d e = trimlab_test::ErrorEarth(s.q_true, f.quaternion());
      nees_att[j] += e.dot(f.covariance().topLeftCorner<3, 3>().ldlt().solve(e));
      const Eigen::Vector3d eb = s.bias_true - f.gyro_bias();
      nees_bias[j] += eb.dot(f.covariance().bottomRightCorner<3, 3>().ldlt().solve(eb));
    }
  }
  const double alpha = 0.01 / kTests;  // two-sided, per test
  const double dof = 3.0 * kRuns;
  const double lo = trimlab_test::ChiSquareQuantile(0.5 * alpha, dof);
  const double hi = trimlab_test::ChiSquareQuantile(1.0 - 0.5 * alpha, dof);
  for (int j = 0; j < kCheckpoints; ++j) {
    std::printf("t = %d s: mean NEES attitude %.2f, bias %.2f (band %.2f .. %.2f)\n", 10 + 5 * j,
                nees_att[j] / kRuns, nees_bias[j] / kRuns, lo / kRuns, hi / kRuns);
    EXPECT_GT(nees_att[j], lo) << "checkpoint " << j;
    EXPECT_LT(nees_att[j], hi) << "checkpoint " << j;
    EXPECT_GT(nees_bias[j], lo) << "checkpoint " << j;
    EXPECT_LT(nees_bias[j], hi) << "checkpoint " << j;
  }
}

// The chi-square quantiles the consistency checks use (Wilson-Hilferty) against exact values
// (inverse of the regularised incomplete gamma function): within 0.3 % down to the 0.05 % tails.
TEST(OrientationFilter, ChiSquareQuantilesMatchExactValues) {
  EXPECT_NEAR(trimlab_test::NormalQuantile(0.975), 1.959964, 1e-6);
  const struct {
    double p, dof, exact;
  } cases[] = {{0.025, 72, 50.4279},   {0.975, 72, 97.3531},   {0.0005, 72, 38.9177},
               {0.9995, 72, 118.1289}, {0.025, 600, 534.0186}, {0.975, 600, 669.7692}};
  for (const auto& c : cases) {
    EXPECT_NEAR(trimlab_test::ChiSquareQuantile(c.p, c.dof), c.exact, 3e-3 * c.exact)
        << "p " << c.p << " dof " << c.dof;
  }
}

}  // namespace
}  // namespace trimlab
