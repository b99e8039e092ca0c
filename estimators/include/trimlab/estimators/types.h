// The project's shared aliases and constants: one place for every layer (runtime, workbench,
// tools, tests). Eigen only.
#pragma once

#include <Eigen/Core>

namespace trimlab {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
// [w, x, y, z], Hamilton (docs/conventions.md).
template <typename T>
using Quat = Eigen::Matrix<T, 4, 1>;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kRadPerDeg = kPi / 180.0;  // degrees -> radians: x_rad = x_deg * kRadPerDeg
inline constexpr double kDegPerRad = 180.0 / kPi;  // radians -> degrees: x_deg = x_rad * kDegPerRad
inline constexpr double kStandardGravity = 9.80665;  // m/s^2 (CGPM 1901)

}  // namespace trimlab
