// trimlab ecompass: tilt-compensated eCompass angles per sample (estimators/ecompass.h).
#include <cmath>
#include <string>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/capture_trim.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/ecompass.h"

namespace trimlab::tools {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

// The Euler order of the angles, from the runtime header: "zxy".
std::string OrderTag() {
  std::string s = EulerOrderName(kEcompassEulerOrder);
  for (char& c : s) c = static_cast<char>(c - 'A' + 'a');
  return s;
}

int RunEcompass(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("ecompass", a);
  }
  Status s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckWritable(FLAGS_output);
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

  const size_t n = capture.num_samples();
  const Triad acc = capture.GetTriad('a');
  const Triad mag = capture.GetTriad('m');
  std::vector<double> heading(n), pitch(n), roll(n), dip(n), valid(n);
  size_t invalid = 0;
  for (size_t i = 0; i < n; ++i) {
    const EcompassAngles<double> e = Ecompass<double>(acc[i], mag[i]);
    heading[i] = e.heading * kDeg;
    pitch[i] = e.pitch * kDeg;
    roll[i] = e.roll * kDeg;
    dip[i] = e.dip * kDeg;
    valid[i] = e.valid ? 1.0 : 0.0;
    invalid += e.valid ? 0 : 1;
  }
  const std::string tag = OrderTag();
  Capture out;
  if (capture.Has("t")) out.SetColumn("t", capture.Column("t"));
  out.SetColumn("heading_" + tag + "_deg", std::move(heading));
  out.SetColumn("pitch_" + tag + "_deg", std::move(pitch));
  out.SetColumn("roll_" + tag + "_deg", std::move(roll));
  out.SetColumn("dip_deg", std::move(dip));
  out.SetColumn("valid", std::move(valid));
  const std::string text =
      "# trimlab ecompass of " + input + "\n"
      "# R_earth_sensor = Rz(-heading) * Rx(pitch) * Ry(roll): intrinsic Euler order " +
      EulerOrderName(kEcompassEulerOrder) +
      " with angles (-heading, pitch, roll); earth ENU, sensor x right, y forward, z up\n"
      "# heading: clockwise from magnetic north [0, 360); pitch: nose up > 0; roll: right side "
      "down > 0; dip: field below the horizontal > 0 (degrees)\n"
      "# valid = 0: accelerometer and magnetometer (nearly) parallel or zero, heading undefined (0)\n" +
      FormatCaptureCsv(out);
  s = WriteFileAtomically(FLAGS_output, text);
  if (!s.ok()) return Report("ecompass", s);
  Info("wrote " + FLAGS_output + " (" + std::to_string(n) + " samples" +
       (invalid > 0 ? ", " + std::to_string(invalid) + " without a heading" : "") + ")");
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
    "cmd_ecompass.cc", {"input", "output", "trim"}, &RunEcompass);

}  // namespace trimlab::tools
