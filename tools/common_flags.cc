#include "common_flags.h"

#include <cstdio>

#include "input.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(input, "", "input capture (CSV, or HDF5 with .h5/.hdf5)");
DEFINE_string(output, "", "output file (written atomically: temporary file, then rename)");
DEFINE_string(report, "", "also write a self-contained HTML report with plots to this path");
DEFINE_string(trim, "", "trim file (JSON): the calibration to apply to the raw samples");
DEFINE_string(device_id, "",
              "the device the trim belongs to (1-64 printable ASCII characters, no quotes or "
              "backslashes); an existing trim file of another device is refused unless --force; "
              "empty: keep the file's, or \"unidentified\"");
DEFINE_string(filter_params, "",
              "FILTER.json with orientation filter parameters (docs/filters.md): the filter to run");
DEFINE_string(serial, "", "the device's serial number (optional; same characters and checks as --device-id)");
DEFINE_bool(force, false,
            "write the result even when it fails the quality checks (exit code stays 1)");
DEFINE_string(loss, "", "none | huber | cauchy: the robust loss of the fit (empty: the command's default)");
DEFINE_double(loss_scale, 0.0,
              "where the robust loss starts, in noise sigmas of the whitened residual (0: the "
              "command's default for the loss)");
DEFINE_bool(quiet, false, "print nothing but errors");
DEFINE_bool(verbose, false, "print solver progress and details");
DEFINE_uint64(seed, 1, "random seed");

namespace trimlab::tools {
namespace {

struct FlagText {
  const char* command;
  const char* flag;
  const char* text;
};

constexpr const char* kTrimForce =
    "write the trim even when it fails the quality checks (exit code stays 1), and re-assign a "
    "trim file of another device to --device-id/--serial";
constexpr const char* kTrimOutput =
    "trim file (JSON) to write the section(s) into: merged into an existing one (written "
    "atomically, under a lock file beside it)";
constexpr const char* kCsvOutput =
    "output CSV (written atomically: temporary file, then rename; '-': standard output)";

// Shared flags whose meaning differs by command.
const FlagText kFlagTexts[] = {
    {"mag", "force", kTrimForce},
    {"imu", "force", kTrimForce},
    {"align", "force", "write ALIGN.json even when it fails the quality checks (exit code stays 1)"},
    {"convert", "force", "with --from: replace a trim file of another (or of a named) device"},
    {"mag", "output", kTrimOutput},
    {"imu", "output", kTrimOutput},
    {"align", "output", "ALIGN.json to write (written atomically: temporary file, then rename)"},
    {"fuse", "output", kCsvOutput},
    {"ecompass", "output", kCsvOutput},
    {"virtual-gyro", "output", kCsvOutput},
    {"simulate", "output",
     "the simulated capture (CSV, written atomically; '-': standard output)"},
    {"export", "output", "the file to write (written atomically: temporary file, then rename)"},
    {"export", "trim", "trim file (JSON) to export"},
    {"export", "filter_params", "FILTER.json with orientation filter parameters to export into the "
                                "trim (docs/filters.md)"},
    {"verify", "trim", "trim file (JSON) whose values the blob must hold"},
    {"verify", "filter_params", "FILTER.json whose parameters the blob must hold (with --trim)"},
    {"convert", "trim", "trim file (JSON) to convert (--to)"},
    {"convert", "input", "with --from: the file in that convention"},
    {"convert", "output",
     "with --to: the file to write (default: print); with --from: the trim file to write"},
};

const char* const kInputPathFlags[] = {"input", "trim", "poses", "fixture", "filter_params", "blob"};
const char* const kOutputPathFlags[] = {"output", "report", "truth"};
const char* const kStdoutCommands[] = {"fuse", "ecompass", "virtual-gyro", "simulate"};

template <size_t N>
bool OneOf(const char* const (&names)[N], const std::string& name) {
  for (const char* n : names) {
    if (name == n) return true;
  }
  return false;
}

}  // namespace

Status IdentityFromFlags(calib::TrimIdentity* identity) {
  calib::TrimIdentity id{FLAGS_device_id, FLAGS_serial};
  TRIMLAB_RETURN_IF_ERROR(calib::CheckTrimIdentity(id, "--device-id", "--serial"));
  *identity = id;
  return Status::Ok();
}

Status TrimOutputFromFlags(calib::TrimSectionInfo* info) {
  TRIMLAB_RETURN_IF_ERROR(IdentityFromFlags(&info->identity));
  info->replace_identity = FLAGS_force;
  TRIMLAB_RETURN_IF_ERROR(RequireFlag(FLAGS_output, "output"));
  TRIMLAB_RETURN_IF_ERROR(CheckWritable(FLAGS_output));
  if (!FLAGS_report.empty()) TRIMLAB_RETURN_IF_ERROR(CheckWritable(FLAGS_report));
  return Status::Ok();
}

std::string LossNameFromFlags(const char* command_default) {
  return FLAGS_loss.empty() ? std::string(command_default) : FLAGS_loss;
}

Status LossFromFlags(const char* command_default, calib::RobustLoss* loss) {
  TRIMLAB_RETURN_IF_ERROR(calib::ParseRobustLoss(LossNameFromFlags(command_default), &loss->kind)
                              .WithPrefix("--loss"));
  TRIMLAB_RETURN_IF_ERROR(calib::CheckLossScale(FLAGS_loss_scale));
  loss->scale = FLAGS_loss_scale;
  return Status::Ok();
}

bool IsInputPathFlag(const std::string& flag) { return OneOf(kInputPathFlags, flag); }
bool IsOutputPathFlag(const std::string& flag) { return OneOf(kOutputPathFlags, flag); }
bool WritesOutputToStdout(const std::string& command) { return OneOf(kStdoutCommands, command); }

std::string FlagHelpText(const std::string& command, const std::string& flag,
                         const std::string& shared) {
  for (const auto& t : kFlagTexts) {
    if (command == t.command && flag == t.flag) return t.text;
  }
  return shared;
}

Status CheckOutput(const std::string& path) {
  if (path == "-") return Status::Ok();
  return CheckWritable(path);
}

Status WriteOutput(const std::string& path, const std::string& text) {
  if (path != "-") return WriteFileAtomically(path, text);
  if (std::fwrite(text.data(), 1, text.size(), stdout) != text.size() || std::fflush(stdout) != 0) {
    return Status::InvalidInput("standard output: write failed");
  }
  return Status::Ok();
}

std::string OutputName(const std::string& path) {
  return path == "-" ? std::string("standard output") : path;
}

}  // namespace trimlab::tools
