// The CLI contract: help, exit codes (0 ok, 1 quality failed, 2 bad input or usage), clean errors.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"

namespace trimlab::testing {
namespace {

TEST(Cli, HelpListsCommandsAndExitsZero) {
  CliResult r = RunCli("help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  EXPECT_NE(r.out.find("Exit codes"), std::string::npos);
  r = RunCli("info --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--input"), std::string::npos);
}

TEST(Cli, NoArgumentsIsUsageError) { EXPECT_EQ(RunCli("").exit_code, 2); }

TEST(Cli, UnknownCommandIsUsageError) {
  CliResult r = RunCli("frobnicate");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("unknown command 'frobnicate'"), std::string::npos) << r.out;
}

TEST(Cli, UnknownOrMalformedOptionIsUsageError) {
  CliResult r = RunCli("info --no-such-option=3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("unknown option '--no-such-option'"), std::string::npos) << r.out;
  r = RunCli("info --input");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("needs a value"), std::string::npos) << r.out;
}

TEST(Cli, MissingInputFileIsExit2NamingIt) {
  CliResult r = RunCli("info --input /no/such/capture.csv");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("/no/such/capture.csv"), std::string::npos) << r.out;
}

TEST(Cli, MalformedCsvNamesLine) {
  const std::string path = TempPath("bad.csv");
  WriteText(path, "t,ax,ay,az\n0,1,2,3\n0.01,1,x,3\n");
  CliResult r = RunCli("info --input " + path);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find(path + ":3:"), std::string::npos) << r.out;
}

TEST(Cli, BinaryGarbageIsACleanError) {
  const std::string path = TempPath("garbage.csv");
  std::mt19937 rng(11);
  std::string junk(20000, '\0');
  for (auto& c : junk) c = static_cast<char>(rng());
  WriteText(path, junk);
  CliResult r = RunCli("info --input " + path);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(path), std::string::npos) << r.out;
}

TEST(Cli, GoodCaptureSummary) {
  const std::string path = TempPath("good.csv");
  WriteText(path, "t,ax,ay,az,odd\n0,0,0,9.8,1\n0.01,0,0,9.8,1\n0.02,0,0,9.8,1\n");
  CliResult r = RunCli("info --input " + path);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("3 samples"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("odd"), std::string::npos) << r.out;
}


// ---- The flag plumbing --------------------------------------------------------------------------

TEST(Cli, RepeatedOptionIsRefused) {
  const std::string path = TempPath("good.csv");
  WriteText(path, "t,ax,ay,az\n0,0,0,9.8\n0.01,0,0,9.8\n");
  for (const std::string& args : std::vector<std::string>{
           "info --input " + path + " --input " + path,
                                 "info --input=" + path + " --quiet --noquiet",
                                 "simulate --scenario mag-tumble --output a.csv --output b.csv"}) {
    const CliResult r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("given more than once"), std::string::npos) << r.out;
  }
}

TEST(Cli, HelpPrintsDefaultsAsWrittenAndTextsPerCommand) {
  for (const char* command : {"mag", "imu", "align", "fuse", "simulate", "virtual-gyro"}) {
    const CliResult r = RunCli(std::string(command) + " --help");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    EXPECT_EQ(r.out.find("00000000"), std::string::npos) << command << ":\n" << r.out;
    EXPECT_EQ(r.out.find("99999999"), std::string::npos) << command << ":\n" << r.out;
  }
  CliResult r = RunCli("align --help");
  EXPECT_NE(r.out.find("(default: 0.1)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("write ALIGN.json even when"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("re-assign"), std::string::npos) << r.out;
  r = RunCli("imu --help");
  EXPECT_NE(r.out.find("(default: 0.1)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(default: 9.80665)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("re-assign a trim file of another device"), std::string::npos) << r.out;
  r = RunCli("fuse --help");
  EXPECT_NE(r.out.find("'-': standard output"), std::string::npos) << r.out;
}

// ---- Outputs that lose nothing ------------------------------------------------------------------

// A minimal trim file (the simulator's true trim) and a short MARG capture.
struct Files {
  std::string capture = TempPath("cap.csv");
  std::string trim = TempPath("trim.json");
};

Files MakeFiles() {
  Files f;
  const std::string truth = TempPath("truth.json");
  const CliResult r = RunCli("simulate --scenario marg-motion --duration 5 --output " + f.capture +
                             " --truth " + truth + " --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  WriteText(f.trim, nlohmann::json::parse(ReadText(truth))["trim"].dump(2) + "\n");
  return f;
}

TEST(Cli, AnOutputThatIsAnInputOfTheRunIsRefused) {
  const Files f = MakeFiles();
  const std::string trim_text = ReadText(f.trim), cap_text = ReadText(f.capture);
  const std::string link = TempPath("trim_link.json");
  ASSERT_EQ(symlink(f.trim.c_str(), link.c_str()), 0);
  const std::string poses = TempPath("poses.csv"), nxp = TempPath("cal.txt");
  WriteText(poses, "start,end,ux,uy,uz\n0,1,0,0,1\n");
  WriteText(nxp, "not read\n");
  const std::string dotted = TestTempDir() + "/./trim.json";
  for (const std::string& args : std::vector<std::string>{
           "fuse --filter imu --input " + f.capture + " --trim " + f.trim + " --output " + f.trim,
           "fuse --filter imu --input " + f.capture + " --trim " + link + " --output " + dotted,
           "ecompass --input " + f.capture + " --trim " + f.trim + " --output " + f.trim,
           "virtual-gyro --input " + f.capture + " --trim " + f.trim + " --output " + dotted,
           "ecompass --input " + f.capture + " --output " + f.capture,
           "ecompass " + f.capture + " --output " + f.capture,
           "export --trim " + f.trim + " --format json --output " + f.trim,
           "align --input " + f.capture + " --poses " + poses + " --output " + poses,
           "convert --from nxp --input " + nxp + " --output " + nxp}) {
    const CliResult r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("of this run"), std::string::npos) << args << "\n" << r.out;
  }
  EXPECT_EQ(ReadText(f.trim), trim_text);
  EXPECT_EQ(ReadText(f.capture), cap_text);
  EXPECT_EQ(ReadText(poses), "start,end,ux,uy,uz\n0,1,0,0,1\n");
  EXPECT_EQ(ReadText(nxp), "not read\n");
}

TEST(Cli, TwoOutputsOfOneRunMustBeTwoFiles) {
  const Files f = MakeFiles();
  const std::string both = TempPath("both.out");
  for (const std::string& args : std::vector<std::string>{
           "mag --input " + f.capture + " --output " + both + " --report " + both,
           "simulate --scenario mag-tumble --output " + both + " --truth " + both,
           "simulate --scenario mag-tumble --output " + both + " --truth " + TestTempDir() +
               "/../" + TestTempDir().substr(TestTempDir().rfind('/') + 1) + "/both.out"}) {
    const CliResult r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("each output needs its own file"), std::string::npos) << r.out;
    EXPECT_NE(access(both.c_str(), F_OK), 0) << args;
  }
}

TEST(Cli, NoOutputIsWrittenThroughASymbolicLink) {
  const std::string target = TempPath("precious.csv"), link = TempPath("out.csv");
  WriteText(target, "keep\n");
  ASSERT_EQ(symlink(target.c_str(), link.c_str()), 0);
  CliResult r = RunCli("simulate --scenario mag-tumble --duration 5 --output " + link);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("symbolic link"), std::string::npos) << r.out;
  r = RunCli("simulate --scenario mag-tumble --duration 5 --output " + TempPath("cap.csv") +
             " --truth " + link);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_EQ(ReadText(target), "keep\n");
  struct stat st;
  ASSERT_EQ(lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
}

TEST(Cli, DashWritesTextOutputsToStdoutAndIsRefusedElsewhere) {
  const Files f = MakeFiles();
  CliResult r = RunCli("simulate --scenario mag-tumble --duration 2 --output - --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out.substr(0, 400);
  EXPECT_EQ(r.out.rfind("t,", 0), 0u) << r.out.substr(0, 200);
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 201);  // header + 2 s at 100 Hz
  r = RunCli("ecompass --input " + f.capture + " --output - --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out.substr(0, 400);
  EXPECT_NE(r.out.find("heading_zxy_deg"), std::string::npos);
  r = RunCli("fuse --filter imu --input " + f.capture + " --output - --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.out.substr(0, 400);
  EXPECT_NE(r.out.find("qw"), std::string::npos) << r.out.substr(0, 400);
  for (const std::string& args : std::vector<std::string>{
           "mag --input " + f.capture + " --output -",
                                 "simulate --scenario mag-tumble --output x.csv --truth -",
                                 "export --trim " + f.trim + " --format blob --output -"}) {
    r = RunCli(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("standard output"), std::string::npos) << r.out;
  }
}

// `mag` and `imu` started together on one trim file: the lock beside the file serialises the
// merges, so both sections are there after every pair.
TEST(Cli, ConcurrentMergesIntoOneTrimFileKeepEverySection) {
  const std::string mag = TempPath("mag.csv"), imu = TempPath("imu.csv");
  ASSERT_EQ(RunCli("simulate --scenario mag-tumble --duration 20 --seed 3 --output " + mag +
                   " --quiet").exit_code, 0);
  ASSERT_EQ(RunCli("simulate --scenario imu-poses --seed 3 --output " + imu + " --quiet").exit_code,
            0);
  const std::string trim = TempPath("device.json");
  const std::string cli = TRIMLAB_CLI;
  for (int pair = 0; pair < 20; ++pair) {
    std::remove(trim.c_str());
    const std::string cmd = "(" + cli + " mag --input " + mag + " --output " + trim +
                            " --quiet --force & " + cli + " imu --input " + imu + " --output " +
                            trim + " --quiet --force & wait) 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    nlohmann::json j = nlohmann::json::parse(ReadText(trim));
    EXPECT_TRUE(j.contains("magnetometer")) << "pair " << pair;
    EXPECT_TRUE(j.contains("accelerometer")) << "pair " << pair;
  }
}

// The same through the library, with the timing the CLI cannot force: two processes merging ten
// sections each into one trim file as fast as they can, twenty times; every section survives.
TEST(TrimMerge, ConcurrentSectionWritesKeepEverySection) {
  const std::string trim = TempPath("merged.json");
  for (int round = 0; round < 20; ++round) {
    std::remove(trim.c_str());
    pid_t pids[2];
    for (int who = 0; who < 2; ++who) {
      pids[who] = fork();
      ASSERT_GE(pids[who], 0);
      if (pids[who] == 0) {
        for (int i = 0; i < 10; ++i) {
          const std::string key = std::string(who == 0 ? "left_" : "right_") + std::to_string(i);
          if (!calib::WriteTrimSection(trim, key, nlohmann::json{{"value", i}}).ok()) _exit(3);
        }
        _exit(0);
      }
    }
    for (pid_t pid : pids) {
      int status = 0;
      ASSERT_EQ(waitpid(pid, &status, 0), pid);
      ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
    }
    const nlohmann::json j = nlohmann::json::parse(ReadText(trim));
    for (int i = 0; i < 10; ++i) {
      EXPECT_TRUE(j.contains("left_" + std::to_string(i))) << "round " << round << ", " << i;
      EXPECT_TRUE(j.contains("right_" + std::to_string(i))) << "round " << round << ", " << i;
    }
  }
}

TEST(Cli, FifoNamedLikeAnHdf5FileIsRefusedWithoutBlocking) {
  const std::string fifo = TempPath("x.h5");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
  const std::string out = " --output " + TempPath("o.json");
  for (const std::string& command :
       std::vector<std::string>{"info", "mag" + out, "imu" + out, "fuse --filter imu" + out}) {
    const CliResult r = RunShell("timeout 60 " + std::string(TRIMLAB_CLI) + " " + command +
                                 " --input " + fifo);
    EXPECT_EQ(r.exit_code, 2) << command << "\n" << r.out;
    EXPECT_NE(r.out.find("FIFO"), std::string::npos) << r.out;
  }
}

TEST(Cli, AxesOfOneSensorInDifferentUnitsAreRefused) {
  const std::string path = TempPath("mixed.csv");
  WriteText(path, "t,mx[uT],my[gauss],mz[counts]\n0,1,2,3\n0.01,1,2,3\n");
  const CliResult r = RunCli("info --input " + path);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(path + ":1:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("mx[uT], my[gauss], mz[counts]"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace trimlab::testing
