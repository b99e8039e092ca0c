// Atomic output: every file trimlab writes goes through here. The content lands in a temporary
// file beside the target, is flushed, and is renamed over the target only when complete (then the
// directory is flushed too), so a failure never leaves a partial file and never clobbers an
// existing one. The inputs and outputs of a run are registered here, so that no output replaces
// an input of the same run or another of its outputs.
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/status.h"

namespace trimlab {

// Writes `content` to `path` atomically. Errors (directory missing, not writable, disk full, the
// target is a device, FIFO, symbolic link or other non-regular file, an input of this run) come
// back as kInvalidInput naming the path; the target is untouched then. SIGINT and SIGTERM during
// the write remove the temporary file before the process ends.
Status WriteFileAtomically(const std::string& path, const std::string& content);

// One output of a job that writes several files.
struct OutputFile {
  std::string path;
  std::string content;
};
// Writes several files as one step: every temporary file is written and flushed first, and only
// when all succeeded are they renamed into place, so a failure leaves every target untouched.
// Two entries naming one file are refused.
Status WriteFilesAtomically(const std::vector<OutputFile>& files);

// Checks up front that `path` could be written (its directory exists and is writable, and the
// path is not a directory), so a job can refuse before doing expensive work. Also refused: a
// symbolic link at `path` (a write never goes through one: its target could be any file), an
// existing target that nobody may write (no write permission bit: a file protected with chmod
// a-w stays protected even for root), a directory without write bits, and any input this
// process has registered (RegisterInput, RegisterInputCapture: an output path mistyped as an
// input must not destroy it).
Status CheckWritable(const std::string& path);

// Marks `path` (the file it names, links followed) as a capture read by this process, which no
// output may replace. The capture readers call it.
void RegisterInputCapture(const std::string& path);

// The run's bookkeeping (the CLI turns it on once per process with BeginRun; library users and
// tests that do not call it keep only the capture registration above):
//  - every file read through ReadFileToString is registered as an input, except a file claimed
//    as an output of the run (a trim file read to merge into is the output, not an input);
//  - RegisterInput marks a file named on the command line as an input (kInvalidInput when it is
//    a claimed output);
//  - ClaimOutput marks a path as an output of the run: kInvalidInput naming `what` when it is an
//    input of the run or another claimed output (same device and inode after following links;
//    by normalised path when it does not exist yet), or a symbolic link.
void BeginRun();
Status RegisterInput(const std::string& path, const std::string& what);
Status ClaimOutput(const std::string& path, const std::string& what);

// True when `a` and `b` name one file: the same device and inode when both exist (links
// followed), else the same normalised path (directory resolved, last component as written).
bool SameFile(const std::string& a, const std::string& b);

// Reads a whole regular file of at most `max_bytes`; a missing, unreadable, non-regular (FIFO,
// device) or larger file is kInvalidInput naming it.
Status ReadFileToString(const std::string& path, std::string* content,
                        size_t max_bytes = size_t(256) << 20);

// kInvalidInput naming the path unless it is an existing regular file (following links).
Status CheckRegularInputFile(const std::string& path);

// An exclusive advisory lock (flock) on "<path>.lock", a file beside `path`, held until the
// object is destroyed: read-modify-write cycles on one file (merging sections into a trim file)
// take it across read, merge and rename, so two processes never lose each other's sections. The
// lock file stays in place (removing it would race with a waiting process).
class FileLock {
 public:
  FileLock() = default;
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  // Blocks until the lock is held; kInvalidInput naming the lock file when it cannot be made
  // (directory not writable, a symbolic link or non-regular file in its place).
  Status Acquire(const std::string& path);
  void Release();
  bool held() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

namespace testing {
// Called after each temporary file is written and before anything is renamed (tests raise a
// signal there to check the temporary is removed). nullptr: none.
void SetAfterTemporaryHook(void (*hook)());
// Ends the run BeginRun started: forgets its registered inputs (captures included) and claims.
void ResetRun();
}  // namespace testing

}  // namespace trimlab
