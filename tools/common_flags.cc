#include "common_flags.h"

#include "input.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(input, "", "input capture (CSV, or HDF5 with .h5/.hdf5)");
DEFINE_string(output, "", "output file (written atomically: temporary file, then rename)");
DEFINE_string(report, "", "also write a self-contained HTML report with plots to this path");
DEFINE_string(trim, "", "trim file (JSON): the calibration to apply to the raw samples, or to export, verify or convert");
DEFINE_string(device_id, "",
              "the device the trim belongs to (1-64 printable ASCII characters, no quotes or "
              "backslashes); an existing trim file of another device is refused unless --force; "
              "empty: keep the file's, or \"unidentified\"");
DEFINE_string(filter_params, "",
              "FILTER.json with orientation filter parameters (docs/filters.md): the filter to run, "
              "or the parameters to export into or verify against a blob");
DEFINE_string(serial, "", "the device's serial number (optional; same characters and checks as --device-id)");
DEFINE_bool(force, false,
            "write the result even when it fails the quality checks (exit code stays 1); mag, "
            "imu: also re-assign a trim file of another device to --device-id/--serial; "
            "convert --from: replace a trim file of another device");
DEFINE_bool(quiet, false, "print nothing but errors");
DEFINE_bool(verbose, false, "print solver progress and details");
DEFINE_uint64(seed, 1, "random seed");

namespace trimlab::tools {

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

}  // namespace trimlab::tools
