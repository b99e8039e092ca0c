// Inline motion and sensor generator for the orientation filter tests (the runtime tests build
// without the simulator in datasets/). Smooth random rotation from a sum of sinusoidal rates,
// optional linear acceleration, white sensor noise given as densities, a constant gyroscope bias
// plus random walk, and an optional magnetic disturbance in an interval.
//
//   omega_sensor(t) = sum_k A_k sin(2 pi f_k t + phi_k)        (rad/s, per axis)
//   gyro  = omega + b(t) + n_g,   n_g ~ N(0, (N_g * sqrt(rate))^2)
//   accel = R^T (a_lin + g e_z) + n_a,   mag = R^T (m_earth + d(t)) + n_m
// where R = R_earth_sensor and the magnetic field is B [0, cos(dip), -sin(dip)] (ENU).
#pragma once

#include <cmath>
#include <random>

#include <Eigen/Core>
#include "trimlab/estimators/types.h"

namespace trimlab_test {

struct MotionConfig {
  double rate_hz = 100.0;
  double rate_amplitude = 1.0;   // rad/s, per axis (sum of three sinusoids)
  double rest_s = 0.0;           // rest at the start
  double linear_accel = 0.0;     // m/s^2 amplitude of a smooth linear acceleration
  // Typical consumer MEMS figures: 0.011 deg/s/sqrt(Hz), 200 ug/sqrt(Hz), 0.05 uT/sqrt(Hz).
  double gyro_noise_density = 2e-4;   // rad/s/sqrt(Hz)
  double accel_noise_density = 2e-3;  // m/s^2/sqrt(Hz)
  double mag_noise_density = 0.05;    // uT/sqrt(Hz)
  double bias_random_walk = 0.0;      // rad/s^2/sqrt(Hz)
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  double field_ut = 50.0, dip_deg = 60.0;
  double gravity = 9.80665;
  // Magnetic disturbance: `disturbance_ut` (earth frame, constant) between the two times.
  Eigen::Vector3d disturbance_ut = Eigen::Vector3d::Zero();
  double disturbance_start = 1e9, disturbance_end = 1e9;
  unsigned seed = 1;
};

struct Sample {
  double t = 0;
  Eigen::Vector3d gyro, accel, mag;
  Eigen::Vector4d q_true;  // q_earth_sensor [w, x, y, z]
  Eigen::Vector3d bias_true;
};

inline Eigen::Vector4d QMul(const Eigen::Vector4d& p, const Eigen::Vector4d& q) {
  return Eigen::Vector4d(p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
                         p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
                         p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
                         p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]);
}
inline Eigen::Vector4d QConj(const Eigen::Vector4d& q) {
  return Eigen::Vector4d(q[0], -q[1], -q[2], -q[3]);
}
inline Eigen::Matrix3d QMatrix(const Eigen::Vector4d& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  Eigen::Matrix3d r;
  r << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return r;
}
inline Eigen::Vector4d QExp(const Eigen::Vector3d& rv) {
  const double a = rv.norm();
  if (a < 1e-12) return Eigen::Vector4d(1, 0.5 * rv.x(), 0.5 * rv.y(), 0.5 * rv.z()).normalized();
  const double s = std::sin(0.5 * a) / a;
  return Eigen::Vector4d(std::cos(0.5 * a), s * rv.x(), s * rv.y(), s * rv.z());
}
// Rotation vector of the earth-frame error est (x) true^-1 (rad): its norm is the angle.
inline Eigen::Vector3d ErrorEarth(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  Eigen::Vector4d e = QMul(q_est, QConj(q_true));
  if (e[0] < 0) e = -e;
  const double s = e.tail<3>().norm();
  if (s < 1e-15) return 2.0 * e.tail<3>();
  return e.tail<3>() * (2.0 * std::atan2(s, e[0]) / s);
}
inline double AngleDeg(const Eigen::Vector4d& a, const Eigen::Vector4d& b) {
  return ErrorEarth(a, b).norm() * trimlab::kDegPerRad;
}
// Heading and inclination parts of the earth-frame error (deg), as in bench/broad_eval.cc.
inline double HeadingErrorDeg(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  Eigen::Vector4d e = QMul(q_est, QConj(q_true));
  return 2.0 * std::atan(std::abs(e[3] / e[0])) * trimlab::kDegPerRad;
}
inline double InclinationErrorDeg(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  Eigen::Vector4d e = QMul(q_est, QConj(q_true));
  return 2.0 * std::acos(std::min(1.0, std::sqrt(e[0] * e[0] + e[3] * e[3]))) * trimlab::kDegPerRad;
}

// Quantile of the standard normal distribution: Newton's method on Phi(z) = p (erfc is exact to
// double precision, so the result is too); p in (0, 1).
inline double NormalQuantile(double p) {
  double z = 0.0;
  for (int i = 0; i < 60; ++i) {
    const double cdf = 0.5 * std::erfc(-z / std::sqrt(2.0));
    const double pdf = std::exp(-0.5 * z * z) / std::sqrt(2.0 * trimlab::kPi);
    const double step = (cdf - p) / pdf;
    z -= step;
    if (std::abs(step) < 1e-12) break;
  }
  return z;
}

// Quantile of the chi-square distribution with `dof` degrees of freedom (Wilson-Hilferty:
// (X / k)^(1/3) is close to normal with mean 1 - 2 / (9k) and variance 2 / (9k); for k >= 70 the
// relative error is below 0.05 % at the 2.5 % tails and 0.2 % at the 0.05 % tails).
inline double ChiSquareQuantile(double p, double dof) {
  const double v = 2.0 / (9.0 * dof);
  const double c = 1.0 - v + NormalQuantile(p) * std::sqrt(v);
  return dof * c * c * c;
}

class MotionGenerator {
 public:
  explicit MotionGenerator(const MotionConfig& c) : c_(c), rng_(c.seed), q_(1, 0, 0, 0) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a) {
        freq_[k][a] = 0.05 + 0.4 * u(rng_);
        phase_[k][a] = 2 * trimlab::kPi * u(rng_);
        lin_freq_[k][a] = 0.2 + 0.8 * u(rng_);
      }
    }
    // A random start attitude.
    q_ = QExp(Eigen::Vector3d(u(rng_) - 0.5, u(rng_) - 0.5, 6.0 * (u(rng_) - 0.5)));
    bias_ = c.bias;
  }

  double dt() const { return 1.0 / c_.rate_hz; }
  void set_rate(double hz) { c_.rate_hz = hz; }

  Eigen::Vector3d Omega(double t) const {
    if (t < c_.rest_s) return Eigen::Vector3d::Zero();
    const double ramp = std::min(1.0, (t - c_.rest_s) / 2.0);
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) w[a] += c_.rate_amplitude / 3.0 * std::sin(2 * trimlab::kPi * freq_[k][a] * t + phase_[k][a]);
    return ramp * w;
  }

  Sample Next() {
    Sample s;
    const double h = dt();
    // Midpoint integration of the true attitude over [t, t + h].
    const Eigen::Vector3d w_mid = Omega(t_ + 0.5 * h);
    q_ = QMul(q_, QExp(w_mid * h)).normalized();
    t_ += h;
    s.t = t_;
    s.q_true = q_;
    const Eigen::Matrix3d r = QMatrix(q_);
    std::normal_distribution<double> n(0.0, 1.0);
    const double sq = std::sqrt(c_.rate_hz);
    bias_ += c_.bias_random_walk * std::sqrt(h) * Eigen::Vector3d(n(rng_), n(rng_), n(rng_));
    s.bias_true = bias_;
    s.gyro = w_mid + bias_ + c_.gyro_noise_density * sq * Eigen::Vector3d(n(rng_), n(rng_), n(rng_));
    Eigen::Vector3d a_lin = Eigen::Vector3d::Zero();
    if (c_.linear_accel > 0 && t_ > c_.rest_s) {
      for (int a = 0; a < 3; ++a)
        a_lin[a] = c_.linear_accel * std::sin(2 * trimlab::kPi * lin_freq_[0][a] * t_ + phase_[1][a]);
    }
    s.accel = r.transpose() * (a_lin + Eigen::Vector3d(0, 0, c_.gravity)) +
              c_.accel_noise_density * sq * Eigen::Vector3d(n(rng_), n(rng_), n(rng_));
    const double dip = c_.dip_deg * trimlab::kRadPerDeg;
    Eigen::Vector3d m_e(0, c_.field_ut * std::cos(dip), -c_.field_ut * std::sin(dip));
    if (t_ >= c_.disturbance_start && t_ < c_.disturbance_end) m_e += c_.disturbance_ut;
    s.mag = r.transpose() * m_e + c_.mag_noise_density * sq * Eigen::Vector3d(n(rng_), n(rng_), n(rng_));
    return s;
  }

 private:
  MotionConfig c_;
  std::mt19937 rng_;
  Eigen::Vector4d q_;
  Eigen::Vector3d bias_;
  double t_ = 0.0;
  double freq_[3][3], phase_[3][3], lin_freq_[3][3];
};

}  // namespace trimlab_test
