// Wahba's problem as a Ceres solve, and the mounting-alignment job built on it
// (docs/alignment.md).
//
// (a) SolveWahbaCeres: the attitude that best maps many weighted direction pairs, on
//     ceres::QuaternionManifold (w, x, y, z) with an optional robust loss, started from the closed
//     form of estimators/wahba.h, with the attitude covariance from ceres::Covariance.
// (b) AlignMounting: the rotation from the sensor frame to the product (fixture) frame from static
//     poses whose up (and optionally field) direction in the product frame is known:
//       v_product = R_product_sensor * v_sensor.
//     Each pose gives the mean calibrated accelerometer direction over its interval (up in the
//     sensor frame) and, with mx,my,mz, the mean magnetometer direction; both are pairs of (a).
//
// The pipeline contract (trimlab/calib/pipeline.h): intervals outside the capture or not static,
// and poses that do not fix all three axes are kInvalidInput naming the file and line; a fit that
// ran returns Ok and its gate is result.checks (residuals and uncertainty against their limits).
// POSES.csv is read by trimlab/datasets/poses.h.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "trimlab/calib/pipeline.h"
#include "trimlab/calib/report.h"
#include "trimlab/calib/robust_loss.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/poses.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/wahba.h"

namespace trimlab::calib {

// ---- (a) Wahba on Ceres ------------------------------------------------------------------------

// The robust loss starts at this many whitened units (multiples of each pair's sigma) unless
// RobustLoss::scale says otherwise.
constexpr double kAlignDefaultLossScale = 3.0;

// One measured/reference direction pair. Lengths do not matter (both are normalised).
struct DirectionPair {
  Eigen::Vector3d v_sensor = Eigen::Vector3d::Zero();     // measured, sensor frame
  Eigen::Vector3d v_reference = Eigen::Vector3d::Zero();  // known, reference frame
  double sigma_rad = 1e-3;  // 1-sigma angular noise of the pair, per axis (rad), > 0
};

struct WahbaCeresOptions {
  RobustLoss loss = RobustLoss::Huber();  // scale 0: kAlignDefaultLossScale
  // Closed form for the initial guess (estimators/wahba.h).
  WahbaMethod initial_method = WahbaMethod::kSvd;
  int max_iterations = 100;
  bool compute_covariance = true;
};

struct WahbaCeresResult {
  Eigen::Vector4d q_ref_sensor = Eigen::Vector4d(1, 0, 0, 0);  // [w, x, y, z], canonical (w >= 0)
  Eigen::Matrix3d r_ref_sensor = Eigen::Matrix3d::Identity();  // v_ref = R v_sensor
  Eigen::Vector4d q_initial = Eigen::Vector4d(1, 0, 0, 0);     // the closed-form start
  // Attitude error covariances (rad^2). "sensor": about sensor axes, q_true = q (x) Exp(delta),
  // the convention of WahbaSolution::covariance; "ref": about reference axes,
  // q_true = Exp(delta) (x) q, P_ref = R P_sensor R^T.
  Eigen::Matrix3d covariance_sensor = Eigen::Matrix3d::Zero();  // from ceres::Covariance
  Eigen::Matrix3d covariance_ref = Eigen::Matrix3d::Zero();     // the same about reference axes
  // [sum w_i (I - b_i b_i^T)]^-1 of the closed form (estimators/wahba.h) at its own solution, all
  // pairs at full weight: equals covariance_sensor when no pair is down-weighted by the loss.
  Eigen::Matrix3d covariance_analytic = Eigen::Matrix3d::Zero();
  bool covariance_ok = false;  // ceres::Covariance succeeded (false also when not requested)
  bool observable = false;     // the closed form found all three axes fixed
  double initial_cost = 0;     // Ceres cost (1/2 sum rho(|r|^2)) at the closed form
  double final_cost = 0;
  double chi2 = 0;             // sum |r_i|^2 without the loss, at the solution
  int iterations = 0;
  std::string termination;     // Ceres' brief report
  std::vector<double> residual_rad;   // per pair: angle between measured and R^T reference
  std::vector<double> loss_weight;    // per pair: rho'(|r|^2) at the solution (1 = full weight)
};

// kInvalidInput for no pairs, a zero vector, a non-positive or non-finite sigma.
Status SolveWahbaCeres(const std::vector<DirectionPair>& pairs, const WahbaCeresOptions& options,
                       WahbaCeresResult* result);

// ---- (b) mounting alignment -------------------------------------------------------------------

// One row of POSES.csv (trimlab/datasets/poses.h): the interval and the product-frame up (and
// optionally field) direction.
using AlignPose = datasets::Pose;

struct AlignOptions {
  // An interval is static when the accelerometer's standard deviation (square root of the summed
  // per-axis variances) is at most this share of its mean magnitude.
  double max_static_std = 0.01;
  int min_samples = 10;  // per interval
  // How well the poses' directions are known (fixture accuracy), 1 sigma per axis (deg); added in
  // quadrature to the measured noise of each mean direction.
  double up_sigma_deg = 0.1;
  double field_sigma_deg = 1.0;
  // With a gyroscope (gx gy gz), an interval is static only when its gyroscope variance norm is at
  // most this many times the capture's quietest windows (static detector, QuietLevel).
  double max_gyro_quiet_ratio = 10.0;
  // Observability: at least two reference directions (up or field) at least this angle apart as
  // lines (parallel and antiparallel directions fix the same two axes only).
  double min_spread_deg = 5.0;
  RobustLoss loss = RobustLoss::Huber();  // scale 0: kAlignDefaultLossScale (whitened units)
  // Inflate the covariance by chi2 / dof when that exceeds 1 (the residuals show more scatter
  // than the sigmas above predict).
  bool scale_by_residuals = true;
  // Quality gate.
  double max_up_residual_deg = 1.0;     // per pose
  double max_field_residual_deg = 5.0;  // per pose with a field direction
  double max_sigma_deg = 1.0;           // each 1-sigma angle
};

struct AlignPoseResult {
  int index = 0;  // 0-based pose number
  int line = 0;   // line in the poses file
  double start_s = 0, end_s = 0;
  int samples = 0;
  Eigen::Vector3d up_sensor = Eigen::Vector3d::Zero();  // mean accelerometer direction (unit)
  double accel_relative_std = 0;                          // the static test value
  double gyro_quiet_ratio = 0;  // gyroscope variance / the capture's quiet level (0: no gyro)
  double up_sigma_deg = 0;        // the pair's sigma (measured noise + up_sigma_deg)
  double up_residual_deg = 0;     // angle between R up_sensor and the given up
  bool has_field = false;
  Eigen::Vector3d field_sensor = Eigen::Vector3d::Zero();
  double field_sigma_deg = 0;
  double field_residual_deg = 0;
};

struct AlignResult : PipelineResult {
  Eigen::Matrix3d r_product_sensor = Eigen::Matrix3d::Identity();  // v_product = R v_sensor
  Eigen::Vector4d q_product_sensor = Eigen::Vector4d(1, 0, 0, 0);  // [w, x, y, z] of R
  double rotation_angle_deg = 0;
  // Attitude error covariance about the PRODUCT axes (rad^2), scaled by variance_factor when
  // scale_by_residuals; sigma_deg its square-rooted diagonal in degrees.
  Eigen::Matrix3d covariance_product = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sigma_deg = Eigen::Vector3d::Zero();
  double chi2 = 0;            // sum of squared whitened residuals
  int dof = 0;                // 2 per pair - 3
  double variance_factor = 1; // chi2 / dof (1 when dof == 0)
  double covariance_scale = 1;  // the factor applied to the covariance
  double max_up_residual_deg = 0, rms_up_residual_deg = 0, max_field_residual_deg = 0;
  int field_pairs = 0;
  std::vector<AlignPoseResult> poses;
  WahbaCeresResult solve;
  AlignOptions options;
  // checks (PipelineResult): max_up_residual_deg, max_field_residual_deg (with field poses),
  // covariance_computed, max_sigma_deg; notes: what the user should know.
};

// Checks the options (kInvalidInput naming the value).
Status ValidateAlignOptions(const AlignOptions& options);

// Runs the alignment on a capture whose ax ay az (and mx my mz for field poses) are calibrated;
// `poses_name` names the poses file in messages. Ok whenever the fit ran (see result->checks).
Status AlignMounting(const Capture& capture, const std::vector<AlignPose>& poses,
                     const std::string& poses_name, const AlignOptions& options,
                     AlignResult* result);

// kQualityFailed listing the failed checks, Ok when passed (GateStatus of the contract).
Status AlignQualityStatus(const AlignResult& result);

// ALIGN.json (docs/alignment.md): format, rotation_matrix (3x3 row-major), quaternion [w,x,y,z],
// sigma_deg, covariance, per-pose residuals, solver and gate. `inputs` is put under "inputs"
// (capture, poses, trim paths as given).
nlohmann::json AlignResultToJson(const AlignResult& result, const nlohmann::json& inputs);

// The HTML report: the verdict and the checks first, then the rotation, per-pose residual bars
// against the gate and the pose table.
Report BuildAlignReport(const std::string& capture_name, const std::string& poses_name,
                        const AlignResult& result);

}  // namespace trimlab::calib
