// Seeded, independent random streams for the simulator.
//
// Every model that draws random numbers (the motion, each sensor's white noise, each sensor's bias
// walk, disturbances, ...) owns one RandomStream, derived from the simulation seed and the
// stream's fixed id. Changing how many numbers one model draws never changes another model's
// draws. The generator is std::mt19937_64 (its output sequence is fixed by the C++ standard);
// uniform and normal variates are computed here rather than with <random>'s distributions, whose
// algorithms differ between standard libraries.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "trimlab/estimators/types.h"

namespace trimlab::sim {

using trimlab::kPi;

// Stream ids. Never renumber: captures made with a given seed must stay the same.
enum class StreamId : uint64_t {
  kMotion = 1,
  kAccelNoise = 2,
  kAccelWalk = 3,
  kGyroNoise = 4,
  kGyroWalk = 5,
  kMagNoise = 6,
  kMagWalk = 7,
  kDisturbance = 8,
  kOutliers = 9,
  kPressure = 10,
  // Scenario parameter draws (ScenarioConfig), one per scenario family.
  kScenarioMag = 101,
  kScenarioImu = 102,
  kScenarioMarg = 103,
  kScenarioStatic = 104,
};

class RandomStream {
 public:
  RandomStream(uint64_t seed, StreamId id) : engine_(Mix(seed, static_cast<uint64_t>(id))) {}

  // Uniform in (0, 1]: never 0, so log(Uniform()) is finite.
  double Uniform() { return (static_cast<double>(engine_() >> 11) + 1.0) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform in [lo, hi] on a log scale (lo, hi > 0).
  double LogUniform(double lo, double hi) {
    return std::exp(Uniform(std::log(lo), std::log(hi)));
  }
  // Standard normal variate (Box-Muller; two uniforms give two variates).
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double r = std::sqrt(-2.0 * std::log(Uniform()));
    const double phi = 2.0 * kPi * Uniform();
    spare_ = r * std::sin(phi);
    has_spare_ = true;
    return r * std::cos(phi);
  }
  Eigen::Vector3d Normal3() {
    const double x = Normal(), y = Normal(), z = Normal();
    return {x, y, z};
  }
  // Uniformly distributed direction on the unit sphere.
  Eigen::Vector3d UnitVector() {
    const double z = Uniform(-1.0, 1.0);
    const double phi = Uniform(0.0, 2.0 * kPi);
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    return {r * std::cos(phi), r * std::sin(phi), z};
  }
  // Uniformly distributed rotation (Haar measure), as a unit quaternion with w >= 0.
  Eigen::Quaterniond RandomRotation() {
    const double u1 = Uniform(), u2 = Uniform(0.0, 2.0 * kPi), u3 = Uniform(0.0, 2.0 * kPi);
    const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
    Eigen::Quaterniond q(b * std::cos(u3), a * std::sin(u2), a * std::cos(u2), b * std::sin(u3));
    q.normalize();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    return q;
  }

 private:
  // splitmix64 finaliser of seed and stream id: nearby seeds give unrelated engine states.
  static uint64_t Mix(uint64_t seed, uint64_t id) {
    uint64_t z = seed + 0x9E3779B97F4A7C15ull * (id + 1);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace trimlab::sim
