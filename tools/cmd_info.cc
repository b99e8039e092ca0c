// trimlab info: reads a capture strictly and prints its summary.
#include <cstdio>

#include "command.h"
#include "common_flags.h"
#include "input.h"

namespace trimlab::tools {
namespace {

int RunInfo(const std::vector<std::string>& positional) {
  Capture capture;
  std::string path;
  Status s = InputFromArgs(FLAGS_input, positional, &path);
  if (s.ok()) s = LoadCapture(path, {}, "trimlab info", &capture);
  if (!s.ok()) return Report("info", s);
  std::printf("%s\n", capture.Summary().c_str());
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(info, "info", "check a capture file and print what it holds",
                         "Usage: trimlab info --input CAP.csv\n"
                         "Reads the capture with the same strict checks every job uses and prints\n"
                         "its samples, duration, sample rate, columns with units and unknown columns.",
                         "cmd_info.cc", {"input"}, &RunInfo);

}  // namespace trimlab::tools
