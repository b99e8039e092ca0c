// Magnetometer fits: closed-form algebraic initial guesses, the Ceres maximum-likelihood
// refinement with its covariance, and the predicted direction error. This is the one translation
// unit of the magnetometer pipeline that builds ellipsoid Ceres problems.
#include <algorithm>
#include <cmath>
#include <complex>
#include <memory>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <ceres/ceres.h>
#include <ceres/iteration_callback.h>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/problems/mag_ellipsoid.h"

namespace trimlab::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Data centred on their mean and scaled to unit RMS radius, for well-conditioned design matrices.
struct Normalised {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 1.0;
};

Normalised NormaliseFor(const std::vector<Eigen::Vector3d>& raw) {
  Normalised n;
  for (const auto& x : raw) n.centre += x;
  n.centre /= static_cast<double>(raw.size());
  double ss = 0;
  for (const auto& x : raw) ss += (x - n.centre).squaredNorm();
  n.scale = std::sqrt(ss / static_cast<double>(raw.size()));
  return n;
}

// Turns an ellipsoid (x - c)^T M (x - c) = 1 in normalised coordinates into MagParams in raw units.
Status ParamsFromEllipsoid(const Eigen::Matrix3d& m_norm, const Eigen::Vector3d& centre_norm,
                           const Normalised& n, MagParams* params) {
  const Eigen::Matrix3d m = 0.5 * (m_norm + m_norm.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(m);
  if (eig.info() != Eigen::Success || !(eig.eigenvalues().minCoeff() > 0) ||
      !std::isfinite(eig.eigenvalues().maxCoeff())) {
    return Status::InvalidInput("the readings do not lie on an ellipsoid");
  }
  const Eigen::Vector3d ev = eig.eigenvalues();
  const double det = ev.prod();
  const double b = std::pow(det, -1.0 / 6.0);  // |W (x - c)| = b with det W = 1
  const Eigen::Matrix3d root =
      eig.eigenvectors() * ev.cwiseSqrt().asDiagonal() * eig.eigenvectors().transpose();
  params->matrix = root * b;
  params->matrix = 0.5 * (params->matrix + params->matrix.transpose()).eval();
  params->offset = n.centre + n.scale * centre_norm;
  params->field = n.scale * b;
  if (!params->offset.allFinite() || !std::isfinite(params->field)) {
    return Status::InvalidInput("the readings do not lie on an ellipsoid");
  }
  return Status::Ok();
}

Status CheckCount(const std::vector<Eigen::Vector3d>& raw, size_t unknowns, const char* what) {
  if (raw.size() < unknowns) {
    return Status::InvalidInput(std::string("the ") + what + " fit needs at least " +
                                std::to_string(unknowns) + " samples, got " +
                                std::to_string(raw.size()));
  }
  return Status::Ok();
}

double Median(std::vector<double>* v) {
  if (v->empty()) return 0;
  const size_t mid = v->size() / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  return (*v)[mid];
}

// 1.4826 * median |r|: the noise standard deviation for Gaussian residuals, robust to outliers.
// Beyond 512 residuals an evenly strided subset of 512 is used (the estimate's own relative
// error is about 1.2 / sqrt(count), ~5 %, which is plenty for a loss scale and a rejection
// threshold; the reported noise comes from the inlier RMS).
double RobustSigma(const std::vector<double>& residuals) {
  const size_t n = residuals.size();
  const size_t count = std::min<size_t>(n, 512);
  std::vector<double> a(count);
  for (size_t i = 0; i < count; ++i) a[i] = std::fabs(residuals[i * n / count]);
  return 1.482602218505602 * Median(&a);
}

void Distances(const problems::MagEllipsoidSamples& samples, const MagParams& p,
               std::vector<double>* r) {
  r->resize(static_cast<size_t>(samples.size()));
  double w[6];
  UpperFromSymmetric<double>(p.matrix, w);
  samples.Distances(p.offset.data(), w, p.field, r->data());
}

// Stops the Ceres solve once the current point is within `epsilon` standard deviations of the
// optimum in the metric of the Fisher information: the Newton decrement g' H^-1 g (tangent space,
// from the compressed cost's normal equations at the point Ceres just accepted) below epsilon^2.
// Ceres' own function and parameter tolerances judge a step only after computing it and then keep
// the point before it, which costs one more evaluation and discards the last step.
class NewtonDecrementStop : public ceres::IterationCallback {
 public:
  NewtonDecrementStop(const problems::MagEllipsoidCompressedCost* cost,
                      const problems::SymmetricUnitDetManifold* manifold, double epsilon)
      : cost_(cost), manifold_(manifold), epsilon2_(epsilon * epsilon) {}

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& /*summary*/) override {
    const auto& s = cost_->last_jacobian_evaluation();
    if (!s.valid) return ceres::SOLVER_CONTINUE;
    const int tw = manifold_ != nullptr ? manifold_->TangentSize() : 0;
    const int t = 3 + tw + 1;
    // Sizes bounded by 10 (no heap).
    using Tangent = Eigen::Matrix<double, 10, Eigen::Dynamic, 0, 10, 9>;
    using Square = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 9, 9>;
    Tangent p = Tangent::Zero(10, t);
    p.topLeftCorner(3, 3).setIdentity();
    if (manifold_ != nullptr) {
      Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor, 6, 5> plus(6, tw);
      if (!manifold_->PlusJacobian(s.w, plus.data())) return ceres::SOLVER_CONTINUE;
      p.block(3, 3, 6, tw) = plus;
    }
    p(9, t - 1) = 1.0;
    const Square ht = p.transpose() * s.h * p;
    const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 9, 1> gt = p.transpose() * s.g;
    Eigen::LDLT<Square> ldlt(ht);
    if (ldlt.info() != Eigen::Success) return ceres::SOLVER_CONTINUE;
    decrement_ = gt.dot(ldlt.solve(gt));
    return std::isfinite(decrement_) && decrement_ < epsilon2_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY
                                                              : ceres::SOLVER_CONTINUE;
  }

 private:
  const problems::MagEllipsoidCompressedCost* cost_;
  const problems::SymmetricUnitDetManifold* manifold_;
  const double epsilon2_;
  double decrement_ = 0;
};

problems::RobustKind KindOf(MagLoss loss) {
  switch (loss) {
    case MagLoss::kHuber:
      return problems::RobustKind::kHuber;
    case MagLoss::kCauchy:
      return problems::RobustKind::kCauchy;
    case MagLoss::kNone:
      break;
  }
  return problems::RobustKind::kNone;
}

}  // namespace

int MagModelParameters(MagModel model) {
  switch (model) {
    case MagModel::kHardIron:
      return 4;
    case MagModel::kDiagonal:
      return 6;
    case MagModel::kEllipsoid:
    case MagModel::kAuto:
      break;
  }
  return 9;
}

// ---- closed-form fits ----------------------------------------------------------------------------

Status FitSphereAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params) {
  TRIMLAB_RETURN_IF_ERROR(CheckCount(raw, 4, "sphere"));
  const Normalised n = NormaliseFor(raw);
  if (!(n.scale > 0) || !std::isfinite(n.scale)) {
    return Status::InvalidInput("all readings are identical");
  }
  // |x|^2 = 2 c.x + k  ->  [2x 2y 2z 1] theta = |x|^2
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  for (const auto& r : raw) {
    const Eigen::Vector3d x = (r - n.centre) / n.scale;
    const Eigen::Vector4d row(2 * x(0), 2 * x(1), 2 * x(2), 1.0);
    ata.selfadjointView<Eigen::Lower>().rankUpdate(row);
    atb += row * x.squaredNorm();
  }
  ata = ata.selfadjointView<Eigen::Lower>();
  Eigen::LDLT<Eigen::Matrix4d> ldlt(ata);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().cwiseAbs().minCoeff() > 1e-12)) {
    return Status::InvalidInput("the readings do not determine a sphere");
  }
  const Eigen::Vector4d theta = ldlt.solve(atb);
  const Eigen::Vector3d c = theta.head<3>();
  const double r2 = theta(3) + c.squaredNorm();
  if (!(r2 > 0) || !std::isfinite(r2)) return Status::InvalidInput("the readings do not determine a sphere");
  params->offset = n.centre + n.scale * c;
  params->matrix.setIdentity();
  params->field = n.scale * std::sqrt(r2);
  return Status::Ok();
}

Status FitDiagonalAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params) {
  TRIMLAB_RETURN_IF_ERROR(CheckCount(raw, 6, "axis-aligned ellipsoid"));
  const Normalised n = NormaliseFor(raw);
  if (!(n.scale > 0) || !std::isfinite(n.scale)) {
    return Status::InvalidInput("all readings are identical");
  }
  // a x^2 + b y^2 + c z^2 + 2 p x + 2 q y + 2 r z = 1
  Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
  for (const auto& r : raw) {
    const Eigen::Vector3d x = (r - n.centre) / n.scale;
    Eigen::Matrix<double, 6, 1> row;
    row << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(0), 2 * x(1), 2 * x(2);
    ata.selfadjointView<Eigen::Lower>().rankUpdate(row);
    atb += row;
  }
  ata = ata.selfadjointView<Eigen::Lower>();
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(ata);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().cwiseAbs().minCoeff() > 1e-12)) {
    return Status::InvalidInput("the readings do not determine an axis-aligned ellipsoid");
  }
  const Eigen::Matrix<double, 6, 1> t = ldlt.solve(atb);
  const Eigen::Vector3d diag = t.head<3>();
  if (!(diag.minCoeff() > 0)) {
    return Status::InvalidInput("the readings do not lie on an axis-aligned ellipsoid");
  }
  const Eigen::Vector3d centre = -t.tail<3>().cwiseQuotient(diag);
  const double kappa = 1.0 + (diag.cwiseProduct(centre.cwiseProduct(centre))).sum();
  if (!(kappa > 0)) return Status::InvalidInput("the readings do not lie on an ellipsoid");
  return ParamsFromEllipsoid(Eigen::Matrix3d(diag.asDiagonal()) / kappa, centre, n, params);
}

// Li, Q. and Griffiths, J. G., "Least squares ellipsoid specific fitting", Geometric Modeling and
// Processing 2004: minimise |D v|^2 subject to k J - I^2 = 1 (k = 4), which only ellipsoids (with
// axis ratios up to 2) satisfy. The 10x10 scatter splits into the quadratic part v1 (6) and the
// linear part v2 (4); v2 = -S22^-1 S12^T v1 and v1 is the eigenvector of
// C1^-1 (S11 - S12 S22^-1 S12^T) with the positive eigenvalue.
Status FitEllipsoidAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params) {
  TRIMLAB_RETURN_IF_ERROR(CheckCount(raw, 10, "ellipsoid"));
  const Normalised n = NormaliseFor(raw);
  if (!(n.scale > 0) || !std::isfinite(n.scale)) {
    return Status::InvalidInput("all readings are identical");
  }
  // Rows [x^2, y^2, z^2, 2yz, 2xz, 2xy, 2x, 2y, 2z, 1] for the quadric
  // a x^2 + b y^2 + c z^2 + 2f yz + 2g xz + 2h xy + 2p x + 2q y + 2r z + d = 0.
  const Eigen::Index count = static_cast<Eigen::Index>(raw.size());
  Eigen::Matrix<double, 10, Eigen::Dynamic> d(10, count);
  for (Eigen::Index i = 0; i < count; ++i) {
    const Eigen::Vector3d x = (raw[static_cast<size_t>(i)] - n.centre) / n.scale;
    d.col(i) << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(1) * x(2), 2 * x(0) * x(2),
        2 * x(0) * x(1), 2 * x(0), 2 * x(1), 2 * x(2), 1.0;
  }
  Eigen::Matrix<double, 10, 10> s;
  s.setZero();
  s.selfadjointView<Eigen::Lower>().rankUpdate(d);
  s = s.selfadjointView<Eigen::Lower>();
  const Eigen::Matrix<double, 6, 6> s11 = s.topLeftCorner<6, 6>();
  const Eigen::Matrix<double, 6, 4> s12 = s.topRightCorner<6, 4>();
  const Eigen::Matrix4d s22 = s.bottomRightCorner<4, 4>();
  Eigen::LDLT<Eigen::Matrix4d> s22_ldlt(s22);
  if (s22_ldlt.info() != Eigen::Success || !(s22_ldlt.vectorD().minCoeff() > 1e-12)) {
    return Status::InvalidInput("the readings do not determine an ellipsoid");
  }
  const Eigen::Matrix<double, 4, 6> s22_inv_s21 = s22_ldlt.solve(s12.transpose());
  const Eigen::Matrix<double, 6, 6> reduced = s11 - s12 * s22_inv_s21;
  // C1^-1 for k = 4: [[0 .5 .5] [.5 0 .5] [.5 .5 0]] and -1/4 on the cross terms.
  Eigen::Matrix<double, 6, 6> c1_inv = Eigen::Matrix<double, 6, 6>::Zero();
  c1_inv.topLeftCorner<3, 3>() << 0, 0.5, 0.5, 0.5, 0, 0.5, 0.5, 0.5, 0;
  c1_inv.bottomRightCorner<3, 3>() = -0.25 * Eigen::Matrix3d::Identity();
  Eigen::EigenSolver<Eigen::Matrix<double, 6, 6>> es(c1_inv * reduced);
  if (es.info() != Eigen::Success) return Status::InvalidInput("the ellipsoid fit did not converge");
  // The solution is the real eigenvector with v' C1 v > 0 (the ellipsoid side of the constraint);
  // its eigenvalue v' M v / v' C1 v is the least non-negative one (0 for noise-free points).
  Eigen::Matrix<double, 6, 6> c1 = Eigen::Matrix<double, 6, 6>::Zero();
  c1.topLeftCorner<3, 3>() << -1, 1, 1, 1, -1, 1, 1, 1, -1;
  c1.bottomRightCorner<3, 3>() = -4.0 * Eigen::Matrix3d::Identity();
  int best = -1;
  double best_value = 0;
  for (int k = 0; k < 6; ++k) {
    const std::complex<double> ev = es.eigenvalues()(k);
    if (std::fabs(ev.imag()) > 1e-9 * (1.0 + std::fabs(ev.real()))) continue;
    const Eigen::Matrix<double, 6, 1> v = es.eigenvectors().col(k).real();
    if (!(v.dot(c1 * v) > 0)) continue;
    if (best < 0 || ev.real() < best_value) {
      best_value = ev.real();
      best = k;
    }
  }
  const Eigen::Matrix<double, 6, 1> v1 = es.eigenvectors().col(best).real();
  const Eigen::Vector4d v2 = -s22_inv_s21 * v1;
  Eigen::Matrix3d a;
  a << v1(0), v1(5), v1(4),  //
      v1(5), v1(1), v1(3),   //
      v1(4), v1(3), v1(2);
  const Eigen::Vector3d lin = v2.head<3>();
  Eigen::FullPivLU<Eigen::Matrix3d> lu(a);
  if (!lu.isInvertible()) return Status::InvalidInput("the readings do not lie on an ellipsoid");
  const Eigen::Vector3d centre = -lu.solve(lin);
  const double kappa = centre.dot(a * centre) - v2(3);
  if (!(std::fabs(kappa) > 0)) return Status::InvalidInput("the readings do not lie on an ellipsoid");
  return ParamsFromEllipsoid(a / kappa, centre, n, params);
}

Status FitMagAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagModel model, MagParams* params) {
  switch (model) {
    case MagModel::kHardIron:
      return FitSphereAlgebraic(raw, params);
    case MagModel::kDiagonal:
      return FitDiagonalAlgebraic(raw, params);
    case MagModel::kEllipsoid:
    case MagModel::kAuto:
      break;
  }
  return FitEllipsoidAlgebraic(raw, params);
}

// ---- maximum-likelihood refinement --------------------------------------------------------------

namespace {

// The refinement on samples already laid out for the cost functions; `start_residuals`, when
// given, are the distances at `start` and `start_sigma` their RobustSigma (saves a pass).
Status RefineImpl(const std::vector<Eigen::Vector3d>& raw, const problems::MagEllipsoidSamples& samples,
                  MagModel model, const MagParams& start, const MagRefineOptions& options,
                  const std::vector<double>* start_residuals, double start_sigma, MagFit* fit) {
  const int p = MagModelParameters(model);
  const int n = static_cast<int>(raw.size());
  if (n <= p) {
    return Status::InvalidInput("the " + std::string(MagModelName(model)) + " model needs more than " +
                                std::to_string(p) + " samples, got " + std::to_string(n));
  }
  if (!(start.field > 0) || !start.offset.allFinite() || !start.matrix.allFinite()) {
    return Status::InvalidInput("invalid start for the magnetometer refinement");
  }
  MagFit out;
  out.model = model;
  out.initial = start;

  // Parameter blocks. The start's W is projected onto the model (identity, or its diagonal) and
  // onto det W = 1.
  double v[3] = {start.offset(0), start.offset(1), start.offset(2)};
  Eigen::Matrix3d w0 = start.matrix;
  if (model == MagModel::kHardIron) w0.setIdentity();
  if (model == MagModel::kDiagonal) w0 = Eigen::Matrix3d(w0.diagonal().cwiseAbs().asDiagonal());
  const double det = w0.determinant();
  if (!(det > 0)) return Status::InvalidInput("invalid start for the magnetometer refinement");
  w0 /= std::cbrt(det);
  double w[6];
  UpperFromSymmetric<double>(w0, w);
  double b = start.field * std::cbrt(det);

  MagParams current;
  current.offset = Eigen::Vector3d(v[0], v[1], v[2]);
  current.matrix = w0;
  current.field = b;
  std::vector<double> residuals;
  const bool start_unchanged = (current.matrix - start.matrix).cwiseAbs().maxCoeff() < 1e-12 &&
                               std::fabs(current.field - start.field) <= 1e-12 * start.field;
  double sigma;
  if (start_residuals != nullptr && start_unchanged) {
    residuals = *start_residuals;
    sigma = start_sigma;
  } else {
    Distances(samples, current, &residuals);
    sigma = RobustSigma(residuals);
  }
  const double sigma_floor = 1e-9 * b;
  sigma = std::max(sigma, sigma_floor);

  const problems::RobustKind kind = KindOf(options.loss);
  problems::SymmetricUnitDetManifold manifold(model == MagModel::kDiagonal);
  std::unique_ptr<problems::MagEllipsoidCompressedCost> cost;
  std::unique_ptr<ceres::Problem> problem;

  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  solver.max_num_iterations = options.max_iterations;
  // The solve stops on the Newton decrement (NewtonDecrementStop: within 0.15 standard deviation
  // of the optimum, which costs at most 1.1 % of RMS error), which from the closed-form start
  // takes one or two Gauss-Newton steps; the tolerances below only catch what that misses.
  solver.function_tolerance = 1e-12;
  solver.gradient_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-10;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  solver.num_threads = 1;

  bool converged = true;
  double residual_sigma = sigma;  // RobustSigma(residuals), without the floor
  for (int round = 0; round < 4; ++round) {
    // Hessian reuse within 2 standard deviations of the optimum (see the cost's comment).
    cost = std::make_unique<problems::MagEllipsoidCompressedCost>(&samples, sigma, kind,
                                                                  options.loss_scale_sigmas, 4.0);
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem = std::make_unique<ceres::Problem>(po);
    problem->AddResidualBlock(cost.get(), nullptr, v, w, &b);
    if (model == MagModel::kHardIron) {
      problem->SetParameterBlockConstant(w);
    } else {
      problem->SetManifold(w, &manifold);
    }
    NewtonDecrementStop stop(cost.get(), model == MagModel::kHardIron ? nullptr : &manifold, 0.15);
    solver.callbacks.assign(1, &stop);
    ceres::Solver::Summary summary;
    ceres::Solve(solver, problem.get(), &summary);
    out.iterations += static_cast<int>(summary.iterations.size()) - 1;
    if (!summary.IsSolutionUsable()) {
      return Status::InvalidInput("the magnetometer refinement failed: " + summary.message);
    }
    converged = summary.termination_type == ceres::CONVERGENCE ||
                summary.termination_type == ceres::USER_SUCCESS;
    current.offset = Eigen::Vector3d(v[0], v[1], v[2]);
    current.matrix = SymmetricFromUpper(w);
    current.field = b;
    // The last Jacobian evaluation is at the final point when the decrement stopped the solve:
    // its distances are the final residuals.
    const auto& snap = cost->last_jacobian_evaluation();
    const bool snapshot_is_final = snap.valid && std::equal(v, v + 3, snap.v) &&
                                   std::equal(w, w + 6, snap.w) && b == snap.b;
    if (snapshot_is_final) {
      residuals = snap.distances;
    } else {
      Distances(samples, current, &residuals);
    }
    residual_sigma = RobustSigma(residuals);
    const double sigma_new = std::max(residual_sigma, sigma_floor);
    // A robust fit started from a disturbed closed-form guess over-estimates the noise at first;
    // once the fit settles the scale shrinks, and the loss is re-scaled from the new estimate.
    const bool rescale = kind != problems::RobustKind::kNone && sigma_new < 0.7 * sigma;
    sigma = sigma_new;
    if (!rescale) break;
  }
  if (!(b > 0)) return Status::InvalidInput("the magnetometer refinement gave a non-positive field");

  // Inliers, noise, rejected samples.
  const double threshold = options.reject_sigmas * residual_sigma;
  out.rejected_mask.assign(raw.size(), 0);
  double ss = 0;
  int inliers = 0;
  for (int i = 0; i < n; ++i) {
    if (std::fabs(residuals[i]) > threshold && threshold > 0) {
      out.rejected_mask[i] = 1;
      ++out.rejected;
    } else {
      ss += residuals[i] * residuals[i];
      ++inliers;
    }
  }
  out.residual_rms = inliers > 0 ? std::sqrt(ss / inliers) : 0.0;
  out.noise_sigma = inliers > p ? std::sqrt(ss / (inliers - p)) : out.residual_rms;
  out.params = current;
  out.residuals = std::move(residuals);
  out.converged = converged;

  if (options.compute_covariance) {
    // The covariance of the inlier least-squares problem at the solution, with the residuals
    // whitened by the noise estimate. (The robust problem's own Gauss-Newton Hessian would scale
    // each sample's information by phi'^2 < 1 and overstate the variance: for an M-estimator the
    // asymptotic covariance is sigma^2 E[psi^2] / E[psi']^2 (J'J)^-1, which for the scales used
    // here is within a few percent of the inlier least-squares one.)
    std::vector<Eigen::Vector3d> inlier_samples;
    inlier_samples.reserve(raw.size());
    for (int i = 0; i < n; ++i) {
      if (!out.rejected_mask[i]) inlier_samples.push_back(raw[i]);
    }
    const double noise = std::max(out.noise_sigma, sigma_floor);
    problems::MagEllipsoidCompressedCost inlier_cost(&inlier_samples, noise);
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem cov_problem(po);
    cov_problem.AddResidualBlock(&inlier_cost, nullptr, v, w, &b);
    if (model == MagModel::kHardIron) {
      cov_problem.SetParameterBlockConstant(w);
    } else {
      cov_problem.SetManifold(w, &manifold);
    }
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.null_space_rank = 0;
    co.num_threads = 1;
    ceres::Covariance covariance(co);
    std::vector<std::pair<const double*, const double*>> blocks = {
        {v, v}, {v, w}, {v, &b}, {w, w}, {w, &b}, {&b, &b}};
    if (model == MagModel::kHardIron) blocks = {{v, v}, {v, &b}, {&b, &b}};
    if (static_cast<int>(inlier_samples.size()) > p && covariance.Compute(blocks, &cov_problem)) {
      double vv[9], vw[18], vb[3], ww[36], wb[6], bb[1];
      MagCovariance c = MagCovariance::Zero();
      covariance.GetCovarianceBlock(v, v, vv);
      covariance.GetCovarianceBlock(v, &b, vb);
      covariance.GetCovarianceBlock(&b, &b, bb);
      c.block<3, 3>(0, 0) = Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(vv);
      c.block<3, 1>(0, 9) = Eigen::Map<Eigen::Vector3d>(vb);
      c(9, 9) = bb[0];
      if (model != MagModel::kHardIron) {
        covariance.GetCovarianceBlock(v, w, vw);
        covariance.GetCovarianceBlock(w, w, ww);
        covariance.GetCovarianceBlock(w, &b, wb);
        c.block<3, 6>(0, 3) = Eigen::Map<Eigen::Matrix<double, 3, 6, Eigen::RowMajor>>(vw);
        c.block<6, 6>(3, 3) = Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(ww);
        c.block<6, 1>(3, 9) = Eigen::Map<Eigen::Matrix<double, 6, 1>>(wb);
      }
      out.covariance = c.selfadjointView<Eigen::Upper>();
      out.has_covariance = out.covariance.allFinite();
      if (!out.has_covariance) out.covariance_note = "the covariance is not finite";
    } else {
      out.covariance_note = "the parameters are not determined by the data (rank-deficient Jacobian)";
    }
  }
  *fit = std::move(out);
  return Status::Ok();
}

}  // namespace

Status RefineMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                      const MagParams& start, const MagRefineOptions& options, MagFit* fit) {
  if (model == MagModel::kAuto) model = MagModel::kEllipsoid;
  const problems::MagEllipsoidSamples samples(raw);
  return RefineImpl(raw, samples, model, start, options, nullptr, 0.0, fit);
}

Status FitMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                   const MagRefineOptions& options, MagFit* fit) {
  if (model == MagModel::kAuto) model = MagModel::kEllipsoid;
  MagParams start;
  TRIMLAB_RETURN_IF_ERROR(FitMagAlgebraic(raw, model, &start));
  if (static_cast<int>(raw.size()) <= MagModelParameters(model)) {
    return RefineMagModel(raw, model, start, options, fit);  // refuses with a message
  }
  const problems::MagEllipsoidSamples samples(raw);
  std::vector<double> r;
  Distances(samples, start, &r);
  double r_sigma = RobustSigma(r);  // kept in step with r
  // Disturbances pull a closed-form fit much more than the refinement, and a start far from the
  // truth also inflates the noise estimate that scales the robust loss. So the closed-form fit is
  // repeated without the samples beyond algebraic_trim_sigmas robust sigmas until the kept set no
  // longer changes (clean data: no sample is beyond, nothing is refitted).
  if (options.loss != MagLoss::kNone && options.algebraic_trim_sigmas > 0) {
    const int p = MagModelParameters(model);
    // Returns true when some samples were dropped.
    auto trim = [&]() {
      std::vector<uint8_t> kept_mask(raw.size(), 1);
      bool dropped = false;
      for (int round = 0; round < 6; ++round) {
        const double limit = options.algebraic_trim_sigmas * r_sigma;
        std::vector<Eigen::Vector3d> kept;
        bool changed = false;
        for (size_t i = 0; i < raw.size(); ++i) {
          const uint8_t keep = std::fabs(r[i]) <= limit ? 1 : 0;
          changed |= keep != kept_mask[i];
          kept_mask[i] = keep;
          if (keep) kept.push_back(raw[i]);
        }
        if (!changed || kept.size() < raw.size() / 2 || static_cast<int>(kept.size()) <= 2 * p) break;
        MagParams trimmed;
        if (!FitMagAlgebraic(kept, model, &trimmed).ok()) break;
        start = trimmed;
        Distances(samples, start, &r);
        r_sigma = RobustSigma(r);
        dropped = true;
      }
      return dropped;
    };
    const bool dropped = trim();
    // A spread above 2 % of the field is far beyond sensor noise (0.3-1 % typically).
    const bool wide = r_sigma > 0.02 * start.field;
    if (dropped || wide) {
      // Disturbed data: a few heavy disturbances can pull a closed-form fit so far that trimming
      // keeps them (their residuals hide in the inflated spread). Least median of squares over
      // random subsets finds a start the disturbances did not pull; trimming then refines it.
      std::mt19937_64 rng(0x6d6167);  // fixed: the same capture gives the same trim
      const size_t n = raw.size();
      const size_t m = std::min(n, static_cast<size_t>(std::max(4 * p, 24)));
      auto median_abs = [](std::vector<double> v) {
        for (double& x : v) x = std::fabs(x);
        return Median(&v);
      };
      double best = median_abs(r);
      MagParams best_start = start;
      std::vector<size_t> index(n);
      for (size_t i = 0; i < n; ++i) index[i] = i;
      std::vector<Eigen::Vector3d> subset(m);
      std::vector<double> rs;
      for (int k = 0; k < 24; ++k) {
        for (size_t j = 0; j < m; ++j) {  // partial Fisher-Yates: m distinct samples
          std::uniform_int_distribution<size_t> pick(j, n - 1);
          std::swap(index[j], index[pick(rng)]);
          subset[j] = raw[index[j]];
        }
        MagParams candidate;
        if (!FitMagAlgebraic(subset, model, &candidate).ok()) continue;
        Distances(samples, candidate, &rs);
        const double med = median_abs(rs);
        if (med < best) {
          best = med;
          best_start = candidate;
        }
      }
      start = best_start;
      Distances(samples, start, &r);
      r_sigma = RobustSigma(r);
      trim();
    }
  }
  return RefineImpl(raw, samples, model, start, options, &r, r_sigma, fit);
}

// ---- predicted direction error ----------------------------------------------------------------------

MagDirectionError PredictMagDirectionError(const MagParams& params, const MagCovariance& cov) {
  // Calibrated reading c = W (m - V) of the noise-free sample m = V + B W^-1 u:
  //   dc = -W dV + dW (B W^-1 u);  dc/dB = 0 (the field strength only scales the sphere).
  // The direction error is the part of dc normal to u, divided by B.
  MagDirectionError out;
  const Eigen::Matrix3d w_inv = params.matrix.inverse();
  const int kPoints = 400;
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  double sum = 0;
  for (int k = 0; k < kPoints; ++k) {
    const double z = 1.0 - (2.0 * k + 1.0) / kPoints;
    const double rxy = std::sqrt(std::max(0.0, 1.0 - z * z));
    const Eigen::Vector3d u(rxy * std::cos(golden * k), rxy * std::sin(golden * k), z);
    const Eigen::Vector3d a = params.field * (w_inv * u);
    Eigen::Matrix<double, 3, 10> g = Eigen::Matrix<double, 3, 10>::Zero();
    g.block<3, 3>(0, 0) = -params.matrix;
    // Upper-triangle entries: (0,0) (0,1) (0,2) (1,1) (1,2) (2,2).
    const int rows[6] = {0, 0, 0, 1, 1, 2};
    const int cols[6] = {0, 1, 2, 1, 2, 2};
    for (int e = 0; e < 6; ++e) {
      Eigen::Vector3d col = Eigen::Vector3d::Zero();
      col(rows[e]) += a(cols[e]);
      if (rows[e] != cols[e]) col(cols[e]) += a(rows[e]);
      g.col(3 + e) = col;
    }
    const Eigen::Matrix3d proj = Eigen::Matrix3d::Identity() - u * u.transpose();
    const Eigen::Matrix<double, 3, 10> pg = proj * g;
    const double var = (pg * cov * pg.transpose()).trace() / (params.field * params.field);
    sum += var;
    out.max_deg = std::max(out.max_deg, std::sqrt(std::max(0.0, var)) * 180.0 / kPi);
  }
  out.rms_deg = std::sqrt(std::max(0.0, sum / kPoints)) * 180.0 / kPi;
  return out;
}

}  // namespace trimlab::calib
