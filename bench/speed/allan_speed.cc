// Allan variance speed (goal: a 10^7-sample log in under 2 s on one core).
//   Curve/N      the overlapping Allan deviation of one axis of N samples at 4 taus per octave up
//                to a tenth of the log (cumulative sums, O(N) per tau)
//   Fit          the Ceres fit of the five terms to that curve, with the two EDF passes
//   RunAllan6    the whole job on a 10^7-sample log with six axes (gx gy gz ax ay az): curves,
//                fits, checks (what trimlab allan does after reading the file)
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "trimlab/calib/allan.h"

namespace {

using namespace trimlab::calib;

std::vector<double> Noise(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> y(n);
  double walk = 0;
  for (double& v : y) {
    v = 1e-3 * n01(rng) + walk;
    walk += 1e-7 * n01(rng);
  }
  return y;
}

void Curve(benchmark::State& state) {
  const size_t n = size_t(state.range(0));
  const std::vector<double> y = Noise(n, 1);
  const std::vector<int> m = AllanClusterSizes(4, 1, int(n / 10));
  AllanCurve c;
  for (auto _ : state) {
    const trimlab::Status s = ComputeAllanDeviation(y, 0.01, m, {}, &c);
    benchmark::DoNotOptimize(s.ok());
    benchmark::DoNotOptimize(c.adev.data());
  }
  state.counters["taus"] = double(m.size());
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(n));
}
BENCHMARK(Curve)->Arg(100000)->Arg(1000000)->Arg(10000000)->Unit(benchmark::kMillisecond);

void Fit(benchmark::State& state) {
  const size_t n = 10000000;
  const std::vector<double> y = Noise(n, 2);
  AllanAxis axis;
  if (!ComputeAllanDeviation(y, 0.01, AllanClusterSizes(4, 1, int(n / 10)), {}, &axis.curve).ok()) {
    state.SkipWithError("curve failed");
    return;
  }
  const AllanCurve curve = axis.curve;
  for (auto _ : state) {
    axis.curve = curve;
    const trimlab::Status s = FitAllanTerms({}, &axis);
    benchmark::DoNotOptimize(s.ok());
  }
}
BENCHMARK(Fit)->Unit(benchmark::kMillisecond);

void RunAllan6(benchmark::State& state) {
  const size_t n = 10000000;
  trimlab::Capture c;
  std::vector<double> t(n);
  for (size_t i = 0; i < n; ++i) t[i] = i * 0.01;
  c.SetColumn("t", std::move(t), "s");
  const char* names[6] = {"gx", "gy", "gz", "ax", "ay", "az"};
  for (int k = 0; k < 6; ++k) c.SetColumn(names[k], Noise(n, 10 + k), k < 3 ? "rad/s" : "m/s^2");
  for (auto _ : state) {
    AllanResult r;
    const trimlab::Status s = RunAllan(c, {}, &r);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
    benchmark::DoNotOptimize(r.gyroscope.axes[0].curve.adev.data());
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(n));
}
BENCHMARK(RunAllan6)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
