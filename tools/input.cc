#include "input.h"

#include "command.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/hdf5.h"

namespace trimlab::tools {
namespace {
bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
}  // namespace

Status RequireFlag(const std::string& value, const std::string& flag) {
  if (value.empty()) return Status::InvalidInput("missing required option --" + flag);
  return Status::Ok();
}

Status InputFromArgs(const std::string& input_flag, const std::vector<std::string>& positional,
                     std::string* input) {
  *input = !input_flag.empty() ? input_flag : positional.empty() ? "" : positional.front();
  if (positional.size() > (input_flag.empty() ? 1u : 0u)) {
    return Status::InvalidInput("unexpected argument '" + positional.back() +
                                "' (options start with --)");
  }
  return Status::Ok();
}

Status NoPositionalArgs(const std::vector<std::string>& positional) {
  if (positional.empty()) return Status::Ok();
  return Status::InvalidInput("unexpected argument '" + positional.front() +
                              "' (options start with --)");
}

Status LoadCapture(const std::string& path, const std::vector<std::string>& columns,
                   const std::string& job, Capture* capture) {
  TRIMLAB_RETURN_IF_ERROR(RequireFlag(path, "input"));
  if (EndsWith(path, ".h5") || EndsWith(path, ".hdf5")) {
    TRIMLAB_RETURN_IF_ERROR(ReadCaptureHdf5(path, capture));
    return capture->Require(columns, job);
  }
  CsvReadOptions options;
  options.required_columns = columns;
  options.progress = [](double share) { ShowProgress("reading", share); };
  return ReadCaptureCsv(path, options, capture);
}

}  // namespace trimlab::tools
