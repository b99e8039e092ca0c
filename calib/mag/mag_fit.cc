// Magnetometer closed-form fits (the algebraic initial guesses) and the predicted direction
// error. Every fit streams over the samples (no design matrix is kept) and can leave samples out
// through a mask, so trimming a start copies nothing.
#include <algorithm>
#include <cmath>
#include <complex>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "mag_internal.h"
#include "trimlab/calib/mag_calibration.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;

using Mask = std::vector<uint8_t>;

bool Kept(const Mask* skip, size_t i) { return skip == nullptr || !(*skip)[i]; }

// Data centred on their mean and scaled to unit RMS radius, for well-conditioned design matrices.
struct Normalised {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 1.0;
  size_t count = 0;
};

Normalised NormaliseFor(const std::vector<Eigen::Vector3d>& raw, const Mask* skip) {
  Normalised n;
  for (size_t i = 0; i < raw.size(); ++i) {
    if (!Kept(skip, i)) continue;
    n.centre += raw[i];
    ++n.count;
  }
  if (n.count == 0) return n;
  n.centre /= static_cast<double>(n.count);
  double ss = 0;
  for (size_t i = 0; i < raw.size(); ++i) {
    if (Kept(skip, i)) ss += (raw[i] - n.centre).squaredNorm();
  }
  n.scale = std::sqrt(ss / static_cast<double>(n.count));
  return n;
}

// Sums row row' and row * rhs over the kept samples, a block of rows at a time (one rank update
// per block instead of per sample, and no N-row design matrix). `row_of` fills the design row of
// a normalised reading and returns its right-hand side.
template <int kCols, typename RowOf>
void Scatter(const std::vector<Eigen::Vector3d>& raw, const Mask* skip, const Normalised& n,
             RowOf row_of, Eigen::Matrix<double, kCols, kCols>* ata,
             Eigen::Matrix<double, kCols, 1>* atb) {
  constexpr int kBlock = 64;
  Eigen::Matrix<double, kCols, kBlock> rows;
  Eigen::Matrix<double, kBlock, 1> rhs;
  ata->setZero();
  atb->setZero();
  int fill = 0;
  auto flush = [&]() {
    rows.rightCols(kBlock - fill).setZero();
    rhs.tail(kBlock - fill).setZero();
    ata->template selfadjointView<Eigen::Lower>().rankUpdate(rows);
    atb->noalias() += rows * rhs;
    fill = 0;
  };
  for (size_t i = 0; i < raw.size(); ++i) {
    if (!Kept(skip, i)) continue;
    Eigen::Matrix<double, kCols, 1> row;
    rhs(fill) = row_of((raw[i] - n.centre) / n.scale, &row);
    rows.col(fill++) = row;
    if (fill == kBlock) flush();
  }
  if (fill > 0) flush();
  *ata = ata->template selfadjointView<Eigen::Lower>();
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

Status CheckCount(size_t count, size_t unknowns, const char* what) {
  if (count < unknowns) {
    return Status::InvalidInput(std::string("the ") + what + " fit needs at least " +
                                std::to_string(unknowns) + " samples, got " +
                                std::to_string(count));
  }
  return Status::Ok();
}

Status Normalise(const std::vector<Eigen::Vector3d>& raw, const Mask* skip, size_t unknowns,
                 const char* what, Normalised* n) {
  *n = NormaliseFor(raw, skip);
  TRIMLAB_RETURN_IF_ERROR(CheckCount(n->count, unknowns, what));
  if (!(n->scale > 0) || !std::isfinite(n->scale)) {
    return Status::InvalidInput("all readings are identical");
  }
  return Status::Ok();
}

Status FitSphere(const std::vector<Eigen::Vector3d>& raw, const Mask* skip, MagParams* params) {
  Normalised n;
  TRIMLAB_RETURN_IF_ERROR(Normalise(raw, skip, 4, "sphere", &n));
  // |x|^2 = 2 c.x + k  ->  [2x 2y 2z 1] theta = |x|^2
  Eigen::Matrix4d ata;
  Eigen::Vector4d atb;
  Scatter<4>(raw, skip, n, [](const Eigen::Vector3d& x, Eigen::Vector4d* row) {
    *row << 2 * x(0), 2 * x(1), 2 * x(2), 1.0;
    return x.squaredNorm();
  }, &ata, &atb);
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

Status FitDiagonal(const std::vector<Eigen::Vector3d>& raw, const Mask* skip, MagParams* params) {
  Normalised n;
  TRIMLAB_RETURN_IF_ERROR(Normalise(raw, skip, 6, "axis-aligned ellipsoid", &n));
  // a x^2 + b y^2 + c z^2 + 2 p x + 2 q y + 2 r z = 1
  Eigen::Matrix<double, 6, 6> ata;
  Eigen::Matrix<double, 6, 1> atb;
  Scatter<6>(raw, skip, n, [](const Eigen::Vector3d& x, Eigen::Matrix<double, 6, 1>* row) {
    *row << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(0), 2 * x(1), 2 * x(2);
    return 1.0;
  }, &ata, &atb);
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

// The index of the real eigenvector with v' C1 v > 0 (the ellipsoid side of the constraint) and
// the least eigenvalue (0 for noise-free points), or -1 when none qualifies.
int EllipsoidEigenvector(const Eigen::EigenSolver<Eigen::Matrix<double, 6, 6>>& es) {
  Eigen::Matrix<double, 6, 6> c1 = Eigen::Matrix<double, 6, 6>::Zero();
  c1.topLeftCorner<3, 3>() << -1, 1, 1, 1, -1, 1, 1, 1, -1;
  c1.bottomRightCorner<3, 3>() = -4.0 * Eigen::Matrix3d::Identity();
  int best = -1;
  double best_value = 0;
  for (int k = 0; k < 6; ++k) {
    const std::complex<double> ev = es.eigenvalues()(k);
    if (std::fabs(ev.imag()) > 1e-9 * (1.0 + std::fabs(ev.real()))) continue;
    const Eigen::Matrix<double, 6, 1> v = es.eigenvectors().col(k).real();
    if (!v.allFinite() || !(v.dot(c1 * v) > 0)) continue;
    if (best < 0 || ev.real() < best_value) {
      best_value = ev.real();
      best = k;
    }
  }
  return best;
}

// Li, Q. and Griffiths, J. G., "Least squares ellipsoid specific fitting", Geometric Modeling and
// Processing 2004: minimise |D v|^2 subject to k J - I^2 = 1 (k = 4), which only ellipsoids (with
// axis ratios up to 2) satisfy. The 10x10 scatter splits into the quadratic part v1 (6) and the
// linear part v2 (4); v2 = -S22^-1 S12^T v1 and v1 is the eigenvector of
// C1^-1 (S11 - S12 S22^-1 S12^T) with the positive eigenvalue.
Status FitEllipsoid(const std::vector<Eigen::Vector3d>& raw, const Mask* skip, MagParams* params) {
  Normalised n;
  TRIMLAB_RETURN_IF_ERROR(Normalise(raw, skip, 10, "ellipsoid", &n));
  // Rows [x^2, y^2, z^2, 2yz, 2xz, 2xy, 2x, 2y, 2z, 1] for the quadric
  // a x^2 + b y^2 + c z^2 + 2f yz + 2g xz + 2h xy + 2p x + 2q y + 2r z + d = 0.
  Eigen::Matrix<double, 10, 10> s;
  Eigen::Matrix<double, 10, 1> unused;
  Scatter<10>(raw, skip, n, [](const Eigen::Vector3d& x, Eigen::Matrix<double, 10, 1>* row) {
    *row << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(1) * x(2), 2 * x(0) * x(2),
        2 * x(0) * x(1), 2 * x(0), 2 * x(1), 2 * x(2), 1.0;
    return 0.0;
  }, &s, &unused);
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
  const int best = EllipsoidEigenvector(es);
  if (best < 0) {
    return Status::InvalidInput(
        "the readings do not lie on an ellipsoid (the ellipsoid-specific fit found no ellipsoid "
        "solution)");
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
  return FitSphere(raw, nullptr, params);
}

Status FitDiagonalAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params) {
  return FitDiagonal(raw, nullptr, params);
}

Status FitEllipsoidAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagParams* params) {
  return FitEllipsoid(raw, nullptr, params);
}

Status FitMagAlgebraic(const std::vector<Eigen::Vector3d>& raw, MagModel model, MagParams* params) {
  return internal::FitMagAlgebraicMasked(raw, nullptr, model, params);
}

Status internal::FitMagAlgebraicMasked(const std::vector<Eigen::Vector3d>& raw,
                                       const std::vector<uint8_t>* skip, MagModel model,
                                       MagParams* params) {
  switch (model) {
    case MagModel::kHardIron:
      return FitSphere(raw, skip, params);
    case MagModel::kDiagonal:
      return FitDiagonal(raw, skip, params);
    case MagModel::kEllipsoid:
    case MagModel::kAuto:
      break;
  }
  return FitEllipsoid(raw, skip, params);
}

// ---- predicted direction error ----------------------------------------------------------------------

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
