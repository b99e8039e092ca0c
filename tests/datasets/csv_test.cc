// The strict CSV reader: every error class names the file and line; good files round-trip.
#include "trimlab/datasets/csv.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include <dirent.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"

namespace trimlab {
namespace {

Status Parse(const std::string& text, Capture* cap, CsvReadOptions options = {}) {
  return ParseCaptureCsv(text, "cap.csv", options, cap);
}

void ExpectError(const std::string& text, const std::string& where, const std::string& what,
                 CsvReadOptions options = {}) {
  Capture cap;
  const Status s = Parse(text, &cap, options);
  ASSERT_FALSE(s.ok()) << "accepted:\n" << text;
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find(where), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(what), std::string::npos) << s.message();
}

TEST(CsvReader, ReadsColumnsUnitsAndRate) {
  Capture cap;
  ASSERT_TRUE(Parse("# a comment\nt,ax,ay,az,mx[counts],extra\n0,1,2,3,4,5\n0.01,1.5,2,3,4,5\r\n"
                    "\n0.02,1,2,3.25e1,-4,5\n",
                    &cap)
                  .ok());
  EXPECT_EQ(cap.num_samples(), 3u);
  EXPECT_EQ(cap.num_columns(), 6u);
  EXPECT_DOUBLE_EQ(cap.Column("ay")[1], 2.0);
  EXPECT_DOUBLE_EQ(cap.Column("az")[2], 32.5);
  EXPECT_EQ(cap.UnitOf("mx"), "counts");
  EXPECT_EQ(cap.UnitOf("ax"), "m/s^2");
  EXPECT_NEAR(cap.SampleRateHz(), 100.0, 1e-9);
  ASSERT_EQ(cap.UnknownColumns().size(), 1u);
  EXPECT_EQ(cap.UnknownColumns()[0], "extra");
  EXPECT_TRUE(cap.HasTriad('a'));
  EXPECT_FALSE(cap.HasTriad('g'));
  EXPECT_EQ(cap.Sample('a', 1), Eigen::Vector3d(1.5, 2, 3));
}

TEST(CsvReader, LastLineWithoutNewlineIsFineWhenComplete) {
  Capture cap;
  ASSERT_TRUE(Parse("t,ax\n0,1\n1,2", &cap).ok());
  EXPECT_EQ(cap.num_samples(), 2u);
}

TEST(CsvReader, EmptyFile) { ExpectError("", "cap.csv", "empty file"); }
TEST(CsvReader, OnlyComments) { ExpectError("# nothing\n\n", "cap.csv", "empty file"); }
TEST(CsvReader, HeaderOnly) { ExpectError("t,ax,ay\n", "cap.csv:1", "header only"); }

TEST(CsvReader, MissingRequiredColumn) {
  CsvReadOptions o;
  o.required_columns = {"t", "mx", "my", "mz"};
  ExpectError("t,mx,my\n0,1,2\n", "cap.csv:1", "missing column 'mz'", o);
}

TEST(CsvReader, WrongFieldCount) {
  ExpectError("t,ax,ay\n0,1,2\n1,2\n2,3,4\n", "cap.csv:3", "expected 3 fields");
  ExpectError("t,ax,ay\n0,1,2\n1,2,3,4\n", "cap.csv:3", "found 4");
}

TEST(CsvReader, NonNumericText) {
  ExpectError("t,ax\n0,1\n1,abc\n", "cap.csv:3", "'abc' is not a number");
  ExpectError("t,ax\n0,1\n1,1.5x\n", "cap.csv:3", "not a number");
  ExpectError("t,ax\n0,1\n1,\n", "cap.csv:3", "is empty");
}

TEST(CsvReader, NanAndInfinity) {
  ExpectError("t,ax\n0,1\n1,nan\n", "cap.csv:3", "NaN");
  ExpectError("t,ax\n0,1\n1,-inf\n", "cap.csv:3", "infinite");
  ExpectError("t,ax\n0,1\n1,1e999\n", "cap.csv:3", "out of the range");
}

TEST(CsvReader, NonIncreasingTime) {
  ExpectError("t,ax\n0,1\n0.5,1\n0.5,1\n", "cap.csv:4", "time does not increase");
  ExpectError("t,ax\n0,1\n0.5,1\n0.4,1\n", "cap.csv:4", "time does not increase");
}

TEST(CsvReader, TruncatedLastLine) {
  ExpectError("t,ax,ay,az\n0,1,2,3\n1,1,2", "cap.csv:3", "truncated last line");
}

TEST(CsvReader, ValuesBeyondPhysicalRange) {
  ExpectError("t,ax\n0,1\n1,3e9\n", "cap.csv:3", "beyond any sensor's range");
  ExpectError("t,temp\n0,20\n1,900\n", "cap.csv:3", "temperature");
  ExpectError("t,p\n0,101325\n1,-5\n", "cap.csv:3", "pressure");
  CsvReadOptions o;
  o.check_ranges = false;
  Capture cap;
  EXPECT_TRUE(Parse("t,ax\n0,1\n1,3e9\n", &cap, o).ok());
}

TEST(CsvReader, HeaderProblems) {
  ExpectError("0,1,2\n1,2,3\n", "cap.csv:1", "must be a header");
  ExpectError("t,ax,ax\n0,1,2\n", "cap.csv:1", "appears twice");
  ExpectError("t,,ax\n0,1,2\n", "cap.csv:1", "empty column name");
}

TEST(CsvReader, BinaryGarbageIsACleanError) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    std::string junk(1 + rng() % 4000, '\0');
    for (auto& c : junk) c = static_cast<char>(rng());
    Capture cap;
    const Status s = Parse(junk, &cap);
    // Random bytes are practically never a valid capture; the point is: no crash, a message.
    if (!s.ok()) {
      EXPECT_NE(s.message().find("cap.csv"), std::string::npos);
    }
  }
  ExpectError(std::string("t,ax\n0,1\n1,\0\0\0\n", 14), "cap.csv:3", "binary data");
}

TEST(CsvReader, FileErrorsNameTheFile) {
  Capture cap;
  Status s = ReadCaptureCsv("/nonexistent/dir/cap.csv", {}, &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/dir/cap.csv"), std::string::npos);
}

TEST(CsvReader, StreamsAcrossChunkBoundaries) {
  // More than one 1 MiB read chunk, so lines straddle chunk boundaries.
  std::string text = "t,ax,ay,az\n";
  const int rows = 60000;
  for (int i = 0; i < rows; ++i) {
    text += std::to_string(i * 0.01) + "," + std::to_string(std::sin(i * 0.1)) + ",0.123456789," +
            std::to_string(i) + "\n";
  }
  ASSERT_GT(text.size(), size_t(2) << 20);
  const std::string path = trimlab::testing::TempPath("csv_stream_test.csv");
  ASSERT_TRUE(WriteFileAtomically(path, text).ok());
  Capture cap;
  ASSERT_TRUE(ReadCaptureCsv(path, {}, &cap).ok());
  ASSERT_EQ(cap.num_samples(), size_t(rows));
  EXPECT_DOUBLE_EQ(cap.Column("az")[rows - 1], rows - 1);
  EXPECT_DOUBLE_EQ(cap.Column("ay")[12345], 0.123456789);
  std::remove(path.c_str());
}

TEST(CsvWriter, RoundTripsEveryDoubleExactly) {
  Capture cap;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1e3, 1e3);
  std::vector<double> t(500), a(500), b(500);
  for (int i = 0; i < 500; ++i) {
    t[i] = i / 97.0;
    a[i] = u(rng);
    b[i] = u(rng) * 1e-7;
  }
  cap.SetColumn("t", t);
  cap.SetColumn("ax", a);
  cap.SetColumn("weird", b, "mV");
  Capture back;
  ASSERT_TRUE(Parse(FormatCaptureCsv(cap), &back).ok());
  ASSERT_EQ(back.num_samples(), 500u);
  EXPECT_EQ(back.UnitOf("weird"), "mV");
  for (int i = 0; i < 500; ++i) {
    EXPECT_EQ(back.Column("t")[i], t[i]);
    EXPECT_EQ(back.Column("ax")[i], a[i]);
    EXPECT_EQ(back.Column("weird")[i], b[i]);
  }
}

TEST(AtomicFile, FailedWriteLeavesExistingFileUntouched) {
  const std::string path = trimlab::testing::TempPath("atomic_test.txt");
  ASSERT_TRUE(WriteFileAtomically(path, "first").ok());
  EXPECT_FALSE(WriteFileAtomically("/nonexistent-dir/x.txt", "second").ok());
  EXPECT_FALSE(WriteFileAtomically(trimlab::testing::TestTempDir(), "second").ok());
  std::string content;
  ASSERT_TRUE(ReadFileToString(path, &content).ok());
  EXPECT_EQ(content, "first");
  ASSERT_TRUE(WriteFileAtomically(path, "second").ok());
  ASSERT_TRUE(ReadFileToString(path, &content).ok());
  EXPECT_EQ(content, "second");
  std::remove(path.c_str());
}

// A capture this process read is never replaced by an output (an output path mistyped as the
// input), nor is a read-only file or a file in a directory without write bits, even for root.
TEST(AtomicFile, RefusesToReplaceAnInputCaptureOrAReadOnlyFile) {
  const std::string dir = trimlab::testing::TestTempDir();
  const std::string capture = dir + "/atomic_input_capture.csv";
  const std::string text = "t,mx,my,mz\n0,1,2,3\n0.01,1,2,3\n";
  ASSERT_TRUE(WriteFileAtomically(capture, text).ok());
  const std::string other = dir + "/atomic_other.txt";
  ASSERT_TRUE(WriteFileAtomically(other, "x").ok());
  Capture cap;
  ASSERT_TRUE(ReadCaptureCsv(capture, CsvReadOptions(), &cap).ok());
  const Status s = WriteFileAtomically(capture, "<html>report</html>");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("input capture"), std::string::npos) << s.message();
  // Also through a symbolic link to it, and as part of a multi-file write.
  const std::string link = dir + "/atomic_input_link.csv";
  std::remove(link.c_str());
  ASSERT_EQ(symlink(capture.c_str(), link.c_str()), 0);
  EXPECT_FALSE(WriteFileAtomically(link, "y").ok());
  EXPECT_FALSE(WriteFilesAtomically({{other, "z"}, {capture, "y"}}).ok());
  std::string content;
  ASSERT_TRUE(ReadFileToString(capture, &content).ok());
  EXPECT_EQ(content, text);
  ASSERT_TRUE(ReadFileToString(other, &content).ok());
  EXPECT_EQ(content, "x");  // all or nothing

  const std::string locked = dir + "/atomic_read_only.txt";
  ASSERT_TRUE(WriteFileAtomically(locked, "keep").ok());
  ASSERT_EQ(chmod(locked.c_str(), 0444), 0);
  const Status r = WriteFileAtomically(locked, "lost");
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.message().find("read-only"), std::string::npos) << r.message();
  ASSERT_TRUE(ReadFileToString(locked, &content).ok());
  EXPECT_EQ(content, "keep");
  const std::string locked_dir = dir + "/atomic_read_only_dir";
  mkdir(locked_dir.c_str(), 0755);
  ASSERT_EQ(chmod(locked_dir.c_str(), 0555), 0);
  EXPECT_FALSE(WriteFileAtomically(locked_dir + "/new.txt", "no").ok());
  chmod(locked_dir.c_str(), 0755);
  rmdir(locked_dir.c_str());
  chmod(locked.c_str(), 0644);
  for (const auto& p : {capture, other, link, locked}) std::remove(p.c_str());
}


TEST(CsvReader, AxesOfOneSensorInDifferentUnitsAreRefused) {
  ExpectError("t,mx[uT],my[gauss],mz[counts]\n0,1,2,3\n0.01,1,2,3\n", "cap.csv:1",
              "mx[uT], my[gauss], mz[counts]");
  ExpectError("t,ax,ay[counts],az\n0,1,2,3\n0.01,1,2,3\n", "cap.csv:1", "different units");
  // One unit for the three axes, written or default, is fine.
  Capture cap;
  EXPECT_TRUE(Parse("t,mx[gauss],my[gauss],mz[gauss],ax,ay[m/s^2],az\n0,1,2,3,0,0,9.8\n"
                    "0.01,1,2,3,0,0,9.8\n", &cap).ok());
}

TEST(CsvReader, HugeSparseFileWithAWideHeaderIsAClearError) {
  const std::string path = testing::TempPath("sparse.csv");
  std::string header = "t";
  for (int c = 0; c < 5000; ++c) header += ",c" + std::to_string(c);
  header += "\n";
  {
    std::ofstream out(path, std::ios::binary);
    out << header;
  }
  // 64 GB, all of it a hole after the header: the reader must not reserve from the size.
  if (truncate(path.c_str(), off_t(64) << 30) != 0) GTEST_SKIP() << "no sparse files here";
  Capture cap;
  const Status s = ReadCaptureCsv(path, CsvReadOptions(), &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path + ":2:"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("NUL"), std::string::npos) << s.message();
}

// ---- Outputs that lose nothing --------------------------------------------------------------

std::vector<std::string> Entries(const std::string& dir) {
  std::vector<std::string> names;
  if (DIR* d = opendir(dir.c_str())) {
    while (const dirent* e = readdir(d)) {
      const std::string n = e->d_name;
      if (n != "." && n != "..") names.push_back(n);
    }
    closedir(d);
  }
  return names;
}

std::string Slurp(const std::string& path) {
  std::string content;
  EXPECT_TRUE(ReadFileToString(path, &content).ok()) << path;
  return content;
}

TEST(AtomicFile, NeverWritesThroughASymbolicLink) {
  const std::string target = testing::TempPath("precious.txt");
  const std::string link = testing::TempPath("out.txt");
  ASSERT_TRUE(WriteFileAtomically(target, "keep").ok());
  ASSERT_EQ(symlink(target.c_str(), link.c_str()), 0);
  const Status s = WriteFileAtomically(link, "lost");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("symbolic link"), std::string::npos) << s.message();
  EXPECT_EQ(Slurp(target), "keep");
  struct stat st;
  ASSERT_EQ(lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
  // A dangling link (a planted name for a file that does not exist yet) too.
  const std::string dangling = testing::TempPath("dangling.txt");
  ASSERT_EQ(symlink(testing::TempPath("would_be_created").c_str(), dangling.c_str()), 0);
  EXPECT_FALSE(WriteFileAtomically(dangling, "x").ok());
  EXPECT_NE(access(testing::TempPath("would_be_created").c_str(), F_OK), 0);
}

TEST(AtomicFile, OneFileNamedTwiceInOneWriteIsRefused) {
  const std::string a = testing::TempPath("a.txt");
  ASSERT_TRUE(WriteFileAtomically(a, "old").ok());
  const Status s = WriteFilesAtomically({{a, "one"}, {testing::TestTempDir() + "/./a.txt", "two"}});
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("named twice"), std::string::npos) << s.message();
  EXPECT_EQ(Slurp(a), "old");
  // Also when the file does not exist yet (normalised paths).
  const std::string b = testing::TempPath("b.txt");
  EXPECT_FALSE(WriteFilesAtomically({{b, "one"}, {testing::TestTempDir() + "//b.txt", "two"}}).ok());
  EXPECT_NE(access(b.c_str(), F_OK), 0);
}

TEST(AtomicFile, RunBookkeepingRefusesAnOutputThatIsAnInputOrAnotherOutput) {
  trimlab::testing::ResetRun();
  BeginRun();
  const std::string in = testing::TempPath("trim.json");
  const std::string link = testing::TempPath("trim_link.json");
  ASSERT_TRUE(WriteFileAtomically(in, "{}").ok());
  ASSERT_EQ(symlink(in.c_str(), link.c_str()), 0);
  ASSERT_TRUE(RegisterInput(link, "--trim").ok());
  Status s = ClaimOutput(in, "--output");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--trim"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("--output"), std::string::npos) << s.message();
  const std::string out = testing::TempPath("new.csv");
  ASSERT_TRUE(ClaimOutput(out, "--output").ok());
  s = ClaimOutput(testing::TestTempDir() + "/../" + testing::TestTempDir().substr(
                      testing::TestTempDir().find_last_of('/') + 1) + "/new.csv", "--report");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("each output needs its own file"), std::string::npos) << s.message();
  // A file read during the run is an input unless it is a claimed output (a merge target).
  const std::string read = testing::TempPath("read.json");
  ASSERT_TRUE(WriteFileAtomically(read, "{}").ok());
  Slurp(read);
  EXPECT_FALSE(WriteFileAtomically(read, "x").ok());
  const std::string merged = testing::TempPath("merged.json");
  ASSERT_TRUE(WriteFileAtomically(merged, "{}").ok());
  ASSERT_TRUE(ClaimOutput(merged, "--output").ok());
  Slurp(merged);
  EXPECT_TRUE(WriteFileAtomically(merged, "{\"a\": 1}").ok());
  trimlab::testing::ResetRun();
}

TEST(AtomicFile, SignalDuringTheWriteRemovesTheTemporaryFile) {
  const std::string dir = testing::TempPath("sig");
  ASSERT_EQ(mkdir(dir.c_str(), 0755), 0);
  const std::string target = dir + "/out.csv";
  ASSERT_TRUE(WriteFileAtomically(target, "old").ok());
  for (int sig : {SIGTERM, SIGINT}) {
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      static int raise_sig;
      raise_sig = sig;
      trimlab::testing::SetAfterTemporaryHook([] { raise(raise_sig); });
      (void)WriteFilesAtomically({{target, "new"}, {dir + "/second.json", "{}"}});
      _exit(0);  // not reached: the signal ends the process
    }
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << status;
    EXPECT_EQ(WTERMSIG(status), sig);
    EXPECT_EQ(Entries(dir), std::vector<std::string>{"out.csv"});
    EXPECT_EQ(Slurp(target), "old");
  }
}

TEST(FileLock, SerialisesReadModifyWriteAcrossProcesses) {
  const std::string path = testing::TempPath("counter.txt");
  ASSERT_TRUE(WriteFileAtomically(path, "").ok());
  constexpr int kRounds = 20, kAppends = 10;
  for (int round = 0; round < kRounds; ++round) {
    pid_t pids[2];
    for (int who = 0; who < 2; ++who) {
      pids[who] = fork();
      ASSERT_GE(pids[who], 0);
      if (pids[who] == 0) {
        for (int i = 0; i < kAppends; ++i) {
          FileLock lock;
          if (!lock.Acquire(path).ok()) _exit(3);
          std::string text;
          if (!ReadFileToString(path, &text).ok()) _exit(4);
          text += std::string(1, char('a' + who)) + std::to_string(i) + "\n";
          if (!WriteFileAtomically(path, text).ok()) _exit(5);
        }
        _exit(0);
      }
    }
    for (pid_t pid : pids) {
      int status = 0;
      ASSERT_EQ(waitpid(pid, &status, 0), pid);
      ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
    }
    const std::string text = Slurp(path);
    const size_t lines = std::count(text.begin(), text.end(), '\n');
    ASSERT_EQ(lines, size_t(2 * kAppends * (round + 1))) << "round " << round;
  }
  // The lock file is beside the target; a symbolic link there is refused.
  const std::string other = testing::TempPath("other.txt");
  ASSERT_EQ(symlink(testing::TempPath("elsewhere").c_str(), (other + ".lock").c_str()), 0);
  FileLock lock;
  EXPECT_FALSE(lock.Acquire(other).ok());
}

}  // namespace
}  // namespace trimlab
