// Flags shared by several commands (gflags names are global, so each is defined once here).
#pragma once

#include <gflags/gflags.h>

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
DECLARE_string(loss);  // defined by cmd_mag.cc; imu and align accept it too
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

}  // namespace trimlab::tools
