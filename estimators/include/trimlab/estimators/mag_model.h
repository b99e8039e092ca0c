// Magnetometer hard/soft-iron model (docs/mag-calibration.md), written once for every scalar:
// float on a device, double in the workbench, ceres::Jet inside the cost functions of
// problems/mag_ellipsoid.h.
//
// Model. A magnetometer reading is
//
//   raw = W^-1 * h + V + noise,   |h| = B,
//
// where h is the undistorted field in the sensor frame, V the hard-iron offset (units of raw),
// W the symmetric positive-definite soft-iron correction with det(W) = 1 and B the field
// strength in units of raw. The trim is the project's one convention,
//
//   calibrated = W * (raw - V)        (trimlab/estimators/trim.h, matrix = W, offset = V),
//
// so the calibrated readings lie on a sphere of radius B. det(W) = 1 separates shape (W) from
// size (B); all-zero tangent coordinates and V = 0 give W = I, the identity trim.
//
// Storage of W: 6 numbers, the upper triangle row by row, [w00, w01, w02, w11, w12, w22].
//
// The set {W symmetric, positive definite, det W = 1} is a 5-dimensional manifold. Its chart at a
// point X = L L^T (Cholesky) is
//
//   Plus(X, delta) = L * exp(S(delta)) * L^T,  S(delta) = sum_k delta_k * E_k,
//
// with E_k an orthonormal (Frobenius) basis of the symmetric traceless matrices:
//   E_0 = diag(1, -1, 0)/sqrt(2),  E_1 = diag(1, 1, -2)/sqrt(6),
//   E_2 = (e0 e1' + e1 e0')/sqrt(2), E_3 = (e0 e2' + e2 e0')/sqrt(2), E_4 = (e1 e2' + e2 e1')/sqrt(2).
// exp of a symmetric matrix is symmetric positive definite and exp(S) has determinant
// e^trace(S) = 1, so every step stays on the manifold exactly; Minus(Y, X) = S^-1(log(L^-1 Y L^-T))
// inverts it. Using only E_0 and E_1 (tangent size 2) keeps a diagonal W diagonal: that is the
// "diagonal" model's manifold. Why this chart rather than W = exp(S) globally: the cost functions
// then see W as a plain symmetric matrix whose entries enter linearly (cheap analytic Jacobians,
// no matrix exponential under autodiff), and the chart is re-centred at every accepted step.
//
// Header-only, Eigen only, fixed-size types, no heap, no exceptions.
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "trimlab/estimators/types.h"  // Vec3<T>, Mat3<T>

namespace trimlab {


// ---- storage of a symmetric 3x3 matrix --------------------------------------------------------

template <typename T>
Mat3<T> SymmetricFromUpper(const T* w) {
  Mat3<T> m;
  m << w[0], w[1], w[2],  //
      w[1], w[3], w[4],   //
      w[2], w[4], w[5];
  return m;
}

template <typename T>
void UpperFromSymmetric(const Mat3<T>& m, T* w) {
  w[0] = m(0, 0);
  w[1] = m(0, 1);
  w[2] = m(0, 2);
  w[3] = m(1, 1);
  w[4] = m(1, 2);
  w[5] = m(2, 2);
}

// ---- the measurement model ----------------------------------------------------------------------

// Calibrated reading W * (raw - V).
template <typename T>
Vec3<T> MagCorrect(const Vec3<T>& raw, const Vec3<T>& offset, const Mat3<T>& w) {
  return w * (raw - offset);
}

// First-order orthogonal distance from `raw` to the ellipsoid {x : |W (x - V)| = B}, in units of
// raw. With f(x) = |W (x - V)|, the distance to the level set f = B is (f - B) / |grad f| to first
// order, and grad f = W y / |y| with y = W (raw - V), hence
//
//   r = (|y| - B) * |y| / |W y|.
//
// Dividing by the gradient norm is what makes the estimate maximum-likelihood under isotropic
// noise on raw (docs/mag-calibration.md#residual): the plain radial residual |y| - B weights
// samples by the local stretch of the ellipsoid. A reading at the centre (y = 0) has no
// direction; it gets r = -B without a derivative instead of a division by zero.
template <typename T>
T MagEllipsoidDistance(const Vec3<T>& raw, const Vec3<T>& offset, const Mat3<T>& w,
                       const T& field) {
  using std::sqrt;
  const Vec3<T> y = w * (raw - offset);
  const Vec3<T> z = w * y;
  const T zz = z.squaredNorm();
  if (!(zz > T(0))) return -field;
  const T rho = sqrt(y.squaredNorm());
  return (rho - field) * rho / sqrt(zz);
}

// A fitted magnetometer model (double in the workbench, float on a device).
template <typename T>
struct MagEllipsoidModel {
  Vec3<T> offset = Vec3<T>::Zero();        // V, units of raw
  Mat3<T> matrix = Mat3<T>::Identity();    // W, symmetric, det 1
  T field = T(1);                                // B, units of raw

  Vec3<T> Correct(const Vec3<T>& raw) const { return MagCorrect(raw, offset, matrix); }
  T Distance(const Vec3<T>& raw) const { return MagEllipsoidDistance(raw, offset, matrix, field); }
  // Magnitude of the calibrated reading relative to B, minus 1 (a runtime disturbance cue).
  T RelativeFieldError(const Vec3<T>& raw) const { return Correct(raw).norm() / field - T(1); }
};

// ---- the symmetric, unit-determinant chart ------------------------------------------------------

// S(delta) for a tangent vector of size 5 (full) or 2 (diagonal only).
template <typename T>
Mat3<T> SymmetricTracelessFromTangent(const T* delta, int tangent_size) {
  const T r2 = T(0.70710678118654752440);  // 1/sqrt(2)
  const T r6 = T(0.40824829046386301637);  // 1/sqrt(6)
  Mat3<T> s = Mat3<T>::Zero();
  s(0, 0) = delta[0] * r2 + delta[1] * r6;
  s(1, 1) = -delta[0] * r2 + delta[1] * r6;
  s(2, 2) = T(-2) * delta[1] * r6;
  if (tangent_size == 5) {
    s(0, 1) = s(1, 0) = delta[2] * r2;
    s(0, 2) = s(2, 0) = delta[3] * r2;
    s(1, 2) = s(2, 1) = delta[4] * r2;
  }
  return s;
}

// The tangent coordinates <S, E_k> of a symmetric matrix (its trace part is dropped).
template <typename T>
void TangentFromSymmetric(const Mat3<T>& s, int tangent_size, T* delta) {
  const T r2 = T(0.70710678118654752440);
  const T r6 = T(0.40824829046386301637);
  delta[0] = (s(0, 0) - s(1, 1)) * r2;
  delta[1] = (s(0, 0) + s(1, 1) - T(2) * s(2, 2)) * r6;
  if (tangent_size == 5) {
    delta[2] = (s(0, 1) + s(1, 0)) * r2;
    delta[3] = (s(0, 2) + s(2, 0)) * r2;
    delta[4] = (s(1, 2) + s(2, 1)) * r2;
  }
}

// Matrix exponential of a symmetric 3x3 matrix by scaling and squaring with a degree-12 Taylor
// polynomial (truncation below 1e-17 relative once |S|/2^k <= 1/4). Arithmetic only, so it also
// runs on ceres::Jet.
template <typename T>
Mat3<T> SymmetricExp(const Mat3<T>& s) {
  using std::sqrt;
  T norm = sqrt(s.squaredNorm());
  int squarings = 0;
  Mat3<T> a = s;
  while (norm > T(0.25) && squarings < 40) {
    a *= T(0.5);
    norm *= T(0.5);
    ++squarings;
  }
  Mat3<T> result = Mat3<T>::Identity();
  Mat3<T> term = Mat3<T>::Identity();
  for (int k = 1; k <= 12; ++k) {
    term = term * a / T(k);
    result += term;
  }
  for (int i = 0; i < squarings; ++i) result = result * result;
  return T(0.5) * (result + result.transpose());
}

// Cholesky factor L (lower, positive diagonal) of a symmetric positive-definite 3x3 matrix.
// Returns false when m is not positive definite.
template <typename T>
bool Cholesky3(const Mat3<T>& m, Mat3<T>* l) {
  using std::sqrt;
  Mat3<T>& L = *l;
  L.setZero();
  if (!(m(0, 0) > T(0))) return false;
  L(0, 0) = sqrt(m(0, 0));
  L(1, 0) = m(1, 0) / L(0, 0);
  L(2, 0) = m(2, 0) / L(0, 0);
  const T d1 = m(1, 1) - L(1, 0) * L(1, 0);
  if (!(d1 > T(0))) return false;
  L(1, 1) = sqrt(d1);
  L(2, 1) = (m(2, 1) - L(2, 0) * L(1, 0)) / L(1, 1);
  const T d2 = m(2, 2) - L(2, 0) * L(2, 0) - L(2, 1) * L(2, 1);
  if (!(d2 > T(0))) return false;
  L(2, 2) = sqrt(d2);
  return true;
}

// Plus(X, delta) = L exp(S(delta)) L^T with X = L L^T, both stored as upper triangles. Returns
// false when x is not positive definite.
template <typename T>
bool UnitDetSpdPlus(const T* x, const T* delta, int tangent_size, T* x_plus_delta) {
  Mat3<T> l;
  if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
  Mat3<T> y = l * SymmetricExp(SymmetricTracelessFromTangent(delta, tangent_size)) *
                 l.transpose();
  y = T(0.5) * (y + y.transpose());
  // det(y) = det(x) exactly in exact arithmetic; dividing by its cube root removes the rounding
  // drift of long step sequences (its derivative in delta is zero, as trace S = 0).
  using std::cbrt;
  y /= cbrt(y.determinant());
  UpperFromSymmetric<T>(y, x_plus_delta);
  return true;
}

// Matrix logarithm of a symmetric positive-definite 3x3 matrix (eigen-decomposition; plain
// floating point only). Returns false when m is not positive definite.
template <typename T>
bool SymmetricLog(const Mat3<T>& m, Mat3<T>* log_m) {
  using std::log;
  Eigen::SelfAdjointEigenSolver<Mat3<T>> eig(m);
  if (eig.info() != Eigen::Success) return false;
  const Vec3<T> ev = eig.eigenvalues();
  if (!(ev.minCoeff() > T(0))) return false;
  const Vec3<T> log_ev(log(ev(0)), log(ev(1)), log(ev(2)));
  *log_m = eig.eigenvectors() * log_ev.asDiagonal() * eig.eigenvectors().transpose();
  return true;
}

// Minus(Y, X) = tangent coordinates of log(L^-1 Y L^-T), X = L L^T (plain floating point only).
template <typename T>
bool UnitDetSpdMinus(const T* y, const T* x, int tangent_size, T* y_minus_x) {
  Mat3<T> l;
  if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
  const Mat3<T> l_inv = l.inverse();
  const Mat3<T> m = l_inv * SymmetricFromUpper(y) * l_inv.transpose();
  Mat3<T> log_m;
  if (!SymmetricLog<T>(T(0.5) * (m + m.transpose()), &log_m)) return false;
  TangentFromSymmetric(log_m, tangent_size, y_minus_x);
  return true;
}

}  // namespace trimlab
