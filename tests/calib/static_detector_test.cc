// The one static detector (calib/static_detector.h) on simulated captures: the still intervals
// the simulator made are found (and nothing else), the gyroscope catches a turn about gravity the
// accelerometer cannot see, the relative statistic with truncated edges finds a rest at the very
// start, and the interval statistics match their definitions.
#include "trimlab/calib/static_detector.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::calib {
namespace {

struct Signals {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> accel, gyro;
};

Signals FromCapture(const Capture& c) {
  Signals s;
  s.t = c.Column("t");
  const Triad a = c.GetTriad('a'), g = c.GetTriad('g');
  for (std::size_t i = 0; i < c.num_samples(); ++i) {
    s.accel.push_back(a[i]);
    s.gyro.push_back(g[i]);
  }
  return s;
}

// Options from the first `rest` samples (known still): limits at 5 times their variance norms.
StaticDetectorOptions FromRest(const Signals& s, std::size_t rest, std::size_t half) {
  auto stats = [&](const std::vector<Eigen::Vector3d>& v, Eigen::Vector3d* mean) {
    *mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < rest; ++i) *mean += v[i];
    *mean /= double(rest);
    Eigen::Vector3d var = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < rest; ++i) var += (v[i] - *mean).cwiseAbs2();
    return Eigen::Vector3d(var / double(rest - 1));
  };
  Eigen::Vector3d am, gm;
  const Eigen::Vector3d av = stats(s.accel, &am), gv = stats(s.gyro, &gm);
  StaticDetectorOptions o;
  o.half_window = half;
  o.accel_limit = 5.0 * av.norm();
  o.gyro_variance_limit = 5.0 * gv.norm();
  o.gyro_mean_sigmas = 3.0;
  o.gyro_bias = gm;
  o.gyro_sigma = gv.cwiseSqrt();
  o.accel_sigma = av.cwiseSqrt();
  o.min_samples = 100;
  return o;
}

TEST(StaticDetector, FindsTheSimulatedStillIntervalsAndNothingElse) {
  sim::SimConfig config;
  ASSERT_TRUE(sim::ScenarioConfig("imu-poses", 2, &config).ok());
  config.motion.num_poses = 12;
  Capture capture;
  sim::SimTruth truth;
  ASSERT_TRUE(sim::Simulate(config, &capture, &truth).ok());
  const Signals s = FromCapture(capture);
  const double rate = capture.SampleRateHz();
  StaticDetectorOptions o = FromRest(s, static_cast<std::size_t>(20 * rate), 50);
  o.grow_sigmas = 4.0;
  o.max_grow = 100;
  const std::vector<StillInterval> found = DetectStill(s.accel, &s.gyro, o);
  ASSERT_EQ(found.size(), truth.static_intervals.size());
  for (std::size_t k = 0; k < found.size(); ++k) {
    const auto& [start, end] = truth.static_intervals[k];
    // Inside the true still period (growing reaches a few samples into the smooth start of a
    // minimum-jerk motion, which moves less than the noise there), and
    // covering most of it.
    EXPECT_GE(s.t[found[k].begin], start - 0.1) << k;
    EXPECT_LE(s.t[found[k].end - 1], end + 0.1) << k;
    EXPECT_GT(s.t[found[k].end - 1] - s.t[found[k].begin], 0.8 * (end - start)) << k;
  }
  // The statistics are those of the window: at rest the accelerometer's is about its noise.
  const WindowStatistics w = ComputeWindowStatistics(s.accel, &s.gyro, o);
  EXPECT_EQ(w.statistic, StillnessStatistic::kVarianceNorm);
  EXPECT_FALSE(w.full(0));
  EXPECT_EQ(w.accel[0], 0.0f);
  EXPECT_LT(w.accel[1000], o.accel_limit);
  // Growing only extends: without it every interval is inside the grown one.
  StaticDetectorOptions plain = o;
  plain.grow_sigmas = 0;
  const std::vector<StillInterval> ungrown = DetectStill(s.accel, &s.gyro, plain);
  ASSERT_EQ(ungrown.size(), found.size());
  for (std::size_t k = 0; k < found.size(); ++k) {
    EXPECT_LE(found[k].begin, ungrown[k].begin);
    EXPECT_GE(found[k].end, ungrown[k].end);
  }
}

TEST(StaticDetector, TheGyroscopeCatchesATurnAboutGravity) {
  // The sensor lies flat for 60 s and turns slowly about the vertical (0.3 rad/s) from 20 to 40 s:
  // the accelerometer reads the same throughout; only the gyroscope sees the turn.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  Signals s;
  const double rate = 100.0;
  for (int i = 0; i < 6000; ++i) {
    const double t = i / rate;
    s.t.push_back(t);
    s.accel.push_back(Eigen::Vector3d(0, 0, 9.81) + 0.01 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
    const double wz = t >= 20.0 && t < 40.0 ? 0.3 : 0.0;
    s.gyro.push_back(Eigen::Vector3d(0.01, -0.02, 0.005 + wz) +
                     0.003 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
  }
  const StaticDetectorOptions o = FromRest(s, 1500, 50);
  const std::vector<StillInterval> accel_only = DetectStill(s.accel, nullptr, o);
  ASSERT_EQ(accel_only.size(), 1u);
  EXPECT_EQ(accel_only[0].samples(), 6000u - 100u);
  const std::vector<StillInterval> both = DetectStill(s.accel, &s.gyro, o);
  ASSERT_EQ(both.size(), 2u);
  EXPECT_NEAR(s.t[both[0].end], 20.0, 0.6);
  EXPECT_NEAR(s.t[both[1].begin], 40.0, 0.6);
  // The turn's windows: variance at rest level, but the mean far from the bias.
  const WindowStatistics w = ComputeWindowStatistics(s.accel, &s.gyro, o);
  EXPECT_LT(w.gyro_variance[3000], o.gyro_variance_limit);
  EXPECT_GT(w.gyro_deviation[3000], 50.0);
  EXPECT_LT(w.gyro_deviation[1000], 3.0);
}

TEST(StaticDetector, RelativeStatisticWithTruncatedEdgesFindsARestAtTheStart) {
  // Still from the first sample for 5 s, shaken for 2 s, still again: the relative standard
  // deviation (a share of |a|) on truncated windows starts the first interval at sample 0.
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<Eigen::Vector3d> a;
  for (int i = 0; i < 1000; ++i) {
    const double shake = i >= 500 && i < 700 ? 2.0 * std::sin(0.9 * i) : 0.0;
    a.push_back(Eigen::Vector3d(shake, 0, 9.81) + 0.005 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
  }
  StaticDetectorOptions o;
  o.half_window = 12;
  o.truncated_edges = true;
  o.statistic = StillnessStatistic::kRelativeStd;
  o.accel_reference = 9.81;
  o.accel_limit = 0.01;
  o.accel_norm_tolerance = 0.05;
  o.min_samples = 25;
  const std::vector<StillInterval> iv = DetectStill(a, nullptr, o);
  ASSERT_EQ(iv.size(), 2u);
  EXPECT_EQ(iv[0].begin, 0u);
  EXPECT_NEAR(double(iv[0].end), 500.0, 13.0);
  EXPECT_NEAR(double(iv[1].begin), 700.0, 13.0);
  EXPECT_EQ(iv[1].end, 1000u);
  // The statistic at rest: sqrt(3) * 0.005 / 9.81.
  const WindowStatistics w = ComputeWindowStatistics(a, nullptr, o);
  EXPECT_NEAR(w.accel[100], std::sqrt(3.0) * 0.005 / 9.81, 3e-4);
  EXPECT_GT(w.accel[0], 0.0f);
  // Without truncated edges the first and last samples are never still.
  o.truncated_edges = false;
  const std::vector<StillInterval> full = DetectStill(a, nullptr, o);
  ASSERT_EQ(full.size(), 2u);
  EXPECT_EQ(full[0].begin, 12u);
  EXPECT_EQ(full[1].end, 1000u - 12u);
}

TEST(StaticDetector, IntervalStatisticsMatchTheirDefinitions) {
  const std::vector<Eigen::Vector3d> a = {{0, 0, 9}, {0, 0, 11}, {0, 2, 10}, {0, -2, 10}};
  const std::vector<Eigen::Vector3d> g = {{1, 0, 0}, {-1, 0, 0}, {1, 0, 0}, {-1, 0, 0}};
  const IntervalStillness m = MeasureInterval(a, &g, 0, 4);
  EXPECT_EQ(m.samples, 4);
  EXPECT_LT((m.accel_mean - Eigen::Vector3d(0, 0, 10)).norm(), 1e-15);
  // Sample variances: y (0 + 0 + 4 + 4) / 3, z (1 + 1 + 0 + 0) / 3.
  EXPECT_NEAR(m.accel_covariance(1, 1), 8.0 / 3.0, 1e-14);
  EXPECT_NEAR(m.accel_covariance(2, 2), 2.0 / 3.0, 1e-14);
  EXPECT_NEAR(m.accel_relative_std, std::sqrt(10.0 / 3.0) / 10.0, 1e-14);
  ASSERT_TRUE(m.has_gyro);
  EXPECT_NEAR(m.gyro_variance_norm, 4.0 / 3.0, 1e-14);
  EXPECT_FALSE(MeasureInterval(a, nullptr, 0, 4).has_gyro);
  EXPECT_EQ(MeasureInterval(a, nullptr, 3, 2).samples, 0);
  // Counts carry the rounding floor; SI values none.
  EXPECT_NEAR(QuantisationVarianceFloor({{1, 2, 3}, {4, 5, 6}}), std::sqrt(3.0) / 12.0, 1e-15);
  EXPECT_EQ(QuantisationVarianceFloor({{1, 2, 3}, {4, 5.5, 6}}), 0.0);
}

}  // namespace
}  // namespace trimlab::calib
