// trimlab allan: Allan variance noise identification of a static log (docs/allan.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/allan.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/estimators/types.h"

DEFINE_int32(taus_per_octave, 4, "cluster times per octave of tau (1..32)");
DEFINE_double(tau_min, 0.0, "smallest tau in s (0: one sample period)");
DEFINE_double(tau_max, 0.0, "largest tau in s (0: a tenth of the log; at most half of it)");
DEFINE_double(confidence, 0.683, "two-sided confidence level of the Allan deviation band");
DEFINE_double(max_noise_density_sigma, 10.0,
              "quality gate: largest 1-sigma uncertainty of the white-noise term (percent)");
DEFINE_double(max_fit_rms, 3.0,
              "quality gate: largest RMS of the fit's residuals in units of their sigma");
// The count sensitivities are shared with trimlab imu (defined in cmd_imu.cc).
DECLARE_double(accel_lsb_per_g);
DECLARE_double(gyro_lsb_per_dps);

namespace trimlab::tools {
namespace {

using trimlab::kPi;
constexpr double kStandardGravity = 9.80665;  // m/s^2 per g (the unit, not the local gravity)

Status Options(calib::AllanOptions* o) {
  const double values[] = {FLAGS_tau_min, FLAGS_tau_max, FLAGS_confidence,
                           FLAGS_max_noise_density_sigma, FLAGS_max_fit_rms,
                           FLAGS_accel_lsb_per_g, FLAGS_gyro_lsb_per_dps};
  for (double v : values) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return Status::InvalidInput("numeric options must be non-negative numbers");
    }
  }
  o->taus_per_octave = FLAGS_taus_per_octave;
  o->tau_min_s = FLAGS_tau_min;
  o->tau_max_s = FLAGS_tau_max;
  o->confidence = FLAGS_confidence;
  o->max_noise_density_sigma_percent = FLAGS_max_noise_density_sigma;
  o->max_fit_rms_sigma = FLAGS_max_fit_rms;
  if (FLAGS_gyro_lsb_per_dps > 0) o->gyro_scale = (kPi / 180.0) / FLAGS_gyro_lsb_per_dps;
  if (FLAGS_accel_lsb_per_g > 0) o->accel_scale = kStandardGravity / FLAGS_accel_lsb_per_g;
  return Status::Ok();
}

void PrintSensor(const calib::AllanSensor& s, const char* name) {
  if (!s.present) return;
  std::printf("%s (samples in %s)\n", name, s.rate_unit.c_str());
  for (int j = 0; j < calib::kAllanTerms; ++j) {
    const auto term = calib::AllanTerm(j);
    std::printf("  %-17s", calib::AllanTermKey(term));
    for (const calib::AllanAxis& a : s.axes) {
      const calib::AllanTermFit& f = a.terms[j];
      if (f.supported) {
        std::printf("  %s %.4g +- %.2g", a.column.c_str(), f.value, f.sigma);
      } else {
        std::printf("  %s not supported", a.column.c_str());
      }
    }
    std::printf("  %s\n", calib::AllanTermUnit(term, s.rate_unit).c_str());
  }
}

void PrintResult(const calib::AllanResult& r) {
  if (FLAGS_quiet) return;
  std::printf("samples          %zu at %.6g Hz (%.6g s)\n", r.samples, r.sample_rate_hz,
              r.duration_s);
  PrintSensor(r.gyroscope, "gyroscope");
  PrintSensor(r.accelerometer, "accelerometer");
  for (const auto& n : r.notes) Info("note: " + n);
}

int RunAllanCommand(const std::vector<std::string>& positional) {
  std::string input;
  calib::AllanOptions options;
  Status s = InputFromArgs(FLAGS_input, positional, &input);
  if (s.ok()) s = Options(&options);
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckWritable(FLAGS_output);
  if (s.ok() && !FLAGS_report.empty()) s = CheckWritable(FLAGS_report);
  if (!s.ok()) return Report("allan", s);
  if (!FLAGS_verbose) FLAGS_minloglevel = std::max(FLAGS_minloglevel, 2);

  Capture capture;
  s = LoadCapture(input, {}, "trimlab allan", &capture);
  calib::AllanResult result;
  if (s.ok()) s = calib::RunAllan(capture, options, &result);
  if (!s.ok()) return Report("allan", s);
  PrintResult(result);

  const Status quality = calib::GateStatus(result, "the noise identification");
  std::vector<OutputFile> files;
  if (quality.ok() || FLAGS_force) {
    files.push_back({FLAGS_output, calib::AllanNoiseDocument(result).dump(2) + "\n"});
  }
  if (!FLAGS_report.empty()) {
    files.push_back({FLAGS_report, calib::BuildAllanReport(capture, result).ToHtml()});
  }
  // NOISE.json and the report land together or not at all.
  if (!files.empty()) s = WriteFilesAtomically(files);
  if (!s.ok()) return Report("allan", s);
  if (quality.ok()) {
    Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
    return kExitOk;
  }
  Info(FLAGS_force ? "written despite the failed quality checks (--force)"
                   : "no " + FLAGS_output + " written (use --force to write it anyway)");
  return Report("allan", quality);
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    allan, "allan", "noise identification of a static log: Allan deviation and IEEE noise terms",
    "Usage: trimlab allan --input STATIC.csv --output NOISE.json [--report REPORT.html]\n"
    "                     [--taus-per-octave N] [--tau-min S] [--tau-max S] [--confidence P]\n"
    "                     [--gyro-lsb-per-dps C] [--accel-lsb-per-g C] [--force]\n"
    "Computes the overlapping Allan deviation of every gyroscope (gx gy gz) and accelerometer\n"
    "(ax ay az) axis of a log taken at rest, with its chi-square confidence band, and fits the\n"
    "IEEE Std 952/1293 terms by weighted least squares: quantisation, white noise (noise density:\n"
    "angle / velocity random walk), bias instability, rate random walk and rate ramp, each with\n"
    "its 1-sigma uncertainty and the tau range that supports it. A term the log cannot show is\n"
    "reported as not supported instead of invented.\n"
    "Samples in rad/s and m/s^2 give SI figures; raw counts give figures in counts unless\n"
    "--gyro-lsb-per-dps / --accel-lsb-per-g convert them. The log must be unbroken (no time gaps,\n"
    "finite values) and long enough for the tau range; otherwise exit 2 with nothing written.\n"
    "Failed quality checks exit 1 and write only the report, unless --force writes NOISE.json.",
    "cmd_allan.cc",
    {"input", "output", "report", "force", "accel_lsb_per_g", "gyro_lsb_per_dps"},
    &RunAllanCommand);

}  // namespace trimlab::tools
