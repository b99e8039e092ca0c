// Rotations for the runtime: quaternions, rotation matrices, rotation vectors.
// Conventions and derivations: docs/conventions.md, section "Rotations and Euler angles".
//
//   * Quaternions are Hamilton (i*j = k), stored [w, x, y, z] in an Eigen 4-vector (Quat<T>).
//   * q_earth_sensor rotates sensor-frame vectors into the earth frame (ENU):
//       v_earth = q (x) [0, v_sensor] (x) q*  =  R(q) * v_sensor,   R(q) = R_earth_sensor.
//   * Composition follows the frame names: q_a_c = q_a_b (x) q_b_c, R_a_c = R_a_b * R_b_c.
//   * A rotation vector rv = angle * unit axis (right-handed, rad). Exp(rv) is the rotation by |rv|
//     about rv/|rv|; Log is its inverse with angle in [0, pi]. (The quaternion's half angle is
//     handled inside: Exp(rv) = [cos(|rv|/2), sin(|rv|/2) rv/|rv|].)
//   * q and -q are the same rotation. Canonical sign: w >= 0 (at w == 0 the first non-zero of
//     x, y, z is positive). Functions that build a quaternion from something else return it
//     canonical; products of quaternions are not re-signed.
//   * Body rate: a gyroscope reads omega_sensor (rad/s, sensor frame) and
//       dq/dt = 1/2 q (x) [0, omega_sensor],   dR/dt = R [omega_sensor]x.
//
// Everything is a template on the scalar T (float on a device, double in the workbench,
// ceres::Jet inside a cost function): no heap, no exceptions, fixed-size Eigen types, and near zero
// angle the exp/log maps switch to Taylor series in |rv|^2 so that derivatives stay finite.
// Unless stated otherwise, quaternion arguments are expected to be unit quaternions.
// Arguments are concrete fixed-size types (Quat<T>, Vec3<T>, Mat3<T>) so the code stays plain; with
// an Eigen expression or an Eigen::Map argument name the scalar explicitly, e.g.
// QuatRotate<T>(Eigen::Map<const Quat<T>>(ptr), v), and the argument converts.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "trimlab/estimators/types.h"  // Vec3<T>, Mat3<T>, Quat<T>, kPi

namespace trimlab {

namespace rotations_internal {
// |angle|^2 below which exp/log use their series (error of the truncated series < eps^1.5).
template <typename T>
T SeriesThreshold() {
  using std::sqrt;
  return sqrt(std::numeric_limits<T>::epsilon());
}
}  // namespace rotations_internal

template <typename T>
Quat<T> QuatIdentity() {
  return Quat<T>(T(1), T(0), T(0), T(0));
}

template <typename T>
Quat<T> QuatFromScalarVector(const T& w, const Vec3<T>& v) {
  return Quat<T>(w, v.x(), v.y(), v.z());
}

// Vector (imaginary) part [x, y, z].
template <typename T>
Vec3<T> QuatVector(const Quat<T>& q) {
  return Vec3<T>(q[1], q[2], q[3]);
}

// [v]x, the cross-product matrix: Skew(a) * b == a.cross(b).
template <typename T>
Mat3<T> Skew(const Vec3<T>& v) {
  Mat3<T> m;
  m << T(0), -v.z(), v.y(),  //
      v.z(), T(0), -v.x(),   //
      -v.y(), v.x(), T(0);
  return m;
}

// Inverse of Skew applied to the antisymmetric part of m: ((m - m^T) / 2)^vee.
template <typename T>
Vec3<T> VeeAntisymmetric(const Mat3<T>& m) {
  return Vec3<T>(T(0.5) * (m(2, 1) - m(1, 2)), T(0.5) * (m(0, 2) - m(2, 0)),
                 T(0.5) * (m(1, 0) - m(0, 1)));
}

// Hamilton product p (x) q.
template <typename T>
Quat<T> QuatMultiply(const Quat<T>& p, const Quat<T>& q) {
  return Quat<T>(p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
                 p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
                 p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
                 p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]);
}

// q* = [w, -x, -y, -z]; the inverse of a unit quaternion.
template <typename T>
Quat<T> QuatConjugate(const Quat<T>& q) {
  return Quat<T>(q[0], -q[1], -q[2], -q[3]);
}

// q / |q|; the identity for a zero quaternion.
template <typename T>
Quat<T> QuatNormalized(const Quat<T>& q) {
  using std::sqrt;
  const T n2 = q.squaredNorm();
  if (!(n2 > T(0))) return QuatIdentity<T>();
  return q / sqrt(n2);
}

// The representative with w >= 0 (ties at w == 0 broken by the first non-zero of x, y, z).
template <typename T>
Quat<T> QuatCanonical(const Quat<T>& q) {
  bool negate = q[0] < T(0);
  if (q[0] == T(0)) {
    for (int i = 1; i < 4; ++i) {
      if (q[i] != T(0)) {
        negate = q[i] < T(0);
        break;
      }
    }
  }
  return negate ? Quat<T>(-q) : q;
}

// v_earth = q (x) [0, v_sensor] (x) q* for a unit quaternion q (15 multiplies: t = 2 qv x v,
// v' = v + w t + qv x t).
template <typename T>
Vec3<T> QuatRotate(const Quat<T>& q, const Vec3<T>& v) {
  const Vec3<T> qv = QuatVector(q);
  const Vec3<T> t = T(2) * qv.cross(v);
  return v + q[0] * t + qv.cross(t);
}

// R(q) with v_earth = R v_sensor (seed book eq. 3.46, the form of q v q*). Unit q expected.
template <typename T>
Mat3<T> QuatToRotationMatrix(const Quat<T>& q) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  const T xx = x * x, yy = y * y, zz = z * z;
  const T xy = x * y, xz = x * z, yz = y * z;
  const T wx = w * x, wy = w * y, wz = w * z;
  Mat3<T> r;
  r << T(1) - T(2) * (yy + zz), T(2) * (xy - wz), T(2) * (xz + wy),  //
      T(2) * (xy + wz), T(1) - T(2) * (xx + zz), T(2) * (yz - wx),   //
      T(2) * (xz - wy), T(2) * (yz + wx), T(1) - T(2) * (xx + yy);
  return r;
}

// Inverse of QuatToRotationMatrix (Shepperd's method: the largest of w^2, x^2, y^2, z^2 is taken
// from the diagonal, the others from off-diagonal sums, so no division by a small number). The
// result is normalised (a slightly non-orthonormal input gives a nearby unit quaternion) and
// canonical (w >= 0).
template <typename T>
Quat<T> RotationMatrixToQuat(const Mat3<T>& r) {
  using std::sqrt;
  const T trace = r(0, 0) + r(1, 1) + r(2, 2);
  Quat<T> q;
  if (trace >= r(0, 0) && trace >= r(1, 1) && trace >= r(2, 2)) {
    const T s = T(2) * sqrt(T(1) + trace);  // 4 w
    q << T(0.25) * s, (r(2, 1) - r(1, 2)) / s, (r(0, 2) - r(2, 0)) / s, (r(1, 0) - r(0, 1)) / s;
  } else if (r(0, 0) >= r(1, 1) && r(0, 0) >= r(2, 2)) {
    const T s = T(2) * sqrt(T(1) + r(0, 0) - r(1, 1) - r(2, 2));  // 4 x
    q << (r(2, 1) - r(1, 2)) / s, T(0.25) * s, (r(0, 1) + r(1, 0)) / s, (r(0, 2) + r(2, 0)) / s;
  } else if (r(1, 1) >= r(2, 2)) {
    const T s = T(2) * sqrt(T(1) - r(0, 0) + r(1, 1) - r(2, 2));  // 4 y
    q << (r(0, 2) - r(2, 0)) / s, (r(0, 1) + r(1, 0)) / s, T(0.25) * s, (r(1, 2) + r(2, 1)) / s;
  } else {
    const T s = T(2) * sqrt(T(1) - r(0, 0) - r(1, 1) + r(2, 2));  // 4 z
    q << (r(1, 0) - r(0, 1)) / s, (r(0, 2) + r(2, 0)) / s, (r(1, 2) + r(2, 1)) / s, T(0.25) * s;
  }
  return QuatCanonical(QuatNormalized(q));
}

// Rotation by `angle` (rad, right-handed) about the unit vector `axis`.
template <typename T>
Quat<T> AngleAxisToQuat(const Vec3<T>& axis, const T& angle) {
  using std::cos;
  using std::sin;
  const T half = T(0.5) * angle;
  return QuatCanonical(QuatFromScalarVector<T>(cos(half), sin(half) * axis));
}

// Exp: rotation vector -> unit quaternion. Exact; below |rv|^2 = sqrt(eps) a Taylor series in
// |rv|^2 (so a Jet at rv = 0 gets the exact derivative 1/2).
template <typename T>
Quat<T> RotationVectorToQuat(const Vec3<T>& rv) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta2 = rv.squaredNorm();
  T w, k;  // q = [w, k * rv]
  if (theta2 < rotations_internal::SeriesThreshold<T>()) {
    w = T(1) - theta2 / T(8) + theta2 * theta2 / T(384);
    k = T(0.5) - theta2 / T(48) + theta2 * theta2 / T(3840);
  } else {
    const T theta = sqrt(theta2);
    w = cos(T(0.5) * theta);
    k = sin(T(0.5) * theta) / theta;
  }
  return QuatFromScalarVector<T>(w, k * rv);
}

// Log: unit quaternion -> rotation vector with angle in [0, pi] (q and -q give the same result).
// Works for non-unit q too (the angle comes from atan2, which ignores the scale).
template <typename T>
Vec3<T> QuatToRotationVector(const Quat<T>& q_in) {
  using std::atan2;
  using std::sqrt;
  const Quat<T> q = q_in[0] < T(0) ? Quat<T>(-q_in) : q_in;
  const Vec3<T> v = QuatVector(q);
  const T n2 = v.squaredNorm();
  const T w2 = q[0] * q[0];
  T k;  // rv = k * v
  if (n2 < rotations_internal::SeriesThreshold<T>() * w2) {
    // 2 atan(n / w) / n = (2 / w) (1 - r/3 + r^2/5), r = n^2 / w^2.
    const T r = n2 / w2;
    k = (T(2) / q[0]) * (T(1) - r / T(3) + r * r / T(5));
  } else {
    const T n = sqrt(n2);
    k = T(2) * atan2(n, q[0]) / n;
  }
  return k * v;
}

template <typename T>
Mat3<T> RotationVectorToMatrix(const Vec3<T>& rv) {
  return QuatToRotationMatrix(RotationVectorToQuat(rv));
}

// Log of a rotation matrix, robust up to and including angle pi (goes through the quaternion).
template <typename T>
Vec3<T> RotationMatrixToRotationVector(const Mat3<T>& r) {
  return QuatToRotationVector(RotationMatrixToQuat(r));
}

// The shortest rotation taking the direction of `from` onto the direction of `to`:
//   to / |to| = QuatRotate(q, from / |from|).
// With h = a + b (a, b the unit inputs), q = [|h| / 2, (a x h) / |h|]: no 1 + a.b cancellation,
// so the rotated vector is accurate to rounding even when a and b are nearly opposite. When they
// are opposite (|h| below eps) the rotation is by pi about an axis perpendicular to `from` (built
// from the coordinate axis least aligned with it; deterministic). Zero inputs give the identity.
// (Seed book section 3.3.3, eqs. 3.54-3.60, derives the frame-rotation version, whose vector part
// has the opposite sign.)
template <typename T>
Quat<T> QuatFromTwoVectors(const Vec3<T>& from, const Vec3<T>& to) {
  using std::abs;
  using std::sqrt;
  const T nf2 = from.squaredNorm();
  const T nt2 = to.squaredNorm();
  if (!(nf2 > T(0)) || !(nt2 > T(0))) return QuatIdentity<T>();
  const Vec3<T> a = from / sqrt(nf2);
  const Vec3<T> b = to / sqrt(nt2);
  const Vec3<T> h = a + b;
  const T h2 = h.squaredNorm();
  const T eps = std::numeric_limits<T>::epsilon();
  if (h2 < eps * eps) {
    int k = 0;  // the coordinate axis least aligned with a
    if (abs(a.y()) < abs(a[k])) k = 1;
    if (abs(a.z()) < abs(a[k])) k = 2;
    Vec3<T> e = Vec3<T>::Zero();
    e[k] = T(1);
    const Vec3<T> axis = a.cross(e).normalized();
    return QuatCanonical(QuatFromScalarVector<T>(T(0), axis));
  }
  const T hn = sqrt(h2);
  return QuatCanonical(QuatNormalized(QuatFromScalarVector<T>(T(0.5) * hn, a.cross(h) / hn)));
}

// Attitude after holding the body rate omega_sensor (rad/s, sensor frame) for dt seconds:
//   q(t + dt) = q(t) (x) Exp(omega_sensor * dt).
// Exact for a constant rate (the exponential of the kinematics above), renormalised. Not re-signed.
template <typename T>
Quat<T> QuatIntegrate(const Quat<T>& q_earth_sensor, const Vec3<T>& omega_sensor, const T& dt) {
  return QuatNormalized(QuatMultiply(q_earth_sensor, RotationVectorToQuat<T>(omega_sensor * dt)));
}

// Angle (rad, in [0, pi]) of the rotation between p and q: |Log(p* (x) q)|. For tests and quality
// checks (its derivative is undefined at zero; do not use it inside a cost function).
template <typename T>
T QuatAngularDistance(const Quat<T>& p, const Quat<T>& q) {
  using std::abs;
  using std::atan2;
  const Quat<T> d = QuatMultiply(QuatConjugate(p), q);
  return T(2) * atan2(QuatVector(d).norm(), abs(d[0]));
}

// Interoperability with Eigen::Quaternion (which stores x, y, z, w internally).
template <typename T>
Eigen::Quaternion<T> ToEigenQuaternion(const Quat<T>& q) {
  return Eigen::Quaternion<T>(q[0], q[1], q[2], q[3]);
}
template <typename T>
Quat<T> FromEigenQuaternion(const Eigen::Quaternion<T>& q) {
  return Quat<T>(q.w(), q.x(), q.y(), q.z());
}

}  // namespace trimlab
