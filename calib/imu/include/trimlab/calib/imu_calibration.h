// Accelerometer and gyroscope calibration from static poses (docs/models.md, "Accelerometer and
// gyroscope").
//
// Multi-position mode (Tedaldi, Pretto, Menegatti, ICRA 2014): a capture that starts with a rest
// period, then holds the sensor still in many orientations joined by hand rotations.
//   1. Static intervals: a moving-window variance of the accelerometer below k times the rest
//      period's, the gyroscope also still (variance and mean), swept over the multipliers k; each
//      interval is then grown sample by sample to the ends of the rest it belongs to.
//   2. Accelerometer: |Ta Ka (m - ba)| = g for every interval mean m, started from a closed-form
//      ellipsoid fit of the means (works on SI values and raw counts alike, no magic numbers). The
//      sweep keeps the multiplier whose fit has the lowest cost per degree of freedom.
//   3. Gyroscope: bias from the rest period and every static interval; scale and misalignment by
//      integrating the calibrated rate over each motion (RK4) and matching the gravity direction
//      the calibrated accelerometer measures after it. Started from a scale found from the
//      rotation angles the successive gravity directions imply.
//   4. A joint refinement of both sensors, ceres::Covariance for 1-sigma values, observability
//      checks (poses, spread, rotation about each axis), plausible-range gate (result.checks).
// Fixture modes replace step 2 by three equations per pose against known gravity directions
// (six-position, or a pose file), which also yields the rotation from body to fixture frame.
// When the capture's `temp` spans more than a few degrees, offsets are fitted as a polynomial in
// temperature (order 1 or 2, chosen by a likelihood-ratio test).
//
// The pipeline contract (trimlab/calib/pipeline.h): CalibrateImu returns Ok whenever the fit ran,
// the gate's outcome is result.checks; ImuTrimSections gives the trim sections and BuildImuReport
// the report. The library never prints: everything it found (and every warning) is in the Result.
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "trimlab/calib/pipeline.h"
#include "trimlab/calib/report.h"
#include "trimlab/calib/robust_loss.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/trim.h"

namespace trimlab::calib {

enum class ImuFixture {
  kNone,         // multi-position, no rig: |a| = g per pose
  kSixPosition,  // gravity along +-x, +-y, +-z of the fixture (any order, repeats allowed)
  kPoseFile,     // expected gravity direction per static interval, in time order (pose file)
};

// The robust loss starts at this many standard deviations of each residual unless
// RobustLoss::scale says otherwise.
constexpr double kImuDefaultLossScale = 3.0;

enum class RawUnits {
  kAuto,    // decide from the data (column units, then the size of the readings)
  kSi,      // m/s^2 and rad/s
  kCounts,  // raw sensor counts (signed or unsigned)
};

struct ImuCalibrationOptions {
  // ---- static-interval detection
  double rest_seconds = 30.0;     // the capture starts with this long a rest
  double window_seconds = 1.0;    // moving-window length for the variances
  std::vector<double> threshold_multipliers = {2, 3, 4, 5, 6, 7, 8, 9, 10};
  double min_interval_seconds = 1.0;  // shorter still periods are not used
  // A window counts as still only if its gyroscope mean is within this many per-sample standard
  // deviations of the rest period's bias (catches slow turns the accelerometer hardly sees; loose
  // enough for the bias drift of a temperature sweep).
  double gyro_mean_sigmas = 3.0;
  // Grow every detected interval sample by sample while each axis stays within this many
  // standard deviations of the interval mean (0 disables growing).
  double grow_sigmas = 4.0;
  // The gyroscope is integrated from this long before the end of one interval to this long after
  // the start of the next, so the first and last samples of a turn, which the growing above
  // still counts as rest, are integrated too (missing them biases the scales up by ~3e-4).
  double integration_margin_seconds = 0.05;

  // ---- models and fit
  double gravity = 9.80665;  // local gravity, in the calibrated accelerometer unit
  ImuFixture fixture = ImuFixture::kNone;
  // kPoseFile: the direction the accelerometer reads at rest (up), fixture frame, one per static
  // interval in time order (the initial rest is the first).
  std::vector<Eigen::Vector3d> fixture_directions;
  // kPoseFile, optional: the interval [start, end] (s, capture time) of each pose, one per
  // direction; each detected static interval must then overlap its pose's. `fixture_lines`
  // (optional, one per direction) names the poses' lines of `fixture_name` in messages.
  std::vector<std::pair<double, double>> fixture_intervals;
  std::vector<int> fixture_lines;
  std::string fixture_name = "the pose file";
  bool fit_gyro = true;
  RobustLoss loss = RobustLoss::None();  // scale 0: kImuDefaultLossScale (standard deviations)
  bool joint_refinement = true;  // final fit of both sensors together
  RawUnits accel_units = RawUnits::kAuto;
  RawUnits gyro_units = RawUnits::kAuto;

  // ---- temperature
  double temp_min_span_c = 3.0;  // fit offset(temp) when the static intervals span more
  int temp_max_order = 2;

  // ---- observability
  int min_poses = 9;               // refuse below (the accelerometer has 9 parameters)
  int warn_poses = 12;             // warn below
  double distinct_pose_deg = 10.0; // directions closer than this count as one pose
  double min_axis_rotation_deg = 45.0;  // effective rotation needed about each body axis

  // ---- quality gate (plausible ranges)
  double max_misalignment_deg = 3.0;
  double scale_tolerance = 0.10;  // |scale / nominal - 1|; checked for SI data or given nominals
  double accel_nominal_scale = 0;  // calibrated unit per raw unit (e.g. 9.80665 / 16384); 0: none
  double gyro_nominal_scale = 0;   // rad/s per raw unit; 0: none
  // A parameter whose 1-sigma exceeds this share of its plausible range is "not determined".
  double max_sigma_fraction = 0.25;
};

// A still period of the capture, samples [begin, end).
struct StaticInterval {
  std::size_t begin = 0, end = 0;
  double t_begin = 0, t_end = 0;
  Eigen::Vector3d accel_mean = Eigen::Vector3d::Zero();  // raw
  Eigen::Vector3d gyro_mean = Eigen::Vector3d::Zero();   // raw
  double temp = 0;                                       // mean temp (degC), 0 without temp
  std::size_t samples() const { return end - begin; }
};

// One multiplier of the detection sweep.
struct ThresholdTrial {
  double multiplier = 0;
  double threshold = 0;   // accelerometer window variance norm (raw units^2)
  int intervals = 0;      // intervals found
  bool fitted = false;    // enough intervals to fit
  double cost_per_dof = 0;  // accelerometer fit: chi-square / degrees of freedom
};

struct ImuParameter {
  std::string name;   // "scale_x", "misalignment_xy", "offset_z", "offset_z_c1", ...
  std::string unit;
  double value = 0;
  double sigma = 0;   // 1-sigma from ceres::Covariance (scaled by the variance factor when > 1)
};

// Per static interval (pose): the norm residual |a| - g (calibrated unit).
struct PoseResidual {
  double t_begin = 0, t_end = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // calibrated unit gravity direction
  double before = 0;  // with the uncalibrated (SI) or sphere-fit (counts) accelerometer
  double after = 0;
  double fixture_error_deg = 0;  // fixture modes: angle to the expected direction, after
};

// Per motion between two intervals: angle between predicted and measured gravity direction.
struct SegmentResidual {
  double t_begin = 0, t_end = 0;
  double rotation_deg = 0;  // angle of the integrated rotation (after)
  double before_deg = 0;    // uncalibrated (SI) or initial scalar scale (counts)
  double after_deg = 0;
};

struct ImuCalibrationResult : PipelineResult {
  // The trims (calibrated = matrix * (raw - offset(temp))); gyro.present is false when the
  // gyroscope was not fitted.
  SensorTrim<double> accel;
  SensorTrim<double> gyro;
  bool accel_counts = false;  // raw accelerometer values are counts (not m/s^2)
  bool gyro_counts = false;
  bool gyro_fitted = false;
  ImuFixture fixture = ImuFixture::kNone;

  // Model parts (physical units): accel matrix = [R_fixture_body *] Ta * diag(accel_scale).
  Eigen::Matrix3d accel_misalignment = Eigen::Matrix3d::Identity();  // Ta
  Eigen::Vector3d accel_scale = Eigen::Vector3d::Ones();             // calibrated unit / raw unit
  Eigen::Matrix3d gyro_misalignment = Eigen::Matrix3d::Identity();   // Tg
  Eigen::Vector3d gyro_scale = Eigen::Vector3d::Ones();
  Eigen::Matrix3d r_fixture_body = Eigen::Matrix3d::Identity();      // fixture modes
  std::vector<ImuParameter> accel_params;  // offsets, scales, misalignments, temperature terms
  std::vector<ImuParameter> gyro_params;
  std::vector<ImuParameter> fixture_params;  // rotation vector of R_fixture_body (rad)

  // Detection.
  double sample_rate_hz = 0;
  std::vector<StaticInterval> intervals;  // at the chosen multiplier; [0] is the initial rest
  std::vector<ThresholdTrial> sweep;
  double chosen_multiplier = 0;
  Eigen::Vector3d accel_noise = Eigen::Vector3d::Zero();  // per-sample sigma at rest, raw units
  Eigen::Vector3d gyro_noise = Eigen::Vector3d::Zero();

  // Observability.
  int distinct_poses = 0;
  double pose_spread = 0;  // smallest eigenvalue of mean(u u^T) over distinct poses (sphere: 1/3)
  Eigen::Vector3d rotation_coverage_deg = Eigen::Vector3d::Zero();  // effective, per body axis

  // Residuals.
  std::vector<PoseResidual> poses;
  std::vector<SegmentResidual> segments;
  double accel_rms_before = 0, accel_rms_after = 0;  // norm residuals, calibrated unit
  double gyro_rms_before_deg = 0, gyro_rms_after_deg = 0;
  double accel_cost_per_dof = 0;  // chi-square per degree of freedom of the final fit
  double gyro_cost_per_dof = 0;
  double variance_factor = 1;     // covariance scale applied (max(1, chi2/dof) of the final fit)
  int linearizations = 0;         // joint fit: solves, each on freshly preintegrated motions

  // Temperature.
  bool temperature_used = false;
  double temp_span_c = 0;
  double temp_ref_c = 0;
  int accel_temp_order = 0, gyro_temp_order = 0;

  // Gate: checks (PipelineResult), one pair per scale and misalignment parameter of each sensor:
  // "<sensor>_<parameter>_..." (the value, and its 1-sigma against max_sigma_fraction of the
  // plausible range). notes (PipelineResult) and warnings: what the user should know.
  std::vector<std::string> warnings;
  double elapsed_ms = 0;  // wall time of CalibrateImu
  std::vector<std::pair<std::string, double>> stage_ms;  // wall time per stage
};

// Runs the whole calibration. kInvalidInput when the capture cannot be calibrated (missing
// columns, no rest period, too few or badly spread poses, no rotation about an axis, clipped
// samples; the message says what was found, what is needed and what to record); Ok whenever the
// fit ran, whether it passed its checks or not (result->checks; the result is complete, so a
// caller may still write it with --force).
Status CalibrateImu(const Capture& capture, const ImuCalibrationOptions& options,
                    ImuCalibrationResult* result);

// Trim sections "accelerometer" and "gyroscope": matrix, offset, temperature (SensorTrimToJson
// layout) plus the named parameters with sigmas and a summary of the fit.
nlohmann::json AccelerometerSection(const ImuCalibrationResult& result,
                                    const ImuCalibrationOptions& options);
nlohmann::json GyroscopeSection(const ImuCalibrationResult& result,
                                const ImuCalibrationOptions& options);
// The trim sections of the result, keyed by name: "accelerometer", and "gyroscope" when it was
// fitted (for WriteTrimSections, which merges them into a trim file in one atomic write).
nlohmann::json ImuTrimSections(const ImuCalibrationResult& result,
                               const ImuCalibrationOptions& options);
// The method the result was found with, for the trim's provenance: "multi-position",
// "six-position" or "pose-file".
const char* ImuMethodName(ImuFixture fixture);

// The HTML report: the verdict and the checks first, then static detection over the
// accelerometer norm, per-pose norm residuals before and after, gyroscope rotation residuals, the
// sweep, and the parameter table with sigmas.
Report BuildImuReport(const Capture& capture, const ImuCalibrationResult& result,
                      const ImuCalibrationOptions& options);

}  // namespace trimlab::calib
