// trimlab virtual-gyro: body rate from successive accelerometer + magnetometer attitudes
// (estimators/virtual_gyro.h).
#include <cmath>
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/capture_trim.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/virtual_gyro.h"

DEFINE_double(rate_cutoff_hz, 5.0, "low-pass cutoff of the virtual rate (Hz); 0 turns the filter off");
DEFINE_bool(small_angle, false,
            "use the small-angle form vee((dR - dR^T) / 2) / dt instead of the exact log map");

namespace trimlab::tools {
namespace {

int RunVirtualGyro(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("virtual-gyro", a);
  }
  Status s = RequireFlag(FLAGS_output, "output");
  if (s.ok() && (!(FLAGS_rate_cutoff_hz >= 0) || !std::isfinite(FLAGS_rate_cutoff_hz))) {
    s = Status::InvalidInput("--rate-cutoff-hz must be a non-negative frequency in Hz");
  }
  if (s.ok()) s = CheckWritable(FLAGS_output);
  if (!s.ok()) return Report("virtual-gyro", s);
  Capture capture;
  s = LoadCapture(input, {"t", "ax", "ay", "az", "mx", "my", "mz"}, "trimlab virtual-gyro",
                  &capture);
  if (s.ok() && !FLAGS_trim.empty()) {
    TrimBundle<double> bundle;
    s = calib::LoadTrimBundle(FLAGS_trim, &bundle);
    std::vector<std::string> notes;
    if (s.ok()) s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, &capture, &notes);
    for (const auto& n : notes) Info(n);
  }
  if (s.ok() && capture.num_samples() < 2) {
    s = Status::InvalidInput(input + ": a rate needs at least two samples");
  }
  if (!s.ok()) return Report("virtual-gyro", s);
  if (FLAGS_trim.empty()) Info("note: no --trim given: accelerometer and magnetometer used as recorded");
  if (FLAGS_rate_cutoff_hz > 0 && FLAGS_rate_cutoff_hz >= 0.5 * capture.SampleRateHz()) {
    Info("note: the cutoff is at or above the Nyquist frequency: the filter barely smooths");
  }

  VirtualGyroParams<double> params;
  params.cutoff_hz = FLAGS_rate_cutoff_hz;
  params.large_angle = !FLAGS_small_angle;
  VirtualGyro<double> gyro(params, 1.0 / capture.SampleRateHz());
  const std::vector<double>& t = capture.Column("t");
  const Triad acc = capture.GetTriad('a');
  const Triad mag = capture.GetTriad('m');
  std::vector<double> out_t, wx, wy, wz;
  size_t invalid = 0;
  double t_prev = 0.0;
  bool have_prev = false;
  for (size_t i = 0; i < t.size(); ++i) {
    Quat<double> q;
    if (!AccelMagQuat<double>(acc[i], mag[i], &q, params.min_sin_angle)) {
      ++invalid;
      continue;
    }
    // Differences against the last valid attitude over the real time since it.
    const bool rate = have_prev ? gyro.UpdateWithDt(q, t[i] - t_prev) : gyro.Update(q);
    t_prev = t[i];
    have_prev = true;
    if (!rate) continue;
    out_t.push_back(t[i]);
    wx.push_back(gyro.rate().x());
    wy.push_back(gyro.rate().y());
    wz.push_back(gyro.rate().z());
  }
  if (out_t.empty()) {
    return Report("virtual-gyro",
                  Status::InvalidInput(input + ": fewer than two samples give an attitude "
                                               "(accelerometer and magnetometer zero or parallel)"));
  }
  Capture out;
  out.SetColumn("t", std::move(out_t));
  out.SetColumn("wx", std::move(wx));
  out.SetColumn("wy", std::move(wy));
  out.SetColumn("wz", std::move(wz));
  char filter[96];
  if (FLAGS_rate_cutoff_hz > 0) {
    std::snprintf(filter, sizeof(filter), "first-order low-pass at %g Hz", FLAGS_rate_cutoff_hz);
  } else {
    std::snprintf(filter, sizeof(filter), "no low-pass");
  }
  const std::string text =
      "# trimlab virtual-gyro of " + input + "\n"
      "# wx wy wz: body angular rate in rad/s, sensor frame (what a gyroscope reads), from the\n"
      "# accelerometer+magnetometer attitudes of successive samples (" +
      std::string(params.large_angle ? "exact log map" : "small-angle form") + ", " + filter +
      "); row t is the sample that ends the difference\n" + FormatCaptureCsv(out);
  s = WriteFileAtomically(FLAGS_output, text);
  if (!s.ok()) return Report("virtual-gyro", s);
  Info("wrote " + FLAGS_output + " (" + std::to_string(out.num_samples()) + " rates" +
       (invalid > 0 ? ", " + std::to_string(invalid) + " samples without an attitude skipped" : "") +
       ")");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    virtual_gyro, "virtual-gyro", "angular rate from successive accelerometer+magnetometer attitudes",
    "Usage: trimlab virtual-gyro --input CAP.csv [--trim TRIM.json] --output RATES.csv\n"
    "                            [--rate-cutoff-hz 5] [--small-angle]\n"
    "Estimates the body angular rate (rad/s, sensor frame) a gyroscope would read from the\n"
    "attitude of each sample (accelerometer + magnetometer, calibrated with --trim): the rotation\n"
    "between successive attitudes over their time difference (exact log map, or the small-angle\n"
    "form), low-pass filtered. Linear acceleration and magnetic disturbances enter the rate\n"
    "directly: it is meaningful during slow, smooth motion. RATES.csv has columns t, wx, wy, wz;\n"
    "the first sample and samples without an attitude (parallel or zero vectors) give no row.",
    "cmd_virtual_gyro.cc", {"input", "output", "trim"}, &RunVirtualGyro);

}  // namespace trimlab::tools
