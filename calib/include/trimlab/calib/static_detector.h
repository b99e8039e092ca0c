// The one static (rest) detector of the workbench: which samples of a capture were taken with the
// sensor still, judged on moving windows of the accelerometer and, where the capture has one, the
// gyroscope together (docs/models.md, "Static intervals").
//
//   StaticDetectorOptions o;  ...            // window, statistic, limits
//   WindowStatistics w = ComputeWindowStatistics(accel, gyro, o);   // once per capture
//   std::vector<StillInterval> iv = FindStillIntervals(w, accel, gyro, o);  // per set of limits
//
// A window (2 * half_window + 1 samples centred on a sample) is still when
//   * the accelerometer's statistic is below accel_limit, and, when asked for, the sample's
//     |a| lies within accel_norm_tolerance of accel_reference;
//   * with a gyroscope: its window variance norm is below gyro_variance_limit and its window mean
//     within gyro_mean_sigmas per-sample standard deviations of gyro_bias.
// Runs of still samples are optionally grown to the neighbouring samples that still look like the
// same rest, and runs shorter than min_samples are dropped. MeasureInterval gives the same
// statistics for an interval chosen by the caller (a pose of POSES.csv).
// The pipelines set the limits: imu from its rest period (multiples of its variance), mag and
// align from the accelerometer magnitude (a share of |a|) and the capture's quietest gyroscope
// windows (QuietLevel).
#pragma once

#include <cstddef>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace trimlab::calib {

// What the accelerometer's stillness is judged by.
enum class StillnessStatistic {
  kVarianceNorm,  // |(var_x, var_y, var_z)| of the window (input units squared)
  kRelativeStd,   // sqrt(var_x + var_y + var_z) / accel_reference (a share of |a|)
};
const char* StillnessStatisticName(StillnessStatistic statistic);  // "variance_norm", ...

struct StaticDetectorOptions {
  std::size_t half_window = 2;  // windows of 2 * half_window + 1 samples, centred
  // Samples closer than half_window to either end: judged on the truncated window (true) or
  // never still (false: a full window is needed).
  bool truncated_edges = false;
  StillnessStatistic statistic = StillnessStatistic::kVarianceNorm;
  double accel_limit = 0;      // still when the accelerometer's statistic is below this
  double accel_reference = 1;  // kRelativeStd: the magnitude the deviation is a share of
  // Also require |a_i| within accel_norm_tolerance * accel_reference of accel_reference
  // (0: not checked).
  double accel_norm_tolerance = 0;
  // Gyroscope, used only when one is given.
  double gyro_variance_limit = std::numeric_limits<double>::infinity();
  double gyro_mean_sigmas = std::numeric_limits<double>::infinity();
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();   // centre of the mean test
  Eigen::Vector3d gyro_sigma = Eigen::Vector3d::Ones();  // per-sample, for mean test and growing
  // Growing: each run is extended sample by sample while every axis stays within grow_sigmas
  // standard deviations (accel_sigma, gyro_sigma) of the run's mean, at most max_grow samples on
  // each side and never into the neighbouring run. 0 disables it.
  double grow_sigmas = 0;
  Eigen::Vector3d accel_sigma = Eigen::Vector3d::Ones();
  std::size_t max_grow = 0;
  std::size_t min_samples = 1;  // shorter runs (after growing) are dropped
};

// Per-sample window statistics (0 where a sample's window is incomplete and edges are not
// truncated). `accel` holds the statistic of options.statistic.
struct WindowStatistics {
  StillnessStatistic statistic = StillnessStatistic::kVarianceNorm;
  std::size_t half_window = 0;
  std::vector<float> accel;
  std::vector<float> gyro_variance;  // empty without a gyroscope
  std::vector<float> gyro_deviation; // max over axes |window mean - gyro_bias| / gyro_sigma
  bool full(std::size_t i) const;    // the window of sample i is complete
};

// A still period, samples [begin, end).
struct StillInterval {
  std::size_t begin = 0, end = 0;
  std::size_t samples() const { return end - begin; }
};

// `gyro` may be null (accelerometer only); otherwise it has accel.size() samples.
WindowStatistics ComputeWindowStatistics(const std::vector<Eigen::Vector3d>& accel,
                                         const std::vector<Eigen::Vector3d>* gyro,
                                         const StaticDetectorOptions& options);
// The still intervals in time order, for the limits in `options` (the window and statistic must
// be those `stats` was computed with).
std::vector<StillInterval> FindStillIntervals(const WindowStatistics& stats,
                                              const std::vector<Eigen::Vector3d>& accel,
                                              const std::vector<Eigen::Vector3d>* gyro,
                                              const StaticDetectorOptions& options);
// Both steps at once.
std::vector<StillInterval> DetectStill(const std::vector<Eigen::Vector3d>& accel,
                                       const std::vector<Eigen::Vector3d>* gyro,
                                       const StaticDetectorOptions& options);

// The statistics of samples [begin, end) of one interval (at least 2 samples).
struct IntervalStillness {
  int samples = 0;
  Eigen::Vector3d accel_mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d accel_covariance = Eigen::Matrix3d::Zero();  // sample covariance
  double accel_relative_std = 0;  // sqrt(trace covariance) / |mean|
  bool has_gyro = false;
  Eigen::Vector3d gyro_mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d gyro_covariance = Eigen::Matrix3d::Zero();
  double gyro_variance_norm = 0;  // |diagonal of gyro_covariance|
};
IntervalStillness MeasureInterval(const std::vector<Eigen::Vector3d>& accel,
                                  const std::vector<Eigen::Vector3d>* gyro, std::size_t begin,
                                  std::size_t end);

// The q-quantile of the complete windows' values (the capture's quiet level for q = 0.05), at
// least `floor`.
double QuietLevel(const WindowStatistics& stats, const std::vector<float>& values, double q,
                  double floor);
// The smallest variance norm that counts for the readings: the rounding noise sqrt(3) / 12 of
// integer data (counts), 0 otherwise.
double QuantisationVarianceFloor(const std::vector<Eigen::Vector3d>& v);

}  // namespace trimlab::calib
