// Real-data check of the accelerometer / gyroscope calibration: the imu_tk Xsens capture
// (raw unsigned counts near 32768, no magic starting values).
//
//   bench_imu_real /work/shared/datasets/imu_tk_xsens/xsens_multiposition.csv
//       [--gravity 9.81744] [--rest-seconds 50] [--repeat 10]
//
// Prints the static intervals found by the sweep, per-pose and per-motion residuals before and
// after, the parameters with 1-sigma values, and the end-to-end time (read + calibrate, and
// calibrate alone, median of --repeat runs on one core). imu_tk: 765 ms in-process on this
// capture (357 ms of it the detection sweep over 9 thresholds); goal < 250 ms.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "trimlab/calib/imu_calibration.h"
#include "trimlab/datasets/csv.h"

namespace {

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

void PrintParams(const char* title, const std::vector<trimlab::calib::ImuParameter>& params) {
  std::printf("\n%s\n", title);
  for (const auto& p : params) {
    std::printf("  %-20s %16.8g  +- %-12.4g %s\n", p.name.c_str(), p.value, p.sigma,
                p.unit.c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: %s CAPTURE.csv [--gravity G] [--rest-seconds S] [--repeat N]\n",
                 argv[0]);
    return 2;
  }
  const std::string path = argv[1];
  trimlab::calib::ImuCalibrationOptions options;
  options.gravity = 9.81744;  // the value the imu_tk paper used for this capture
  options.rest_seconds = 50.0;
  int repeat = 10;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const double v = std::atof(argv[i + 1]);
    if (flag == "--gravity") {
      options.gravity = v;
    } else if (flag == "--rest-seconds") {
      options.rest_seconds = v;
    } else if (flag == "--repeat") {
      repeat = std::max(1, static_cast<int>(v));
    } else {
      std::fprintf(stderr, "unknown option %s\n", flag.c_str());
      return 2;
    }
  }

  std::vector<double> read_ms, calib_ms;
  trimlab::calib::ImuCalibrationResult result;
  trimlab::Status status;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    trimlab::Capture capture;
    trimlab::CsvReadOptions read_options;
    read_options.required_columns = {"t", "ax", "ay", "az", "gx", "gy", "gz"};
    status = trimlab::ReadCaptureCsv(path, read_options, &capture);
    if (!status.ok()) {
      std::fprintf(stderr, "%s\n", status.message().c_str());
      return 2;
    }
    const auto t1 = std::chrono::steady_clock::now();
    status = trimlab::calib::CalibrateImu(capture, options, &result);
    const auto t2 = std::chrono::steady_clock::now();
    read_ms.push_back(Ms(t0, t1));
    calib_ms.push_back(Ms(t1, t2));
    if (status.code() == trimlab::StatusCode::kInvalidInput) break;
  }
  std::printf("capture: %s\n", path.c_str());
  std::printf("status: %s %s\n", status.ok() ? "ok" : "NOT OK", status.message().c_str());
  if (status.code() == trimlab::StatusCode::kInvalidInput) return 1;
  for (const auto& f : result.checks.Failures()) std::printf("quality check failed: %s\n", f.c_str());

  std::printf("\nsample rate %.2f Hz, rest noise accel [%.3g %.3g %.3g], gyro [%.3g %.3g %.3g] "
              "(raw, per sample)\n",
              result.sample_rate_hz, result.accel_noise.x(), result.accel_noise.y(),
              result.accel_noise.z(), result.gyro_noise.x(), result.gyro_noise.y(),
              result.gyro_noise.z());
  std::printf("\ndetection sweep (multiplier: intervals, accel chi2/dof):\n");
  for (const auto& t : result.sweep) {
    std::printf("  %4.1fx: %3d intervals%s", t.multiplier, t.intervals,
                t.fitted ? "" : " (not fitted)\n");
    if (t.fitted) std::printf(", %.4g\n", t.cost_per_dof);
  }
  std::printf("chosen %.1fx: %zu static intervals, %d distinct poses, spread %.3f\n",
              result.chosen_multiplier, result.intervals.size(), result.distinct_poses,
              result.pose_spread);
  std::printf("\n  #   t_begin    t_end  samples  |a|-g before  |a|-g after (m/s^2)\n");
  for (std::size_t i = 0; i < result.intervals.size(); ++i) {
    const auto& iv = result.intervals[i];
    const auto& p = result.poses[i];
    std::printf("  %2zu %8.2f %8.2f %8zu %13.5f %12.5f\n", i, iv.t_begin, iv.t_end, iv.samples(),
                p.before, p.after);
  }
  std::printf("accel norm residual RMS: before (sphere fit) %.5f, after %.5f m/s^2; chi2/dof %.3g\n",
              result.accel_rms_before, result.accel_rms_after, result.accel_cost_per_dof);
  if (result.gyro_fitted) {
    std::printf("\n  motion  t_begin    t_end  rotation(deg)  before(deg)  after(deg)\n");
    for (std::size_t i = 0; i < result.segments.size(); ++i) {
      const auto& s = result.segments[i];
      std::printf("  %6zu %8.2f %8.2f %14.2f %12.4f %11.4f\n", i, s.t_begin, s.t_end,
                  s.rotation_deg, s.before_deg, s.after_deg);
    }
    std::printf("gyro direction residual RMS: before (common scale) %.4f, after %.4f deg; "
                "chi2/dof %.3g; rotation coverage x %.0f y %.0f z %.0f deg\n",
                result.gyro_rms_before_deg, result.gyro_rms_after_deg, result.gyro_cost_per_dof,
                result.rotation_coverage_deg.x(), result.rotation_coverage_deg.y(),
                result.rotation_coverage_deg.z());
  }
  PrintParams("accelerometer parameters (1-sigma):", result.accel_params);
  PrintParams("gyroscope parameters (1-sigma):", result.gyro_params);
  for (const auto& w : result.warnings) std::printf("warning: %s\n", w.c_str());
  for (const auto& n : result.notes) std::printf("note: %s\n", n.c_str());
  std::printf("\njoint fit: %d solves on preintegrated motions", result.linearizations);
  std::printf("\nstages of the last run:");
  for (const auto& [name, ms] : result.stage_ms) std::printf(" %s %.1f ms;", name.c_str(), ms);
  std::printf("\n");
  std::printf("\ntiming over %zu runs (median): read %.1f ms, calibrate %.1f ms, end to end %.1f ms"
              " (imu_tk: 765 ms in-process; goal < 250 ms)\n",
              calib_ms.size(), Median(read_ms), Median(calib_ms),
              Median(read_ms) + Median(calib_ms));
  return 0;
}
