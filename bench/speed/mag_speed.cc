// Magnetometer fit speed (goal: the full ML fit, robust loss included, in at most 5x the
// closed-form fit's time). In the same run, for N = 100, 1 000, 10 000 samples on a full sphere
// (sigma 0.3 uT, B = 48 uT, soft iron 0.8-1.25, offsets up to 40 uT):
//   ClosedForm  Li-Griffiths ellipsoid-specific fit (the initial guess)
//   MlFit       closed form + ML refinement as trimlab runs it: FitMagModel with the default
//               Cauchy loss, covariance off (the Levenberg-Marquardt solver of mag_solver.h over
//               the compressed normal equations of the analytic per-sample residuals,
//               Newton-decrement stop)
//   PlainCeres  closed form + the plain setup: one autodiff residual block per sample with a
//               CauchyLoss, DENSE_QR
// Each is reported as the median of repetitions, with the instructions per fit when the kernel
// lets a process count its own (perf_event_open; virtual machines often have no PMU, then
// `valgrind --tool=callgrind` gives instruction counts), then the ratios to ClosedForm.
#include <benchmark/benchmark.h>
#include <linux/perf_event.h>
#include <sys/ioctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <ceres/ceres.h>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/problems/mag_ellipsoid.h"

namespace {

using trimlab::calib::MagParams;

std::vector<Eigen::Vector3d> Points(int n) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> n01;
  Eigen::Matrix3d w;
  w << 1.1, 0.06, -0.04, 0.06, 0.92, 0.05, -0.04, 0.05, 1.0;
  w /= std::cbrt(w.determinant());
  const Eigen::Vector3d v(25, -38, 12);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    out.push_back(v + 48.0 * (w.inverse() * u) + 0.3 * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)));
  }
  return out;
}

// Counts this thread's user-space instructions; unavailable() when the kernel refuses.
class InstructionCounter {
 public:
  InstructionCounter() {
    perf_event_attr attr;
    std::memset(&attr, 0, sizeof(attr));
    attr.type = PERF_TYPE_HARDWARE;
    attr.size = sizeof(attr);
    attr.config = PERF_COUNT_HW_INSTRUCTIONS;
    attr.disabled = 1;
    attr.exclude_kernel = 1;
    attr.exclude_hv = 1;
    fd_ = static_cast<int>(syscall(SYS_perf_event_open, &attr, 0, -1, -1, 0));
  }
  ~InstructionCounter() {
    if (fd_ >= 0) close(fd_);
  }
  bool available() const { return fd_ >= 0; }
  void Start() {
    if (fd_ < 0) return;
    ioctl(fd_, PERF_EVENT_IOC_RESET, 0);
    ioctl(fd_, PERF_EVENT_IOC_ENABLE, 0);
  }
  long long Stop() {
    if (fd_ < 0) return 0;
    ioctl(fd_, PERF_EVENT_IOC_DISABLE, 0);
    long long count = 0;
    if (read(fd_, &count, sizeof(count)) != sizeof(count)) return 0;
    return count;
  }

 private:
  int fd_ = -1;
};

template <typename Fit>
void Run(benchmark::State& state, Fit fit) {
  const std::vector<Eigen::Vector3d> pts = Points(static_cast<int>(state.range(0)));
  InstructionCounter counter;
  long long instructions = 0;
  for (auto _ : state) {
    counter.Start();
    fit(pts);
    instructions += counter.Stop();
  }
  if (counter.available()) {
    state.counters["instructions"] =
        benchmark::Counter(static_cast<double>(instructions) / static_cast<double>(state.iterations()));
  }
}

void BM_ClosedForm(benchmark::State& state) {
  Run(state, [](const std::vector<Eigen::Vector3d>& pts) {
    MagParams p;
    if (!trimlab::calib::FitEllipsoidAlgebraic(pts, &p).ok()) std::abort();
    benchmark::DoNotOptimize(p.field);
  });
}

void BM_MlFit(benchmark::State& state) {
  trimlab::calib::MagRefineOptions o;
  o.loss = trimlab::calib::RobustLoss::Cauchy();
  o.compute_covariance = false;
  Run(state, [&](const std::vector<Eigen::Vector3d>& pts) {
    trimlab::calib::MagFit fit;
    if (!trimlab::calib::FitMagModel(pts, trimlab::calib::MagModel::kEllipsoid, o, &fit).ok()) std::abort();
    benchmark::DoNotOptimize(fit.params.field);
  });
}

void BM_PlainCeres(benchmark::State& state) {
  Run(state, [](const std::vector<Eigen::Vector3d>& pts) {
    MagParams p;
    if (!trimlab::calib::FitEllipsoidAlgebraic(pts, &p).ok()) std::abort();
    double v[3] = {p.offset(0), p.offset(1), p.offset(2)};
    double w[6];
    trimlab::UpperFromSymmetric<double>(p.matrix, w);
    double b = p.field;
    ceres::Problem problem;
    for (const auto& x : pts) {
      problem.AddResidualBlock(trimlab::problems::MagEllipsoidResidual::Create(x, 0.3),
                               new ceres::CauchyLoss(3.0), v, w, &b);
    }
    problem.SetManifold(w, new trimlab::problems::SymmetricUnitDetManifold(false));
    ceres::Solver::Options options;
    options.linear_solver_type = ceres::DENSE_QR;
    options.logging_type = ceres::SILENT;
    options.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(options, &problem, &summary);
    benchmark::DoNotOptimize(b);
  });
}

void Sizes(benchmark::internal::Benchmark* b) {
  b->Arg(100)->Arg(1000)->Arg(10000)->Unit(benchmark::kMicrosecond)->Repetitions(7)
      ->ReportAggregatesOnly(true);
}
BENCHMARK(BM_ClosedForm)->Apply(Sizes);
BENCHMARK(BM_MlFit)->Apply(Sizes);
BENCHMARK(BM_PlainCeres)->Apply(Sizes);

// Keeps the medians to print the ratios after the table.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.aggregate_name != "median") continue;
      // run_name.str() is e.g. "BM_MlFit/1000/repeats:7": keep "BM_MlFit/1000".
      std::string name = r.run_name.str();
      const auto rep = name.find("/repeats:");
      if (rep != std::string::npos) name = name.substr(0, rep);
      medians_[name] = r.GetAdjustedRealTime();
      cpu_medians_[name] = r.GetAdjustedCPUTime();
      auto it = r.counters.find("instructions");
      if (it != r.counters.end()) instructions_[name] = it->second.value;
    }
    ConsoleReporter::ReportRuns(runs);
  }
  void Summary() const {
    std::printf("\nmedians per fit (us; wall, and CPU in brackets) and the ratio to the closed-form fit\n");
    std::printf("%6s %22s %22s %22s %16s %16s %14s\n", "N", "closed-form", "ML fit", "plain Ceres",
                "ML ratio", "plain ratio", "ML instr.");
    for (int n : {100, 1000, 10000}) {
      const std::string s = "/" + std::to_string(n);
      const double c = Get(medians_, "BM_ClosedForm" + s), m = Get(medians_, "BM_MlFit" + s),
                   p = Get(medians_, "BM_PlainCeres" + s);
      const double cc = Get(cpu_medians_, "BM_ClosedForm" + s), mc = Get(cpu_medians_, "BM_MlFit" + s),
                   pc = Get(cpu_medians_, "BM_PlainCeres" + s);
      const double mi = Get(instructions_, "BM_MlFit" + s), ci = Get(instructions_, "BM_ClosedForm" + s);
      auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
      std::printf("%6d %10.1f (%9.1f) %10.1f (%9.1f) %10.1f (%9.1f) %6.2fx (%5.2fx) %6.2fx (%5.2fx)", n,
                  c, cc, m, mc, p, pc, ratio(m, c), ratio(mc, cc), ratio(p, c), ratio(pc, cc));
      if (mi > 0 && ci > 0) {
        std::printf(" %8.3g (%.2fx)\n", mi, mi / ci);
      } else {
        std::printf(" %14s\n", "n/a (no PMU)");
      }
    }
  }

 private:
  static double Get(const std::map<std::string, double>& m, const std::string& k) {
    auto it = m.find(k);
    return it == m.end() ? 0.0 : it->second;
  }
  std::map<std::string, double> medians_;
  std::map<std::string, double> cpu_medians_;
  std::map<std::string, double> instructions_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.Summary();
  benchmark::Shutdown();
  return 0;
}
