// Cost per update of the orientation filter (Google Benchmark): 9-axis (MARG) and 6-axis (IMU),
// float and double, on a synthetic sequence of smooth motion (no rest, field undisturbed, so every
// update runs prediction, inclination and heading). For instruction counts:
//   valgrind --tool=callgrind bin/bench_filter_speed --benchmark_filter=Marg/double
// and divide the filter's instructions by the number of updates (docs/filters.md, "Cost").
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "trimlab/estimators/orientation_filter.h"

namespace {

template <typename T>
struct Sequence {
  std::vector<Eigen::Matrix<T, 3, 1>> gyro, accel, mag;
};

template <typename T>
const Sequence<T>& GetSequence() {
  static const Sequence<T> seq = [] {
    Sequence<T> s;
    const int n = 4096;
    Eigen::Vector4d q(1, 0, 0, 0);
    for (int i = 0; i < n; ++i) {
      const double t = i * 0.0035;
      const Eigen::Vector3d w(0.8 * std::sin(0.7 * t), 0.6 * std::cos(0.45 * t + 1), 0.9 * std::sin(0.3 * t + 2));
      const double a = w.norm() * 0.0035;
      const Eigen::Vector3d ax = w.normalized() * std::sin(0.5 * a);
      q = trimlab::orientation_internal::Mul(q, Eigen::Vector4d(std::cos(0.5 * a), ax.x(), ax.y(), ax.z()));
      const Eigen::Matrix3d r = trimlab::orientation_internal::ToMatrix(q);
      s.gyro.push_back(w.cast<T>());
      s.accel.push_back((r.transpose() * Eigen::Vector3d(0.2 * std::sin(3 * t), 0, 9.80665)).cast<T>());
      s.mag.push_back((r.transpose() * Eigen::Vector3d(0, 20, -40)).cast<T>());
    }
    return s;
  }();
  return seq;
}

template <typename T, bool kMarg>
void BM_Update(benchmark::State& state) {
  const Sequence<T>& s = GetSequence<T>();
  trimlab::OrientationFilter<T> f(trimlab::OrientationFilterParams<T>::Default(), T(0.0035));
  // Warm up past the initial alignment and the first field reference.
  for (size_t i = 0; i < s.gyro.size(); ++i) {
    if (kMarg) {
      f.UpdateMarg(s.gyro[i], s.accel[i], s.mag[i], T(0.0035));
    } else {
      f.UpdateImu(s.gyro[i], s.accel[i], T(0.0035));
    }
  }
  size_t i = 0;
  for (auto _ : state) {
    if (kMarg) {
      f.UpdateMarg(s.gyro[i], s.accel[i], s.mag[i], T(0.0035));
    } else {
      f.UpdateImu(s.gyro[i], s.accel[i], T(0.0035));
    }
    benchmark::DoNotOptimize(f.state());
    i = (i + 1) % s.gyro.size();
  }
  state.SetItemsProcessed(state.iterations());
}

BENCHMARK_TEMPLATE(BM_Update, double, true)->Name("Marg/double");
BENCHMARK_TEMPLATE(BM_Update, float, true)->Name("Marg/float");
BENCHMARK_TEMPLATE(BM_Update, double, false)->Name("Imu/double");
BENCHMARK_TEMPLATE(BM_Update, float, false)->Name("Imu/float");

}  // namespace

BENCHMARK_MAIN();
