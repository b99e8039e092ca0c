// Magnetometer hard/soft-iron calibration (docs/mag-calibration.md).
//
// Pipeline: raw mx my mz -> geometry checks (refuse identical, collinear, planar, too few) ->
// gross outliers set aside -> closed-form algebraic fit per model (sphere, axis-aligned
// ellipsoid, Li-Griffiths ellipsoid-specific fit) -> maximum-likelihood refinement of the
// orthogonal distance (the Levenberg-Marquardt solver of mag_solver.h over the residuals of
// problems/mag_ellipsoid.h) with a robust loss scaled from the noise estimate -> covariance ->
// predicted direction/heading error -> model selection -> coverage -> optional
// magnetometer-accelerometer alignment from the dip angle -> quality checks -> MagResult
// (pipeline.h: Ok whenever the job ran; the checks carry the verdict).
//
// Model: raw = W^-1 h + V + noise, |h| = B, W symmetric positive definite with det W = 1
// (trimlab/estimators/mag_model.h). Trim: calibrated = matrix * (raw - offset) with
// matrix = s * R * W, offset = V, where s = field_strength / B (1 unless an absolute field strength
// is given) and R the magnetometer-to-accelerometer rotation (identity unless the joint alignment
// ran). The library never prints or exits; bad data come back as kInvalidInput naming what is
// wrong and, for degenerate captures, the motion that is missing.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "trimlab/calib/pipeline.h"
#include "trimlab/calib/robust_loss.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/trim.h"

namespace trimlab::calib {

// hard_iron: V and B (W = I), 4 parameters. diagonal: V, diagonal W, B, 6 parameters.
// ellipsoid: V, symmetric W, B, 9 parameters. auto: the richest model the data support.
enum class MagModel { kAuto, kHardIron, kDiagonal, kEllipsoid };

const char* MagModelName(MagModel model);  // "auto", "hard_iron", "diagonal", "ellipsoid"
Status ParseMagModel(const std::string& name, MagModel* model);
// Free parameters of a model (hard_iron 4, diagonal 6, ellipsoid 9).
int MagModelParameters(MagModel model);

// ---- building blocks (public for tests and benchmarks) -----------------------------------------

// Model parameters in the units of raw: offset V, matrix W (symmetric, det 1), field B.
struct MagParams {
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Identity();
  double field = 1.0;
};

// Closed-form fits (the initial guesses). Each centres and scales the data first. kInvalidInput
// when the points do not determine the surface (fewer points than unknowns, degenerate geometry,
// or a quadric that is not an ellipsoid).
//  - sphere: |x|^2 = 2 c.x + k, linear least squares (hard_iron)
//  - diagonal: a x^2 + b y^2 + c z^2 + 2 p x + 2 q y + 2 r z = 1, linear least squares
//  - ellipsoid: Li & Griffiths' ellipsoid-specific fit (constraint 4J - I^2 = 1)
Status FitSphereAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params);
Status FitDiagonalAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params);
Status FitEllipsoidAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params);
// The closed-form fit of `model` (not kAuto).
Status FitMagAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagModel model, MagParams* params);

// The loss scale (noise sigmas) the pipeline uses when RobustLoss::scale is 0.
constexpr double kDefaultMagLossScale = 3.0;

struct MagRefineOptions {
  // The robust loss; its scale in units of the noise estimate (0: kDefaultMagLossScale).
  RobustLoss loss = RobustLoss::Cauchy();
  double reject_sigmas = 5.0;      // |residual| above this many noise sigmas counts as rejected
  int max_iterations = 50;
  bool compute_covariance = true;
  // With a robust loss the closed-form start is refitted without the samples beyond this many
  // robust sigmas until the kept set settles (disturbances pull algebraic fits far more than the
  // ML fit, and a disturbed start inflates the noise estimate that scales the loss).
  double algebraic_trim_sigmas = 5.0;
};

// Covariance layout of a fit: [V (3), W upper triangle (6), B (1)], units of raw squared.
using MagCovariance = Eigen::Matrix<double, 10, 10>;

struct MagFit {
  MagModel model = MagModel::kEllipsoid;
  MagParams params;
  MagParams initial;          // the closed-form start
  double noise_sigma = 0;     // noise standard deviation from the inlier residuals (units of raw)
  double residual_rms = 0;    // RMS of the inlier residuals
  int rejected = 0;           // samples beyond reject_sigmas * noise_sigma
  std::vector<double> residuals;       // orthogonal distance per sample (units of raw)
  std::vector<uint8_t> rejected_mask;  // 1 for rejected samples
  int iterations = 0;         // solver steps, all rounds
  bool converged = false;
  bool has_covariance = false;
  MagCovariance covariance = MagCovariance::Zero();
  std::string covariance_note;  // why the covariance is missing, when it is
};

// Maximum-likelihood refinement of `model` from `start` (SolveMagModel, mag_solver.h).
Status RefineMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                      const MagParams& start, const MagRefineOptions& options, MagFit* fit);
// Closed-form start + refinement.
Status FitMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                   const MagRefineOptions& options, MagFit* fit);

// Sphere coverage of unit directions: share of equal-area bins visited and the largest spherical
// cap without any direction (its half-angle and centre).
struct MagCoverage {
  int bins = 0;
  int bins_visited = 0;
  double bin_share = 0;
  double largest_empty_cap_deg = 180;
  Eigen::Vector3d empty_cap_center = Eigen::Vector3d::UnitZ();
};
// bins = 0 picks the bin count from the number of directions (about 5 per bin, 12..100 bins:
// cells of about 20 degrees at most, so a continuous tumble fills them).
MagCoverage ComputeMagCoverage(const std::vector<Eigen::Vector3d>& directions, int bins = 0);

// An equal-area partition of the unit sphere into `count` cells: two polar caps and rings of
// cells whose boundaries are placed so that every cell has area 4 pi / count.
class EqualAreaSphereBins {
 public:
  explicit EqualAreaSphereBins(int count);
  int count() const { return count_; }
  int Index(const Eigen::Vector3d& unit) const;

 private:
  struct Zone {
    double z_low;  // the zone spans z in [z_low, previous zone's z_low)
    int cells;
    int first;
  };
  int count_;
  std::vector<Zone> zones_;
};

// Predicted 1-sigma error of calibrated directions from the parameter covariance (the angle
// between the calibrated and true field direction), RMS and maximum over the sphere.
struct MagDirectionError {
  double rms_deg = 0;
  double max_deg = 0;
};
MagDirectionError PredictMagDirectionError(const MagParams& params, const MagCovariance& cov);

// Refuses captures whose readings cannot determine a field sphere: fewer than `min_samples`,
// all identical, along a line, or in a plane; the message names the motion that is missing.
struct MagGeometryLimits {
  int min_samples = 10;
  double line_thickness = 0.03;   // sqrt(lambda_2 / lambda_1) of the reading scatter below: line
  double plane_thickness = 0.03;  // sqrt(lambda_3 / lambda_1) below: plane
};
Status CheckMagGeometry(const std::vector<Eigen::Vector3d>& raw, const MagGeometryLimits& limits,
                        const std::string& source);

// ---- the pipeline --------------------------------------------------------------------------------

struct MagQualityThresholds {
  double max_fit_error_percent = 2.0;    // RMS residual / B * 100
  double min_bin_share = 0.4;            // share of equal-area bins visited
  double max_empty_cap_deg = 110.0;      // largest cap without data (90 = a hemisphere)
  double max_direction_error_deg = 1.0;  // predicted 1-sigma RMS direction error
  double max_rejected_share = 0.2;       // share of samples the robust loss rejected
  // Largest soft-iron axis ratio (largest / smallest eigenvalue of W). Shields and screws inside
  // a product stretch the field by tens of percent; a ratio beyond this means the capture did not
  // determine the ellipsoid (a fit running away along a direction the data leave open).
  double max_axis_ratio = 2.5;
  double min_field_ut = 20.0;            // plausible geomagnetic field (checked for uT data)
  double max_field_ut = 70.0;
};

struct MagOptions {
  MagModel model = MagModel::kAuto;
  MagRefineOptions refine;
  // > 0: the local geomagnetic field strength in uT; the trim then maps onto a sphere of this
  // radius (absolute scale, output in uT) instead of radius B in the input units.
  double field_strength_ut = 0;
  // Estimate the magnetometer-to-accelerometer rotation when ax ay az with rest poses exist.
  bool joint_alignment = true;
  // Dip angle used for the predicted heading error when it is not measured (joint mode).
  double assumed_dip_deg = 60.0;
  // Minimum samples per model, and the predicted direction error (1 sigma, RMS over the sphere)
  // above which the data do not support a model.
  int min_samples_hard_iron = 10;
  int min_samples_diagonal = 15;
  int min_samples_ellipsoid = 25;
  double max_support_direction_error_deg = 2.0;
  MagGeometryLimits geometry;
  // Readings farther from the coordinate-wise median reading than this many times the median
  // such distance (a field of B reads at most ~2.5 B from it) are gross outliers (a glitch, a
  // saturated or corrupted sample): they are set aside before the geometry checks and the fits,
  // counted as rejected and noted. 0 keeps every reading.
  double gross_outlier_factor = 10.0;
  MagQualityThresholds gate;
  // Rest detection for the joint alignment: window length (s), and the largest standard
  // deviation of the accelerometer within a window relative to its median magnitude.
  double rest_window_s = 0.5;
  double rest_max_relative_std = 0.01;
  int min_rest_poses = 6;
  // The alignment is applied only when its rotation is known to this 1-sigma angle.
  double max_alignment_sigma_deg = 2.0;
};

// What the pipeline tried for each model (auto mode tries all three, richest first).
struct MagCandidate {
  MagModel model = MagModel::kEllipsoid;
  bool supported = false;
  double direction_error_deg = 0;  // predicted, 1 sigma RMS
  double fit_error_percent = 0;
  std::string reason;  // why it is not supported
};

struct MagAlignment {
  bool estimated = false;
  std::string note;  // what was done, or why not
  Eigen::Quaterniond q_accel_mag = Eigen::Quaterniond::Identity();  // mag frame -> accel frame
  double dip_deg = 0;
  double sigma_dip_deg = 0;
  double sigma_rotation_deg = 0;  // 1 sigma of the rotation angle (largest axis)
  double residual_rms_deg = 0;    // spread of the dip angle over the rest poses
  int rest_poses = 0;
};

struct MagResult : PipelineResult {
  MagModel model = MagModel::kEllipsoid;
  MagFit fit;  // units of raw, det W = 1
  std::vector<MagCandidate> candidates;
  SensorTrim<double> trim;   // matrix = scale * R * W, offset = V
  double scale = 1.0;        // field_strength / fit.params.field
  double field_strength = 0; // radius of the calibrated sphere, output units
  std::string input_units;   // "uT", "gauss", "counts", ... (declared or detected)
  std::string output_units;  // input units, or "uT" with an absolute field strength
  double fit_error_percent = 0;
  double axis_ratio = 1;     // soft iron: largest / smallest eigenvalue of W
  double residual_rms = 0;   // units of raw
  int samples = 0;
  int rejected = 0;
  MagCoverage coverage;
  // 1-sigma uncertainties of the trim (output units).
  Eigen::Vector3d sigma_offset = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sigma_matrix = Eigen::Matrix3d::Zero();
  double sigma_field = 0;
  MagDirectionError direction_error;
  double heading_error_deg = 0;  // predicted 1 sigma RMS heading error of a level compass
  double heading_dip_deg = 0;    // the dip angle that heading error assumes
  MagAlignment alignment;
  int gross_outliers = 0;    // readings set aside before the fits (counted in `rejected`)
  std::vector<std::string> warnings;
  // checks (PipelineResult): converged, fit_error_percent, coverage_percent, empty_cap_deg,
  // direction_error_deg, axis_ratio, rejected_percent and, for uT data without a given field
  // strength, field_strength_ut (at least and at most). notes: what was assumed or set aside.
};

// Runs the pipeline on a capture with mx my mz (and optionally ax ay az). Degenerate captures and
// models the data cannot support are kInvalidInput. A fit that fails its quality checks is NOT an
// error here: it comes back Ok with the failed checks in result->checks (see MagQualityStatus).
Status CalibrateMagnetometer(const Capture& capture, const MagOptions& options, MagResult* result);
// Ok, or kQualityFailed listing the failed checks (GateStatus of pipeline.h).
Status MagQualityStatus(const MagResult& result);
// The trim file sections of the result: {"magnetometer": ...} (docs/trim-format.md#magnetometer).
nlohmann::json MagTrimSections(const MagResult& result);
// The "magnetometer" section alone (MagTrimSections(result)["magnetometer"]).
nlohmann::json MagTrimSection(const MagResult& result);
// The report lives in trimlab/calib/mag_report.h.

}  // namespace trimlab::calib
