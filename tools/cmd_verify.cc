// trimlab verify: checks a trim blob (magic, version, length, CRC, sections) and, given the trim
// JSON, that the blob holds the same values to float precision.
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/trim_export.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(blob, "", "trim blob to check (from 'trimlab export --format blob' or a device)");
// FILTER.json; the flag is defined once, with `trimlab fuse` (tools/cmd_fuse.cc).

namespace trimlab::tools {
namespace {

int RunVerify(const std::vector<std::string>& positional) {
  if (const Status a = NoPositionalArgs(positional); !a.ok()) return Report("verify", a);
  Status s = RequireFlag(FLAGS_blob, "blob");
  if (s.ok() && !FLAGS_filter_params.empty() && FLAGS_trim.empty()) {
    s = Status::InvalidInput("--filter-params needs --trim (the blob is checked against both)");
  }
  std::string blob;
  if (s.ok()) s = ReadFileToString(FLAGS_blob, &blob);
  TrimBlobContents contents;
  if (s.ok()) s = calib::ReadBlob(blob, FLAGS_blob, &contents);
  if (!s.ok()) return Report("verify", s);
  if (!FLAGS_quiet) std::printf("%s", calib::DescribeBlob(blob, FLAGS_verbose).c_str());
  if (FLAGS_trim.empty()) {
    Info(FLAGS_blob + ": valid");
    return kExitOk;
  }
  nlohmann::json trim;
  s = calib::LoadTrimFile(FLAGS_trim, &trim);
  std::vector<std::string> notes;
  const std::string against =
      FLAGS_filter_params.empty() ? FLAGS_trim : FLAGS_trim + " with " + FLAGS_filter_params;
  if (s.ok() && !FLAGS_filter_params.empty()) {
    s = calib::SetTrimFilterParams(FLAGS_filter_params, FLAGS_trim, &trim, &notes);
  }
  if (s.ok()) s = calib::VerifyBlobAgainstTrim(blob, FLAGS_blob, trim, against, &notes);
  for (const auto& n : notes) Info("note: " + n);
  if (!s.ok()) return Report("verify", s);
  Info(FLAGS_blob + ": valid, and holds the values of " + against + " to float precision");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    verify, "verify", "check a trim blob, and that it holds the values of a trim file",
    "Usage: trimlab verify --blob F [--trim TRIM.json [--filter-params FILTER.json]]\n"
    "Reads the blob as a device does (magic, format version, payload length: truncated or\n"
    "trailing bytes are corrupt, CRC-32, every section) and lists its sections (--verbose: with\n"
    "the filter parameters' values). With --trim, also checks that every trim value and filter\n"
    "parameter in the blob is the JSON value to float precision and that the device identity\n"
    "matches; --filter-params stands for the trim's orientation_filter section, as in export.\n"
    "Exit codes: 0 valid (and matching), 2 corrupt, mismatching or unreadable.",
    "cmd_verify.cc", (std::vector<std::string>{"trim", "filter_params"}), &RunVerify);

}  // namespace trimlab::tools
