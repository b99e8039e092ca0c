// trimlab virtual-gyro: body rate from successive accelerometer + magnetometer attitudes
// (estimators/virtual_gyro.h).
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/attitude_pipelines.h"
#include "trimlab/calib/capture_trim.h"

DEFINE_double(rate_cutoff_hz, 5.0, "low-pass cutoff of the virtual rate (Hz); 0 turns the filter off");
DEFINE_bool(small_angle, false,
            "use the small-angle form vee((dR - dR^T) / 2) / dt instead of the exact log map");

namespace trimlab::tools {
namespace {

// Applies --trim to the capture (notes printed).
Status ApplyTrim(Capture* capture) {
  if (FLAGS_trim.empty()) {
    Info("note: no --trim given: accelerometer and magnetometer used as recorded");
    return Status::Ok();
  }
  TrimBundle<double> bundle;
  TRIMLAB_RETURN_IF_ERROR(calib::LoadTrimBundle(FLAGS_trim, &bundle));
  std::vector<std::string> notes;
  const Status s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, capture, &notes);
  for (const auto& n : notes) Info(n);
  return s;
}

int RunVirtualGyroCommand(const std::vector<std::string>& positional) {
  std::string input;
  calib::VirtualGyroOptions options;
  options.rate_cutoff_hz = FLAGS_rate_cutoff_hz;
  options.small_angle = FLAGS_small_angle;
  Status s = InputFromArgs(FLAGS_input, positional, &input);
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = calib::CheckVirtualGyroOptions(options);
  if (s.ok()) s = CheckOutput(FLAGS_output);
  if (!s.ok()) return Report("virtual-gyro", s);
  Capture capture;
  s = LoadCapture(input, {"t", "ax", "ay", "az", "mx", "my", "mz"}, "trimlab virtual-gyro",
                  &capture);
  if (s.ok()) s = ApplyTrim(&capture);
  calib::VirtualGyroResult result;
  if (s.ok()) s = calib::RunVirtualGyro(capture, options, &result);
  for (const auto& n : result.notes) Info(n);
  if (s.ok()) s = WriteOutput(FLAGS_output, calib::VirtualGyroCsvText(result, options, input));
  if (!s.ok()) return Report("virtual-gyro", s);
  const size_t skipped = result.skipped_samples;
  Info("wrote " + OutputName(FLAGS_output) + " (" + std::to_string(result.rates.num_samples()) +
       " rates" +
       (skipped > 0 ? ", " + std::to_string(skipped) + " samples without an attitude skipped" : "") +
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
    "cmd_virtual_gyro.cc", {"input", "output", "trim"}, &RunVirtualGyroCommand);

}  // namespace trimlab::tools
