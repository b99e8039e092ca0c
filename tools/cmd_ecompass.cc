// trimlab ecompass: tilt-compensated eCompass angles per sample (estimators/ecompass.h).
#include <string>
#include <vector>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/attitude_pipelines.h"
#include "trimlab/calib/capture_trim.h"

namespace trimlab::tools {
namespace {

int RunEcompassCommand(const std::vector<std::string>& positional) {
  std::string input;
  Status s = InputFromArgs(FLAGS_input, positional, &input);
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckOutput(FLAGS_output);
  if (!s.ok()) return Report("ecompass", s);
  Capture capture;
  s = LoadCapture(input, {"ax", "ay", "az", "mx", "my", "mz"}, "trimlab ecompass", &capture);
  if (s.ok() && !FLAGS_trim.empty()) {
    TrimBundle<double> bundle;
    s = calib::LoadTrimBundle(FLAGS_trim, &bundle);
    std::vector<std::string> notes;
    if (s.ok()) s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, &capture, &notes);
    for (const auto& n : notes) Info(n);
  }
  if (!s.ok()) return Report("ecompass", s);
  if (FLAGS_trim.empty()) Info("note: no --trim given: accelerometer and magnetometer used as recorded");
  calib::EcompassResult result;
  s = calib::RunEcompass(capture, &result);
  if (s.ok()) s = WriteOutput(FLAGS_output, calib::EcompassCsvText(result, input));
  if (!s.ok()) return Report("ecompass", s);
  const size_t invalid = result.invalid_samples;
  Info("wrote " + OutputName(FLAGS_output) + " (" + std::to_string(result.angles.num_samples()) +
       " samples" + (invalid > 0 ? ", " + std::to_string(invalid) + " without a heading" : "") +
       ")");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    ecompass, "ecompass", "tilt-compensated eCompass: heading, pitch, roll and dip per sample",
    "Usage: trimlab ecompass --input CAP.csv [--trim TRIM.json] --output OUT.csv\n"
    "Computes the heading (clockwise from magnetic north), pitch, roll and magnetic dip of every\n"
    "sample from the accelerometer and magnetometer (calibrated with --trim). The angles are the\n"
    "intrinsic Euler order ZXY, R_earth_sensor = Rz(-heading) Rx(pitch) Ry(roll) with earth ENU and\n"
    "the sensor's y axis forward, so the columns are t, heading_zxy_deg, pitch_zxy_deg,\n"
    "roll_zxy_deg, dip_deg, valid (0 where accelerometer and magnetometer are parallel). Degrees.",
    "cmd_ecompass.cc", {"input", "output", "trim"}, &RunEcompassCommand);

}  // namespace trimlab::tools
