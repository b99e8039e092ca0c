// The device path of a trim, in float: reading the blob (magic, length, CRC-32, sections, the
// orientation-filter parameters decoded into OrientationFilterParams<float>) and applying a
// SensorTrim<float> to one sample, with the blob's size per section.
//
//   bin/bench_blob_reader                      Google Benchmark timings, then the size table
//   bin/bench_blob_reader --driver=apply0 N    N applications (order 0) for callgrind, e.g.
//     valgrind --tool=callgrind --toggle-collect='*Measured*'
//              bin/bench_blob_reader --driver=apply0 100000
//   then instructions / N is the cost of one application
//   (drivers: apply0, apply2, bundle, read, crc, readf (the blob with the filter section),
//   filter (decoding the filter section body alone); each calls one noinline Measured* function
//   N times, chosen before the loop so that nothing else is counted)
//
// Figures are in the closing note of the trim issue and docs/trim-format.md ("Footprint").
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "trimlab/estimators/trim_blob.h"

namespace {

using trimlab::SensorTrim;
using trimlab::TrimBlobContents;
using trimlab::TrimBlobWriter;
using trimlab::TrimBundle;

SensorTrim<float> MakeTrim(int order) {
  SensorTrim<float> t;
  t.present = true;
  t.matrix << 1.02f, 0.01f, -0.02f, 0.01f, 0.97f, 0.03f, -0.02f, 0.03f, 1.01f;
  t.offset = Eigen::Vector3f(12.0f, -30.5f, 4.25f);
  t.temp_order = order;
  t.temp_ref = 25.0f;
  t.temp_coeffs << 1e-3f, 1e-5f, -2e-3f, 0.0f, 5e-4f, -1e-6f;
  return t;
}

TrimBundle<float> MakeBundle() {
  TrimBundle<float> b;
  b.accelerometer = MakeTrim(2);
  b.gyroscope = MakeTrim(1);
  b.magnetometer = MakeTrim(0);
  return b;
}

// Tuned filter parameters (every value off its default, as a real tuning gives).
trimlab::OrientationFilterParams<float> MakeFilter() {
  trimlab::OrientationFilterParams<float> p;
  for (uint16_t i = 0; i < trimlab::kTrimBlobFilterParamCount; ++i) {
    p.*(trimlab::kTrimBlobFilterParamMembers<float>[i]) *= 1.25f;
  }
  return p;
}

std::vector<uint8_t> MakeBlob(const TrimBundle<float>& b, bool identity, bool filter = false) {
  static const char kId[] = "imu-board-07";
  static const char kSerial[] = "SN0042";
  trimlab::TrimBlobIdentity id;
  id.device_id = kId;
  id.device_id_size = sizeof(kId) - 1;
  id.serial = kSerial;
  id.serial_size = sizeof(kSerial) - 1;
  id.created_unix_s = 1714566896;
  std::vector<uint8_t> out(1024);
  TrimBlobWriter w(out.data(), out.size());
  if (identity) w.AddIdentity(id);
  w.AddSensor(trimlab::kTrimBlobAccelerometer, b.accelerometer);
  w.AddSensor(trimlab::kTrimBlobGyroscope, b.gyroscope);
  w.AddSensor(trimlab::kTrimBlobMagnetometer, b.magnetometer);
  if (filter) w.AddFilterParams(MakeFilter());
  out.resize(w.Finish());
  return out;
}

// ---- the measured operations (noinline so callgrind can isolate them) ------------------------

__attribute__((noinline)) Eigen::Vector3f MeasuredApply(const SensorTrim<float>& t,
                                                      const Eigen::Vector3f& raw, float temp) {
  return t.Apply(raw, temp);
}

__attribute__((noinline)) float MeasuredApplyBundle(const TrimBundle<float>& b, const float* raw,
                                                  float temp) {
  const Eigen::Vector3f a = b.accelerometer.Apply(Eigen::Vector3f(raw[0], raw[1], raw[2]), temp);
  const Eigen::Vector3f g = b.gyroscope.Apply(Eigen::Vector3f(raw[3], raw[4], raw[5]), temp);
  const Eigen::Vector3f m = b.magnetometer.Apply(Eigen::Vector3f(raw[6], raw[7], raw[8]), temp);
  return a.sum() + g.sum() + m.sum();
}

__attribute__((noinline)) bool MeasuredRead(const std::vector<uint8_t>& blob, TrimBlobContents* c) {
  return trimlab::ReadTrimBlob(blob.data(), blob.size(), c) == trimlab::TrimBlobError::kOk;
}

__attribute__((noinline)) uint32_t MeasuredCrc(const std::vector<uint8_t>& blob) {
  return trimlab::Crc32(blob.data(), blob.size());
}

__attribute__((noinline)) bool MeasuredFilterDecode(const TrimBlobContents& c,
                                                    trimlab::OrientationFilterParams<float>* p) {
  uint16_t count = 0;
  return trimlab::blob_detail::ParseFilterParams(c.filter_parameters.data, c.filter_parameters.size,
                                                 p, &count) == trimlab::TrimBlobError::kOk;
}

// ---- Google Benchmark ------------------------------------------------------------------------

void BM_ApplySensorTrim(benchmark::State& state) {
  const SensorTrim<float> t = MakeTrim(static_cast<int>(state.range(0)));
  Eigen::Vector3f raw(20.0f, -10.0f, 35.0f);
  for (auto _ : state) {
    raw = MeasuredApply(t, raw, 31.0f) * 0.5f + Eigen::Vector3f(20.0f, -10.0f, 35.0f);
    benchmark::DoNotOptimize(raw);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ApplySensorTrim)->Arg(0)->Arg(1)->Arg(2);

void BM_ApplyBundle(benchmark::State& state) {
  const TrimBundle<float> b = MakeBundle();
  float raw[9] = {1, 2, 3, 0.1f, 0.2f, 0.3f, 20, -10, 35};
  for (auto _ : state) {
    raw[0] = MeasuredApplyBundle(b, raw, 31.0f) * 1e-3f;
    benchmark::DoNotOptimize(raw);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ApplyBundle);

// Arg 0: the trims only; 1: with the orientation filter section.
void BM_ReadBlob(benchmark::State& state) {
  const std::vector<uint8_t> blob = MakeBlob(MakeBundle(), true, state.range(0) != 0);
  TrimBlobContents c;
  for (auto _ : state) {
    benchmark::DoNotOptimize(MeasuredRead(blob, &c));
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(blob.size()));
  state.counters["blob_bytes"] = static_cast<double>(blob.size());
}
BENCHMARK(BM_ReadBlob)->ArgName("filter")->Arg(0)->Arg(1);

void BM_Crc32(benchmark::State& state) {
  const std::vector<uint8_t> blob = MakeBlob(MakeBundle(), true);
  for (auto _ : state) benchmark::DoNotOptimize(MeasuredCrc(blob));
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(blob.size()));
}
BENCHMARK(BM_Crc32);

void PrintSizes() {
  const TrimBundle<float> b = MakeBundle();
  const std::vector<uint8_t> full = MakeBlob(b, true);
  std::printf("\nBlob size per section (bytes, section header included):\n");
  std::printf("  container (magic, version, count, length, CRC-32)  %zu\n",
              trimlab::kTrimBlobMinSize);
  for (int order = 0; order <= 2; ++order) {
    std::printf("  sensor trim, temperature order %d                  %zu\n", order,
                trimlab::kTrimBlobSectionHeaderSize + trimlab::kTrimBlobSensorBodySize[order]);
  }
  std::printf("  device identity (12-char id, 6-char serial)        %zu\n",
              full.size() - MakeBlob(b, false).size());
  std::printf("  orientation-filter parameters (%u floats)          %zu\n",
              static_cast<unsigned>(trimlab::kTrimBlobFilterParamCount),
              MakeBlob(b, true, true).size() - full.size());
  std::printf("  example: identity + accel (order 2) + gyro (1) + mag (0) = %zu bytes\n",
              full.size());
  std::printf("  example: the same + filter parameters = %zu bytes\n",
              MakeBlob(b, true, true).size());
  std::printf("RAM per runtime trim: sizeof(SensorTrim<float>) = %zu, sizeof(TrimBundle<float>) = "
              "%zu\n",
              sizeof(SensorTrim<float>), sizeof(TrimBundle<float>));
  std::printf("RAM of the decoded blob: sizeof(OrientationFilterParams<float>) = %zu, "
              "sizeof(TrimBlobContents) = %zu\n",
              sizeof(trimlab::OrientationFilterParams<float>), sizeof(TrimBlobContents));
}

int RunDriver(const std::string& which, long n) {
  static const TrimBundle<float> b = MakeBundle();
  static const std::vector<uint8_t> blob = MakeBlob(b, true);
  static const std::vector<uint8_t> blob_f = MakeBlob(b, true, true);
  static float nine[9] = {1, 2, 3, 0.1f, 0.2f, 0.3f, 20, -10, 35};
  static TrimBlobContents c;
  static TrimBlobContents cf;
  static trimlab::OrientationFilterParams<float> params;
  if (!MeasuredRead(blob_f, &cf)) return 2;
  using Step = float (*)();
  Step step = nullptr;
  if (which == "apply0") {
    step = [] { return MeasuredApply(b.magnetometer, Eigen::Vector3f(20, -10, 35), 31.0f).x(); };
  } else if (which == "apply2") {
    step = [] { return MeasuredApply(b.accelerometer, Eigen::Vector3f(20, -10, 35), 31.0f).x(); };
  } else if (which == "bundle") {
    step = [] { return MeasuredApplyBundle(b, nine, 31.0f); };
  } else if (which == "read") {
    step = [] { return MeasuredRead(blob, &c) ? 1.0f : 0.0f; };
  } else if (which == "crc") {
    step = [] { return static_cast<float>(MeasuredCrc(blob) & 1u); };
  } else if (which == "readf") {
    step = [] { return MeasuredRead(blob_f, &c) ? 1.0f : 0.0f; };
  } else if (which == "filter") {
    step = [] { return MeasuredFilterDecode(cf, &params) ? params.accel_noise : 0.0f; };
  } else {
    std::fprintf(stderr,
                 "unknown driver '%s' (apply0, apply2, bundle, read, crc, readf, filter)\n",
                 which.c_str());
    return 2;
  }
  float acc = 0.0f;
  for (long i = 0; i < n; ++i) acc += step();
  std::printf("%s x %ld done (%g); blob %zu bytes\n", which.c_str(), n, static_cast<double>(acc),
              which == "readf" || which == "filter" ? blob_f.size() : blob.size());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::strncmp(argv[1], "--driver=", 9) == 0) {
    return RunDriver(argv[1] + 9, argc >= 3 ? std::atol(argv[2]) : 100000);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  PrintSizes();
  return 0;
}
