// Wahba on Ceres and the mounting-alignment job (docs/alignment.md).
#include "trimlab/calib/alignment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string_view>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>

#include "ceres_loss.h"
#include "trimlab/calib/static_detector.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/problems/wahba.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;
constexpr double kRad = kPi / 180.0;

std::string Num(double v, int digits = 4) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
  return buf;
}

std::string Vec(const Eigen::Vector3d& v) {
  return "[" + Num(v.x()) + ", " + Num(v.y()) + ", " + Num(v.z()) + "]";
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

std::unique_ptr<ceres::LossFunction> MakeLoss(const RobustLoss& loss) {
  return std::unique_ptr<ceres::LossFunction>(NewCeresLoss(loss, kAlignDefaultLossScale));
}

// The attitude covariance of the solution at q from ceres::Covariance (reference and sensor axes).
void SolutionCovariance(ceres::Problem* problem, Eigen::Vector4d* q, WahbaCeresResult* out) {
  ceres::Covariance::Options cov_options;
  cov_options.algorithm_type = ceres::DENSE_SVD;
  cov_options.num_threads = 1;
  ceres::Covariance covariance(cov_options);
  const std::vector<std::pair<const double*, const double*>> blocks = {{q->data(), q->data()}};
  if (!covariance.Compute(blocks, problem)) return;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> tangent;
  if (!covariance.GetCovarianceBlockInTangentSpace(q->data(), q->data(), tangent.data())) return;
  // Plus(q, d) = Exp_quat(d) (x) q rotates by 2 |d| about reference axes: P_ref = 4 C.
  out->covariance_ref = 4.0 * Eigen::Matrix3d(tangent);
  out->covariance_ref = 0.5 * (out->covariance_ref + out->covariance_ref.transpose()).eval();
  out->covariance_sensor = out->r_ref_sensor.transpose() * out->covariance_ref * out->r_ref_sensor;
  out->covariance_ok = out->covariance_ref.allFinite();
}

}  // namespace

// ---- (a) --------------------------------------------------------------------------------------

Status SolveWahbaCeres(const std::vector<DirectionPair>& pairs, const WahbaCeresOptions& options,
                       WahbaCeresResult* result) {
  if (pairs.empty()) return Status::InvalidInput("Wahba problem without direction pairs");
  TRIMLAB_RETURN_IF_ERROR(CheckLossScale(options.loss.scale));
  WahbaAccumulator<double> acc;
  for (size_t i = 0; i < pairs.size(); ++i) {
    const DirectionPair& p = pairs[i];
    if (!(p.sigma_rad > 0) || !std::isfinite(p.sigma_rad)) {
      return Status::InvalidInput("direction pair " + std::to_string(i + 1) +
                                  ": sigma must be a positive number of radians");
    }
    if (!p.v_sensor.allFinite() || !p.v_reference.allFinite() || !acc.Add(p.v_sensor, p.v_reference,
                                                                          1.0 / (p.sigma_rad * p.sigma_rad))) {
      return Status::InvalidInput("direction pair " + std::to_string(i + 1) +
                                  ": zero or non-finite vector");
    }
  }
  WahbaCeresResult out;
  const WahbaSolution<double> closed = SolveWahba(acc, options.initial_method);
  out.q_initial = closed.q_earth_sensor;
  out.observable = closed.observable;
  out.covariance_analytic = closed.covariance;

  Eigen::Vector4d q = closed.q_earth_sensor;
  ceres::Problem problem;
  problem.AddParameterBlock(q.data(), 4, problems::WahbaPairResidual::QuaternionManifold());
  for (const DirectionPair& p : pairs) {
    problem.AddResidualBlock(
        problems::WahbaPairResidual::Create(p.v_sensor, p.v_reference, p.sigma_rad),
        MakeLoss(options.loss).release(), q.data());
  }
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_QR;
  solver.max_num_iterations = options.max_iterations;
  solver.function_tolerance = 1e-14;
  solver.gradient_tolerance = 1e-14;
  solver.parameter_tolerance = 1e-14;
  solver.logging_type = ceres::SILENT;
  solver.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return Status::QualityFailed("the Wahba solve failed: " + summary.BriefReport());
  }
  out.q_ref_sensor = QuatCanonical(QuatNormalized<double>(q));
  out.r_ref_sensor = QuatToRotationMatrix<double>(out.q_ref_sensor);
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  out.iterations = static_cast<int>(summary.iterations.size()) - 1;
  out.termination = summary.BriefReport();

  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options.loss);
  for (const DirectionPair& p : pairs) {
    const problems::WahbaPairResidual f(p.v_sensor, p.v_reference, p.sigma_rad);
    Eigen::Vector3d r;
    f(out.q_ref_sensor.data(), r.data());
    const double s = r.squaredNorm();
    out.chi2 += s;
    out.residual_rad.push_back(AngleBetween(f.s_unit(), out.r_ref_sensor.transpose() * f.e_unit()));
    double rho[3] = {s, 1.0, 0.0};
    if (loss) loss->Evaluate(s, rho);
    out.loss_weight.push_back(rho[1]);
  }

  if (options.compute_covariance) {
    q = out.q_ref_sensor;  // the covariance at the (canonical) optimum
    SolutionCovariance(&problem, &q, &out);
  }
  *result = std::move(out);
  return Status::Ok();
}

// ---- (b) --------------------------------------------------------------------------------------

Status ValidateAlignOptions(const AlignOptions& o) {
  if (!(o.max_static_std > 0) || !(o.max_static_std < 1)) {
    return Status::InvalidInput("the static limit must be a share in (0, 1), e.g. 0.01");
  }
  if (!(o.min_spread_deg > 0) || !(o.min_spread_deg < 90)) {
    return Status::InvalidInput("the minimum pose spread must be in (0, 90) degrees");
  }
  // 0 is allowed here (exact poses: the sigma is the measured noise alone); a noise-free pose
  // with a zero sigma is refused per pose.
  if (!(o.up_sigma_deg >= 0) || !std::isfinite(o.up_sigma_deg) || !(o.field_sigma_deg >= 0) ||
      !std::isfinite(o.field_sigma_deg)) {
    return Status::InvalidInput("the pose sigmas must be non-negative numbers of degrees");
  }
  if (!(o.max_gyro_quiet_ratio > 0) || o.min_samples < 2) {
    return Status::InvalidInput("alignment options out of range");
  }
  return CheckLossScale(o.loss.scale);
}

namespace {

// What the pose stage measures on the capture, beside the per-pose results.
struct PoseMeasurements {
  std::vector<DirectionPair> pairs;
  std::vector<int> up_pair, field_pair;  // index into pairs per pose (-1: none)
};

// The capture's signals for the static test: accelerometer, magnetometer (field poses) and, when
// present, the gyroscope with its quiet level.
struct AlignSignals {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> accel, mag, gyro;
  double gyro_quiet = 0;  // the gyroscope's quiet window variance norm (static detector)
  double tol = 0;         // half a sample period (s)
};

std::vector<Eigen::Vector3d> TriadVector(const Capture& capture, char sensor) {
  const Triad triad = capture.GetTriad(sensor);
  std::vector<Eigen::Vector3d> v(triad.size());
  for (size_t i = 0; i < v.size(); ++i) v[i] = triad[i];
  return v;
}

Status LoadAlignSignals(const Capture& capture, bool any_field, const std::string& poses_name,
                        AlignSignals* s) {
  std::vector<std::string> columns = {"t", "ax", "ay", "az"};
  if (any_field) columns.insert(columns.end(), {"mx", "my", "mz"});
  TRIMLAB_RETURN_IF_ERROR(capture.Require(
      columns, any_field ? "trimlab align (" + poses_name + " gives field directions)"
                         : "trimlab align"));
  s->t = capture.Column("t");
  if (s->t.size() < 2) return Status::InvalidInput(capture.source + ": fewer than two samples");
  const double rate = capture.SampleRateHz();
  s->tol = rate > 0 ? 0.5 / rate : 0.0;
  s->accel = TriadVector(capture, 'a');
  if (any_field) s->mag = TriadVector(capture, 'm');
  if (capture.HasTriad('g')) {
    s->gyro = TriadVector(capture, 'g');
    StaticDetectorOptions d;
    d.half_window = rate > 0 ? std::max<size_t>(2, static_cast<size_t>(std::lround(0.25 * rate))) : 12;
    const WindowStatistics w = ComputeWindowStatistics(s->accel, &s->gyro, d);
    s->gyro_quiet = QuietLevel(w, w.gyro_variance, 0.05,
                               std::max(QuantisationVarianceFloor(s->gyro), 1e-300));
  }
  return Status::Ok();
}

// Angular noise of a mean direction over `count` samples, per axis perpendicular to it (rad): the
// scatter perpendicular to u shared by two axes, over |mean| sqrt(N), with `prior_deg` (how well
// the reference is known) added in quadrature.
double DirectionSigma(const Eigen::Matrix3d& cov, const Eigen::Vector3d& u, double norm,
                      int count, double prior_deg) {
  const double perp = std::max(0.0, cov.trace() - u.dot(cov * u)) / 2.0;
  return std::hypot(std::sqrt(perp) / norm / std::sqrt(static_cast<double>(count)),
                    prior_deg * kRad);
}

// The samples [lo, hi) of one pose, checked to be inside the capture and long enough.
Status PoseSamples(const AlignSignals& s, const AlignPose& p, const std::string& where,
                   const std::string& source, int min_samples, size_t* lo, size_t* hi) {
  const std::vector<double>& t = s.t;
  if (p.start_s < t.front() - s.tol || p.end_s > t.back() + s.tol) {
    return Status::InvalidInput(where + " lies outside the capture " + source + " (t = " +
                                Num(t.front(), 9) + " .. " + Num(t.back(), 9) + " s)");
  }
  *lo = std::lower_bound(t.begin(), t.end(), p.start_s) - t.begin();
  *hi = std::upper_bound(t.begin(), t.end(), p.end_s) - t.begin();
  const int count = *hi > *lo ? static_cast<int>(*hi - *lo) : 0;
  if (count < min_samples) {
    return Status::InvalidInput(where + " holds " + std::to_string(count) + " samples, at least " +
                                std::to_string(min_samples) + " are needed");
  }
  return Status::Ok();
}

// The static test of one pose: the accelerometer (and gyroscope, when there is one) still.
Status CheckPoseStatic(const IntervalStillness& still, const AlignSignals& s,
                       const AlignOptions& o, const std::string& where, AlignPoseResult* pr) {
  pr->accel_relative_std = still.accel_relative_std;
  if (!(still.accel_mean.norm() > 0)) {
    return Status::InvalidInput(where + ": the mean accelerometer reading is zero");
  }
  if (!(pr->accel_relative_std <= o.max_static_std)) {
    return Status::InvalidInput(where + " is not static: the accelerometer's standard deviation is " +
                                Num(100 * pr->accel_relative_std, 3) + " % of |a| (limit " +
                                Num(100 * o.max_static_std, 3) +
                                " %); shorten the interval to the rest or check the times");
  }
  if (!still.has_gyro) return Status::Ok();
  pr->gyro_quiet_ratio = still.gyro_variance_norm / s.gyro_quiet;
  if (!(pr->gyro_quiet_ratio <= o.max_gyro_quiet_ratio)) {
    return Status::InvalidInput(where + " is not static: the gyroscope's variance is " +
                                Num(pr->gyro_quiet_ratio, 3) +
                                " times that of the capture's quietest windows (limit " +
                                Num(o.max_gyro_quiet_ratio, 3) +
                                "); shorten the interval to the rest or check the times");
  }
  return Status::Ok();
}

// One pose: its samples, the static test, the up pair and, with a field direction, the field pair.
Status MeasurePose(const AlignSignals& s, const AlignPose& p, size_t k, const std::string& where,
                   const std::string& source, const AlignOptions& o, AlignPoseResult* pr,
                   PoseMeasurements* m) {
  size_t lo = 0, hi = 0;
  TRIMLAB_RETURN_IF_ERROR(PoseSamples(s, p, where, source, o.min_samples, &lo, &hi));
  const IntervalStillness still =
      MeasureInterval(s.accel, s.gyro.empty() ? nullptr : &s.gyro, lo, hi);
  pr->index = static_cast<int>(k);
  pr->line = p.line;
  pr->start_s = p.start_s;
  pr->end_s = p.end_s;
  pr->samples = still.samples;
  TRIMLAB_RETURN_IF_ERROR(CheckPoseStatic(still, s, o, where, pr));
  const double g = still.accel_mean.norm();
  pr->up_sensor = still.accel_mean / g;
  const double sigma_up =
      DirectionSigma(still.accel_covariance, pr->up_sensor, g, still.samples, o.up_sigma_deg);
  if (!(sigma_up > 0)) {
    return Status::InvalidInput(where + ": the accelerometer is noise-free and up_sigma_deg is 0: "
                                        "no weight can be given (set a positive up sigma)");
  }
  pr->up_sigma_deg = sigma_up * kDeg;
  m->up_pair[k] = static_cast<int>(m->pairs.size());
  m->pairs.push_back({pr->up_sensor, p.up, sigma_up});
  if (!p.has_field) return Status::Ok();
  const IntervalStillness field = MeasureInterval(s.mag, nullptr, lo, hi);
  const double b = field.accel_mean.norm();
  if (!(b > 0)) return Status::InvalidInput(where + ": the mean magnetometer reading is zero");
  pr->has_field = true;
  pr->field_sensor = field.accel_mean / b;
  const double sigma_field = DirectionSigma(field.accel_covariance, pr->field_sensor, b,
                                            field.samples, o.field_sigma_deg);
  if (!(sigma_field > 0)) {
    return Status::InvalidInput(where + ": the magnetometer is noise-free and field_sigma_deg "
                                        "is 0: no weight can be given");
  }
  pr->field_sigma_deg = sigma_field * kDeg;
  m->field_pair[k] = static_cast<int>(m->pairs.size());
  m->pairs.push_back({pr->field_sensor, p.field, sigma_field});
  return Status::Ok();
}

Status MeasurePoses(const Capture& capture, const std::vector<AlignPose>& poses,
                    const std::string& poses_name, const AlignOptions& o, bool any_field,
                    AlignResult* out, PoseMeasurements* m) {
  AlignSignals s;
  TRIMLAB_RETURN_IF_ERROR(LoadAlignSignals(capture, any_field, poses_name, &s));
  m->up_pair.assign(poses.size(), -1);
  m->field_pair.assign(poses.size(), -1);
  for (size_t k = 0; k < poses.size(); ++k) {
    const AlignPose& p = poses[k];
    if (!p.has_interval) {
      return Status::InvalidInput(poses_name + ":" + std::to_string(p.line) +
                                  ": the pose has no start,end interval");
    }
    const std::string where = poses_name + ":" + std::to_string(p.line) + ": pose " +
                              std::to_string(k + 1) + " (" + Num(p.start_s, 9) + " - " +
                              Num(p.end_s, 9) + " s)";
    AlignPoseResult pr;
    TRIMLAB_RETURN_IF_ERROR(MeasurePose(s, p, k, where, capture.source, o, &pr, m));
    if (pr.has_field) ++out->field_pairs;
    out->poses.push_back(pr);
  }
  return Status::Ok();
}

// Observability from the reference geometry: the widest angle between two reference lines.
Status CheckObservable(const std::vector<DirectionPair>& pairs, bool any_field,
                       const std::string& poses_name, const AlignOptions& o) {
  double spread = 0.0;
  for (size_t i = 0; i < pairs.size(); ++i) {
    for (size_t j = i + 1; j < pairs.size(); ++j) {
      const Eigen::Vector3d a = pairs[i].v_reference.normalized();
      const Eigen::Vector3d b = pairs[j].v_reference.normalized();
      spread = std::max(spread, std::atan2(a.cross(b).norm(), std::fabs(a.dot(b))));
    }
  }
  if (spread * kDeg >= o.min_spread_deg) return Status::Ok();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const DirectionPair& p : pairs) {
    const Eigen::Vector3d e = p.v_reference.normalized();
    scatter += e * e.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  const Eigen::Vector3d axis = eig.eigenvectors().col(2);
  return Status::InvalidInput(
      poses_name + ": the poses do not constrain all three axes: " +
      (any_field ? "all up and field directions" : "all up directions") +
      " are parallel to the product axis " + Vec(axis) + " (within " + Num(spread * kDeg, 3) +
      " deg; at least " + Num(o.min_spread_deg, 3) +
      " deg between two of them needed), so the rotation about it is unobservable. Add a pose "
      "with a different up direction" +
      (any_field ? "" : ", or give the field direction mx,my,mz of the poses"));
}

// Residuals per pose and their summaries, chi2 and the covariance (scaled by chi2/dof).
void FillResiduals(const PoseMeasurements& m, AlignResult* out) {
  double sum_up2 = 0.0;
  for (size_t k = 0; k < out->poses.size(); ++k) {
    AlignPoseResult& pr = out->poses[k];
    pr.up_residual_deg = out->solve.residual_rad[m.up_pair[k]] * kDeg;
    sum_up2 += pr.up_residual_deg * pr.up_residual_deg;
    out->max_up_residual_deg = std::max(out->max_up_residual_deg, pr.up_residual_deg);
    if (m.field_pair[k] >= 0) {
      pr.field_residual_deg = out->solve.residual_rad[m.field_pair[k]] * kDeg;
      out->max_field_residual_deg = std::max(out->max_field_residual_deg, pr.field_residual_deg);
    }
  }
  out->rms_up_residual_deg = std::sqrt(sum_up2 / out->poses.size());
  out->chi2 = out->solve.chi2;
  out->dof = 2 * static_cast<int>(m.pairs.size()) - 3;
  out->variance_factor = out->dof > 0 ? out->chi2 / out->dof : 1.0;
  out->covariance_scale =
      out->options.scale_by_residuals && out->variance_factor > 1.0 ? out->variance_factor : 1.0;
  if (out->dof <= 0) {
    out->notes.push_back("only " + std::to_string(m.pairs.size()) +
                         " direction pairs: no redundancy, the residuals cannot check the poses");
  }
  if (out->solve.covariance_ok) {
    out->covariance_product = out->covariance_scale * out->solve.covariance_ref;
    out->sigma_deg = out->covariance_product.diagonal().cwiseMax(0.0).cwiseSqrt() * kDeg;
  } else {
    out->covariance_product = Eigen::Matrix3d::Identity() * INFINITY;
    out->sigma_deg = Eigen::Vector3d::Constant(INFINITY);
  }
  if (out->covariance_scale > 1.0) {
    out->notes.push_back("covariance scaled by chi2/dof = " + Num(out->variance_factor, 3) +
                         ": the residuals exceed what the sigmas predict");
  }
}

// "pose N (POSES.csv:L)" of the pose with the largest residual of one kind.
std::string WorstPose(const AlignResult& r, bool field, const std::string& poses_name) {
  const AlignPoseResult* worst = nullptr;
  for (const AlignPoseResult& p : r.poses) {
    const double v = field ? (p.has_field ? p.field_residual_deg : -1.0) : p.up_residual_deg;
    const double w = worst == nullptr ? -1.0 : field ? worst->field_residual_deg : worst->up_residual_deg;
    if (worst == nullptr || v > w) worst = &p;
  }
  if (worst == nullptr) return "";
  return "pose " + std::to_string(worst->index + 1) + " (" + poses_name + ":" +
         std::to_string(worst->line) + ")";
}

// The gate as checks: per-pose residuals, the covariance, the largest 1-sigma angle.
void JudgeAlignment(const std::string& poses_name, AlignResult* out) {
  const AlignOptions& o = out->options;
  out->checks.AtMost("max_up_residual_deg", out->max_up_residual_deg, o.max_up_residual_deg, "deg",
                     WorstPose(*out, false, poses_name) +
                         ": up residual largest there; check that pose's ux,uy,uz and interval");
  if (out->field_pairs > 0) {
    out->checks.AtMost("max_field_residual_deg", out->max_field_residual_deg,
                       o.max_field_residual_deg, "deg",
                       WorstPose(*out, true, poses_name) +
                           ": field residual largest there; check that pose's mx,my,mz (and "
                           "magnetic disturbances near it)");
  }
  Check cov;
  cov.name = "covariance_computed";
  cov.value = out->solve.covariance_ok ? 1 : 0;
  cov.limit = 1;
  cov.sense = Check::Sense::kAtLeast;
  cov.passed = out->solve.covariance_ok;
  cov.hint = "the covariance could not be computed (poses nearly degenerate)";
  out->checks.Add(cov);
  if (!out->solve.covariance_ok) return;
  out->checks.AtMost("max_sigma_deg", out->sigma_deg.maxCoeff(), o.max_sigma_deg, "deg",
                     "1-sigma angles " + Vec(out->sigma_deg) + " deg" +
                         (out->covariance_scale > 1.0
                              ? " (scaled by chi2/dof = " + Num(out->variance_factor, 3) +
                                    ": large residuals)"
                              : " (the poses' directions are too close together)"));
}

}  // namespace

Status AlignMounting(const Capture& capture, const std::vector<AlignPose>& poses,
                     const std::string& poses_name, const AlignOptions& options,
                     AlignResult* result) {
  if (poses.empty()) return Status::InvalidInput(poses_name + ": no poses");
  TRIMLAB_RETURN_IF_ERROR(ValidateAlignOptions(options));
  bool any_field = false;
  for (const AlignPose& p : poses) any_field = any_field || p.has_field;
  AlignResult out;
  out.options = options;
  PoseMeasurements m;
  TRIMLAB_RETURN_IF_ERROR(MeasurePoses(capture, poses, poses_name, options, any_field, &out, &m));
  TRIMLAB_RETURN_IF_ERROR(CheckObservable(m.pairs, any_field, poses_name, options));
  WahbaCeresOptions wopt;
  wopt.loss = options.loss;
  TRIMLAB_RETURN_IF_ERROR(SolveWahbaCeres(m.pairs, wopt, &out.solve));
  out.r_product_sensor = out.solve.r_ref_sensor;
  out.q_product_sensor = out.solve.q_ref_sensor;
  out.rotation_angle_deg = QuatToRotationVector<double>(out.q_product_sensor).norm() * kDeg;
  FillResiduals(m, &out);
  JudgeAlignment(poses_name, &out);
  *result = std::move(out);
  return Status::Ok();
}

Status AlignQualityStatus(const AlignResult& result) {
  return GateStatus(result, "the alignment");
}

namespace {

// The per-pose part of ALIGN.json.
nlohmann::json PosesJson(const AlignResult& r) {
  using nlohmann::json;
  auto vec = [](const Eigen::Vector3d& v) { return json::array({v(0), v(1), v(2)}); };
  json poses = json::array();
  for (const AlignPoseResult& p : r.poses) {
    json e = {{"pose", p.index + 1},
              {"line", p.line},
              {"start", p.start_s},
              {"end", p.end_s},
              {"samples", p.samples},
              {"up_sensor", vec(p.up_sensor)},
              {"accel_relative_std", p.accel_relative_std},
              {"up_sigma_deg", p.up_sigma_deg},
              {"up_residual_deg", p.up_residual_deg}};
    if (p.has_field) {
      e["field_sensor"] = vec(p.field_sensor);
      e["field_sigma_deg"] = p.field_sigma_deg;
      e["field_residual_deg"] = p.field_residual_deg;
    } else {
      e["field_residual_deg"] = nullptr;
    }
    poses.push_back(e);
  }
  return poses;
}

// The checks as JSON: name, value, limit, unit, sense, margin, passed, hint.
nlohmann::json ChecksJson(const Checks& checks) {
  nlohmann::json a = nlohmann::json::array();
  auto finite_or_null = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  for (const Check& c : checks.items()) {
    a.push_back({{"name", c.name},
                 {"value", finite_or_null(c.value)},
                 {"limit", c.limit},
                 {"unit", c.unit},
                 {"sense", c.sense == Check::Sense::kAtMost ? "at_most" : "at_least"},
                 {"margin", finite_or_null(c.margin())},
                 {"passed", c.passed},
                 {"hint", c.hint}});
  }
  return a;
}

void AddRotationAndResiduals(const AlignResult& r, Report* report_ptr) {
  Report& report = *report_ptr;
  report.AddSection("Rotation sensor -> product");
  Table rot;
  rot.title = "R_product_sensor (v_product = R v_sensor)";
  rot.headers = {"row", "x", "y", "z"};
  for (int row = 0; row < 3; ++row) {
    rot.rows.push_back({std::string(1, "xyz"[row]), FormatNumber(r.r_product_sensor(row, 0), 8),
                        FormatNumber(r.r_product_sensor(row, 1), 8),
                        FormatNumber(r.r_product_sensor(row, 2), 8)});
  }
  rot.caption = "quaternion [w, x, y, z] = [" + FormatNumber(r.q_product_sensor[0], 8) + ", " +
                FormatNumber(r.q_product_sensor[1], 8) + ", " +
                FormatNumber(r.q_product_sensor[2], 8) + ", " +
                FormatNumber(r.q_product_sensor[3], 8) + "]";
  report.AddTable(std::move(rot));

  report.AddSection("Per-pose residuals");
  BarPlot bars;
  bars.title = "Residual per pose";
  bars.y_label = "residual (deg)";
  BarSeries up{"up residual", {}, "#1f77b4"}, field{"field residual", {}, "#2ca02c"},
      sigma{"up 1-sigma", {}, "rgba(127,127,127,0.6)"};
  for (const AlignPoseResult& p : r.poses) {
    bars.categories.push_back("pose " + std::to_string(p.index + 1));
    up.values.push_back(p.up_residual_deg);
    sigma.values.push_back(p.up_sigma_deg);
    field.values.push_back(p.has_field ? p.field_residual_deg : 0.0);
  }
  bars.series.push_back(std::move(up));
  bars.series.push_back(std::move(sigma));
  if (r.field_pairs > 0) bars.series.push_back(std::move(field));
  bars.caption = "Angle between the measured direction rotated into the product frame and the "
                 "given one. Gate: up " + FormatNumber(r.options.max_up_residual_deg, 3) +
                 " deg, field " + FormatNumber(r.options.max_field_residual_deg, 3) + " deg.";
  report.AddPlot(std::move(bars));
}

void AddPoseTable(const AlignResult& r, Report* report_ptr) {
  Report& report = *report_ptr;
  Table table;
  table.title = "Poses";
  table.headers = {"pose", "line", "start (s)", "end (s)", "samples", "accel std (% of |a|)",
                   "up sigma (deg)", "up residual (deg)", "field residual (deg)", "up in sensor frame"};
  for (const AlignPoseResult& p : r.poses) {
    table.rows.push_back({std::to_string(p.index + 1), std::to_string(p.line),
                          FormatNumber(p.start_s, 8), FormatNumber(p.end_s, 8),
                          std::to_string(p.samples), FormatNumber(100 * p.accel_relative_std, 3),
                          FormatNumber(p.up_sigma_deg, 3), FormatNumber(p.up_residual_deg, 3),
                          p.has_field ? FormatNumber(p.field_residual_deg, 3) : "-",
                          Vec(p.up_sensor)});
  }
  report.AddTable(std::move(table));
}

}  // namespace

nlohmann::json AlignResultToJson(const AlignResult& r, const nlohmann::json& inputs) {
  using nlohmann::json;
  auto mat = [](const Eigen::Matrix3d& m) {
    json a = json::array();
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) a.push_back(m(row, col));
    return a;
  };
  auto finite_or_null = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json j;
  j["format"] = "trimlab-align";
  j["version"] = 1;
  j["tool_version"] = TrimToolVersion();
  j["created"] = TrimTimestampNow();
  j["inputs"] = inputs;
  j["convention"] =
      "v_product = R * v_sensor; rotation_matrix row-major; quaternion Hamilton [w, x, y, z] of R; "
      "sigma_deg and covariance_rad2 about the product x, y, z axes "
      "(q_true = Exp(delta) * q)";
  j["rotation_matrix"] = mat(r.r_product_sensor);
  j["quaternion"] = {r.q_product_sensor[0], r.q_product_sensor[1], r.q_product_sensor[2],
                     r.q_product_sensor[3]};
  j["rotation_angle_deg"] = r.rotation_angle_deg;
  j["sigma_deg"] = {finite_or_null(r.sigma_deg[0]), finite_or_null(r.sigma_deg[1]),
                    finite_or_null(r.sigma_deg[2])};
  json cov = json::array();
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) cov.push_back(finite_or_null(r.covariance_product(row, col)));
  j["covariance_rad2"] = cov;
  j["poses"] = PosesJson(r);
  j["residuals"] = {{"max_up_deg", finite_or_null(r.max_up_residual_deg)},
                    {"rms_up_deg", finite_or_null(r.rms_up_residual_deg)},
                    {"max_field_deg", finite_or_null(r.max_field_residual_deg)},
                    {"chi2", finite_or_null(r.chi2)},
                    {"dof", r.dof},
                    {"variance_factor", finite_or_null(r.variance_factor)},
                    {"covariance_scale", finite_or_null(r.covariance_scale)}};
  j["solver"] = {{"initial", "closed form (SVD, Markley 1988)"},
                 {"q_initial", {r.solve.q_initial[0], r.solve.q_initial[1], r.solve.q_initial[2],
                                r.solve.q_initial[3]}},
                 {"loss", RobustLossName(r.options.loss.kind)},
                 {"loss_scale", r.options.loss.ScaleOr(kAlignDefaultLossScale)},
                 {"iterations", r.solve.iterations},
                 {"initial_cost", r.solve.initial_cost},
                 {"final_cost", r.solve.final_cost}};
  const AlignOptions& o = r.options;
  j["options"] = {{"max_static_std", o.max_static_std},
                  {"min_samples", o.min_samples},
                  {"up_sigma_deg", o.up_sigma_deg},
                  {"field_sigma_deg", o.field_sigma_deg},
                  {"min_spread_deg", o.min_spread_deg},
                  {"scale_by_residuals", o.scale_by_residuals}};
  j["quality"] = {{"passed", r.passed()},
                  {"failures", r.checks.Failures()},
                  {"checks", ChecksJson(r.checks)},
                  {"max_up_residual_deg", o.max_up_residual_deg},
                  {"max_field_residual_deg", o.max_field_residual_deg},
                  {"max_sigma_deg", o.max_sigma_deg}};
  j["notes"] = r.notes;
  return j;
}

Report BuildAlignReport(const std::string& capture_name, const std::string& poses_name,
                        const AlignResult& r) {
  Report report("Mounting alignment");
  report.SetSubtitle(capture_name + " with poses " + poses_name);
  AddVerdictAndChecks(r, &report);
  report.AddSummary("poses", std::to_string(r.poses.size()) +
                                 (r.field_pairs > 0 ? " (" + std::to_string(r.field_pairs) +
                                                          " with a field direction)"
                                                    : ""));
  report.AddSummary("rotation angle", r.rotation_angle_deg, "deg");
  report.AddSummary("1-sigma about product x", r.sigma_deg[0], "deg", 3);
  report.AddSummary("1-sigma about product y", r.sigma_deg[1], "deg", 3);
  report.AddSummary("1-sigma about product z", r.sigma_deg[2], "deg", 3);
  report.AddSummary("largest up residual", r.max_up_residual_deg, "deg", 3);
  report.AddSummary("RMS up residual", r.rms_up_residual_deg, "deg", 3);
  if (r.field_pairs > 0) report.AddSummary("largest field residual", r.max_field_residual_deg, "deg", 3);
  report.AddSummary("chi2 / dof", r.variance_factor, "", 3);
  for (const auto& n : r.notes) report.AddNote(n);
  AddRotationAndResiduals(r, &report);
  AddPoseTable(r, &report);
  return report;
}

}  // namespace trimlab::calib
