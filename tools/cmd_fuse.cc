// trimlab fuse: orientation per sample from gyroscope + accelerometer (+ magnetometer), the
// runtime filter of estimators/orientation_filter.h run over a capture (docs/filters.md); with
// --offline the forward-backward smoother over the whole log. The pipeline is calib/filter
// (trimlab/calib/fuse.h): this file parses flags, loads, calls RunFuse and writes.
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/capture_trim.h"
#include "trimlab/calib/filter_params.h"
#include "trimlab/calib/fuse.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/estimators/euler.h"

DEFINE_string(filter, "marg", "imu (gyroscope + accelerometer) or marg (+ magnetometer)");
DEFINE_string(euler, "ZYX", "Euler order of the angle columns (any of the 12, e.g. ZYX, ZXY, XYZ), or 'none'");
DEFINE_bool(offline, false,
            "forward-backward smoothing over the whole log (post-processing, tuning reference)");

namespace trimlab::tools {
namespace {

// --filter, --euler and --offline as FuseOptions (the parameters come later).
Status OptionsFromFlags(calib::FuseOptions* options) {
  if (FLAGS_filter != "imu" && FLAGS_filter != "marg") {
    return Status::InvalidInput("--filter must be imu or marg, not '" + FLAGS_filter + "'");
  }
  options->marg = FLAGS_filter == "marg";
  options->offline = FLAGS_offline;
  options->euler = FLAGS_euler != "none";
  if (options->euler && !ParseEulerOrder(FLAGS_euler.c_str(), &options->euler_order)) {
    return Status::InvalidInput("--euler: '" + FLAGS_euler +
                                "' is not an Euler order (e.g. ZYX, ZXY, XYX) or 'none'");
  }
  if (!FLAGS_filter_params.empty()) {
    TRIMLAB_RETURN_IF_ERROR(calib::LoadFilterParams(FLAGS_filter_params, &options->params));
  }
  return Status::Ok();
}

// Applies --trim to the capture; the device's filter parameters travel in the trim's
// orientation_filter section, and an explicit --filter-params overrides them.
Status ApplyTrim(Capture* capture, calib::FuseOptions* options) {
  if (FLAGS_trim.empty()) {
    Info("note: no --trim given: sensors used as recorded");
    return Status::Ok();
  }
  TrimBundle<double> bundle;
  TRIMLAB_RETURN_IF_ERROR(calib::LoadTrimBundle(FLAGS_trim, &bundle));
  std::vector<std::string> notes;
  const Status applied = calib::ApplyTrimToCapture(bundle, FLAGS_trim, capture, &notes);
  for (const auto& n : notes) Info(n);
  TRIMLAB_RETURN_IF_ERROR(applied);
  nlohmann::json trim;
  bool present = false;
  OrientationFilterParams<double> from_trim;
  TRIMLAB_RETURN_IF_ERROR(calib::LoadTrimFile(FLAGS_trim, &trim));
  TRIMLAB_RETURN_IF_ERROR(calib::FilterParamsFromTrim(trim, FLAGS_trim, &present, &from_trim));
  if (present && FLAGS_filter_params.empty()) {
    options->params = from_trim;
    Info("note: filter parameters from the orientation_filter section of " + FLAGS_trim);
  } else if (present) {
    Info("note: --filter-params " + FLAGS_filter_params +
         " overrides the orientation_filter section of " + FLAGS_trim);
  }
  return Status::Ok();
}

int RunFuseCommand(const std::vector<std::string>& positional) {
  std::string input;
  calib::FuseOptions options;
  Status s = InputFromArgs(FLAGS_input, positional, &input);
  if (s.ok()) s = OptionsFromFlags(&options);
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckOutput(FLAGS_output);
  if (!s.ok()) return Report("fuse", s);
  std::vector<std::string> required = {"t", "ax", "ay", "az", "gx", "gy", "gz"};
  if (options.marg) required.insert(required.end(), {"mx", "my", "mz"});
  Capture capture;
  s = LoadCapture(input, required, "trimlab fuse --filter " + FLAGS_filter, &capture);
  if (s.ok()) s = ApplyTrim(&capture, &options);
  calib::FuseResult result;
  if (s.ok()) s = calib::RunFuse(capture, options, &result);
  if (s.ok()) s = WriteOutput(FLAGS_output, calib::FuseCsvText(result, options, input));
  if (!s.ok()) return Report("fuse", s);
  const size_t invalid = result.invalid_samples, rejected = result.mag_rejected_samples;
  Info("wrote " + OutputName(FLAGS_output) + " (" +
       std::to_string(result.orientation.num_samples()) + " samples" +
       (FLAGS_offline ? ", smoothed" : "") +
       (invalid > 0 ? ", " + std::to_string(invalid) + " with invalid input" : "") +
       (rejected > 0 ? ", magnetometer rejected in " + std::to_string(rejected) : "") + ")");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    fuse, "fuse", "orientation per sample from gyroscope, accelerometer and magnetometer",
    "Usage: trimlab fuse --input CAP.csv|CAP.hdf5 --filter imu|marg [--trim TRIM.json]\n"
    "                    [--filter-params FILTER.json] [--euler ZYX|none] [--offline]\n"
    "                    --output ORIENT.csv\n"
    "Runs the device's orientation filter (estimators/orientation_filter.h, docs/filters.md) over\n"
    "the capture, one update per sample with dt from the t column, with the parameters of\n"
    "--filter-params, else of the trim's orientation_filter section, else the defaults. Writes\n"
    "t, qw, qx, qy, qz (sensor\n"
    "to ENU earth), the gyroscope bias estimate (rad/s), the filter flags, the Euler angles in the\n"
    "named order (degrees) and, when the capture has p, the barometric altitude (m).\n"
    "--offline smooths over the whole log instead (post-processing, a reference for tuning): the\n"
    "same filter runs forward and over the time-reversed log, and the two estimates are fused at\n"
    "each sample by their covariances, so every sample uses the data before and after it (no\n"
    "start-up transient; a magnetic disturbance is bridged from both sides). Same columns, one\n"
    "row per sample; flags 0, 1, 3, 6 when either direction has them, 2, 4, 5 when both agree.\n"
    "6-axis: the heading frame is the forward filter's.",
    "cmd_fuse.cc", {"input", "output", "trim", "filter_params"}, &RunFuseCommand);

}  // namespace trimlab::tools
