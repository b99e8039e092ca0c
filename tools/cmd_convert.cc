// trimlab convert: a trim in other tools' conventions (NXP, ArduPilot, PX4, x-io Fusion, MATLAB),
// and back from them where the convention carries enough information.
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/trim_convert.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(to, "", "write the trim in this convention: nxp | ardupilot | px4 | fusion | matlab");
DEFINE_string(from, "", "read --input in this convention into a trim file: nxp | ardupilot | px4 | "
                        "fusion | matlab");
DEFINE_string(sensors, "", "with --to: comma-separated sensors to convert (magnetometer, "
                           "accelerometer, gyroscope; default: all the convention holds)");
DEFINE_bool(lossy, false, "with --to: drop what the convention cannot hold (rotation, "
                          "misalignment, gyro scale, temperature terms) instead of refusing");
DEFINE_double(at_temp, 25.0, "with --to: evaluate temperature-dependent offsets at this "
                             "temperature (degC)");

namespace trimlab::tools {
namespace {

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s + ",") {
    if (c == ',') {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else if (c != ' ') {
      cur += c;
    }
  }
  return out;
}

Status ConventionFlag(const std::string& value, const char* flag, calib::Convention* c) {
  if (!calib::ParseConvention(value, c)) {
    return Status::InvalidInput(std::string("--") + flag + " must be one of " +
                                calib::kConventionNames + " (not '" + value + "')");
  }
  return Status::Ok();
}

int RunTo() {
  calib::Convention c;
  Status s = ConventionFlag(FLAGS_to, "to", &c);
  if (s.ok()) s = RequireFlag(FLAGS_trim, "trim");
  if (s.ok() && (!FLAGS_device_id.empty() || !FLAGS_serial.empty() || !FLAGS_input.empty())) {
    s = Status::InvalidInput("--device-id, --serial and --input belong to --from");
  }
  if (s.ok() && !FLAGS_output.empty()) s = CheckWritable(FLAGS_output);
  if (!s.ok()) return Report("convert", s);
  nlohmann::json trim;
  s = calib::LoadTrimFile(FLAGS_trim, &trim);
  calib::ConvertToOptions options;
  options.sensors = SplitList(FLAGS_sensors);
  options.lossy = FLAGS_lossy;
  if (!gflags::GetCommandLineFlagInfoOrDie("at_temp").is_default) options.at_temp_c = FLAGS_at_temp;
  std::string text;
  std::vector<std::string> notes;
  if (s.ok()) s = calib::ConvertTrimTo(trim, FLAGS_trim, c, options, &text, &notes);
  if (s.ok() && !FLAGS_output.empty()) s = WriteFileAtomically(FLAGS_output, text);
  if (!s.ok()) return Report("convert", s);
  for (const auto& n : notes) Info("note: " + n);
  if (FLAGS_output.empty()) {
    std::fwrite(text.data(), 1, text.size(), stdout);
  } else {
    Info("wrote " + FLAGS_output + " (" + calib::ConventionName(c) + ")");
  }
  return kExitOk;
}

int RunFrom() {
  calib::Convention c;
  Status s = ConventionFlag(FLAGS_from, "from", &c);
  if (s.ok()) s = RequireFlag(FLAGS_input, "input");
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok() && (!FLAGS_trim.empty() || !FLAGS_sensors.empty() || FLAGS_lossy)) {
    s = Status::InvalidInput("--trim, --sensors and --lossy belong to --to");
  }
  calib::ConvertFromOptions options;
  std::vector<std::string> notes;
  if (s.ok()) s = IdentityFromFlags(&options.identity);
  if (s.ok()) s = CheckWritable(FLAGS_output);
  // The output replaces a whole file: another device's trim only with --force.
  if (s.ok()) s = calib::CheckTrimReplaceIdentity(FLAGS_output, options.identity, FLAGS_force, &notes);
  std::string text;
  if (s.ok()) s = ReadFileToString(FLAGS_input, &text);
  if (!s.ok()) return Report("convert", s);
  options.input_name = FLAGS_input;
  nlohmann::json trim;
  s = calib::ConvertTrimFrom(c, text, options, &trim, &notes);
  if (s.ok()) s = calib::WriteTrimFile(FLAGS_output, trim);
  if (!s.ok()) return Report("convert", s);
  for (const auto& n : notes) Info("note: " + n);
  if (FLAGS_device_id.empty()) {
    Info(std::string("note: no --device-id given: the trim's device_id is \"") +
         calib::kUnidentifiedDevice + "\"");
  }
  Info("wrote " + FLAGS_output);
  return kExitOk;
}

int RunConvert(const std::vector<std::string>& positional) {
  if (const Status a = NoPositionalArgs(positional); !a.ok()) return Report("convert", a);
  if (FLAGS_to.empty() == FLAGS_from.empty()) {
    return Report("convert", Status::InvalidInput("give exactly one of --to and --from"));
  }
  return FLAGS_to.empty() ? RunFrom() : RunTo();
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    convert, "convert", "a trim in NXP, ArduPilot, PX4, x-io Fusion or MATLAB conventions, and back",
    "Usage: trimlab convert --trim TRIM.json --to nxp|ardupilot|px4|fusion|matlab [--output F]\n"
    "       trimlab convert --from NAME --input F --output TRIM.json [--device-id ID] [--serial S]\n"
    "                       [--force]\n"
    "--to writes the same calibration in the tool's own format (printed, or written to --output):\n"
    "  nxp        fV, finvW, fB assignments (magnetometer)\n"
    "  ardupilot  COMPASS_OFS/DIA/ODI, INS_ACCOFFS/ACCSCAL, INS_GYROFFS (.param NAME,VALUE)\n"
    "  px4        CAL_MAG0_*, CAL_ACC0_*, CAL_GYRO0_* (QGroundControl parameter file)\n"
    "  fusion     softIronMatrix/hardIronOffset, *Misalignment/*Sensitivity/*Offset (C)\n"
    "  matlab     magcal's A, b and expmfs, row-vector convention C = (D - b) * A\n"
    "What a convention cannot hold is refused with the reason (or dropped with --lossy, and\n"
    "the loss reported). --from reads those formats back (ArduPilot also as NAME VALUE, PX4\n"
    "also as param set lines) into a validated trim file, which replaces --output: a trim file\n"
    "of another device (or, without --device-id, of any named device) is refused unless --force.\n"
    "docs/conventions.md has the sources.",
    "cmd_convert.cc",
    (std::vector<std::string>{"trim", "input", "output", "device_id", "serial", "force"}),
    &RunConvert);

}  // namespace trimlab::tools
