// Magnetometer-accelerometer alignment from the constancy of the dip angle
// (docs/mag-calibration.md#joint-alignment).
#include <algorithm>
#include <cmath>
#include <memory>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>

#include "mag_internal.h"
#include "trimlab/calib/static_detector.h"
#include "trimlab/problems/mag_accel_dip.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib::internal {
namespace {

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;

struct RestPose {
  Eigen::Vector3d g_hat;  // accelerometer frame, up
  Eigen::Vector3d u_hat;  // magnetometer frame, calibrated field direction
  int samples = 0;
};

// The static detector's options for the rest poses: the accelerometer's window standard deviation
// below rest_max_relative_std of the median |a| and each |a| within 5 % of it, and, with a
// gyroscope, its window variance at most kGyroQuietMultiplier times the capture's quietest
// windows (a turn about the vertical hardly moves the accelerometer but spins the field).
constexpr double kGyroQuietMultiplier = 10.0;

StaticDetectorOptions RestDetectorOptions(size_t window, double g, const MagOptions& options) {
  StaticDetectorOptions d;
  d.half_window = window / 2;
  d.truncated_edges = true;
  d.statistic = StillnessStatistic::kRelativeStd;
  d.accel_reference = g;
  d.accel_limit = options.rest_max_relative_std;
  d.accel_norm_tolerance = 0.05;
  d.min_samples = window;
  return d;
}

std::vector<RestPose> FindRestPoses(const Capture& capture, const MagParams& params,
                                    const std::vector<uint8_t>& rejected, const MagOptions& options) {
  const Triad acc = capture.GetTriad('a');
  const Triad mag = capture.GetTriad('m');
  const size_t n = acc.size();
  std::vector<RestPose> poses;
  if (n < 10) return poses;
  const double rate = capture.SampleRateHz();
  const size_t window =
      rate > 0 ? std::max<size_t>(5, static_cast<size_t>(std::lround(options.rest_window_s * rate)))
               : 25;
  if (n < window) return poses;
  std::vector<Eigen::Vector3d> a(n), gyro;
  for (size_t i = 0; i < n; ++i) a[i] = acc[i];
  std::vector<double> norms(n);
  for (size_t i = 0; i < n; ++i) norms[i] = a[i].norm();
  std::nth_element(norms.begin(), norms.begin() + n / 2, norms.end());
  const double g = norms[n / 2];
  if (!(g > 0)) return poses;
  if (capture.HasTriad('g')) {
    const Triad w = capture.GetTriad('g');
    gyro.resize(n);
    for (size_t i = 0; i < n; ++i) gyro[i] = w[i];
  }
  const std::vector<Eigen::Vector3d>* gp = gyro.empty() ? nullptr : &gyro;
  StaticDetectorOptions detector = RestDetectorOptions(window, g, options);
  const WindowStatistics stats = ComputeWindowStatistics(a, gp, detector);
  if (gp != nullptr) {
    detector.gyro_variance_limit =
        kGyroQuietMultiplier *
        QuietLevel(stats, stats.gyro_variance, 0.05, std::max(QuantisationVarianceFloor(gyro), 1e-300));
  }
  for (const StillInterval& run : FindStillIntervals(stats, a, gp, detector)) {
    const size_t i = run.begin, j = run.end;
    Eigen::Vector3d a_sum = Eigen::Vector3d::Zero(), u_sum = Eigen::Vector3d::Zero();
    int used = 0;
    for (size_t k = i; k < j; ++k) {
      a_sum += a[k];
      if (k < rejected.size() && rejected[k]) continue;
      const Eigen::Vector3d c = params.matrix * (mag[k] - params.offset);
      if (c.squaredNorm() > 0) {
        u_sum += c.normalized();
        ++used;
      }
    }
    if (used * 2 >= static_cast<int>(j - i) && u_sum.squaredNorm() > 0 && a_sum.squaredNorm() > 0) {
      poses.push_back({a_sum.normalized(), u_sum.normalized(), used});
    }
  }
  return poses;
}

// The 24 rotations that map coordinate axes onto coordinate axes (signed permutations, det +1):
// starting points, since sensors are usually mounted with axes swapped or flipped.
std::vector<Eigen::Quaterniond> AxisRotations() {
  std::vector<Eigen::Quaterniond> out;
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& p : perms) {
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d r = Eigen::Matrix3d::Zero();
      for (int row = 0; row < 3; ++row) r(row, p[row]) = (signs >> row) & 1 ? -1.0 : 1.0;
      if (r.determinant() > 0) out.emplace_back(r);
    }
  }
  return out;
}

// One start of the alignment problem; the parameters live beside the problem that points to them.
struct Solved {
  double cost = 0;
  double q[4] = {1, 0, 0, 0};
  double dip = 0;
  bool ok = false;
  std::unique_ptr<ceres::Problem> problem;
};

std::unique_ptr<Solved> SolveFrom(const std::vector<RestPose>& poses, const Eigen::Quaterniond& q0) {
  auto s = std::make_unique<Solved>();
  const Eigen::Matrix3d r0 = q0.toRotationMatrix();
  double mean_dot = 0;
  for (const auto& p : poses) mean_dot += p.g_hat.dot(r0 * p.u_hat);
  mean_dot /= static_cast<double>(poses.size());
  s->dip = std::asin(std::clamp(-mean_dot, -1.0, 1.0));
  s->q[0] = q0.w();
  s->q[1] = q0.x();
  s->q[2] = q0.y();
  s->q[3] = q0.z();
  s->problem = std::make_unique<ceres::Problem>();
  for (const auto& p : poses) {
    s->problem->AddResidualBlock(problems::MagAccelDipResidual::Create(p.g_hat, p.u_hat, 1.0),
                                 nullptr, s->q, &s->dip);
  }
  s->problem->SetManifold(s->q, new ceres::QuaternionManifold);
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.max_num_iterations = 100;
  o.logging_type = ceres::SILENT;
  o.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(o, s->problem.get(), &summary);
  s->cost = summary.final_cost;
  s->ok = summary.IsSolutionUsable();
  return s;
}

}  // namespace

void EstimateMagAccelAlignment(const Capture& capture, const MagParams& params,
                               const std::vector<uint8_t>& rejected, const MagOptions& options,
                               MagAlignment* alignment) {
  MagAlignment out;
  const std::vector<RestPose> poses = FindRestPoses(capture, params, rejected, options);
  out.rest_poses = static_cast<int>(poses.size());
  if (out.rest_poses < options.min_rest_poses) {
    out.note = "ax ay az present but only " + std::to_string(out.rest_poses) +
               " rest poses found (at least " + std::to_string(options.min_rest_poses) +
               " held still in different orientations are needed): no magnetometer-accelerometer "
               "alignment";
    *alignment = out;
    return;
  }
  // The gravity directions must spread: poses that differ only by a turn about the vertical do
  // not fix the rotation.
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : poses) scatter += p.g_hat * p.g_hat.transpose();
  scatter /= static_cast<double>(poses.size());
  const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvalues();
  if (ev(1) < 0.02) {
    out.note = "the " + std::to_string(out.rest_poses) +
               " rest poses all have gravity along nearly the same sensor axis: no "
               "magnetometer-accelerometer alignment (tilt the device between rest poses)";
    *alignment = out;
    return;
  }
  std::unique_ptr<Solved> best_start;
  for (const auto& q0 : AxisRotations()) {
    std::unique_ptr<Solved> s = SolveFrom(poses, q0);
    if (s->ok && (!best_start || s->cost < best_start->cost)) best_start = std::move(s);
  }
  if (!best_start) {
    out.note = "the magnetometer-accelerometer alignment did not converge";
    *alignment = out;
    return;
  }
  Solved& best = *best_start;
  // Keep the dip in [-90, 90] degrees (sin is the observable).
  const double dip = std::asin(std::sin(best.dip));
  const int k = out.rest_poses;
  const double dof = static_cast<double>(k - 4);
  const double var = dof > 0 ? 2.0 * best.cost / dof : 0.0;
  out.q_accel_mag = Eigen::Quaterniond(best.q[0], best.q[1], best.q[2], best.q[3]).normalized();
  out.dip_deg = dip * kDeg;
  const double cos_dip = std::max(1e-6, std::cos(dip));
  out.residual_rms_deg = std::sqrt(2.0 * best.cost / k) / cos_dip * kDeg;

  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance covariance(co);
  const double* qp = best.q;
  const double* dp = &best.dip;
  bool determined = false;
  if (dof > 0 && covariance.Compute({{qp, qp}, {dp, dp}}, best.problem.get())) {
    double cq[9], cd[1];
    covariance.GetCovarianceBlockInTangentSpace(qp, qp, cq);
    covariance.GetCovarianceBlock(dp, dp, cd);
    const Eigen::Matrix3d c = Eigen::Map<Eigen::Matrix3d>(cq) * var;
    const double lmax = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(0.5 * (c + c.transpose()))
                            .eigenvalues()
                            .maxCoeff();
    // QuaternionManifold: a tangent step delta rotates by 2 |delta|.
    out.sigma_rotation_deg = 2.0 * std::sqrt(std::max(0.0, lmax)) * kDeg;
    out.sigma_dip_deg = std::sqrt(std::max(0.0, cd[0] * var)) * kDeg;
    determined = std::isfinite(out.sigma_rotation_deg);
  }
  const Eigen::AngleAxisd aa(out.q_accel_mag);
  char buf[256];
  if (!determined || out.sigma_rotation_deg > options.max_alignment_sigma_deg) {
    std::snprintf(buf, sizeof(buf),
                  "magnetometer-accelerometer rotation not determined by the %d rest poses "
                  "(1-sigma %.2f deg, limit %.2f deg): not applied",
                  k, out.sigma_rotation_deg, options.max_alignment_sigma_deg);
    out.note = buf;
    *alignment = out;
    return;
  }
  out.estimated = true;
  std::snprintf(buf, sizeof(buf),
                "magnetometer-accelerometer alignment from %d rest poses: rotation %.2f deg "
                "(1-sigma %.2f deg), dip %.2f deg (1-sigma %.2f deg, spread %.2f deg); calibrated "
                "readings are in the accelerometer frame",
                k, aa.angle() * kDeg, out.sigma_rotation_deg, out.dip_deg, out.sigma_dip_deg,
                out.residual_rms_deg);
  out.note = buf;
  *alignment = out;
}

}  // namespace trimlab::calib::internal
