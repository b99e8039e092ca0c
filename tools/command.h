// The CLI's command registry. Each subcommand lives in its own tools/cmd_<name>.cc and registers
// itself with TRIMLAB_REGISTER_COMMAND; main.cc dispatches. Commands are thin: parse flags, load,
// call calib, write outputs atomically, map the Status to the exit code.
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/status.h"

namespace trimlab::tools {

// Exit codes (docs/cli.md).
constexpr int kExitOk = 0;
constexpr int kExitQualityFailed = 1;
constexpr int kExitUsage = 2;

struct Command {
  std::string name;
  std::string summary;  // one line, for `trimlab help`
  std::string usage;    // synopsis and description, for `trimlab <name> --help`
  // Flags this command accepts: its own (defined in its source file, matched by `source_file`)
  // plus these shared ones from common_flags.cc (for example "input", "output", "report").
  std::string source_file;
  std::vector<std::string> common_flags;
  int (*run)(const std::vector<std::string>& positional);
};

std::vector<Command>& Registry();

// A command's own text (and shown default) for a shared flag, used by that command's --help in
// place of the shared one (for example what --force or --loss mean for this command).
struct FlagHelp {
  std::string command, flag;  // flag as gflags names it ("loss_scale")
  std::string description;
  std::string default_value;  // empty: gflags' default
};
std::vector<FlagHelp>& FlagHelpRegistry();
struct FlagHelpRegistrar {
  explicit FlagHelpRegistrar(FlagHelp h) { FlagHelpRegistry().push_back(std::move(h)); }
};
#define TRIMLAB_COMMAND_FLAG_HELP(var, ...) \
  static ::trimlab::tools::FlagHelpRegistrar trimlab_flag_help_##var(::trimlab::tools::FlagHelp{__VA_ARGS__})

// The value of a flag renamed to `name` whose old name `old_name` stays one release as an alias:
// the old flag's value (with a deprecation note on stderr) when only it was given; kInvalidInput
// when both were.
Status ResolveRenamedFlag(const std::string& name, const std::string& old_name);
const Command* FindCommand(const std::string& name);

struct Registrar {
  explicit Registrar(Command c) { Registry().push_back(std::move(c)); }
};

#define TRIMLAB_REGISTER_COMMAND(var, ...) \
  static ::trimlab::tools::Registrar trimlab_registrar_##var(::trimlab::tools::Command{__VA_ARGS__})

// Parses `--flag=value`, `--flag value`, `--flag` / `--noflag` (booleans) for `command`; dashes in
// flag names map to gflags' underscores. Unknown flags, bad values and a flag given twice are
// errors (exit 2).
Status ParseFlags(const Command& command, int argc, char** argv, std::vector<std::string>* positional,
                  bool* help);
// The file bookkeeping of a run (datasets/atomic_file.h), before the command runs: registers
// every input it names (positional arguments, --input, --trim, --poses, ...) and claims every
// output (--output, --report, --truth); an output that is also an input or another output, a
// symbolic link at an output path, or "-" where the output cannot go to standard output is
// kInvalidInput.
Status CheckRunPaths(const Command& command, const std::vector<std::string>& positional);
// The `--help` text of a command: usage, then each flag with its type, default and meaning.
std::string CommandHelp(const Command& command);

// Prints "trimlab <cmd>: error: <message>" (or a quality failure) and returns the exit code.
int Report(const std::string& command, const Status& status);
// Progress to stderr, throttled; silent under --quiet. `share` in [0, 1].
void ShowProgress(const std::string& what, double share);
// Informational line to stderr (suppressed by --quiet).
void Info(const std::string& line);

}  // namespace trimlab::tools
