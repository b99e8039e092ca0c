// Internal pieces of the accelerometer / gyroscope calibration (calib/imu_calibration.h), shared
// by imu_detect.cc (static intervals), imu_initial.cc (closed-form starting values), imu_fit.cc
// (the Ceres problems: the only translation unit that instantiates the cost functions) and
// imu_calibration.cc (the pipeline).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "trimlab/calib/imu_calibration.h"
#include "trimlab/calib/static_detector.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/imu_model.h"

namespace trimlab::calib::imu_internal {

// The capture's columns copied into contiguous arrays.
struct Signals {
  std::size_t n = 0;
  double t0 = 0;          // time of the first sample (s, capture time)
  std::vector<double> t;  // time since t0 (s)
  std::vector<Eigen::Vector3d> accel, gyro;  // raw
  std::vector<double> temp;                  // empty without a temp column
  bool has_gyro = false;
};

Status ExtractSignals(const Capture& capture, bool need_gyro, Signals* signals);

// Moving-window statistics (the static detector's, calib/static_detector.h), computed once and
// thresholded per multiplier.
struct WindowStats {
  std::size_t half = 0;      // window = 2 * half + 1 samples, centred
  std::size_t rest_end = 0;  // samples [0, rest_end) are the initial rest
  // accel: |per-axis variance| of the window centred at i (0 at edges); gyro_variance likewise;
  // gyro_deviation: max over axes of |window mean - rest bias| / per-sample sigma.
  WindowStatistics windows;
  double rest_accel_var = 0;     // the same norms over the whole rest period
  double rest_gyro_var = 0;
  Eigen::Vector3d rest_gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d rest_accel_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_sigma = Eigen::Vector3d::Zero();  // per-sample, raw units
  Eigen::Vector3d gyro_sigma = Eigen::Vector3d::Zero();
  // Before the rounding-noise floor of integer data.
  Eigen::Vector3d accel_sigma_unfloored = Eigen::Vector3d::Zero();
};

// The detector's options for a multiplier of the rest variances (window, limits, growing).
StaticDetectorOptions DetectorOptions(const WindowStats& stats, double rate_hz,
                                      const ImuCalibrationOptions& options, double multiplier);

// Checks that the capture starts with a still rest period and computes the window statistics.
Status ComputeWindowStats(const Signals& s, double rate_hz, const ImuCalibrationOptions& options,
                          WindowStats* stats);

// The static intervals at one multiplier (time order; the first holds the initial rest).
std::vector<StaticInterval> DetectIntervals(const Signals& s, const WindowStats& stats,
                                            double rate_hz, const ImuCalibrationOptions& options,
                                            double multiplier);

// Clipped samples (a pile-up at an axis' extreme value) inside the intervals (accelerometer) or
// from the first interval to the last (gyroscope): kInvalidInput naming the axis, the value and
// where. `pose_outlier_sigmas`: |norm residual| / sigma of each interval after the accelerometer
// fit (tells a clipped pose of a sub-count-quiet sensor from one that merely sits on one count).
Status CheckSaturation(const Signals& s, const std::vector<StaticInterval>& intervals,
                       const Eigen::Vector3d& accel_rest_sigma,
                       const std::vector<double>& pose_outlier_sigmas);

// x' = scale .* (x - center): the change of variables that puts every fit near identity.
struct Normalization {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return scale.cwiseProduct(x - center); }
};

// ---- closed-form starting values (imu_initial.cc)

// Ellipsoid through the interval means: |U (m - offset)| = g with U upper triangular (= Ta Ka).
// False when the means do not determine a proper ellipsoid (then use FitSphere).
bool FitEllipsoid(const std::vector<Eigen::Vector3d>& means, double gravity, Eigen::Matrix3d* u,
                  Eigen::Vector3d* offset);
// Sphere |m - center| = radius (least squares, linear). False with fewer than 4 usable means.
bool FitSphere(const std::vector<Eigen::Vector3d>& means, Eigen::Vector3d* center, double* radius);
// Fixture: m_i = offset + N g u_i solved linearly for N (3x3) and offset; M = N^-1.
bool FitFixtureLinear(const std::vector<Eigen::Vector3d>& means,
                      const std::vector<Eigen::Vector3d>& gravity_fixture, Eigen::Matrix3d* m,
                      Eigen::Vector3d* offset);

// The common gyroscope scale (calibrated unit per raw unit) that best carries each gravity
// direction u_from[i] onto u_to[i] by the rotation vector scale * raw_rotation[i] (the bias-free
// raw rate summed over the motion): a grid over log scale around the median of the per-motion
// ratios (angle between the directions) / |raw rotation|, refined by golden section. 0 when no
// motion turns gravity by more than 20 degrees.
double GyroScaleGuess(const std::vector<Eigen::Vector3d>& raw_rotation,
                      const std::vector<Eigen::Vector3d>& u_from,
                      const std::vector<Eigen::Vector3d>& u_to);

// ---- fit data (normalized) and state

struct FitInterval {
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  // normalized accel mean
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   // normalized gyro mean
  double temp_delta = 0;
  double n = 0;
  Eigen::Vector3d expected_up = Eigen::Vector3d::Zero();  // fixture modes (unit)
};

struct FitSegment {
  std::size_t first = 0, last = 0;  // sample indices, inclusive
  std::size_t from = 0;             // interval index before the motion (to = from + 1)
  std::vector<double> raw, raw_mid, dt;  // normalized gyro, RawMidpoints, steps
  double temp_delta = 0;
  double sum_dt2 = 0;
  Eigen::Vector3d raw_rotation = Eigen::Vector3d::Zero();  // sum of normalized rate * dt
};

struct FitData {
  double gravity = 9.80665;
  bool fixture = false;
  bool with_temperature = false;
  std::vector<FitInterval> intervals;
  std::vector<FitSegment> segments;
  Eigen::Vector3d accel_sigma = Eigen::Vector3d::Zero();  // per-sample, normalized units
  Eigen::Vector3d gyro_sigma = Eigen::Vector3d::Zero();
  RobustLoss loss = RobustLoss::None();  // scale 0: kImuDefaultLossScale
};

struct FitState {
  double accel[kAccelParams] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  double accel_temp[kTempCoeffs] = {0, 0, 0, 0, 0, 0};
  double rotation[3] = {0, 0, 0};  // fixture: rotation vector of R_fixture_body
  double gyro[kGyroParams] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  double gyro_temp[kTempCoeffs] = {0, 0, 0, 0, 0, 0};
  int accel_temp_order = 0;
  int gyro_temp_order = 0;
};

struct FitSummary {
  bool converged = false;
  double chi2 = 0;  // 2 * cost (whitened residuals, so a chi-square)
  int dof = 0;
  std::string message;
  double per_dof() const { return dof > 0 ? chi2 / dof : 0.0; }
};

// Accelerometer alone (norm residuals, or fixture residuals when data.fixture).
FitSummary FitAccel(const FitData& data, FitState* state);
// Gyroscope alone (accelerometer fixed at state).
FitSummary FitGyro(const FitData& data, FitState* state);

struct Covariances {
  bool ok = false;
  Eigen::Matrix<double, kAccelParams, kAccelParams> accel =
      Eigen::Matrix<double, kAccelParams, kAccelParams>::Zero();
  Eigen::Matrix<double, kTempCoeffs, kTempCoeffs> accel_temp =
      Eigen::Matrix<double, kTempCoeffs, kTempCoeffs>::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, kGyroParams, kGyroParams> gyro =
      Eigen::Matrix<double, kGyroParams, kGyroParams>::Zero();
  Eigen::Matrix<double, kTempCoeffs, kTempCoeffs> gyro_temp =
      Eigen::Matrix<double, kTempCoeffs, kTempCoeffs>::Zero();
};

// Both sensors together (when with_gyro) and the covariance of every block; also the chi-square
// split by sensor.
struct JointSummary {
  FitSummary total;
  double accel_chi2 = 0, gyro_chi2 = 0;
  int accel_dof = 0, gyro_dof = 0;
  int linearizations = 0;  // preintegrations of the motions (solves)
  double last_change_rad = 0;
};
JointSummary FitJoint(const FitData& data, bool with_gyro, bool solve, FitState* state,
                      Covariances* cov);

// The gyroscope direction residuals of every segment (angle between predicted and measured
// gravity direction, rad) for a given state, by exact integration; `rotation` (optional) gets the
// angle of each integrated rotation (rad).
std::vector<double> SegmentAngles(const FitData& data, const FitState& state,
                                  std::vector<double>* rotation);

// Unit gravity direction of interval i in the body frame for the state.
Eigen::Vector3d BodyDirection(const FitData& data, const FitState& state, std::size_t i);

}  // namespace trimlab::calib::imu_internal
