#include "trimlab/datasets/atomic_file.h"

#include <fcntl.h>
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

std::string ErrnoText() { return std::strerror(errno); }

// The file a write to `path` replaces: the target of a symbolic link, else `path` itself.
std::string ResolveOutput(const std::string& path) {
  struct stat st;
  if (lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) {
    char* real = realpath(path.c_str(), nullptr);
    if (real != nullptr) {
      std::string out(real);
      free(real);
      return out;
    }
  }
  return path;
}

// The captures this process has read, as device, inode and inode change time (an inode freed by
// a deleted file and reused for a new one does not match).
using FileKey = std::tuple<dev_t, ino_t, long long, long long>;
FileKey KeyOf(const struct stat& st) {
  return FileKey(st.st_dev, st.st_ino, static_cast<long long>(st.st_ctim.tv_sec),
                 static_cast<long long>(st.st_ctim.tv_nsec));
}
std::mutex& InputsMutex() {
  static std::mutex m;
  return m;
}
std::set<FileKey>& Inputs() {
  static std::set<FileKey> inputs;
  return inputs;
}

}  // namespace

void RegisterInputCapture(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return;
  std::lock_guard<std::mutex> lock(InputsMutex());
  Inputs().insert(KeyOf(st));
}

Status CheckWritable(const std::string& path_in) {
  if (path_in.empty()) return Status::InvalidInput("output path is empty");
  const std::string path = ResolveOutput(path_in);
  struct stat st;
  if (stat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) {
      return Status::InvalidInput(path_in + ": is a directory, cannot write a file there");
    }
    if (!S_ISREG(st.st_mode)) {
      return Status::InvalidInput(path_in +
                                  ": is a device, FIFO or socket, not a regular file; refusing to "
                                  "replace it");
    }
    {
      std::lock_guard<std::mutex> lock(InputsMutex());
      if (Inputs().count(KeyOf(st)) > 0) {
        return Status::InvalidInput(path_in +
                                    ": is an input capture of this run; refusing to overwrite it");
      }
    }
    if ((st.st_mode & (S_IWUSR | S_IWGRP | S_IWOTH)) == 0) {
      return Status::InvalidInput(path_in + ": is read-only; refusing to replace it");
    }
  }
  const std::string dir = DirectoryOf(path);
  if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    return Status::InvalidInput(path + ": directory '" + dir + "' does not exist");
  }
  if (access(dir.c_str(), W_OK) != 0 || (st.st_mode & (S_IWUSR | S_IWGRP | S_IWOTH)) == 0) {
    return Status::InvalidInput(path + ": directory '" + dir + "' is not writable");
  }
  return Status::Ok();
}

namespace {

// Writes `content` to a new temporary file beside `path` (links resolved) and returns its name.
Status WriteTemporary(const std::string& path_in, const std::string& content, std::string* tmp) {
  TRIMLAB_RETURN_IF_ERROR(CheckWritable(path_in));
  const std::string path = ResolveOutput(path_in);
  std::string tmpl = path + ".tmp.XXXXXX";
  int fd = mkstemp(tmpl.data());
  if (fd < 0) return Status::InvalidInput(path_in + ": cannot create temporary file: " + ErrnoText());
  const char* data = content.data();
  size_t left = content.size();
  while (left > 0) {
    const ssize_t n = write(fd, data, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string why = ErrnoText();
      close(fd);
      unlink(tmpl.c_str());
      return Status::InvalidInput(path_in + ": write failed: " + why);
    }
    data += n;
    left -= static_cast<size_t>(n);
  }
  // Files get the usual 0666-under-umask permissions instead of mkstemp's 0600.
  const mode_t mask = umask(0);
  umask(mask);
  fchmod(fd, 0666 & ~mask);
  if (fsync(fd) != 0 || close(fd) != 0) {
    const std::string why = ErrnoText();
    unlink(tmpl.c_str());
    return Status::InvalidInput(path_in + ": write failed: " + why);
  }
  *tmp = tmpl;
  return Status::Ok();
}

}  // namespace

Status WriteFilesAtomically(const std::vector<OutputFile>& files) {
  std::vector<std::string> temps;
  for (const auto& f : files) {
    std::string tmp;
    const Status s = WriteTemporary(f.path, f.content, &tmp);
    if (!s.ok()) {
      for (const auto& t : temps) unlink(t.c_str());
      return s;
    }
    temps.push_back(tmp);
  }
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string target = ResolveOutput(files[i].path);
    if (std::rename(temps[i].c_str(), target.c_str()) != 0) {
      const std::string why = ErrnoText();
      for (size_t j = i; j < temps.size(); ++j) unlink(temps[j].c_str());
      return Status::InvalidInput(files[i].path + ": cannot rename temporary file into place: " +
                                  why);
    }
  }
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const std::string& content) {
  return WriteFilesAtomically({OutputFile{path, content}});
}

Status CheckRegularInputFile(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return Status::InvalidInput(path + ": no such file");
  if (S_ISDIR(st.st_mode)) return Status::InvalidInput(path + ": is a directory, not a file");
  if (!S_ISREG(st.st_mode)) {
    return Status::InvalidInput(path + ": is a device, FIFO or socket, not a regular file");
  }
  return Status::Ok();
}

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
  return Status::Ok();
}

}  // namespace trimlab
