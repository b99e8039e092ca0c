// Closed-form starting values for the accelerometer / gyroscope calibration: nothing here depends
// on the units of the data or on a nominal sensitivity (docs/models.md, "Starting values").
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "imu_internal.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib::imu_internal {
namespace {

// Centre and RMS radius of a point set, for conditioning.
bool Conditioning(const std::vector<Eigen::Vector3d>& p, Eigen::Vector3d* c, double* s) {
  if (p.empty()) return false;
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const auto& x : p) m += x;
  m /= static_cast<double>(p.size());
  double ss = 0.0;
  for (const auto& x : p) ss += (x - m).squaredNorm();
  ss = std::sqrt(ss / static_cast<double>(p.size()));
  if (!(ss > 0.0) || !std::isfinite(ss)) return false;
  *c = m;
  *s = ss;
  return true;
}

}  // namespace

bool FitEllipsoid(const std::vector<Eigen::Vector3d>& means, double gravity, Eigen::Matrix3d* u,
                  Eigen::Vector3d* offset) {
  const int n = static_cast<int>(means.size());
  if (n < 9) return false;
  Eigen::Vector3d c0;
  double s0;
  if (!Conditioning(means, &c0, &s0)) return false;
  // Algebraic fit of the quadric x^T A x + b.x + c = 0 (10 coefficients up to scale): the right
  // singular vector of the smallest singular value of the design matrix.
  Eigen::MatrixXd d(n, 10);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d x = (means[i] - c0) / s0;
    d.row(i) << x.x() * x.x(), x.y() * x.y(), x.z() * x.z(), 2 * x.x() * x.y(),
        2 * x.x() * x.z(), 2 * x.y() * x.z(), x.x(), x.y(), x.z(), 1.0;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(d, Eigen::ComputeFullV);
  Eigen::Matrix<double, 10, 1> v = svd.matrixV().col(9);
  Eigen::Matrix3d a;
  a << v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2];
  Eigen::Vector3d b(v[6], v[7], v[8]);
  double c = v[9];
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(a);
  if (eig.eigenvalues().maxCoeff() < 0.0) {
    a = -a;
    b = -b;
    c = -c;
    eig.compute(a);
  }
  const Eigen::Vector3d ev = eig.eigenvalues();
  if (!(ev.minCoeff() > 0.0) || ev.maxCoeff() > 1e4 * ev.minCoeff()) return false;
  const Eigen::Vector3d x0 = -0.5 * a.ldlt().solve(b);
  const double k = x0.dot(a * x0) - c;
  if (!(k > 0.0)) return false;
  // |U_n (x - x0)| = g  <=>  U_n^T U_n = g^2 A / k, U_n upper triangular (Cholesky: A = L L^T).
  Eigen::LLT<Eigen::Matrix3d> llt(gravity * gravity * a / k);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Matrix3d un = llt.matrixL().transpose();
  *u = un / s0;
  *offset = c0 + s0 * x0;
  return u->allFinite() && offset->allFinite();
}

bool FitSphere(const std::vector<Eigen::Vector3d>& means, Eigen::Vector3d* center,
               double* radius) {
  const int n = static_cast<int>(means.size());
  if (n < 4) return false;
  Eigen::Vector3d c0;
  double s0;
  if (!Conditioning(means, &c0, &s0)) return false;
  // |x|^2 = 2 x.c + (r^2 - |c|^2), linear in (c, r^2 - |c|^2).
  Eigen::MatrixXd a(n, 4);
  Eigen::VectorXd rhs(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d x = (means[i] - c0) / s0;
    a.row(i) << 2 * x.x(), 2 * x.y(), 2 * x.z(), 1.0;
    rhs[i] = x.squaredNorm();
  }
  const Eigen::Vector4d sol = a.colPivHouseholderQr().solve(rhs);
  const Eigen::Vector3d cn = sol.head<3>();
  const double r2 = sol[3] + cn.squaredNorm();
  if (!(r2 > 0.0) || !sol.allFinite()) return false;
  *center = c0 + s0 * cn;
  *radius = s0 * std::sqrt(r2);
  return true;
}

bool FitFixtureLinear(const std::vector<Eigen::Vector3d>& means,
                      const std::vector<Eigen::Vector3d>& gravity_fixture, Eigen::Matrix3d* m,
                      Eigen::Vector3d* offset) {
  const int n = static_cast<int>(means.size());
  if (n < 4 || gravity_fixture.size() != means.size()) return false;
  Eigen::Vector3d c0;
  double s0;
  if (!Conditioning(means, &c0, &s0)) return false;
  // (m_i - c0) / s0 = [N' b'] [g u_i; 1]: least squares for the 3x4 matrix.
  Eigen::MatrixXd x(4, n), y(3, n);
  for (int i = 0; i < n; ++i) {
    x.col(i) << gravity_fixture[i], 1.0;
    y.col(i) = (means[i] - c0) / s0;
  }
  const Eigen::Matrix4d xxt = x * x.transpose();
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(xxt);
  const Eigen::Vector4d sv = svd.singularValues();
  if (!(sv[3] > 1e-9 * sv[0])) return false;
  const Eigen::Matrix<double, 3, 4> nb = y * x.transpose() * xxt.inverse();
  const Eigen::Matrix3d nn = s0 * nb.leftCols<3>();
  if (!(std::fabs(nn.determinant()) > 0.0)) return false;
  *m = nn.inverse();
  *offset = c0 + s0 * nb.col(3);
  return m->allFinite() && offset->allFinite();
}

double GyroScaleGuess(const std::vector<Eigen::Vector3d>& raw_rotation,
                      const std::vector<Eigen::Vector3d>& u_from,
                      const std::vector<Eigen::Vector3d>& u_to) {
  constexpr double kMinTurn = 20.0 * trimlab::kRadPerDeg;
  std::vector<double> ratios;
  for (std::size_t i = 0; i < raw_rotation.size(); ++i) {
    const double turn = std::acos(std::clamp(u_from[i].dot(u_to[i]), -1.0, 1.0));
    const double raw = raw_rotation[i].norm();
    if (turn > kMinTurn && raw > 0.0) ratios.push_back(turn / raw);
  }
  if (ratios.empty()) return 0.0;
  std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
  const double median = ratios[ratios.size() / 2];
  auto cost = [&](double scale) {
    double sum = 0.0;
    for (std::size_t i = 0; i < raw_rotation.size(); ++i) {
      const Vec3<double> rv = scale * raw_rotation[i];
      const Quat<double> q = RotationVectorToQuat(rv);
      sum += (QuatRotate(QuatConjugate(q), Vec3<double>(u_from[i])) - u_to[i]).squaredNorm();
    }
    return sum;
  };
  // The rotation angle is at least the turn of gravity, so the true scale is at or above most
  // ratios; search log scale over [median / 3, median * 3].
  constexpr int kGrid = 49;
  const double lo = std::log(median / 3.0), hi = std::log(median * 3.0);
  const double step = (hi - lo) / (kGrid - 1);
  int best = 0;
  double best_cost = cost(std::exp(lo));
  for (int k = 1; k < kGrid; ++k) {
    const double c = cost(std::exp(lo + k * step));
    if (c < best_cost) {
      best_cost = c;
      best = k;
    }
  }
  double a = lo + std::max(best - 1, 0) * step, b = lo + std::min(best + 1, kGrid - 1) * step;
  const double phi = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = b - phi * (b - a), x2 = a + phi * (b - a);
  double f1 = cost(std::exp(x1)), f2 = cost(std::exp(x2));
  for (int it = 0; it < 40; ++it) {
    if (f1 < f2) {
      b = x2;
      x2 = x1;
      f2 = f1;
      x1 = b - phi * (b - a);
      f1 = cost(std::exp(x1));
    } else {
      a = x1;
      x1 = x2;
      f1 = f2;
      x2 = a + phi * (b - a);
      f2 = cost(std::exp(x2));
    }
  }
  return std::exp(0.5 * (a + b));
}

}  // namespace trimlab::calib::imu_internal
