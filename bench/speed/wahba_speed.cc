// Speed of the Wahba solvers: the three closed forms of estimators/wahba.h (SVD, Davenport's
// q-method, QUEST) in float and double with 2 and 10 vector pairs, and the Ceres solve of
// calib/alignment.h for reference.
//
//   bench_wahba_speed [--benchmark_filter=...]
//
// "solve" times one solve from a filled accumulator (what a filter does each step); "pairs" adds
// the accumulation of the n pairs (what a one-shot attitude fix costs). The time column is
// nanoseconds per solve. Inputs cycle through 64 different noisy problems so that no branch or
// cache pattern repeats.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "trimlab/calib/alignment.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/wahba.h"

namespace {

using trimlab::VectorPair;
using trimlab::WahbaAccumulator;
using trimlab::WahbaMethod;

constexpr int kProblems = 64;

// kProblems sets of n noisy pairs (0.5 deg noise) for random attitudes, weights 1..4.
std::vector<std::vector<VectorPair<double>>> Problems(int n) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> weight(1.0, 4.0);
  std::vector<std::vector<VectorPair<double>>> out(kProblems);
  for (auto& set : out) {
    const trimlab::Quat<double> q =
        trimlab::QuatNormalized<double>(trimlab::Quat<double>(n01(rng), n01(rng), n01(rng), n01(rng)));
    const trimlab::Mat3<double> r = trimlab::QuatToRotationMatrix(q);
    for (int i = 0; i < n; ++i) {
      VectorPair<double> p;
      p.v_earth = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
      p.v_sensor = (r.transpose() * p.v_earth +
                    0.0087 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)))
                       .normalized();
      p.weight = weight(rng);
      set.push_back(p);
    }
  }
  return out;
}

template <typename T>
std::vector<std::vector<VectorPair<T>>> Cast(const std::vector<std::vector<VectorPair<double>>>& in) {
  std::vector<std::vector<VectorPair<T>>> out(in.size());
  for (size_t k = 0; k < in.size(); ++k) {
    for (const auto& p : in[k]) {
      VectorPair<T> c;
      c.v_sensor = p.v_sensor.cast<T>();
      c.v_earth = p.v_earth.cast<T>();
      c.weight = T(p.weight);
      out[k].push_back(c);
    }
  }
  return out;
}

template <typename T, WahbaMethod kMethod>
void BM_Solve(benchmark::State& state) {
  const auto problems = Cast<T>(Problems(static_cast<int>(state.range(0))));
  std::vector<WahbaAccumulator<T>> accs(problems.size());
  for (size_t k = 0; k < problems.size(); ++k) {
    accs[k].Add(problems[k].data(), static_cast<int>(problems[k].size()));
  }
  size_t k = 0;
  for (auto _ : state) {
    const auto sol = trimlab::SolveWahba(accs[k], kMethod);
    benchmark::DoNotOptimize(sol);
    k = (k + 1) % accs.size();
  }
  state.SetLabel(trimlab::WahbaMethodName(kMethod));
}

template <typename T, WahbaMethod kMethod>
void BM_PairsAndSolve(benchmark::State& state) {
  const auto problems = Cast<T>(Problems(static_cast<int>(state.range(0))));
  size_t k = 0;
  for (auto _ : state) {
    const auto sol = trimlab::SolveWahba(problems[k].data(), static_cast<int>(problems[k].size()), kMethod);
    benchmark::DoNotOptimize(sol);
    k = (k + 1) % problems.size();
  }
  state.SetLabel(trimlab::WahbaMethodName(kMethod));
}

// The workbench solve: closed-form start, Ceres refinement, with or without the covariance.
void BM_Ceres(benchmark::State& state) {
  const auto problems = Problems(static_cast<int>(state.range(0)));
  std::vector<std::vector<trimlab::calib::DirectionPair>> sets;
  for (const auto& set : problems) {
    std::vector<trimlab::calib::DirectionPair> pairs;
    for (const auto& p : set) pairs.push_back({p.v_sensor, p.v_earth, 1.0 / std::sqrt(p.weight)});
    sets.push_back(pairs);
  }
  trimlab::calib::WahbaCeresOptions options;
  options.loss = trimlab::calib::RobustLoss::Huber();
  options.compute_covariance = state.range(1) != 0;
  size_t k = 0;
  for (auto _ : state) {
    trimlab::calib::WahbaCeresResult r;
    const trimlab::Status s = trimlab::calib::SolveWahbaCeres(sets[k], options, &r);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(r);
    k = (k + 1) % sets.size();
  }
  state.SetLabel(options.compute_covariance ? "ceres+covariance" : "ceres");
}

#define TRIMLAB_WAHBA_BENCH(fn, T, M) BENCHMARK_TEMPLATE(fn, T, M)->Arg(2)->Arg(10)

TRIMLAB_WAHBA_BENCH(BM_Solve, float, WahbaMethod::kSvd);
TRIMLAB_WAHBA_BENCH(BM_Solve, float, WahbaMethod::kDavenport);
TRIMLAB_WAHBA_BENCH(BM_Solve, float, WahbaMethod::kQuest);
TRIMLAB_WAHBA_BENCH(BM_Solve, double, WahbaMethod::kSvd);
TRIMLAB_WAHBA_BENCH(BM_Solve, double, WahbaMethod::kDavenport);
TRIMLAB_WAHBA_BENCH(BM_Solve, double, WahbaMethod::kQuest);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, float, WahbaMethod::kSvd);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, float, WahbaMethod::kDavenport);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, float, WahbaMethod::kQuest);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, double, WahbaMethod::kSvd);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, double, WahbaMethod::kDavenport);
TRIMLAB_WAHBA_BENCH(BM_PairsAndSolve, double, WahbaMethod::kQuest);
BENCHMARK(BM_Ceres)->Args({2, 0})->Args({10, 0})->Args({2, 1})->Args({10, 1});

}  // namespace

BENCHMARK_MAIN();
