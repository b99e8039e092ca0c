// Shared helpers for the estimators tests: seeded random rotations and vectors, quaternion
// comparisons. Include after eigen_guard.h.
#pragma once

#include <cmath>
#include <random>

#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab_test {

using trimlab::kPi;

// Uniformly distributed rotation (normalised 4-D Gaussian), canonical sign.
template <typename Rng>
trimlab::Quat<double> RandomQuat(Rng& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  trimlab::Quat<double> q(n(rng), n(rng), n(rng), n(rng));
  return trimlab::QuatCanonical(trimlab::Quat<double>(q.normalized()));
}

// Uniformly distributed unit vector.
template <typename Rng>
trimlab::Vec3<double> RandomUnitVector(Rng& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  trimlab::Vec3<double> v(n(rng), n(rng), n(rng));
  return v.normalized();
}

// `unit` perturbed by isotropic angular noise of sigma rad per axis (perpendicular to it).
template <typename Rng>
trimlab::Vec3<double> PerturbDirection(const trimlab::Vec3<double>& unit, double sigma, Rng& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  trimlab::Vec3<double> t1 = unit.unitOrthogonal();
  trimlab::Vec3<double> t2 = unit.cross(t1);
  return (unit + sigma * (n(rng) * t1 + n(rng) * t2)).normalized();
}

// Rotation angle between two attitudes (rad), sign-agnostic.
inline double AngleBetween(const trimlab::Quat<double>& a, const trimlab::Quat<double>& b) {
  return trimlab::QuatAngularDistance(a, b);
}

// Wraps an angle difference to (-pi, pi].
inline double WrapPi(double a) {
  while (a > kPi) a -= 2 * kPi;
  while (a <= -kPi) a += 2 * kPi;
  return a;
}

}  // namespace trimlab_test
