// Virtual gyroscope: body angular rate from successive accelerometer + magnetometer attitudes,
// low-pass filtered. Seed book section 3.4; docs/conventions.md, "Virtual gyroscope".
//
// With R_k = R_earth_sensor at sample k and a constant body rate omega (rad/s, sensor frame, what
// a gyroscope reads) over dt:  R_{k+1} = R_k Exp(omega dt), so with dR = R_k^T R_{k+1}
// (quaternion dq = q_k* (x) q_{k+1}):
//   large-angle (exact for a constant rate):  omega = Log(dR) / dt,
//   small-angle (seed book eqs. 3.69-3.72):    omega = vee((dR - dR^T) / 2) / dt = 2 dq_w dq_v / dt,
// the second being sin(angle) * axis / dt, good to O(angle^2). Sign: the book differentiates
// M = R^T (earth -> sensor) and its omega is the rate of the earth frame seen from the sensor, the
// negative of the gyroscope reading used here.
//
// The raw rate goes through a first-order low-pass, y += alpha (x - y) with
// alpha = 1 - exp(-2 pi f_c dt) (the exact discretisation of 1 / (1 + s / (2 pi f_c)) for a
// sample-and-hold input). The first rate initialises the filter.
//
// Odd data never fails: an accelerometer/magnetometer sample that gives no attitude (zero or
// parallel vectors) raises `attitude_invalid`, is skipped, and the next valid sample differences
// against the last valid attitude over the accumulated time.
// Header-only, Eigen only, no heap, templated on the scalar T.
#pragma once

#include <cmath>

#include "trimlab/estimators/ecompass.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab {

// Body rate (rad/s, sensor frame) between two attitudes dt seconds apart.
template <typename T>
Vec3<T> VirtualGyroRate(const Quat<T>& q_prev_earth_sensor, const Quat<T>& q_earth_sensor,
                        const T& dt, bool large_angle) {
  const Quat<T> dq = QuatMultiply(QuatConjugate(q_prev_earth_sensor), q_earth_sensor);
  if (large_angle) return QuatToRotationVector(dq) / dt;
  return (T(2) * dq[0] / dt) * QuatVector(dq);  // invariant under dq -> -dq
}

template <typename T>
struct VirtualGyroParams {
  T cutoff_hz = T(5);       // low-pass cutoff (Hz); <= 0 turns the filter off
  bool large_angle = true;  // exact log map (true) or the small-angle form (false)
  T min_sin_angle = T(1e-3);  // accel/mag validity, as in AccelMagRotationMatrix
};

template <typename T>
struct VirtualGyroCoefficients {
  T dt = T(0);     // s, nominal sample period
  T alpha = T(1);  // low-pass gain per nominal sample
};

template <typename T>
struct VirtualGyroState {
  Quat<T> q_prev = QuatIdentity<T>();     // last valid attitude (q_earth_sensor)
  T time_since_prev = T(0);               // s since q_prev (more than dt after skipped samples)
  Vec3<T> rate_raw = Vec3<T>::Zero();     // rad/s, unfiltered, sensor frame
  Vec3<T> rate = Vec3<T>::Zero();         // rad/s, filtered, sensor frame
  bool have_attitude = false;             // q_prev is set
  bool have_rate = false;                 // rate is set
  bool attitude_invalid = false;          // the last sample gave no attitude
};

template <typename T>
class VirtualGyro {
 public:
  using Params = VirtualGyroParams<T>;
  using Coefficients = VirtualGyroCoefficients<T>;
  using State = VirtualGyroState<T>;

  VirtualGyro(const Params& params, const T& sample_period_s) { Setup(params, sample_period_s); }

  // Derives the coefficients from params and the sample period; keeps the state.
  void Setup(const Params& params, const T& sample_period_s) {
    params_ = params;
    coeffs_.dt = sample_period_s;
    coeffs_.alpha = Alpha(sample_period_s);
  }

  void Reset() { state_ = State(); }

  // Feeds the attitude of the next sample (one nominal period after the previous one). Returns
  // true when a new rate is available (from the second attitude on).
  bool Update(const Quat<T>& q_earth_sensor) { return Step(q_earth_sensor, coeffs_.dt, true); }

  // As Update, for a sample `dt` seconds after the previous one (dt > 0; alpha recomputed).
  bool UpdateWithDt(const Quat<T>& q_earth_sensor, const T& dt) {
    return Step(q_earth_sensor, dt, false);
  }

  // Attitude from calibrated accel + mag (AccelMagRotationMatrix), then Update.
  bool UpdateAccelMag(const Vec3<T>& accel, const Vec3<T>& mag) {
    Quat<T> q;
    if (!AccelMagQuat<T>(accel, mag, &q, params_.min_sin_angle)) {
      state_.attitude_invalid = true;
      if (state_.have_attitude) state_.time_since_prev += coeffs_.dt;
      return false;
    }
    return Update(q);
  }

  const Vec3<T>& rate() const { return state_.rate; }  // rad/s, filtered, sensor frame
  const Vec3<T>& rate_raw() const { return state_.rate_raw; }
  const Params& params() const { return params_; }
  const Coefficients& coefficients() const { return coeffs_; }
  const State& state() const { return state_; }
  void set_state(const State& state) { state_ = state; }

 private:
  T Alpha(const T& dt) const {
    using std::exp;
    if (!(params_.cutoff_hz > T(0))) return T(1);
    return T(1) - exp(-T(2 * kPi) * params_.cutoff_hz * dt);
  }

  bool Step(const Quat<T>& q, const T& dt, bool nominal) {
    state_.attitude_invalid = false;
    if (!state_.have_attitude) {
      state_.q_prev = q;
      state_.time_since_prev = T(0);
      state_.have_attitude = true;
      return false;
    }
    const T elapsed = state_.time_since_prev + dt;
    if (!(elapsed > T(0))) return false;
    state_.rate_raw = VirtualGyroRate<T>(state_.q_prev, q, elapsed, params_.large_angle);
    state_.q_prev = q;
    state_.time_since_prev = T(0);
    if (!state_.have_rate) {
      state_.rate = state_.rate_raw;
      state_.have_rate = true;
    } else {
      const T alpha = (nominal && elapsed == coeffs_.dt) ? coeffs_.alpha : Alpha(elapsed);
      state_.rate += alpha * (state_.rate_raw - state_.rate);
    }
    return true;
  }

  Params params_;
  Coefficients coeffs_;
  State state_;
};

}  // namespace trimlab
