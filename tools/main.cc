// trimlab: calibration and estimator-tuning workbench for MEMS inertial and magnetic sensors.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "command.h"
#include "common_flags.h"

namespace {

void PrintHelp() {
  std::printf("trimlab %s: calibration and estimator tuning for MEMS sensors\n\n", TRIMLAB_VERSION);
  std::printf("Usage: trimlab <command> [options]     trimlab <command> --help\n\nCommands:\n");
  for (const auto& c : trimlab::tools::Registry()) {
    std::printf("  %-14s %s\n", c.name.c_str(), c.summary.c_str());
  }
  std::printf("\nExit codes: 0 success, 1 quality check failed, 2 bad input or usage.\n"
              "Documentation: docs/cli.md\n");
}

}  // namespace

int main(int argc, char** argv) {
  FLAGS_logtostderr = true;
  FLAGS_minloglevel = 1;
  google::InitGoogleLogging(argv[0]);
  gflags::SetVersionString(TRIMLAB_VERSION);
  if (argc < 2) {
    PrintHelp();
    return trimlab::tools::kExitUsage;
  }
  const std::string name = argv[1];
  if (name == "help" || name == "--help" || name == "-h") {
    if (argc >= 3) {
      if (const auto* c = trimlab::tools::FindCommand(argv[2])) {
        std::printf("%s", trimlab::tools::CommandHelp(*c).c_str());
        return trimlab::tools::kExitOk;
      }
    }
    PrintHelp();
    return trimlab::tools::kExitOk;
  }
  if (name == "--version" || name == "version") {
    std::printf("trimlab %s\n", TRIMLAB_VERSION);
    return trimlab::tools::kExitOk;
  }
  const auto* command = trimlab::tools::FindCommand(name);
  if (command == nullptr) {
    std::fprintf(stderr, "trimlab: unknown command '%s' (see 'trimlab help')\n", name.c_str());
    return trimlab::tools::kExitUsage;
  }
  std::vector<std::string> positional;
  bool help = false;
  const trimlab::Status parsed =
      trimlab::tools::ParseFlags(*command, argc - 2, argv + 2, &positional, &help);
  if (help) {
    std::printf("%s", trimlab::tools::CommandHelp(*command).c_str());
    return trimlab::tools::kExitOk;
  }
  if (!parsed.ok()) return trimlab::tools::Report(name, parsed);
  const trimlab::Status paths = trimlab::tools::CheckRunPaths(*command, positional);
  if (!paths.ok()) return trimlab::tools::Report(name, paths);
  if (FLAGS_verbose) FLAGS_minloglevel = 0;
  try {
    return command->run(positional);
  } catch (const std::exception& e) {
    // Library code reports user errors as Status; reaching here is a bug, but still no crash.
    std::fprintf(stderr, "trimlab %s: error: %s\n", name.c_str(), e.what());
    return trimlab::tools::kExitUsage;
  }
}
