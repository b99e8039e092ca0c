// Magnetometer ellipsoid fit: per-sample residuals and the manifold of W
// (docs/mag-calibration.md).
//
// Model (trimlab/estimators/mag_model.h): raw = W^-1 h + V + noise, |h| = B, W symmetric
// positive definite with det W = 1, trim calibrated = W (raw - V).
//
// Parameter blocks, in this order everywhere:
//   offset  V  [3]  units of raw
//   matrix  W  [6]  upper triangle row by row [w00 w01 w02 w11 w12 w22], on
//                   SymmetricUnitDetManifold (tangent 5, or 2 for the diagonal model); held
//                   constant at the identity for the hard-iron model
//   field   B  [1]  units of raw
//
// Residual of one sample (MagEllipsoidDistance): the first-order orthogonal distance from the
// reading to the ellipsoid, r = (|y| - B) |y| / |W y| with y = W (raw - V), whitened by the noise
// standard deviation sigma: e = r / sigma. Under isotropic Gaussian noise of deviation sigma on
// raw this makes the fit maximum-likelihood to first order in sigma (the nuisance directions of
// the true field drop out: only the normal component of the noise changes the distance).
//
// Two cost functions with that residual, both one sample and both gradient-checked by the tests:
//   MagEllipsoidResidual          templated, autodiff (the reference)
//   MagEllipsoidAnalyticResidual  the analytic Jacobian (MagEllipsoidDistanceJacobian), which the
//                                 magnetometer solver in calib/mag/ sums into its normal equations
// The robust loss is not part of a residual: it is a ceres::LossFunction (calib's RobustLoss).
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/sized_cost_function.h>

#include "trimlab/estimators/mag_model.h"

namespace trimlab::problems {

// ---- one sample, autodiff ----------------------------------------------------------------------

class MagEllipsoidResidual {
 public:
  MagEllipsoidResidual(const Eigen::Vector3d& raw, double sigma)
      : raw_(raw), inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* offset, const T* w_upper, const T* field, T* residual) const {
    const Eigen::Map<const Vec3<T>> v(offset);
    const Mat3<T> w = SymmetricFromUpper(w_upper);
    residual[0] = MagEllipsoidDistance<T>(raw_.cast<T>(), v, w, field[0]) * T(inv_sigma_);
    return true;
  }

  // Residual size 1; parameter blocks offset [3], matrix [6], field [1].
  static ceres::CostFunction* Create(const Eigen::Vector3d& raw, double sigma) {
    return new ceres::AutoDiffCostFunction<MagEllipsoidResidual, 1, 3, 6, 1>(
        new MagEllipsoidResidual(raw, sigma));
  }

 private:
  const Eigen::Vector3d raw_;
  const double inv_sigma_;
};

// ---- one sample, analytic Jacobian ----------------------------------------------------------------
//
// Derivation (a = raw - V, y = W a, z = W y, u = W z, v = W u, rho = |y|, zeta = |z|,
// r = (rho - B) rho / zeta):
//   dr = (2 rho - B) / zeta * d rho  -  r / zeta * d zeta  -  rho / zeta * dB
//   d rho  = y . dy / rho,           d zeta = z . dz / zeta
//   offset:  dy = -W dV, dz = -W^2 dV  =>  y . dy = -z . dV,  z . dz = -v . dV
//   matrix:  dy = E a, dz = E y + W E a for the symmetric basis matrix E of entry (k, l), so
//            y . dy = sym(y, a)_kl,  z . dz = sym(z, y)_kl + sym(u, a)_kl
//            with sym(p, q)_kl = p_k q_l + p_l q_k (k != l) and p_k q_k (k == l).
// A reading exactly at the centre (z = 0) has no direction: r = -B, dr/dB = -1 and the other
// derivatives 0 (the value MagEllipsoidDistance gives there).

// The distance r (units of raw) of one reading and, when J_r_params is not null, its derivatives
// in the 10 ambient parameters [V0 V1 V2 w00 w01 w02 w11 w12 w22 B].
inline double MagEllipsoidDistanceJacobian(const Eigen::Vector3d& raw, const double* offset,
                                           const double* w_upper, double field,
                                           double* J_r_params) {
  const Eigen::Matrix3d w = SymmetricFromUpper(w_upper);
  const Eigen::Vector3d a = raw - Eigen::Map<const Eigen::Vector3d>(offset);
  const Eigen::Vector3d y = w * a;
  const Eigen::Vector3d z = w * y;
  const double zz = z.squaredNorm();
  if (!(zz > 0)) {
    if (J_r_params != nullptr) {
      for (int k = 0; k < 9; ++k) J_r_params[k] = 0;
      J_r_params[9] = -1;
    }
    return -field;
  }
  const double rho = y.norm();
  const double zeta = std::sqrt(zz);
  const double r = (rho - field) * rho / zeta;
  if (J_r_params == nullptr) return r;
  // c_rho multiplies y . dy and c_zeta multiplies z . dz.
  const double c_rho = rho > 0 ? (2.0 * rho - field) / (zeta * rho) : 0.0;
  const double c_zeta = -r / zz;
  const Eigen::Vector3d u = w * z;
  const Eigen::Vector3d v = w * u;
  const Eigen::Vector3d d_offset = -(c_rho * z + c_zeta * v);
  // c_rho y + c_zeta u pairs with a, c_zeta z with y.
  const Eigen::Vector3d p = c_rho * y + c_zeta * u;
  const Eigen::Vector3d q = c_zeta * z;
  J_r_params[0] = d_offset(0);
  J_r_params[1] = d_offset(1);
  J_r_params[2] = d_offset(2);
  J_r_params[3] = p(0) * a(0) + q(0) * y(0);
  J_r_params[4] = p(0) * a(1) + p(1) * a(0) + q(0) * y(1) + q(1) * y(0);
  J_r_params[5] = p(0) * a(2) + p(2) * a(0) + q(0) * y(2) + q(2) * y(0);
  J_r_params[6] = p(1) * a(1) + q(1) * y(1);
  J_r_params[7] = p(1) * a(2) + p(2) * a(1) + q(1) * y(2) + q(2) * y(1);
  J_r_params[8] = p(2) * a(2) + q(2) * y(2);
  J_r_params[9] = -rho / zeta;
  return r;
}

// The whitened residual e = r / sigma of one sample with the analytic Jacobian; the same value as
// MagEllipsoidResidual.
class MagEllipsoidAnalyticResidual : public ceres::SizedCostFunction<1, 3, 6, 1> {
 public:
  MagEllipsoidAnalyticResidual(const Eigen::Vector3d& raw, double sigma)
      : raw_(raw), inv_sigma_(1.0 / sigma) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    double J[10];
    const bool want = jacobians != nullptr;
    const double r = MagEllipsoidDistanceJacobian(raw_, parameters[0], parameters[1],
                                                  parameters[2][0], want ? J : nullptr);
    residuals[0] = r * inv_sigma_;
    if (!want) return std::isfinite(residuals[0]);
    const int offsets[3] = {0, 3, 9};
    const int sizes[3] = {3, 6, 1};
    for (int b = 0; b < 3; ++b) {
      if (jacobians[b] == nullptr) continue;
      for (int k = 0; k < sizes[b]; ++k) jacobians[b][k] = J[offsets[b] + k] * inv_sigma_;
    }
    return std::isfinite(residuals[0]);
  }

 private:
  const Eigen::Vector3d raw_;
  const double inv_sigma_;
};

// ---- the manifold of W -------------------------------------------------------------------------
//
// Symmetric positive-definite 3x3 matrices with unit determinant, stored as the upper triangle
// (ambient size 6). The chart is the one in trimlab/estimators/mag_model.h:
// Plus(X, delta) = L exp(S(delta)) L^T, X = L L^T. Tangent size 5 (full) or 2 (diagonal
// matrices only: the "diagonal" model). At delta = 0 the derivative of Plus is
// d/d delta_k = L E_k L^T, and Minus' derivative in y at y = x maps an ambient change dY to
// <L^-1 dY L^-T, E_k>; the two are inverse on the tangent space.
class SymmetricUnitDetManifold : public ceres::Manifold {
 public:
  explicit SymmetricUnitDetManifold(bool diagonal_only = false)
      : tangent_size_(diagonal_only ? 2 : 5) {}

  int AmbientSize() const override { return 6; }
  int TangentSize() const override { return tangent_size_; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    return UnitDetSpdPlus(x, delta, tangent_size_, x_plus_delta);
  }

  // Row-major 6 x TangentSize().
  bool PlusJacobian(const double* x, double* jacobian) const override {
    Eigen::Matrix3d l;
    if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
    for (int k = 0; k < tangent_size_; ++k) {
      double unit[5] = {0, 0, 0, 0, 0};
      unit[k] = 1.0;
      const Eigen::Matrix3d d = l * SymmetricTracelessFromTangent(unit, tangent_size_) *
                                l.transpose();
      double upper[6];
      UpperFromSymmetric<double>(d, upper);
      for (int a = 0; a < 6; ++a) jacobian[a * tangent_size_ + k] = upper[a];
    }
    return true;
  }

  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    return UnitDetSpdMinus(y, x, tangent_size_, y_minus_x);
  }

  // Row-major TangentSize() x 6.
  bool MinusJacobian(const double* x, double* jacobian) const override {
    Eigen::Matrix3d l;
    if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
    const Eigen::Matrix3d l_inv = l.inverse();
    for (int a = 0; a < 6; ++a) {
      double unit[6] = {0, 0, 0, 0, 0, 0};
      unit[a] = 1.0;
      const Eigen::Matrix3d m = l_inv * SymmetricFromUpper(unit) * l_inv.transpose();
      double delta[5];
      TangentFromSymmetric<double>(m, tangent_size_, delta);
      for (int k = 0; k < tangent_size_; ++k) jacobian[k * 6 + a] = delta[k];
    }
    return true;
  }

 private:
  const int tangent_size_;
};

}  // namespace trimlab::problems
