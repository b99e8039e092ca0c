#include "command.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <sstream>

#include <gflags/gflags.h>

#include "common_flags.h"
#include "trimlab/datasets/atomic_file.h"

namespace trimlab::tools {
namespace {

std::string ToFlagName(std::string s) {
  for (auto& c : s) {
    if (c == '-') c = '_';
  }
  return s;
}
std::string ToCliName(std::string s) {
  for (auto& c : s) {
    if (c == '_') c = '-';
  }
  return s;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool Accepts(const Command& command, const gflags::CommandLineFlagInfo& info) {
  if (info.name == "quiet" || info.name == "verbose") return true;
  if (!command.source_file.empty() && EndsWith(info.filename, command.source_file)) return true;
  for (const auto& c : command.common_flags) {
    if (c == info.name) return true;
  }
  return false;
}

// The shortest text that reads back as the same double ("0.1", not "0.10000000000000001").
std::string ShortestDouble(const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0') return text;
  char buf[40];
  for (int digits = 1; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

// The flag `body` ("--body" as typed) names, resolved for `command`: "no" prefixes negate
// booleans.
Status ResolveFlag(const Command& command, const std::string& body, bool has_value,
                   std::string* name, gflags::CommandLineFlagInfo* info, bool* negated) {
  *name = ToFlagName(body);
  *negated = false;
  if (gflags::GetCommandLineFlagInfo(name->c_str(), info) && Accepts(command, *info)) {
    return Status::Ok();
  }
  if (name->rfind("no", 0) == 0 && gflags::GetCommandLineFlagInfo(name->substr(2).c_str(), info) &&
      Accepts(command, *info) && info->type == "bool" && !has_value) {
    *negated = true;
    *name = name->substr(2);
    return Status::Ok();
  }
  return Status::InvalidInput("unknown option '--" + body + "' for 'trimlab " + command.name +
                              "' (see 'trimlab " + command.name + " --help')");
}

}  // namespace

std::vector<FlagHelp>& FlagHelpRegistry() {
  static std::vector<FlagHelp> registry;
  return registry;
}

Status ResolveRenamedFlag(const std::string& name, const std::string& old_name) {
  gflags::CommandLineFlagInfo old_info, new_info;
  if (!gflags::GetCommandLineFlagInfo(old_name.c_str(), &old_info) ||
      !gflags::GetCommandLineFlagInfo(name.c_str(), &new_info) || old_info.is_default) {
    return Status::Ok();
  }
  if (!new_info.is_default) {
    return Status::InvalidInput("--" + ToCliName(old_name) + " is the deprecated name of --" +
                                ToCliName(name) + ": give only --" + ToCliName(name));
  }
  Info("note: --" + ToCliName(old_name) + " is deprecated and goes in the next release: use --" +
       ToCliName(name));
  gflags::SetCommandLineOption(name.c_str(), old_info.current_value.c_str());
  return Status::Ok();
}

std::vector<Command>& Registry() {
  static std::vector<Command> registry;
  return registry;
}

const Command* FindCommand(const std::string& name) {
  for (const auto& c : Registry()) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

Status ParseFlags(const Command& command, int argc, char** argv, std::vector<std::string>* positional,
                  bool* help) {
  *help = false;
  std::set<std::string> seen;
  for (int i = 0; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h" || arg == "--helpfull") {
      *help = true;
      continue;
    }
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      positional->push_back(arg);
      continue;
    }
    std::string body = arg.substr(2), value, name;
    bool has_value = false, negated = false;
    const auto eq = body.find('=');
    if (eq != std::string::npos) {
      value = body.substr(eq + 1);
      body = body.substr(0, eq);
      has_value = true;
    }
    gflags::CommandLineFlagInfo info;
    TRIMLAB_RETURN_IF_ERROR(ResolveFlag(command, body, has_value, &name, &info, &negated));
    if (!seen.insert(name).second) {
      return Status::InvalidInput("option '--" + ToCliName(name) +
                                  "' given more than once (give each option once)");
    }
    if (info.type == "bool") {
      if (!has_value) value = negated ? "false" : "true";
    } else if (!has_value) {
      if (i + 1 >= argc) {
        return Status::InvalidInput("option '--" + body + "' needs a value (" + info.type + ")");
      }
      value = argv[++i];
    }
    if (gflags::SetCommandLineOption(name.c_str(), value.c_str()).empty()) {
      return Status::InvalidInput("option '--" + body + "': '" + value + "' is not a valid " +
                                  info.type);
    }
  }
  return Status::Ok();
}

Status CheckRunPaths(const Command& command, const std::vector<std::string>& positional) {
  BeginRun();
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  for (const auto& p : positional) TRIMLAB_RETURN_IF_ERROR(RegisterInput(p, "the input"));
  for (const auto& f : flags) {
    if (!Accepts(command, f) || !IsInputPathFlag(f.name) || f.current_value.empty()) continue;
    TRIMLAB_RETURN_IF_ERROR(RegisterInput(f.current_value, "--" + ToCliName(f.name)));
  }
  for (const auto& f : flags) {
    if (!Accepts(command, f) || !IsOutputPathFlag(f.name) || f.current_value.empty()) continue;
    const std::string flag = "--" + ToCliName(f.name);
    if (f.current_value == "-" && !(f.name == "output" && WritesOutputToStdout(command.name))) {
      return Status::InvalidInput(flag + " -: 'trimlab " + command.name + "' cannot write " + flag +
                                  " to standard output (name a file)");
    }
    TRIMLAB_RETURN_IF_ERROR(ClaimOutput(f.current_value, flag));
  }
  return Status::Ok();
}

std::string CommandHelp(const Command& command) {
  std::ostringstream out;
  out << "trimlab " << command.name << ": " << command.summary << "\n\n" << command.usage << "\n";
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  out << "\nOptions:\n";
  for (const auto& f : flags) {
    if (!Accepts(command, f)) continue;
    // The command's own text: its TRIMLAB_COMMAND_FLAG_HELP entry, else the shared table's.
    std::string description = FlagHelpText(command.name, f.name, f.description);
    std::string default_value = f.default_value;
    for (const FlagHelp& h : FlagHelpRegistry()) {
      if (h.command != command.name || h.flag != f.name) continue;
      description = h.description;
      if (!h.default_value.empty()) default_value = h.default_value;
    }
    out << "  --" << ToCliName(f.name);
    if (f.type != "bool") out << " <" << f.type << ">";
    out << "\n      " << description;
    if (!default_value.empty()) {
      out << " (default: " << (f.type == "double" ? ShortestDouble(default_value) : default_value)
          << ")";
    }
    out << "\n";
  }
  return out.str();
}

int Report(const std::string& command, const Status& status) {
  if (status.ok()) return kExitOk;
  const char* kind = status.code() == StatusCode::kQualityFailed ? "quality check failed" : "error";
  std::fprintf(stderr, "trimlab %s: %s: %s\n", command.c_str(), kind, status.message().c_str());
  return status.exit_code();
}

void ShowProgress(const std::string& what, double share) {
  if (FLAGS_quiet) return;
  static auto last = std::chrono::steady_clock::time_point();
  const auto now = std::chrono::steady_clock::now();
  const bool done = share >= 1.0;
  if (!done && now - last < std::chrono::milliseconds(500)) return;
  last = now;
  const bool tty = isatty(2);
  std::fprintf(stderr, "%s%s: %3.0f%%%s", tty ? "\r" : "", what.c_str(), 100.0 * share,
               tty && !done ? "" : "\n");
  std::fflush(stderr);
}

void Info(const std::string& line) {
  if (FLAGS_quiet) return;
  std::fprintf(stderr, "%s\n", line.c_str());
}

}  // namespace trimlab::tools
