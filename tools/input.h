// Loading captures for the commands: CSV or HDF5 by file extension, with progress.
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"

namespace trimlab::tools {

// Reads --input (CSV, or HDF5 when the name ends in .h5/.hdf5), requiring `columns` for `job`.
Status LoadCapture(const std::string& path, const std::vector<std::string>& columns,
                   const std::string& job, Capture* capture);

// kInvalidInput when a required flag is empty.
Status RequireFlag(const std::string& value, const std::string& flag);

// The capture path of a command that reads one: --input, else its one positional argument; any
// further argument is kInvalidInput ("unexpected argument 'X' (options start with --)").
Status InputFromArgs(const std::string& input_flag, const std::vector<std::string>& positional,
                     std::string* input);

// kInvalidInput for a command that takes no positional arguments when it got one.
Status NoPositionalArgs(const std::vector<std::string>& positional);

}  // namespace trimlab::tools
