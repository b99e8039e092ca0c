// The magnetometer's Levenberg-Marquardt solver over compressed normal equations
// (trimlab/calib/mag_solver.h).
#include "trimlab/calib/mag_solver.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include "mag_internal.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/problems/mag_ellipsoid.h"

namespace trimlab::calib {
namespace {

constexpr double kDefaultLossScale = 3.0;  // sigmas, when the loss leaves it to the pipeline

// Samples are taken a block at a time into local arrays, one per coordinate and one per Jacobian
// entry (structure of arrays), so that each step below is a plain loop over the block's samples
// that the compiler vectorises; H is then one triangular matrix product per block.
constexpr double kLn2 = 0.6931471805599453094172321;
constexpr int kBlock = 128;
using BlockRows = Eigen::Matrix<double, 10, kBlock, Eigen::RowMajor>;

struct Block {
  double x[3][kBlock];  // raw - V
  double rho[kBlock];   // |W a|
  double zeta[kBlock];  // |W W a|
  double r[kBlock];     // distance
  double e[kBlock];     // whitened residual (0 for skipped samples)
  double d[kBlock];     // rho'(s)
  double omega[kBlock];
  BlockRows j;          // dx_i/dparams, one column per sample
  BlockRows jw;         // omega_i dx_i/dparams
};

// Kernel-side loss sums: the plain part of the cost, and for Cauchy the product of the factors
// 1 + s/c^2 kept as mantissa and binary exponent (log taken once, at the end) plus the part of
// each s/c^2 that rounding 1 + s/c^2 lost (which is all of it for tiny residuals).
struct CostSum {
  double plain = 0;
  double mantissa = 1;
  long exponent = 0;
  double lost = 0;
  double Total(const MagLoss& loss) const {
    if (loss.kind != RobustLoss::Kind::kCauchy) return plain;
    return plain + loss.b * (std::log(mantissa) + static_cast<double>(exponent) * kLn2 + lost);
  }
};

// y = W a and z = W y of sample i of the block.
struct Images {
  double y0, y1, y2, z0, z1, z2;
};
inline Images ImagesOf(const double* w, const Block& k, int i) {
  const double a0 = k.x[0][i], a1 = k.x[1][i], a2 = k.x[2][i];
  Images m;
  m.y0 = w[0] * a0 + w[1] * a1 + w[2] * a2;
  m.y1 = w[1] * a0 + w[3] * a1 + w[4] * a2;
  m.y2 = w[2] * a0 + w[4] * a1 + w[5] * a2;
  m.z0 = w[0] * m.y0 + w[1] * m.y1 + w[2] * m.y2;
  m.z1 = w[1] * m.y0 + w[3] * m.y1 + w[4] * m.y2;
  m.z2 = w[2] * m.y0 + w[4] * m.y1 + w[5] * m.y2;
  return m;
}

// Distances (and with kJacobian the 10 ambient derivatives) of samples [0, m) of the block: the
// arithmetic of problems::MagEllipsoidDistanceJacobian, one sample per lane. The square roots have
// a loop of their own: std::sqrt keeps a branch (errno for negative arguments) that would leave
// the whole loop scalar; the loops around it vectorise.
template <bool kJacobian>
void BlockDistances(const double* w, double field, int m, Block* k) {
  for (int i = 0; i < m; ++i) {
    const Images g = ImagesOf(w, *k, i);
    k->rho[i] = g.y0 * g.y0 + g.y1 * g.y1 + g.y2 * g.y2;
    k->zeta[i] = g.z0 * g.z0 + g.z1 * g.z1 + g.z2 * g.z2;
  }
  for (int i = 0; i < m; ++i) {
    k->rho[i] = std::sqrt(k->rho[i]);
    k->zeta[i] = std::sqrt(k->zeta[i]);
  }
  for (int i = 0; i < m; ++i) {
    const Images g = ImagesOf(w, *k, i);
    const double rho = k->rho[i];
    const bool ok = k->zeta[i] > 0;  // a reading at the centre: r = -B, dr/dB = -1, the rest 0
    const double s = ok ? 1.0 : 0.0;
    const double zeta = ok ? k->zeta[i] : 1.0;
    const double zz = zeta * zeta;
    const double r = (rho - field) * rho / zeta;
    k->r[i] = s * r + (s - 1.0) * field;
    if (!kJacobian) continue;
    // Divisions by safe denominators, results masked by multiplication: under -ftrapping-math
    // a division the compiler sinks into one arm of a select leaves the loop scalar.
    const double rho_pos = rho > 0 ? 1.0 : 0.0;
    const double c_rho = rho_pos * ((2.0 * rho - field) / (zeta * (rho > 0 ? rho : 1.0)));
    const double c_zeta = -r / zz;
    const double d_field = -rho / zeta;  // 0 at the centre (rho = 0 there)
    const double u0 = w[0] * g.z0 + w[1] * g.z1 + w[2] * g.z2;
    const double u1 = w[1] * g.z0 + w[3] * g.z1 + w[4] * g.z2;
    const double u2 = w[2] * g.z0 + w[4] * g.z1 + w[5] * g.z2;
    const double v0 = w[0] * u0 + w[1] * u1 + w[2] * u2;
    const double v1 = w[1] * u0 + w[3] * u1 + w[4] * u2;
    const double v2 = w[2] * u0 + w[4] * u1 + w[5] * u2;
    const double p0 = c_rho * g.y0 + c_zeta * u0, p1 = c_rho * g.y1 + c_zeta * u1,
                 p2 = c_rho * g.y2 + c_zeta * u2;
    const double q0 = c_zeta * g.z0, q1 = c_zeta * g.z1, q2 = c_zeta * g.z2;
    const double a0 = k->x[0][i], a1 = k->x[1][i], a2 = k->x[2][i];
    k->j(0, i) = s * -(c_rho * g.z0 + c_zeta * v0);
    k->j(1, i) = s * -(c_rho * g.z1 + c_zeta * v1);
    k->j(2, i) = s * -(c_rho * g.z2 + c_zeta * v2);
    k->j(3, i) = s * (p0 * a0 + q0 * g.y0);
    k->j(4, i) = s * (p0 * a1 + p1 * a0 + q0 * g.y1 + q1 * g.y0);
    k->j(5, i) = s * (p0 * a2 + p2 * a0 + q0 * g.y2 + q2 * g.y0);
    k->j(6, i) = s * (p1 * a1 + q1 * g.y1);
    k->j(7, i) = s * (p1 * a2 + p2 * a1 + q1 * g.y2 + q2 * g.y1);
    k->j(8, i) = s * (p2 * a2 + q2 * g.y2);
    k->j(9, i) = s * d_field + (s - 1.0);
  }
}

// rho'(s), the curvature weight and the cost of samples [0, m) (k->e set; skipped samples have
// e = 0 and are masked out of the cost by `use`).
void BlockLoss(const MagLoss& loss, int m, const uint8_t* use, Block* k, CostSum* cost) {
  switch (loss.kind) {
    case RobustLoss::Kind::kNone:
      for (int i = 0; i < m; ++i) {
        const double s = k->e[i] * k->e[i];
        cost->plain += use[i] ? s : 0.0;
        k->d[i] = 1.0;
        k->omega[i] = 1.0;
      }
      return;
    case RobustLoss::Kind::kHuber:
      for (int i = 0; i < m; ++i) {
        const double ae = std::fabs(k->e[i]), s = ae * ae;
        const bool inside = s <= loss.b;
        const double d = inside ? 1.0 : loss.a / ae;
        cost->plain += use[i] ? (inside ? s : 2.0 * loss.a * ae - loss.b) : 0.0;
        k->d[i] = d;
        k->omega[i] = d;  // outside the corner rho' + 2 s rho'' vanishes: the fallback rho'
      }
      return;
    case RobustLoss::Kind::kCauchy:
      break;
  }
  // Factors of 1 + s/c^2 below 2^100 multiply up in groups of 8 (below 2^800), each group's
  // product split by frexp; larger ones (residuals beyond 1e15 sigmas) take their own log.
  double factor[kBlock];
  double lost[kBlock];
  int big = 0;
  for (int i = 0; i < m; ++i) {
    const double s = k->e[i] * k->e[i];
    const double t = 1.0 + s * loss.c;
    const double inv = 1.0 / t;
    const double curved = inv + 2.0 * s * (-loss.c * (inv * inv));
    k->d[i] = inv;
    const double keep = use[i] ? 1.0 : 0.0;
    const double curved_ok = curved > 1e-9 * inv ? 1.0 : 0.0;  // blends by multiplication (exact)
    k->omega[i] = curved_ok * curved + (1.0 - curved_ok) * inv;
    const bool small = t < 0x1p100;
    factor[i] = (use[i] != 0) & small ? t : 1.0;
    lost[i] = keep * ((s * loss.c - (t - 1.0)) * inv);
    big += (use[i] != 0) & !small ? 1 : 0;
  }
  for (int i = 0; i < m; ++i) cost->lost += lost[i];
  for (int i = 0; big > 0 && i < m; ++i) {
    const double t = 1.0 + k->e[i] * k->e[i] * loss.c;
    if (use[i] && !(t < 0x1p100)) cost->plain += loss.b * std::log(t);
  }
  for (int i0 = 0; i0 < m; i0 += 8) {
    double prod = 1.0;
    for (int i = i0; i < std::min(m, i0 + 8); ++i) prod *= factor[i];
    int e1 = 0, e2 = 0;
    const double f = std::frexp(prod, &e1);
    cost->mantissa = std::frexp(cost->mantissa * f, &e2);
    cost->exponent += e1 + e2;
  }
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

void MagLoss::Evaluate(double e, double rho[3]) const {
  const double s = e * e;
  rho[0] = s;
  rho[1] = 1.0;
  rho[2] = 0.0;
  if (kind == RobustLoss::Kind::kHuber && s > b) {
    const double ae = std::fabs(e);
    rho[0] = 2.0 * a * ae - b;
    rho[1] = a / ae;
    rho[2] = -rho[1] / (2.0 * s);
  } else if (kind == RobustLoss::Kind::kCauchy) {
    const double t = 1.0 + s * c;
    const double inv = 1.0 / t;
    rho[0] = b * std::log(t);
    rho[1] = inv;
    rho[2] = -c * (inv * inv);
  }
}

void internal::AccumulateMag(const std::vector<Eigen::Vector3d>& raw, const MagParams& params,
                             double sigma, const RobustLoss& loss, bool gradient, bool hessian,
                             const std::vector<uint8_t>* skip, MagNormalEquations* ne,
                             std::vector<double>* distances) {
  const bool jacobian = gradient || hessian;
  const MagLoss rho(loss, kDefaultLossScale);
  const Point x = PointOf(params);
  const double inv_sigma = 1.0 / sigma;
  const int n = static_cast<int>(raw.size());
  *ne = MagNormalEquations();
  if (distances != nullptr) distances->resize(raw.size());
  const std::unique_ptr<Block> k(new Block);  // default-initialised: no 25 kB of zeros per pass
  uint8_t use[kBlock];
  CostSum cost;
  for (int i0 = 0; i0 < n; i0 += kBlock) {
    const int m = std::min(kBlock, n - i0);
    for (int i = 0; i < m; ++i) {
      for (int c = 0; c < 3; ++c) k->x[c][i] = raw[i0 + i](c) - x.v[c];
      use[i] = skip != nullptr && (*skip)[i0 + i] ? 0 : 1;
    }
    if (jacobian) {
      BlockDistances<true>(x.w, x.b, m, k.get());
    } else {
      BlockDistances<false>(x.w, x.b, m, k.get());
    }
    for (int i = 0; i < m; ++i) k->e[i] = use[i] ? k->r[i] * inv_sigma : 0.0;
    if (distances != nullptr) std::copy(k->r, k->r + m, distances->data() + i0);
    BlockLoss(rho, m, use, k.get(), &cost);
    if (!jacobian) continue;
    for (int i = 0; i < m; ++i) k->d[i] *= k->e[i] * inv_sigma;  // rho' x / sigma
    for (int i = 0; i < m; ++i) k->omega[i] *= inv_sigma * inv_sigma;
    for (int c = 0; c < 10 && skip != nullptr; ++c) {
      for (int i = 0; i < m; ++i) k->j(c, i) = use[i] ? k->j(c, i) : 0.0;
    }
    for (int c = 0; c < 10; ++c) {
      for (int i = 0; i < m; ++i) k->jw(c, i) = k->j(c, i) * k->omega[i];
    }
    const auto j = k->j.leftCols(m);
    ne->g.noalias() += j * Eigen::Map<const Eigen::VectorXd>(k->d, m);
    if (hessian) ne->h.triangularView<Eigen::Upper>() += k->jw.leftCols(m) * j.transpose();
  }
  ne->h.triangularView<Eigen::StrictlyLower>() = ne->h.transpose();
  ne->cost = cost.Total(rho);
  ne->finite = std::isfinite(ne->cost) && ne->h.allFinite() && ne->g.allFinite();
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
