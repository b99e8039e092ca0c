// Attitude from one accelerometer + magnetometer sample: tilt-compensated eCompass (heading,
// pitch, roll, dip) and an Android-style rotation matrix. docs/conventions.md, "eCompass".
//
// Frames: earth ENU (x east, y north, z up). The accelerometer reads +g along up at rest, so a
// calibrated reading `accel` points up in the sensor frame; `mag` is the calibrated magnetometer
// reading (any unit, e.g. uT). The earth field is m_earth = B [0, cos(dip), -sin(dip)] (north,
// pointing down in the northern hemisphere, dip > 0). Heading is magnetic (no declination).
//
// Angles: the sensor's forward axis is +y, right is +x, up is +z (a phone lying face up, top
// edge ahead). At heading = pitch = roll = 0 the sensor frame coincides with ENU (y north). Then
//
//   R_earth_sensor = Rz(-heading) * Rx(pitch) * Ry(roll),
//
// i.e. the intrinsic Euler order ZXY (kEcompassEulerOrder) with angles (-heading, pitch, roll):
//   heading in [0, 2 pi): compass angle of the forward axis, clockwise from magnetic north
//                        (east = pi/2); it is minus the right-handed rotation about up.
//   pitch in [-pi/2, pi/2]: right-handed about the sensor x axis, nose (forward axis) up > 0.
//   roll in (-pi, pi]: right-handed about the forward axis, right side down > 0.
//   dip in [-pi/2, pi/2]: angle of the field below the horizontal (positive down).
// Android's SensorManager.getOrientation returns (azimuth, pitch, roll) = (heading, -pitch, roll)
// of this convention (its pitch is positive nose down).
//
// At pitch = +-pi/2 (forward axis vertical) roll and heading are in gimbal lock: roll is set to 0
// (as RotationMatrixToEuler does for kZXY) and heading is the compass direction of the sensor's
// -z axis (back of the device) at pitch = +pi/2 and of its +z axis at pitch = -pi/2: the axis that
// pitching moved into the former forward direction.
//
// Closed forms (derivation in docs/conventions.md; compare seed book ch. 3.4 and its ref. [58],
// NXP AN4248, which uses a different frame): with u = accel / |accel|,
//   roll  = atan2(-u_x, u_z),  pitch = atan2(u_y, sqrt(u_x^2 + u_z^2)),
//   h = Rx(pitch) Ry(roll) mag  (the field de-rotated to the level frame),
//   heading = atan2(-h_x, h_y),  dip = atan2(-u . mag, |u x mag|).
// Header-only, Eigen only, templated on the scalar T.
#pragma once

#include <cmath>
#include <limits>

#include "trimlab/estimators/euler.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab {

constexpr EulerOrder kEcompassEulerOrder = EulerOrder::kZXY;

template <typename T>
struct EcompassAngles {
  T heading = T(0);  // rad, [0, 2 pi), clockwise from magnetic north
  T pitch = T(0);    // rad, nose up > 0
  T roll = T(0);     // rad, right side down > 0
  T dip = T(0);      // rad, field below horizontal > 0
  // False when accel or mag is zero or they are (nearly) parallel: |sin(angle)| below
  // min_sin_angle, so the horizontal field is too small for a heading. Angles are then those of
  // the tilt alone with heading 0 (or all zero for a zero accelerometer reading).
  bool valid = false;
};

namespace ecompass_internal {
template <typename T>
T WrapTwoPi(const T& angle) {
  const T two_pi = T(2 * kPi);
  T a = angle;
  if (a < T(0)) a += two_pi;
  if (a >= two_pi) a -= two_pi;
  return a;
}
}  // namespace ecompass_internal

// Dip (inclination) of the field, rad, positive when the field points below the horizontal.
// Independent of tilt. Zero for a zero input.
template <typename T>
T MagneticDip(const Vec3<T>& accel, const Vec3<T>& mag) {
  using std::atan2;
  if (!(accel.squaredNorm() > T(0)) || !(mag.squaredNorm() > T(0))) return T(0);
  const Vec3<T> u = accel.normalized();
  return atan2(-u.dot(mag), u.cross(mag).norm());
}

// Tilt-compensated eCompass. `min_sin_angle` sets the validity test (see EcompassAngles::valid).
template <typename T>
EcompassAngles<T> Ecompass(const Vec3<T>& accel, const Vec3<T>& mag,
                           const T& min_sin_angle = T(1e-3)) {
  using std::atan2;
  using std::cos;
  using std::sin;
  using std::sqrt;
  EcompassAngles<T> out;
  const T na2 = accel.squaredNorm();
  if (!(na2 > T(0))) return out;
  const Vec3<T> u = accel / sqrt(na2);
  const T horizontal = sqrt(u.x() * u.x() + u.z() * u.z());  // cos(pitch)
  out.pitch = atan2(u.y(), horizontal);
  // Gimbal lock (forward axis vertical): roll = 0, matching RotationMatrixToEuler(kZXY).
  const bool lock = horizontal < T(8) * std::numeric_limits<T>::epsilon();
  out.roll = lock ? T(0) : atan2(-u.x(), u.z());
  const T nm2 = mag.squaredNorm();
  if (!(nm2 > T(0))) return out;
  const T sin_angle = u.cross(mag).norm() / sqrt(nm2);
  out.dip = atan2(-u.dot(mag), u.cross(mag).norm());
  if (!(sin_angle >= min_sin_angle)) return out;
  const T cp = cos(out.pitch), sp = sin(out.pitch);
  const T cr = cos(out.roll), sr = sin(out.roll);
  // h = Rx(pitch) * Ry(roll) * mag.
  const T hx = mag.x() * cr + mag.z() * sr;
  const T hy = mag.y() * cp + sp * (mag.x() * sr - mag.z() * cr);
  out.heading = ecompass_internal::WrapTwoPi<T>(atan2(-hx, hy));
  out.valid = true;
  return out;
}

// R_earth_sensor = Rz(-heading) * Rx(pitch) * Ry(roll).
template <typename T>
Mat3<T> EcompassToRotationMatrix(const T& heading, const T& pitch, const T& roll) {
  return EulerToRotationMatrix<T>(Vec3<T>(-heading, pitch, roll), kEcompassEulerOrder);
}

template <typename T>
Quat<T> EcompassToQuat(const T& heading, const T& pitch, const T& roll) {
  return EulerToQuat<T>(Vec3<T>(-heading, pitch, roll), kEcompassEulerOrder);
}

// Heading, pitch and roll of an attitude (dip is left 0, valid true).
template <typename T>
EcompassAngles<T> RotationMatrixToEcompass(const Mat3<T>& r_earth_sensor) {
  const Vec3<T> a = RotationMatrixToEuler<T>(r_earth_sensor, kEcompassEulerOrder);
  EcompassAngles<T> out;
  out.heading = ecompass_internal::WrapTwoPi<T>(-a[0]);
  out.pitch = a[1];
  out.roll = a[2];
  out.valid = true;
  return out;
}

// Android SensorManager.getRotationMatrix in this project's frames: rows are east, north and up
// expressed in the sensor frame,
//   east = normalize(mag x accel), up = normalize(accel), north = up x east,
//   R_earth_sensor = [east^T; north^T; up^T]   (v_earth = R v_sensor),
// which is TRIAD with gravity as the exact vector. Returns false (and leaves *r untouched) when
// accel or mag is zero or |sin(angle between them)| < min_sin_angle.
template <typename T>
bool AccelMagRotationMatrix(const Vec3<T>& accel, const Vec3<T>& mag, Mat3<T>* r_earth_sensor,
                            const T& min_sin_angle = T(1e-3)) {
  using std::sqrt;
  const T na2 = accel.squaredNorm();
  const T nm2 = mag.squaredNorm();
  if (!(na2 > T(0)) || !(nm2 > T(0))) return false;
  const Vec3<T> east_raw = mag.cross(accel);
  const T ne2 = east_raw.squaredNorm();
  if (!(ne2 >= min_sin_angle * min_sin_angle * na2 * nm2)) return false;
  const Vec3<T> east = east_raw / sqrt(ne2);
  const Vec3<T> up = accel / sqrt(na2);
  const Vec3<T> north = up.cross(east);
  r_earth_sensor->row(0) = east.transpose();
  r_earth_sensor->row(1) = north.transpose();
  r_earth_sensor->row(2) = up.transpose();
  return true;
}

// Quaternion form of AccelMagRotationMatrix (canonical, w >= 0).
template <typename T>
bool AccelMagQuat(const Vec3<T>& accel, const Vec3<T>& mag, Quat<T>* q_earth_sensor,
                  const T& min_sin_angle = T(1e-3)) {
  Mat3<T> r;
  if (!AccelMagRotationMatrix<T>(accel, mag, &r, min_sin_angle)) return false;
  *q_earth_sensor = RotationMatrixToQuat(r);
  return true;
}

}  // namespace trimlab
