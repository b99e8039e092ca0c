// CSV reader throughput (goal: >= 50 MB/s). Beside it, in the same run, a baseline that only
// reads the file line by line with std::getline and splits on commas without parsing numbers,
// so the ratio says how much the strict parse costs over bare I/O.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"

namespace {

const std::string& TestFile() {
  static const std::string path = [] {
    const std::string p = "/tmp/trimlab_bench_capture.csv";
    std::string text = "t,ax,ay,az,gx,gy,gz,mx,my,mz,temp\n";
    char line[400];
    for (int i = 0; text.size() < (64u << 20); ++i) {
      const double t = i * 0.005;
      std::snprintf(line, sizeof(line),
                    "%.6f,%.7g,%.7g,%.7g,%.7g,%.7g,%.7g,%.6g,%.6g,%.6g,%.3f\n", t, 0.1 * std::sin(t),
                    0.2 * std::cos(t), 9.80665 + 0.01 * std::sin(3 * t), 0.001 * i / 7.0,
                    -0.002 * std::sin(t), 0.0031, 20.5 * std::cos(t), -13.25, 41.0 + std::sin(t),
                    25.0 + 0.001 * i / 100.0);
      text += line;
    }
    if (!trimlab::WriteFileAtomically(p, text).ok()) std::abort();
    return p;
  }();
  return path;
}

size_t FileSize(const std::string& p) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);
  return static_cast<size_t>(in.tellg());
}

void BM_ReadCaptureCsv(benchmark::State& state) {
  const std::string& path = TestFile();
  const size_t bytes = FileSize(path);
  for (auto _ : state) {
    trimlab::Capture cap;
    const trimlab::Status s = trimlab::ReadCaptureCsv(path, {}, &cap);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
    benchmark::DoNotOptimize(cap.num_samples());
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes));
}
BENCHMARK(BM_ReadCaptureCsv)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_BaselineGetlineSplit(benchmark::State& state) {
  const std::string& path = TestFile();
  const size_t bytes = FileSize(path);
  for (auto _ : state) {
    std::ifstream in(path);
    std::string line;
    size_t fields = 0;
    while (std::getline(in, line)) {
      for (char c : line) fields += c == ',';
    }
    benchmark::DoNotOptimize(fields);
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes));
}
BENCHMARK(BM_BaselineGetlineSplit)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
