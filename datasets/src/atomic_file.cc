#include "trimlab/datasets/atomic_file.h"

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <tuple>

namespace trimlab {
namespace {

std::string DirectoryOf(const std::string& path) {
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

std::string BaseOf(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::string ErrnoText() { return std::strerror(errno); }

// The path with its directory resolved (links, "..", "."), the last component as written.
std::string NormalisedPath(const std::string& path) {
  const std::string dir = DirectoryOf(path);
  char* real = realpath(dir.c_str(), nullptr);
  if (real == nullptr) return path;
  std::string out(real);
  free(real);
  return (out == "/" ? "" : out) + "/" + BaseOf(path);
}

bool IsSymlink(const std::string& path) {
  struct stat st;
  return lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode);
}

// A registered input, as device, inode and inode change time (an inode freed by a deleted file
// and reused for a new one does not match), with what it was ("--trim", "an input capture").
using FileKey = std::tuple<dev_t, ino_t, long long, long long>;
FileKey KeyOf(const struct stat& st) {
  return FileKey(st.st_dev, st.st_ino, static_cast<long long>(st.st_ctim.tv_sec),
                 static_cast<long long>(st.st_ctim.tv_nsec));
}
struct Registered {
  FileKey key;
  std::string what;
};
struct Claim {
  std::string path;
  std::string what;
};
struct RunState {
  std::mutex mutex;
  bool run = false;
  std::vector<Registered> inputs;
  std::vector<Claim> outputs;
};
RunState& State() {
  static RunState state;
  return state;
}

// The input `st` is, or nullptr (caller holds the mutex).
const Registered* FindInput(const struct stat& st) {
  for (const auto& r : State().inputs) {
    if (r.key == KeyOf(st)) return &r;
  }
  return nullptr;
}

const Claim* FindClaim(const std::string& path) {
  for (const auto& c : State().outputs) {
    if (SameFile(c.path, path)) return &c;
  }
  return nullptr;
}

void AddInput(const struct stat& st, const std::string& what) {
  if (FindInput(st) == nullptr) State().inputs.push_back({KeyOf(st), what});
}

}  // namespace

bool SameFile(const std::string& a, const std::string& b) {
  struct stat sa, sb;
  const bool ea = stat(a.c_str(), &sa) == 0, eb = stat(b.c_str(), &sb) == 0;
  if (ea && eb) return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
  if (ea != eb) return false;
  return NormalisedPath(a) == NormalisedPath(b);
}

void RegisterInputCapture(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return;
  std::lock_guard<std::mutex> lock(State().mutex);
  AddInput(st, "an input capture");
}

void BeginRun() {
  std::lock_guard<std::mutex> lock(State().mutex);
  State().run = true;
}

Status RegisterInput(const std::string& path, const std::string& what) {
  struct stat st;
  if (path.empty() || path == "-" || stat(path.c_str(), &st) != 0) return Status::Ok();
  std::lock_guard<std::mutex> lock(State().mutex);
  if (const Claim* c = FindClaim(path)) {
    return Status::InvalidInput(path + ": is both " + what + " and " + c->what +
                                " of this run; refusing to overwrite an input");
  }
  AddInput(st, what);
  return Status::Ok();
}

Status ClaimOutput(const std::string& path, const std::string& what) {
  if (path.empty() || path == "-") return Status::Ok();
  if (IsSymlink(path)) {
    return Status::InvalidInput(path + " (" + what +
                                "): is a symbolic link; refusing to write through it");
  }
  std::lock_guard<std::mutex> lock(State().mutex);
  struct stat st;
  if (stat(path.c_str(), &st) == 0) {
    for (const auto& r : State().inputs) {
      if (std::get<0>(r.key) == st.st_dev && std::get<1>(r.key) == st.st_ino) {
        return Status::InvalidInput(path + ": is both " + r.what + " and " + what +
                                    " of this run; refusing to overwrite an input");
      }
    }
  }
  if (const Claim* c = FindClaim(path)) {
    return Status::InvalidInput(path + ": is both " + c->what + " and " + what +
                                " of this run; each output needs its own file");
  }
  State().outputs.push_back({path, what});
  return Status::Ok();
}

namespace {

// The existing file at `path` may be replaced: a regular file, no input of this run, with a
// write permission bit.
Status CheckReplaceable(const std::string& path, const struct stat& st) {
  if (S_ISDIR(st.st_mode)) {
    return Status::InvalidInput(path + ": is a directory, cannot write a file there");
  }
  if (!S_ISREG(st.st_mode)) {
    return Status::InvalidInput(path +
                                ": is a device, FIFO or socket, not a regular file; refusing to "
                                "replace it");
  }
  {
    std::lock_guard<std::mutex> lock(State().mutex);
    if (const Registered* r = FindInput(st)) {
      return Status::InvalidInput(path + ": is " + r->what +
                                  " of this run; refusing to overwrite it");
    }
  }
  if ((st.st_mode & (S_IWUSR | S_IWGRP | S_IWOTH)) == 0) {
    return Status::InvalidInput(path + ": is read-only; refusing to replace it");
  }
  return Status::Ok();
}

}  // namespace

Status CheckWritable(const std::string& path) {
  if (path.empty()) return Status::InvalidInput("output path is empty");
  if (IsSymlink(path)) {
    return Status::InvalidInput(path + ": is a symbolic link; refusing to write through it "
                                       "(name the file itself)");
  }
  struct stat st;
  if (stat(path.c_str(), &st) == 0) TRIMLAB_RETURN_IF_ERROR(CheckReplaceable(path, st));
  const std::string dir = DirectoryOf(path);
  if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    return Status::InvalidInput(path + ": directory '" + dir + "' does not exist");
  }
  if (access(dir.c_str(), W_OK) != 0 || (st.st_mode & (S_IWUSR | S_IWGRP | S_IWOTH)) == 0) {
    return Status::InvalidInput(path + ": directory '" + dir + "' is not writable");
  }
  return Status::Ok();
}

// ---- Temporary files that SIGINT and SIGTERM remove -------------------------------------------
namespace {

constexpr int kTempSlots = 64;
constexpr size_t kTempNameMax = 4096;
char g_temp_names[kTempSlots][kTempNameMax];
volatile sig_atomic_t g_temp_used[kTempSlots];
void (*g_after_temporary_hook)() = nullptr;

// Async-signal-safe: unlink, signal and raise only.
void RemoveTemporariesAndReraise(int sig) {
  for (int i = 0; i < kTempSlots; ++i) {
    if (g_temp_used[i]) unlink(g_temp_names[i]);
  }
  signal(sig, SIG_DFL);
  raise(sig);
}

void InstallSignalHandlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
      struct sigaction old;
      if (sigaction(sig, nullptr, &old) != 0 || old.sa_handler != SIG_DFL) continue;
      struct sigaction sa;
      std::memset(&sa, 0, sizeof sa);
      sa.sa_handler = RemoveTemporariesAndReraise;
      sigemptyset(&sa.sa_mask);
      sigaction(sig, &sa, nullptr);
    }
  });
}

std::mutex& SlotMutex() {
  static std::mutex m;
  return m;
}

// Blocks the signals the handler catches while a temporary's name is created and recorded.
class SignalBlock {
 public:
  SignalBlock() {
    sigset_t set;
    sigemptyset(&set);
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&set, sig);
    pthread_sigmask(SIG_BLOCK, &set, &old_);
  }
  ~SignalBlock() { pthread_sigmask(SIG_SETMASK, &old_, nullptr); }

 private:
  sigset_t old_;
};

// Creates the temporary file for `path` and records it for the signal handler; -1 on failure.
int CreateTemporary(const std::string& path, std::string* name, int* slot) {
  InstallSignalHandlers();
  std::string tmpl = path + ".tmp.XXXXXX";
  std::lock_guard<std::mutex> lock(SlotMutex());
  SignalBlock block;
  *slot = -1;
  for (int i = 0; i < kTempSlots && tmpl.size() < kTempNameMax; ++i) {
    if (!g_temp_used[i]) {
      *slot = i;
      break;
    }
  }
  const int fd = mkstemp(tmpl.data());
  if (fd >= 0 && *slot >= 0) {
    std::memcpy(g_temp_names[*slot], tmpl.c_str(), tmpl.size() + 1);
    g_temp_used[*slot] = 1;
  }
  *name = tmpl;
  return fd;
}

void ForgetTemporary(int slot) {
  if (slot < 0) return;
  std::lock_guard<std::mutex> lock(SlotMutex());
  g_temp_used[slot] = 0;
}

struct Temporary {
  std::string name;
  int slot = -1;
};

void Discard(const std::vector<Temporary>& temps, size_t from = 0) {
  for (size_t i = from; i < temps.size(); ++i) {
    unlink(temps[i].name.c_str());
    ForgetTemporary(temps[i].slot);
  }
}

Status WriteAll(int fd, const std::string& content) {
  const char* data = content.data();
  size_t left = content.size();
  while (left > 0) {
    const ssize_t n = write(fd, data, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Status::InvalidInput("write failed: " + ErrnoText());
    }
    data += n;
    left -= static_cast<size_t>(n);
  }
  return Status::Ok();
}

// Writes `content` to a new temporary file beside `path`.
Status WriteTemporary(const std::string& path, const std::string& content, Temporary* tmp) {
  TRIMLAB_RETURN_IF_ERROR(CheckWritable(path));
  const int fd = CreateTemporary(path, &tmp->name, &tmp->slot);
  if (fd < 0) return Status::InvalidInput(path + ": cannot create temporary file: " + ErrnoText());
  Status s = WriteAll(fd, content);
  // Files get the usual 0666-under-umask permissions instead of mkstemp's 0600.
  const mode_t mask = umask(0);
  umask(mask);
  fchmod(fd, 0666 & ~mask);
  if (s.ok() && fsync(fd) != 0) s = Status::InvalidInput("write failed: " + ErrnoText());
  if (close(fd) != 0 && s.ok()) s = Status::InvalidInput("write failed: " + ErrnoText());
  if (!s.ok()) {
    Discard({*tmp});
    return s.WithPrefix(path);
  }
  return Status::Ok();
}

// Flushes the directory entry of a renamed file (a finished write survives a power cut).
void SyncDirectory(const std::string& dir) {
  const int fd = open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  fsync(fd);
  close(fd);
}

Status RefuseDuplicates(const std::vector<OutputFile>& files) {
  for (size_t i = 0; i < files.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (SameFile(files[i].path, files[j].path)) {
        return Status::InvalidInput(files[i].path + ": named twice as an output (also as " +
                                    files[j].path + "); each output needs its own file");
      }
    }
  }
  return Status::Ok();
}

}  // namespace

namespace testing {
void SetAfterTemporaryHook(void (*hook)()) { g_after_temporary_hook = hook; }
void ResetRun() {
  std::lock_guard<std::mutex> lock(State().mutex);
  State().run = false;
  State().inputs.clear();
  State().outputs.clear();
}
}  // namespace testing

Status WriteFilesAtomically(const std::vector<OutputFile>& files) {
  TRIMLAB_RETURN_IF_ERROR(RefuseDuplicates(files));
  std::vector<Temporary> temps;
  for (const auto& f : files) {
    Temporary tmp;
    const Status s = WriteTemporary(f.path, f.content, &tmp);
    if (!s.ok()) {
      Discard(temps);
      return s;
    }
    temps.push_back(tmp);
  }
  if (g_after_temporary_hook != nullptr) g_after_temporary_hook();
  std::set<std::string> dirs;
  for (size_t i = 0; i < files.size(); ++i) {
    // rename() replaces whatever is at the path, a link included, never a link's target.
    if (std::rename(temps[i].name.c_str(), files[i].path.c_str()) != 0) {
      const std::string why = ErrnoText();
      Discard(temps, i);
      return Status::InvalidInput(files[i].path + ": cannot rename temporary file into place: " +
                                  why);
    }
    ForgetTemporary(temps[i].slot);
    dirs.insert(DirectoryOf(files[i].path));
  }
  for (const auto& d : dirs) SyncDirectory(d);
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const std::string& content) {
  return WriteFilesAtomically({OutputFile{path, content}});
}

// ---- Inputs -------------------------------------------------------------------------------------

Status CheckRegularInputFile(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return Status::InvalidInput(path + ": no such file");
  if (S_ISDIR(st.st_mode)) return Status::InvalidInput(path + ": is a directory, not a file");
  if (!S_ISREG(st.st_mode)) {
    return Status::InvalidInput(path + ": is a device, FIFO or socket, not a regular file");
  }
  return Status::Ok();
}

namespace {

// A file read during a run is one of its inputs unless it is a claimed output (a merge target).
void RegisterRead(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return;
  std::lock_guard<std::mutex> lock(State().mutex);
  if (!State().run || FindClaim(path) != nullptr) return;
  AddInput(st, "an input");
}

}  // namespace

Status ReadFileToString(const std::string& path, std::string* content, size_t max_bytes) {
  TRIMLAB_RETURN_IF_ERROR(CheckRegularInputFile(path));
  struct stat st;
  stat(path.c_str(), &st);
  if (static_cast<uint64_t>(st.st_size) > max_bytes) {
    return Status::InvalidInput(path + ": " + std::to_string(st.st_size) +
                                " bytes, larger than the " + std::to_string(max_bytes) +
                                " this input may have");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::InvalidInput(path + ": cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status::InvalidInput(path + ": read error");
  *content = ss.str();
  RegisterRead(path);
  return Status::Ok();
}

// ---- FileLock -----------------------------------------------------------------------------------

FileLock::~FileLock() { Release(); }

void FileLock::Release() {
  if (fd_ < 0) return;
  flock(fd_, LOCK_UN);
  close(fd_);
  fd_ = -1;
}

Status FileLock::Acquire(const std::string& path) {
  Release();
  TRIMLAB_RETURN_IF_ERROR(CheckWritable(path));
  const std::string lock_path = path + ".lock";
  const int fd = open(lock_path.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0666);
  if (fd < 0) {
    return Status::InvalidInput(lock_path + ": cannot open the lock file: " + ErrnoText());
  }
  struct stat st;
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    close(fd);
    return Status::InvalidInput(lock_path + ": is not a regular file; cannot lock " + path);
  }
  while (flock(fd, LOCK_EX) != 0) {
    if (errno == EINTR) continue;
    const std::string why = ErrnoText();
    close(fd);
    return Status::InvalidInput(lock_path + ": cannot lock: " + why);
  }
  fd_ = fd;
  return Status::Ok();
}

}  // namespace trimlab
