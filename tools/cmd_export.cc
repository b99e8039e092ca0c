// trimlab export: a trim file for firmware, as a C header, a CRC-checked blob or canonical JSON.
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/trim_export.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(format, "", "c-header | blob | json (canonical: sorted keys, exact numbers)");
DEFINE_string(symbol, trimlab::calib::kDefaultCHeaderSymbol,
              "name of the static const struct the C header defines (a C identifier, not a C or "
              "C++ reserved word)");
// FILTER.json; the flag is defined once, with `trimlab fuse` (tools/cmd_fuse.cc).

namespace trimlab::tools {
namespace {

int RunExport(const std::vector<std::string>& positional) {
  if (const Status a = NoPositionalArgs(positional); !a.ok()) return Report("export", a);
  Status s = RequireFlag(FLAGS_trim, "trim");
  if (s.ok()) s = RequireFlag(FLAGS_format, "format");
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok() && FLAGS_format != "c-header" && FLAGS_format != "blob" && FLAGS_format != "json") {
    s = Status::InvalidInput("--format must be c-header, blob or json (not '" + FLAGS_format + "')");
  }
  if (s.ok() && FLAGS_format == "c-header") s = calib::CheckCHeaderSymbol(FLAGS_symbol);
  if (s.ok()) s = CheckWritable(FLAGS_output);
  if (!s.ok()) return Report("export", s);

  nlohmann::json trim;
  std::vector<std::string> notes;
  s = calib::LoadTrimFile(FLAGS_trim, &trim);
  if (s.ok() && !FLAGS_filter_params.empty()) {
    s = calib::SetTrimFilterParams(FLAGS_filter_params, FLAGS_trim, &trim, &notes);
  }
  if (!s.ok()) return Report("export", s);
  std::string out;
  if (FLAGS_format == "blob") {
    s = calib::TrimToBlob(trim, FLAGS_trim, &out, &notes);
  } else if (FLAGS_format == "c-header") {
    s = calib::TrimToCHeader(trim, FLAGS_trim, FLAGS_symbol, &out, &notes);
  } else {
    s = calib::CanonicalTrimJson(trim, FLAGS_trim, &out);
  }
  if (s.ok()) s = WriteFileAtomically(FLAGS_output, out);
  if (!s.ok()) return Report("export", s);
  for (const auto& n : notes) Info("note: " + n);
  if (FLAGS_format == "blob" && FLAGS_verbose) Info(calib::DescribeBlob(out, /*values=*/true));
  Info("wrote " + FLAGS_output + " (" + FLAGS_format + ", " + std::to_string(out.size()) +
       " bytes)");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    export, "export", "write a trim for firmware: C header, CRC-checked blob or canonical JSON",
    "Usage: trimlab export --trim TRIM.json [--filter-params FILTER.json]\n"
    "                      --format c-header|blob|json --output F\n"
    "Validates the trim file, then writes it as\n"
    "  c-header  a static const struct of floats (C99/C++), each printed with the fewest digits\n"
    "            that convert back to exactly the same float;\n"
    "  blob      the little-endian binary container with a CRC-32 that firmware reads with\n"
    "            estimators/trim_blob.h, or with its own reader (docs/trim-format.md);\n"
    "  json      the canonical JSON (sorted keys, exact numbers) whose CRC-32 is the trim id.\n"
    "The trim's orientation_filter section (orientation-filter parameters, blob section\n"
    "0x0100) travels with the sensor trims. --filter-params FILTER.json sets that section from\n"
    "a FILTER.json (docs/filters.md) for this export; to keep it in the trim file itself, export\n"
    "--format json with --output TRIM.json (written atomically).\n"
    "Values that do not fit a float are refused. Check a blob with 'trimlab verify'.",
    "cmd_export.cc", (std::vector<std::string>{"trim", "output", "filter_params"}), &RunExport);

}  // namespace trimlab::tools
