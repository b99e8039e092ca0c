// Atomic output: every file trimlab writes goes through here. The content lands in a temporary
// file beside the target, is flushed, and is renamed over the target only when complete, so a
// failure never leaves a partial file and never clobbers an existing one.
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/status.h"

namespace trimlab {

// Writes `content` to `path` atomically. Errors (directory missing, not writable, disk full, the
// target is a device, FIFO or other non-regular file) come back as kInvalidInput naming the path;
// the target is untouched then. A symbolic link is followed: its target file is replaced.
Status WriteFileAtomically(const std::string& path, const std::string& content);

// One output of a job that writes several files.
struct OutputFile {
  std::string path;
  std::string content;
};
// Writes several files as one step: every temporary file is written and flushed first, and only
// when all succeeded are they renamed into place, so a failure leaves every target untouched.
Status WriteFilesAtomically(const std::vector<OutputFile>& files);

// Checks up front that `path` could be written (its directory exists and is writable, and the
// path is not a directory), so a job can refuse before doing expensive work. Also refused: an
// existing target that nobody may write (no write permission bit: a file protected with
// chmod a-w stays protected even for root), a directory without write bits, and any capture this
// process has read (RegisterInputCapture: recordings are irreplaceable, and an output path
// mistyped as the input must not destroy it).
Status CheckWritable(const std::string& path);

// Marks `path` (the file it names, links followed) as a capture read by this process, which no
// output may replace. The capture readers call it.
void RegisterInputCapture(const std::string& path);

// Reads a whole regular file of at most `max_bytes`; a missing, unreadable, non-regular (FIFO,
// device) or larger file is kInvalidInput naming it.
Status ReadFileToString(const std::string& path, std::string* content,
                        size_t max_bytes = size_t(256) << 20);

// kInvalidInput naming the path unless it is an existing regular file (following links).
Status CheckRegularInputFile(const std::string& path);

}  // namespace trimlab
