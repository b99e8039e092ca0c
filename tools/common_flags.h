// Flags shared by several commands (gflags names are global, so each is defined once here), the
// roles of the flags that name files, and the per-command meaning of shared flags.
#pragma once

#include <string>

#include <gflags/gflags.h>

#include "trimlab/calib/robust_loss.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/status.h"

DECLARE_string(input);
DECLARE_string(output);
DECLARE_string(report);
DECLARE_string(trim);
DECLARE_string(device_id);
DECLARE_string(serial);
DECLARE_string(filter_params);
DECLARE_bool(force);
DECLARE_string(loss);
DECLARE_double(loss_scale);
DECLARE_bool(quiet);
DECLARE_bool(verbose);
DECLARE_uint64(seed);

namespace trimlab::tools {

// The device identity of --device-id and --serial (empty fields: not given), checked against the
// trim format's character rules (kInvalidInput naming the flag).
Status IdentityFromFlags(calib::TrimIdentity* identity);

// What a command that writes a trim section checks before its work: the identity flags (and
// --force, which lets them re-assign the file), --output given and writable, --report writable.
Status TrimOutputFromFlags(calib::TrimSectionInfo* info);

// --loss (empty: `command_default`) and --loss-scale, checked, for a command with a robust fit.
Status LossFromFlags(const char* command_default, calib::RobustLoss* loss);
// The --loss the command runs with (for provenance).
std::string LossNameFromFlags(const char* command_default);

// Flags (gflags names) whose value names a file the command reads, or one it writes.
bool IsInputPathFlag(const std::string& flag);
bool IsOutputPathFlag(const std::string& flag);

// True when `command`'s --output is text that "-" sends to standard output.
bool WritesOutputToStdout(const std::string& command);

// The help text of `flag` for `command`: its own text where a shared flag means something else
// there, else `shared` (the flag's gflags description).
std::string FlagHelpText(const std::string& command, const std::string& flag,
                         const std::string& shared);

// CheckWritable, except that "-" (standard output) is fine.
Status CheckOutput(const std::string& path);
// Writes `text` to `path` atomically, or to standard output when `path` is "-".
Status WriteOutput(const std::string& path, const std::string& text);
// How Info lines name an output: the path, or "standard output".
std::string OutputName(const std::string& path);

}  // namespace trimlab::tools
