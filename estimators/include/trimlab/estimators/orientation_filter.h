// Orientation filter for the device: 6-axis (gyroscope + accelerometer, "IMU") and 9-axis
// (+ magnetometer, "MARG") fusion in one class. Design and derivation: docs/filters.md.
//
// Output: q_earth_sensor [w, x, y, z] (Hamilton), rotating sensor-frame vectors into the ENU earth
// frame; the gyroscope bias (rad/s, sensor frame); the 6x6 error covariance; flags; the linear
// acceleration in the earth frame (m/s^2, gravity removed).
//
// Structure (an error-state Kalman filter on three factors of the attitude):
//
//   q_earth_sensor = q_earth_inertial (x) q_inertial_sensor
//
//   * q_inertial_sensor is the pure strapdown integral of the bias-corrected gyroscope: it defines
//     an "almost inertial" frame I that only drifts with the residual gyroscope error.
//   * The accelerometer is rotated into I and low-pass filtered there by a second-order
//     Butterworth filter (low-frequency lag accel_filter_tau). In I, gravity is nearly constant
//     while the sensor moves, so the filter averages out linear acceleration without lagging the
//     motion; its output is the filter's measurement of the tilt (small residual noise, so the
//     tilt follows it closely: the frequency shaping happens once, in the low-pass).
//   * q_earth_inertial is corrected by a Kalman filter whose error state is
//       x = [dtheta (3, earth frame, true = Exp(dtheta) (x) estimate), db (3, sensor frame)],
//     with dtheta' = -R_earth_sensor db - R_earth_sensor n_gyro and db' = n_bias_walk.
//     Measurements: inclination from the filtered accelerometer (2 rows), heading from the
//     magnetometer (1 row), and the low-pass filtered gyroscope at rest (3 rows, bias).
//   * Decoupling: the accelerometer never corrects heading and the magnetometer only corrects
//     heading (never tilt, never bias). These are Schmidt ("consider") updates: the skipped states
//     keep their estimate and the covariance stays consistent (docs/filters.md, "Decoupling").
//   * Magnetic disturbances: the field norm and dip in the earth frame are compared against a
//     learned reference; a disturbed field is ignored for up to mag_max_rejection_time, then used
//     with inflated noise. A new homogeneous field is accepted after mag_new_time of consistent
//     readings during motion.
//   * Rest detection (gyroscope and accelerometer close to their low-pass values for
//     rest_min_time) feeds the bias measurement.
//
// Header-only, Eigen only, no heap, no exceptions, no printing; templated on the scalar
// (float on a device, double in the workbench, ceres::Jet when Ceres differentiates through it).
// The few value-dependent branches (rest, disturbance, angle wrapping) act on detection logic;
// the Kalman gains themselves are smooth functions of the noise parameters.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>

#include "trimlab/estimators/orientation_filter_params.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab {

// Small helpers over rotations.h (the same [w, x, y, z] 4-vectors).
namespace orientation_internal {

template <typename T>
using V3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using M3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using Q4 = Eigen::Matrix<T, 4, 1>;  // [w, x, y, z]

template <typename T>
Q4<T> Mul(const Q4<T>& p, const Q4<T>& q) {
  return QuatMultiply<T>(p, q);
}

template <typename T>
Q4<T> Normalized(const Q4<T>& q) {
  return QuatNormalized<T>(q);
}

template <typename T>
V3<T> Cross(const V3<T>& a, const V3<T>& b) {
  return V3<T>(a.y() * b.z() - a.z() * b.y(), a.z() * b.x() - a.x() * b.z(),
               a.x() * b.y() - a.y() * b.x());
}

// Inverse of a 3x3 matrix by its adjugate (the callers pass positive definite matrices).
template <typename T>
M3<T> Inverse3(const M3<T>& m) {
  M3<T> adj;
  adj(0, 0) = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
  adj(0, 1) = m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2);
  adj(0, 2) = m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1);
  adj(1, 0) = m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2);
  adj(1, 1) = m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0);
  adj(1, 2) = m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2);
  adj(2, 0) = m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0);
  adj(2, 1) = m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1);
  adj(2, 2) = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
  const T det = m(0, 0) * adj(0, 0) + m(0, 1) * adj(1, 0) + m(0, 2) * adj(2, 0);
  return adj / det;
}

// R(q) = R_earth_sensor for q = q_earth_sensor.
template <typename T>
M3<T> ToMatrix(const Q4<T>& q) {
  return QuatToRotationMatrix<T>(q);
}

// Exp of a rotation vector (rad) as a quaternion (rotations.h RotationVectorToQuat, with the
// series taken further: below 0.1 rad (every gyroscope step at any
// sensible rate) the series to a^4 is exact to 1e-11 and needs no trigonometry; it also keeps the
// derivative finite at zero.
template <typename T>
Q4<T> ExpRotationVector(const V3<T>& rv) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T a2 = rv.squaredNorm();
  if (a2 < T(1e-2)) {
    const T a4 = a2 * a2;
    const T s = T(0.5) - a2 / T(48) + a4 / T(3840);
    return Q4<T>(T(1) - a2 / T(8) + a4 / T(384), s * rv.x(), s * rv.y(), s * rv.z());
  }
  const T a = sqrt(a2);
  const T s = sin(T(0.5) * a) / a;
  return Q4<T>(cos(T(0.5) * a), s * rv.x(), s * rv.y(), s * rv.z());
}

// Rotation about the earth z axis (up) by `angle`.
template <typename T>
Q4<T> YawQuat(const T& angle) {
  using std::cos;
  using std::sin;
  return Q4<T>(cos(T(0.5) * angle), T(0), T(0), sin(T(0.5) * angle));
}

template <typename T>
T WrapPi(T a) {
  const T pi = T(kPi);
  while (a > pi) a -= T(2) * pi;
  while (a < -pi) a += T(2) * pi;
  return a;
}

// Initial alignment: the attitude that maps the measured accelerometer (gravity reads up) onto +z
// and, with `use_mag`, the horizontal magnetometer component onto north (+y). Without the
// magnetometer the heading is the one of the smallest rotation taking the sensor's up onto +z.
template <typename T>
Q4<T> AlignFromVectors(const V3<T>& accel, const V3<T>& mag, bool use_mag, const T& declination) {
  using std::sqrt;
  const V3<T> up = accel / sqrt(accel.squaredNorm());
  if (!use_mag) {
    // q = normalize([1 + up.z, up x z]); the antipodal case turns about x.
    const T w = T(1) + up.z();
    if (w < T(1e-9)) return Q4<T>(T(0), T(1), T(0), T(0));
    return Normalized(Q4<T>(w, up.y(), -up.x(), T(0)));
  }
  V3<T> east = Cross(mag, up);
  east /= sqrt(east.squaredNorm());
  const V3<T> north = Cross(up, east);
  // Rows of R_earth_sensor are the earth axes seen in the sensor frame.
  M3<T> r;
  r.row(0) = east.transpose();
  r.row(1) = north.transpose();
  r.row(2) = up.transpose();
  const Q4<T> q = RotationMatrixToQuat<T>(r);
  return Mul(YawQuat(declination), q);
}

}  // namespace orientation_internal

// Flags (bit mask) describing the last update.
enum OrientationFlag : uint32_t {
  kOrientationInitialised = 1u << 0,   // aligned from a first sample
  kOrientationRest = 1u << 1,          // the sensor is at rest (bias measured)
  kOrientationAccelGated = 1u << 2,    // accelerometer noise inflated (|f| far from g)
  kOrientationMagUsed = 1u << 3,       // the magnetometer corrected heading in this update
  kOrientationMagDisturbed = 1u << 4,  // field norm or dip off the learned reference
  kOrientationMagRejected = 1u << 5,   // disturbed field ignored in this update
  kOrientationMagReference = 1u << 6,  // a field reference (norm, dip) has been learned
  kOrientationInvalidInput = 1u << 7,  // non-finite or zero input ignored in this update
};

// Tuning values in physical units: OrientationFilterParams<T>, its members, units, defaults and
// ranges generated from the one parameter table in estimators/orientation_filter_params.h (the
// defaults are the one set used for all BROAD trials, docs/filters.md, "Parameters").

// Values derived from the parameters and the sample time: the one place where densities become
// discrete variances (Compute()).
template <typename T>
struct OrientationFilterCoefficients {
  T dt = T(0);
  T q_attitude = T(0);  // rad^2 per update: gyro_noise_density^2 * dt
  T q_rate = T(0);      // s^2 per update: gyro_rate_noise^2 * dt (times |omega|^2)
  T q_bias = T(0);      // (rad/s)^2 per update: gyro_bias_random_walk^2 * dt
  T r_accel = T(0);     // rad^2: (accel_noise / gravity)^2
  T r_rest = T(0);      // (rad/s)^2: rest bias measurement, gyro_noise_density^2 / dt
  T k_accel = T(1);     // first-order gains dt / (tau + dt); k_accel: gating's (|f| - g)^2
  T k_accel_pos = T(0);  // accelerometer low-pass (second order): dt * 2 / tau^2, 1/s
  T k_accel_vel = T(0);  // dt * 2 / tau (0 and 0: no filter)
  T k_rest = T(1);
  T k_mag_current = T(1);
  T k_mag_ref = T(1);
  T inv_gate2 = T(0);   // 1 / accel_gate^2

  static OrientationFilterCoefficients Compute(const OrientationFilterParams<T>& p, const T& dt) {
    OrientationFilterCoefficients c;
    c.dt = dt;
    c.q_attitude = p.gyro_noise_density * p.gyro_noise_density * dt;
    c.q_rate = p.gyro_rate_noise * p.gyro_rate_noise * dt;
    c.q_bias = p.gyro_bias_random_walk * p.gyro_bias_random_walk * dt;
    const T s = p.accel_noise / p.gravity;
    c.r_accel = s * s;
    c.r_rest = p.gyro_noise_density * p.gyro_noise_density / dt;
    c.k_accel = dt / (p.accel_filter_tau + dt);
    if (p.accel_filter_tau > T(0)) {
      // x'' = w^2 (u - x) - 2 zeta w x' with zeta = 1/sqrt(2), w = sqrt(2) / tau: w^2 = 2 / tau^2,
      // 2 zeta w = 2 / tau (docs/filters.md, "Accelerometer low-pass").
      c.k_accel_pos = T(2) * dt / (p.accel_filter_tau * p.accel_filter_tau);
      c.k_accel_vel = T(2) * dt / p.accel_filter_tau;
    } else {
      c.k_accel_pos = T(0);
      c.k_accel_vel = T(0);
    }
    c.k_rest = dt / (p.rest_filter_tau + dt);
    c.k_mag_current = dt / (p.mag_current_tau + dt);
    c.k_mag_ref = dt / (p.mag_ref_tau + dt);
    c.inv_gate2 = T(1) / (p.accel_gate * p.accel_gate);
    return c;
  }
};

// Everything the filter remembers; readable and settable (debugging, tests, warm starts).
template <typename T>
struct OrientationFilterState {
  using Vec3 = Eigen::Matrix<T, 3, 1>;
  using Quat = Eigen::Matrix<T, 4, 1>;
  Quat q_inertial_sensor = Quat(T(1), T(0), T(0), T(0));
  Quat q_earth_inertial = Quat(T(1), T(0), T(0), T(0));
  Vec3 gyro_bias = Vec3::Zero();                         // rad/s, sensor frame
  Eigen::Matrix<T, 6, 6> covariance = Eigen::Matrix<T, 6, 6>::Zero();  // [dtheta, db]
  Vec3 accel_lp_inertial = Vec3::Zero();                 // filtered specific force in I, m/s^2
  Vec3 accel_lp_rate_inertial = Vec3::Zero();            // its rate (low-pass state), m/s^3
  T accel_dev2_lp = T(0);                                // low-pass (|f| - g)^2, (m/s^2)^2
  // Rest detection.
  Vec3 rest_gyro_lp = Vec3::Zero();
  Vec3 rest_accel_lp = Vec3::Zero();
  T rest_time = T(0);
  // Magnetic field reference and disturbance logic.
  // Norm (input unit) and sine of the dip of the field in the earth frame: smoothed current value,
  // learned reference, candidate for a new reference.
  T mag_norm_lp = T(0), mag_dip_lp = T(0);
  T mag_ref_norm = T(0), mag_ref_dip = T(0);
  T mag_candidate_norm = T(-1), mag_candidate_dip = T(0), mag_candidate_time = T(0);
  T mag_undisturbed_time = T(0), mag_reject_time = T(0);
  T time = T(0);  // s since initialisation
  bool initialised = false;
  bool heading_initialised = false;
  bool rest = false;
  bool mag_disturbed = true;
  bool mag_reference = false;
  uint32_t flags = 0;
  Vec3 linear_accel_earth = Vec3::Zero();  // m/s^2
};

template <typename T>
class OrientationFilter {
 public:
  using Params = OrientationFilterParams<T>;
  using Coefficients = OrientationFilterCoefficients<T>;
  using State = OrientationFilterState<T>;
  using Vec3 = Eigen::Matrix<T, 3, 1>;
  using Mat3 = Eigen::Matrix<T, 3, 3>;
  using Quat = Eigen::Matrix<T, 4, 1>;
  using Mat6 = Eigen::Matrix<T, 6, 6>;

  OrientationFilter() { Setup(Params::Default(), T(0.01)); }
  OrientationFilter(const Params& params, const T& nominal_dt) { Setup(params, nominal_dt); }

  // Sets the parameters and the nominal sample time (s) and resets the state.
  void Setup(const Params& params, const T& nominal_dt) {
    params_ = params;
    coeffs_ = Coefficients::Compute(params_, nominal_dt);
    Reset();
  }
  void Reset() { state_ = State(); }

  // One 6-axis update: gyroscope (rad/s), accelerometer (m/s^2), dt (s) since the last sample.
  void UpdateImu(const Vec3& gyro, const Vec3& accel, const T& dt) {
    Update(gyro, accel, Vec3::Zero(), false, dt);
  }
  // One 9-axis update: as UpdateImu plus the magnetometer (uT, any consistent unit).
  void UpdateMarg(const Vec3& gyro, const Vec3& accel, const Vec3& mag, const T& dt) {
    Update(gyro, accel, mag, true, dt);
  }

  // q_earth_sensor [w, x, y, z].
  Quat quaternion() const {
    return orientation_internal::Mul(state_.q_earth_inertial, state_.q_inertial_sensor);
  }
  Mat3 rotation_earth_sensor() const { return orientation_internal::ToMatrix(quaternion()); }
  const Vec3& gyro_bias() const { return state_.gyro_bias; }
  // Error covariance of [dtheta (rad, earth frame), gyro bias error (rad/s, sensor frame)].
  const Mat6& covariance() const { return state_.covariance; }
  uint32_t flags() const { return state_.flags; }
  bool rest() const { return state_.rest; }
  bool mag_disturbed() const { return state_.mag_disturbed; }
  const Vec3& linear_acceleration() const { return state_.linear_accel_earth; }

  const Params& params() const { return params_; }
  const Coefficients& coefficients() const { return coeffs_; }
  const State& state() const { return state_; }
  void set_state(const State& s) { state_ = s; }
  void set_gyro_bias(const Vec3& b) { state_.gyro_bias = b; }

 private:
  void Initialise(const Vec3& accel, const Vec3& mag, bool use_mag) {
    namespace oi = orientation_internal;
    state_.q_inertial_sensor = Quat(T(1), T(0), T(0), T(0));
    state_.q_earth_inertial = oi::AlignFromVectors(accel, mag, use_mag, params_.declination);
    state_.accel_lp_inertial = accel;
    state_.accel_lp_rate_inertial.setZero();
    state_.rest_gyro_lp.setZero();
    state_.rest_accel_lp = accel;
    Mat6& p = state_.covariance;
    p.setZero();
    // Tilt from one accelerometer sample; heading unknown until the magnetometer has spoken.
    const T tilt = params_.accel_noise / params_.gravity;
    p(0, 0) = p(1, 1) = tilt * tilt;
    p(2, 2) = use_mag ? T(0.25) : T(0);
    const T b0 = params_.gyro_bias_sigma_init;
    p(3, 3) = p(4, 4) = p(5, 5) = b0 * b0;
    state_.initialised = true;
    state_.heading_initialised = use_mag;
  }

  void Update(const Vec3& gyro, const Vec3& accel, const Vec3& mag, bool use_mag, const T& dt) {
    namespace oi = orientation_internal;
    using std::abs;
    using std::asin;
    using std::atan2;
    using std::isfinite;
    using std::sqrt;
    state_.flags = 0;
    const T a2 = accel.squaredNorm();
    const T m2 = mag.squaredNorm();
    // Odd input becomes a flag: non-finite values or a zero accelerometer skip the corrections.
    const bool accel_ok = a2 > T(1e-6) && isfinite(a2);
    const bool mag_ok = use_mag && m2 > T(1e-6) && isfinite(m2);
    const bool gyro_ok = isfinite(gyro.squaredNorm()) && dt > T(0) && isfinite(dt);
    if (!accel_ok || (use_mag && !mag_ok) || !gyro_ok) state_.flags |= kOrientationInvalidInput;
    if (!state_.initialised) {
      if (!accel_ok) return;
      Initialise(accel, mag, mag_ok);
    }
    if (gyro_ok && dt != coeffs_.dt) coeffs_ = Coefficients::Compute(params_, dt);
    state_.flags |= kOrientationInitialised;
    const Coefficients& c = coeffs_;

    // ---- prediction: strapdown in I, covariance with dtheta' = -R db -------------------------
    // The rotation matrices of the two factors after the strapdown step, and their product
    // R_earth_sensor, which serves the covariance step, the outputs and the magnetometer (the
    // corrections change it by far less than the measurement noise).
    if (gyro_ok) {
      state_.time += dt;
      const Vec3 w = gyro - state_.gyro_bias;
      state_.q_inertial_sensor =
          oi::Normalized(oi::Mul(state_.q_inertial_sensor, oi::ExpRotationVector<T>(w * dt)));
    }
    const Mat3 r_is = oi::ToMatrix(state_.q_inertial_sensor);
    Mat3 r_ei = oi::ToMatrix(state_.q_earth_inertial);
    const Mat3 r_es = r_ei * r_is;
    if (gyro_ok) {
      const Vec3 w = gyro - state_.gyro_bias;
      Mat6& p = state_.covariance;
      // With A = d dtheta / d db = -R dt: P_tt += A P_bt + P_tb A' + A P_bb A' = X + X' with
      // X = A (P_tb + A P_bb / 2)' (two 3x3 products instead of three; exactly symmetric).
      const Mat3 a = r_es * (-dt);
      const Mat3 m = a * p.template block<3, 3>(3, 3);  // A P_bb
      const Mat3 x = a * (p.template block<3, 3>(0, 3) + T(0.5) * m).transpose();
      p.template block<3, 3>(0, 0) += x + x.transpose();
      p.template block<3, 3>(0, 3) += m;
      p.template block<3, 3>(3, 0) = p.template block<3, 3>(0, 3).transpose();
      const T q_att = c.q_attitude + c.q_rate * w.squaredNorm();
      for (int i = 0; i < 3; ++i) {
        p(i, i) += q_att;
        p(3 + i, 3 + i) += c.q_bias;
      }
    }

    // ---- rest detection and bias measurement -------------------------------------------------
    if (gyro_ok && accel_ok) {
      state_.rest_gyro_lp += c.k_rest * (gyro - state_.rest_gyro_lp);
      state_.rest_accel_lp += c.k_rest * (accel - state_.rest_accel_lp);
      const T dg = (gyro - state_.rest_gyro_lp).squaredNorm();
      const T da = (accel - state_.rest_accel_lp).squaredNorm();
      const T thg = params_.rest_gyro_threshold, tha = params_.rest_accel_threshold;
      const bool still = dg < thg * thg && da < tha * tha &&
                         state_.rest_gyro_lp.cwiseAbs().maxCoeff() < params_.gyro_bias_max;
      state_.rest_time = still ? state_.rest_time + dt : T(0);
      state_.rest = Reached(state_.rest_time, params_.rest_min_time, dt);
      if (state_.rest) {
        state_.flags |= kOrientationRest;
        BiasUpdate(state_.rest_gyro_lp, c.r_rest);
        r_ei = oi::ToMatrix(state_.q_earth_inertial);  // the bias update also corrected q_EI
      }
    }

    // ---- inclination from the accelerometer filtered in I ------------------------------------
    if (accel_ok) {
      // Second-order low-pass in I, semi-implicit Euler steps of x'' = w^2 (u - x) - 2 zeta w x'
      // (the increments are small, so float keeps its precision; the DC gain is exactly one).
      if (c.k_accel_vel > T(0)) {
        state_.accel_lp_rate_inertial += c.k_accel_pos * (r_is * accel - state_.accel_lp_inertial) -
                                         c.k_accel_vel * state_.accel_lp_rate_inertial;
        state_.accel_lp_inertial += c.dt * state_.accel_lp_rate_inertial;
      } else {
        state_.accel_lp_inertial = r_is * accel;
      }
      const T dev = sqrt(a2) - params_.gravity;
      state_.accel_dev2_lp += c.k_accel * (dev * dev - state_.accel_dev2_lp);
      const T inflate = T(1) + state_.accel_dev2_lp * c.inv_gate2;
      if (inflate > T(2)) state_.flags |= kOrientationAccelGated;
      const Vec3 f_e = r_ei * state_.accel_lp_inertial;
      const Vec3 u = f_e / sqrt(f_e.squaredNorm());
      // Rotation vector (horizontal) that takes u onto up: axis u x z, angle acos(u_z).
      const T s2 = u.x() * u.x() + u.y() * u.y();
      T scale = T(1);
      if (s2 > T(1e-12)) {
        const T s = sqrt(s2);
        scale = atan2(s, u.z()) / s;
      }
      const Eigen::Matrix<T, 2, 1> y(u.y() * scale, -u.x() * scale);
      InclinationUpdate(y, c.r_accel * inflate);
      state_.linear_accel_earth = r_es * accel - Vec3(T(0), T(0), params_.gravity);
    }

    // ---- heading from the magnetometer --------------------------------------------------------
    if (mag_ok) MagneticUpdate(r_es * mag, gyro, dt);
    if (state_.mag_reference) state_.flags |= kOrientationMagReference;
    if (state_.mag_disturbed && mag_ok) state_.flags |= kOrientationMagDisturbed;
  }

  // Injects a heading correction (rad, about the earth's up): q_EI <- Yaw(angle) (x) q_EI. The
  // magnetometer corrects nothing else, so this is Inject() for dx = [0, 0, angle, 0, 0, 0]
  // without the general exponential map.
  void InjectHeading(const T& angle) {
    namespace oi = orientation_internal;
    Quat& q = state_.q_earth_inertial;
    T c, s;
    const T a2 = angle * angle;
    if (a2 < T(1e-2)) {  // series of cos and sin of angle / 2, exact to 1e-11 here
      c = T(1) - a2 / T(8) + a2 * a2 / T(384);
      s = angle * (T(0.5) - a2 / T(48) + a2 * a2 / T(3840));
    } else {
      using std::cos;
      using std::sin;
      c = cos(T(0.5) * angle);
      s = sin(T(0.5) * angle);
    }
    q = oi::Normalized(Quat(c * q[0] - s * q[3], c * q[1] - s * q[2], c * q[2] + s * q[1],
                            c * q[3] + s * q[0]));
  }

  // Whether a duration summed from sample intervals has reached `duration`: with half a sample
  // of margin, so the rounding of the sum never moves the decision by a sample (float and double
  // then switch at the same sample; a float sum of 150 steps of 0.01 is 1.4999998).
  static bool Reached(const T& elapsed, const T& duration, const T& dt) {
    return elapsed + T(0.5) * dt >= duration;
  }

  // Injects the error estimate into the nominal state.
  void Inject(const Eigen::Matrix<T, 6, 1>& dx) {
    namespace oi = orientation_internal;
    const Vec3 dtheta = dx.template head<3>();
    state_.q_earth_inertial =
        oi::Normalized(oi::Mul(oi::ExpRotationVector<T>(dtheta), state_.q_earth_inertial));
    state_.gyro_bias += dx.template tail<3>();
    for (int i = 0; i < 3; ++i) {
      const T lim = params_.gyro_bias_max;
      if (state_.gyro_bias[i] > lim) state_.gyro_bias[i] = lim;
      if (state_.gyro_bias[i] < -lim) state_.gyro_bias[i] = -lim;
    }
  }

  // Schmidt-consistent covariance update: with W = P H' S^-1 H P, entries where both states are
  // "consider" states (not corrected) keep their value; all others lose W (docs/filters.md).
  // W = K (P H')' is symmetric: only its upper triangle is formed, and P stays exactly symmetric.
  template <int M>
  static void ApplySchmidt(Mat6* p, const Eigen::Matrix<T, 6, M>& k,
                           const Eigen::Matrix<T, 6, M>& pht, const bool* corrected) {
    for (int i = 0; i < 6; ++i) {
      for (int j = i; j < 6; ++j) {
        if (!corrected[i] && !corrected[j]) continue;
        T w = k(i, 0) * pht(j, 0);
        for (int m = 1; m < M; ++m) w += k(i, m) * pht(j, m);
        (*p)(i, j) -= w;
        if (i != j) (*p)(j, i) = (*p)(i, j);
      }
    }
  }

  // Inclination: y = [dtheta_x, dtheta_y] + v, v ~ N(0, r I2). Corrects tilt and bias, not heading.
  void InclinationUpdate(const Eigen::Matrix<T, 2, 1>& y, const T& r) {
    Mat6& p = state_.covariance;
    const Eigen::Matrix<T, 6, 2> pht = p.template block<6, 2>(0, 0);
    Eigen::Matrix<T, 2, 2> s = p.template block<2, 2>(0, 0);
    s(0, 0) += r;
    s(1, 1) += r;
    const T det = s(0, 0) * s(1, 1) - s(0, 1) * s(1, 0);
    Eigen::Matrix<T, 2, 2> si;
    si << s(1, 1) / det, -s(0, 1) / det, -s(1, 0) / det, s(0, 0) / det;
    const Eigen::Matrix<T, 6, 2> k = pht * si;
    Eigen::Matrix<T, 6, 1> dx = k * y;
    dx[2] = T(0);
    static const bool kCorrected[6] = {true, true, false, true, true, true};
    ApplySchmidt<2>(&p, k, pht, kCorrected);
    Inject(dx);
  }

  // Bias at rest: y = gyro_lp - b = db + v, v ~ N(0, r I3).
  void BiasUpdate(const Vec3& gyro_lp, const T& r) {
    Mat6& p = state_.covariance;
    const Eigen::Matrix<T, 6, 3> pht = p.template block<6, 3>(0, 3);
    Mat3 s = p.template block<3, 3>(3, 3);
    for (int i = 0; i < 3; ++i) s(i, i) += r;
    const Eigen::Matrix<T, 6, 3> k = pht * orientation_internal::Inverse3(s);
    const Eigen::Matrix<T, 6, 1> dx = k * (gyro_lp - state_.gyro_bias);
    static const bool kCorrected[6] = {true, true, true, true, true, true};
    ApplySchmidt<3>(&p, k, pht, kCorrected);
    Inject(dx);
  }

  // m_e: the magnetometer reading rotated into the earth frame.
  void MagneticUpdate(const Vec3& m_e, const Vec3& gyro, const T& dt) {
    namespace oi = orientation_internal;
    using std::abs;
    using std::atan2;
    using std::sqrt;
    const Coefficients& c = coeffs_;
    State& st = state_;
    // Norm and dip. The dip is tracked as its sine (the field's downward fraction), and the dip
    // threshold compared in that space: d(sin dip) = cos(dip) d(dip).
    const T bh2 = m_e.x() * m_e.x() + m_e.y() * m_e.y();
    const T norm = sqrt(bh2 + m_e.z() * m_e.z());
    const T dip = -m_e.z() / norm;
    // Smoothed current norm and dip.
    if (st.mag_norm_lp == T(0)) {
      st.mag_norm_lp = norm;
      st.mag_dip_lp = dip;
    } else {
      st.mag_norm_lp += c.k_mag_current * (norm - st.mag_norm_lp);
      st.mag_dip_lp += c.k_mag_current * (dip - st.mag_dip_lp);
    }
    const T n = st.mag_norm_lp, d = st.mag_dip_lp;
    const T nth = params_.mag_norm_threshold;
    const T ref_cos2 = T(1) - st.mag_ref_dip * st.mag_ref_dip;
    const T dth = params_.mag_dip_threshold * sqrt(ref_cos2 > T(1e-6) ? ref_cos2 : T(1e-6));
    const T cand_cos2 = T(1) - st.mag_candidate_dip * st.mag_candidate_dip;
    const T dth_cand =
        params_.mag_dip_threshold * sqrt(cand_cos2 > T(1e-6) ? cand_cos2 : T(1e-6));
    // Disturbance against the learned reference.
    if (st.mag_reference && abs(n - st.mag_ref_norm) < nth * st.mag_ref_norm &&
        abs(d - st.mag_ref_dip) < dth) {
      st.mag_undisturbed_time += dt;
      if (Reached(st.mag_undisturbed_time, params_.mag_min_undisturbed_time, dt)) {
        st.mag_disturbed = false;
        st.mag_ref_norm += c.k_mag_ref * (n - st.mag_ref_norm);
        st.mag_ref_dip += c.k_mag_ref * (d - st.mag_ref_dip);
      }
    } else {
      st.mag_undisturbed_time = T(0);
      st.mag_disturbed = true;
    }
    // A new homogeneous field: consistent readings for a while, counted only during motion
    // (at rest, a constant disturbance would look homogeneous).
    if (st.mag_candidate_norm > T(0) && abs(n - st.mag_candidate_norm) < nth * st.mag_candidate_norm &&
        abs(d - st.mag_candidate_dip) < dth_cand) {
      // The first reference may also be learned at rest: without one the heading has nothing to
      // hold on to, and a field that rotates with the sensor is caught once it moves.
      if (!st.mag_reference ||
          (gyro - st.gyro_bias).squaredNorm() >= params_.mag_new_min_gyro * params_.mag_new_min_gyro) {
        st.mag_candidate_time += dt;
      }
      st.mag_candidate_norm += c.k_mag_ref * (n - st.mag_candidate_norm);
      st.mag_candidate_dip += c.k_mag_ref * (d - st.mag_candidate_dip);
      const T needed = st.mag_reference ? params_.mag_new_time : params_.mag_new_first_time;
      if (st.mag_disturbed && Reached(st.mag_candidate_time, needed, dt)) {
        st.mag_ref_norm = st.mag_candidate_norm;
        st.mag_ref_dip = st.mag_candidate_dip;
        st.mag_reference = true;
        st.mag_disturbed = false;
        st.mag_undisturbed_time = params_.mag_min_undisturbed_time;
      }
    } else {
      st.mag_candidate_time = T(0);
      st.mag_candidate_norm = n;
      st.mag_candidate_dip = d;
    }

    // Heading measurement y = atan2(m_e,x, m_e,y) - declination = H dtheta + v, with
    // H = [-m_z m_x, -m_z m_y, m_x^2 + m_y^2] / (m_x^2 + m_y^2) (tilt errors leak into heading
    // through the dip; the filter knows it but corrects heading only).
    if (bh2 < T(1e-12)) return;
    // Heading noise from the field's horizontal strength: the learned reference once there is
    // one (a disturbance that strengthens the field must not make it more trusted).
    const T bh2_ref = st.mag_reference ? st.mag_ref_norm * st.mag_ref_norm * ref_cos2 : bh2;
    T r = params_.mag_noise * params_.mag_noise / bh2_ref;
    // Before a reference exists the field counts as disturbed, except in the first
    // mag_new_first_time seconds, when it sets the heading (the large initial covariance makes
    // those updates an average of the first readings).
    const bool warmup = !st.mag_reference && !Reached(st.time, params_.mag_new_first_time, dt);
    if (!warmup) {
      if (st.mag_disturbed) {
        if (!Reached(st.mag_reject_time, params_.mag_max_rejection_time + dt, dt)) {
          st.mag_reject_time += dt;
          st.flags |= kOrientationMagRejected;
          return;
        }
        r *= params_.mag_rejection_factor * params_.mag_rejection_factor;
      } else {
        st.mag_reject_time -= params_.mag_rejection_factor * dt;
        if (st.mag_reject_time < T(0)) st.mag_reject_time = T(0);
      }
    }
    const T y = oi::WrapPi(atan2(m_e.x(), m_e.y()) - params_.declination);
    Eigen::Matrix<T, 1, 3> h(-m_e.z() * m_e.x() / bh2, -m_e.z() * m_e.y() / bh2, T(1));
    Mat6& p = st.covariance;
    const Eigen::Matrix<T, 6, 1> pht = p.template block<6, 3>(0, 0) * h.transpose();
    const T s = h.dot(pht.template head<3>().transpose()) + r;
    const Eigen::Matrix<T, 6, 1> k = pht / s;
    static const bool kCorrected[6] = {false, false, true, false, false, false};
    ApplySchmidt<1>(&p, k, pht, kCorrected);
    InjectHeading(k[2] * y);
    st.flags |= kOrientationMagUsed;
  }

  Params params_;
  Coefficients coeffs_;
  State state_;
};

}  // namespace trimlab
