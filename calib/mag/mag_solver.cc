// The magnetometer's Levenberg-Marquardt solver over compressed normal equations
// (trimlab/calib/mag_solver.h).
#include "trimlab/calib/mag_solver.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <ceres/loss_function.h>

#include "ceres_loss.h"
#include "mag_internal.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/problems/mag_ellipsoid.h"

namespace trimlab::calib {
namespace {

constexpr double kDefaultLossScale = 3.0;  // sigmas, when the loss leaves it to the pipeline

// Samples are summed into H a block at a time: the block's Jacobian columns and their weighted
// copies, then one small matrix product (no per-sample outer product, nothing kept beyond the
// block).
constexpr int kBlock = 128;
using Block = Eigen::Matrix<double, 10, kBlock>;

struct BlockSums {
  Block j = Block::Zero();   // dx_i/dparams, one column per sample
  Block jw = Block::Zero();  // omega_i dx_i/dparams
  Eigen::Matrix<double, kBlock, 1> gx = Eigen::Matrix<double, kBlock, 1>::Zero();  // rho' x
  int fill = 0;

  void Flush(bool hessian, MagNormalEquations* ne) {
    if (fill == 0) return;
    for (int c = fill; c < kBlock; ++c) {
      j.col(c).setZero();
      jw.col(c).setZero();
      gx(c) = 0;
    }
    if (hessian) ne->h.noalias() += jw * j.transpose();
    ne->g.noalias() += j * gx;
    fill = 0;
  }
};

// rho(s), rho'(s) and the curvature weight of one squared residual.
struct LossTerms {
  double rho = 0, d_rho = 1, omega = 1;
};
LossTerms Loss(const ceres::LossFunction* loss, double s) {
  LossTerms t;
  if (loss == nullptr) {
    t.rho = s;
    return t;
  }
  double rho[3];
  loss->Evaluate(s, rho);
  t.rho = rho[0];
  t.d_rho = rho[1];
  // Positive beyond rounding (Huber's is exactly 0 outside its corner, computed as ~1e-17).
  const double curved = rho[1] + 2.0 * s * rho[2];
  t.omega = curved > 1e-9 * rho[1] ? curved : rho[1];
  return t;
}

struct Point {
  double v[3];
  double w[6];
  double b;
};

Point PointOf(const MagParams& p) {
  Point x;
  for (int k = 0; k < 3; ++k) x.v[k] = p.offset(k);
  UpperFromSymmetric<double>(p.matrix, x.w);
  x.b = p.field;
  return x;
}

MagParams ParamsOf(const Point& x) {
  MagParams p;
  p.offset = Eigen::Vector3d(x.v[0], x.v[1], x.v[2]);
  p.matrix = SymmetricFromUpper(x.w);
  p.field = x.b;
  return p;
}

int WTangentSize(MagModel model) {
  switch (model) {
    case MagModel::kHardIron:
      return 0;
    case MagModel::kDiagonal:
      return 2;
    case MagModel::kEllipsoid:
    case MagModel::kAuto:
      break;
  }
  return 5;
}

// x boxplus delta (tangent of the model); false when W's chart refuses the step.
bool Plus(const Point& x, const Eigen::VectorXd& delta, int tw, Point* out) {
  *out = x;
  for (int k = 0; k < 3; ++k) out->v[k] = x.v[k] + delta(k);
  if (tw > 0 && !UnitDetSpdPlus(x.w, delta.data() + 3, tw, out->w)) return false;
  out->b = x.b + delta(3 + tw);
  return true;
}

// The tangent normal equations and the Newton decrement g_t' H_t^-1 g_t; false when H_t is not
// positive definite.
bool TangentSystem(const MagNormalEquations& ne, const Eigen::MatrixXd& p, Eigen::MatrixXd* ht,
                   Eigen::VectorXd* gt, double* decrement) {
  *ht = p.transpose() * ne.h * p;
  *gt = p.transpose() * ne.g;
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(*ht);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return false;
  *decrement = gt->dot(ldlt.solve(*gt));
  return std::isfinite(*decrement);
}

// One damped step from x: tries growing damping until the cost falls. On success x, ne and
// distances are the new point's.
bool DampedStep(const std::vector<Eigen::Vector3d>& raw, MagModel model, double sigma,
                const RobustLoss& loss, const Eigen::MatrixXd& ht, const Eigen::VectorXd& gt,
                double* lambda, Point* x, MagNormalEquations* ne, std::vector<double>* distances,
                MagSolverSummary* summary) {
  const int tw = WTangentSize(model);
  for (int attempt = 0; attempt < 20; ++attempt) {
    Eigen::MatrixXd a = ht;
    a.diagonal() += *lambda * ht.diagonal();
    const Eigen::VectorXd delta = -a.ldlt().solve(gt);
    Point candidate;
    if (delta.allFinite() && Plus(*x, delta, tw, &candidate)) {
      // The candidate's cost and gradient; its H only when needed (SolveMagModel: chord).
      MagNormalEquations next;
      internal::AccumulateMag(raw, ParamsOf(candidate), sigma, loss, true, false, nullptr, &next,
                              distances);
      ++summary->evaluations;
      if (next.finite && next.cost < ne->cost) {
        next.h = ne->h;
        *x = candidate;
        *ne = next;
        *lambda = std::max(*lambda * 0.1, 1e-12);
        return true;
      }
    }
    *lambda = std::max(*lambda * 10.0, 1e-6);
  }
  return false;
}

}  // namespace

void AccumulateMagNormalEquations(const std::vector<Eigen::Vector3d>& raw, const MagParams& params,
                                  double sigma, const RobustLoss& loss, bool jacobian,
                                  const std::vector<uint8_t>* skip, MagNormalEquations* ne,
                                  std::vector<double>* distances) {
  internal::AccumulateMag(raw, params, sigma, loss, jacobian, jacobian, skip, ne, distances);
}

void internal::AccumulateMag(const std::vector<Eigen::Vector3d>& raw, const MagParams& params,
                             double sigma, const RobustLoss& loss, bool gradient, bool hessian,
                             const std::vector<uint8_t>* skip, MagNormalEquations* ne,
                             std::vector<double>* distances) {
  const bool jacobian = gradient || hessian;
  const std::unique_ptr<ceres::LossFunction> loss_fn(NewCeresLoss(loss, kDefaultLossScale));
  const Point x = PointOf(params);
  const double inv_sigma = 1.0 / sigma;
  const size_t n = raw.size();
  *ne = MagNormalEquations();
  if (distances != nullptr) distances->resize(n);
  BlockSums block;
  double J[10];
  bool finite = true;
  for (size_t i = 0; i < n; ++i) {
    const double r = problems::MagEllipsoidDistanceJacobian(raw[i], x.v, x.w, x.b,
                                                           jacobian ? J : nullptr);
    if (distances != nullptr) (*distances)[i] = r;
    if (skip != nullptr && (*skip)[i]) continue;
    const double e = r * inv_sigma;
    const LossTerms t = Loss(loss_fn.get(), e * e);
    ne->cost += t.rho;
    finite = finite && std::isfinite(r);
    if (!jacobian) continue;
    const int c = block.fill++;
    for (int k = 0; k < 10; ++k) {
      const double jk = J[k] * inv_sigma;
      block.j(k, c) = jk;
      block.jw(k, c) = t.omega * jk;
    }
    block.gx(c) = t.d_rho * e;
    if (block.fill == kBlock) block.Flush(hessian, ne);
  }
  block.Flush(hessian, ne);
  ne->finite = finite && std::isfinite(ne->cost) && ne->h.allFinite() && ne->g.allFinite();
}

Eigen::MatrixXd MagTangentBasis(MagModel model, const MagParams& params) {
  const int tw = WTangentSize(model);
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(10, 3 + tw + 1);
  p.topLeftCorner(3, 3).setIdentity();
  if (tw > 0) {
    const problems::SymmetricUnitDetManifold manifold(tw == 2);
    double w[6];
    UpperFromSymmetric<double>(params.matrix, w);
    Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor> plus(6, tw);
    if (!manifold.PlusJacobian(w, plus.data())) plus.setConstant(std::nan(""));
    p.block(3, 3, 6, tw) = plus;
  }
  p(9, 3 + tw) = 1.0;
  return p;
}

Status SolveMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model, double sigma,
                     const RobustLoss& loss, const MagSolverOptions& options, MagParams* params,
                     std::vector<double>* distances, MagSolverSummary* summary) {
  *summary = MagSolverSummary();
  Point x = PointOf(*params);
  MagNormalEquations ne;
  AccumulateMagNormalEquations(raw, *params, sigma, loss, true, nullptr, &ne, distances);
  summary->evaluations = 1;
  if (!ne.finite) return Status::InvalidInput("the magnetometer refinement failed: non-finite start");
  double lambda = options.initial_lambda;
  bool distances_at_x = true;
  bool h_stale = false;  // ne.h is the previous point's (the gradient is always the current one's)
  for (;;) {
    Eigen::MatrixXd ht;
    Eigen::VectorXd gt;
    double decrement = 0;
    const bool solved = TangentSystem(ne, MagTangentBasis(model, ParamsOf(x)), &ht, &gt, &decrement);
    if (solved && h_stale && decrement < options.decrement_stop * options.decrement_stop) {
      summary->decrement = decrement;
      summary->converged = true;
      summary->message = "Newton decrement (chord) below the stop";
      break;
    }
    if (h_stale) {  // refresh H at the current point before judging or stepping
      internal::AccumulateMag(raw, ParamsOf(x), sigma, loss, true, true, nullptr, &ne, distances);
      ++summary->evaluations;
      h_stale = false;
      continue;
    }
    if (!solved) {
      if (summary->iterations == 0) {
        return Status::InvalidInput(
            "the magnetometer refinement failed: the data do not determine the parameters");
      }
      summary->message = "the normal equations became singular";
      break;
    }
    summary->decrement = decrement;
    if (decrement < options.decrement_stop * options.decrement_stop) {
      summary->converged = true;
      summary->message = "Newton decrement below the stop";
      break;
    }
    if (summary->iterations >= options.max_iterations) {
      summary->message = "the iteration limit was reached";
      break;
    }
    const double cost_before = ne.cost;
    distances_at_x =
        DampedStep(raw, model, sigma, loss, ht, gt, &lambda, &x, &ne, distances, summary);
    h_stale = distances_at_x;
    if (!distances_at_x) {
      // At the rounding floor (a noise-free capture) no step can lower the cost any more.
      summary->converged = decrement <= 1e-10 * (1.0 + ne.cost);
      summary->message = "no step reduced the cost";
      break;
    }
    ++summary->iterations;
    if (cost_before - ne.cost <= 1e-12 * cost_before) {
      summary->converged = true;
      summary->message = "the cost no longer changes";
      break;
    }
  }
  *params = ParamsOf(x);
  summary->cost = ne.cost;
  if (!distances_at_x && distances != nullptr) {
    MagNormalEquations unused;
    AccumulateMagNormalEquations(raw, *params, sigma, loss, false, nullptr, &unused, distances);
  }
  return Status::Ok();
}

bool MagCovarianceAt(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                     const MagParams& params, double noise, const std::vector<uint8_t>* skip,
                     MagCovariance* covariance, std::string* note) {
  MagNormalEquations ne;
  AccumulateMagNormalEquations(raw, params, noise, RobustLoss::None(), true, skip, &ne, nullptr);
  const Eigen::MatrixXd p = MagTangentBasis(model, params);
  const Eigen::MatrixXd ht = p.transpose() * ne.h * p;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(ht);
  const Eigen::VectorXd lambda = eig.eigenvalues();
  // The singular values of the whitened Jacobian are the square roots: condition up to 1e14.
  if (!ne.finite || eig.info() != Eigen::Success || !(lambda.minCoeff() > 0) ||
      std::sqrt(lambda.minCoeff() / lambda.maxCoeff()) < 1e-14) {
    *note = "the parameters are not determined by the data (rank-deficient Jacobian)";
    return false;
  }
  const Eigen::MatrixXd ct =
      eig.eigenvectors() * lambda.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  *covariance = p * ct * p.transpose();
  if (!covariance->allFinite()) {
    *note = "the covariance is not finite";
    return false;
  }
  return true;
}

}  // namespace trimlab::calib
