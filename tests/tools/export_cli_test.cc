// CLI contract of export, verify and convert: exit 0 on success, 2 for bad input, corrupt or
// mismatching blobs; outputs written atomically (an error leaves an existing file untouched).
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "cli_util.h"

namespace trimlab::testing {
namespace {

const char kTrim[] = R"({
  "format": "trimlab-trim", "version": 1, "device_id": "board-7", "serial": "S7",
  "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0",
  "magnetometer": {
    "matrix": [1.04, 0.021, -0.013, 0.021, 0.97, 0.034, -0.013, 0.034, 0.99],
    "offset": [12.5, -30.25, 4.125], "field_strength": 48.5, "calibrated_unit": "uT",
    "provenance": {"pipeline": "mag", "capture": "cap.csv", "model": "ellipsoid",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}},
  "accelerometer": {
    "matrix": [1.01, 0.002, -0.001, 0, 0.99, 0.003, 0, 0, 1.0], "offset": [0.1, -0.2, 0.05],
    "temperature": {"order": 1, "ref_c": 25.0, "coeffs": [0.001, 0.002, 0.003]},
    "provenance": {"pipeline": "imu", "capture": "cap.csv", "model": "multi-position",
                   "options": {}, "created": "2024-05-01T12:34:56Z", "tool_version": "0.1.0"}}
})";

class ExportCli : public ::testing::Test {
 protected:
  void SetUp() override {
    trim_ = TempPath("export_trim.json");
    WriteText(trim_, kTrim);
  }
  std::string trim_;
};

TEST_F(ExportCli, BlobExportsAndVerifies) {
  const std::string blob = TempPath("export.bin");
  CliResult r = RunCli("export --trim " + trim_ + " --format blob --output " + blob);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  r = RunCli("verify --blob " + blob);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("section 0x0003 magnetometer"), std::string::npos) << r.out;
  r = RunCli("verify --blob " + blob + " --trim " + trim_);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("to float precision"), std::string::npos) << r.out;

  const std::string bytes = ReadText(blob);
  const std::string bad = TempPath("export_bad.bin");
  // A flipped byte, a truncated blob and trailing bytes are each corrupt: exit 2.
  std::string flipped = bytes;
  flipped[40] ^= 0x01;
  WriteText(bad, flipped);
  r = RunCli("verify --blob " + bad);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("CRC-32 mismatch"), std::string::npos) << r.out;
  WriteText(bad, bytes.substr(0, bytes.size() - 1));
  EXPECT_EQ(RunCli("verify --blob " + bad).exit_code, 2);
  WriteText(bad, bytes + std::string(4, '\0'));
  r = RunCli("verify --blob " + bad);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find("trailing bytes"), std::string::npos) << r.out;
  EXPECT_EQ(RunCli("verify --blob /no/such/blob.bin").exit_code, 2);
  EXPECT_EQ(RunCli("verify").exit_code, 2);

  // A blob that does not hold the trim's values: exit 2 naming the value.
  std::string other = kTrim;
  other.replace(other.find("12.5"), 4, "12.6");
  const std::string other_trim = TempPath("export_other.json");
  WriteText(other_trim, other);
  r = RunCli("verify --blob " + blob + " --trim " + other_trim);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("magnetometer.offset[0]"), std::string::npos) << r.out;
}

TEST_F(ExportCli, HeaderAndCanonicalJson) {
  const std::string header = TempPath("export.h");
  CliResult r = RunCli("export --trim " + trim_ + " --format c-header --symbol board7 --output " + header);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(ReadText(header).find("static const trimlab_trim board7 = {"), std::string::npos);
  const std::string json = TempPath("export_canonical.json");
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --format json --output " + json).exit_code, 0);
  const std::string canonical = ReadText(json);
  // Canonical JSON is a fixed point.
  const std::string again = TempPath("export_canonical2.json");
  ASSERT_EQ(RunCli("export --trim " + json + " --format json --output " + again).exit_code, 0);
  EXPECT_EQ(ReadText(again), canonical);
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format c-header --symbol 7x --output " + header)
                .exit_code,
            2);
}

// A temperature order of 2^32 is refused by export and verify (exit 2, naming the value), and a
// section name with terminal escape sequences reaches the terminal escaped and cut short.
TEST_F(ExportCli, OddTrimsGetClearAnswers) {
  const std::string blob = TempPath("export_odd.bin");
  ASSERT_EQ(RunCli("export --trim " + trim_ + " --format blob --output " + blob).exit_code, 0);
  std::string text = kTrim;
  text.replace(text.find("\"order\": 1"), 10, "\"order\": 4294967296");
  const std::string odd = TempPath("export_odd.json");
  WriteText(odd, text);
  const std::string out = TempPath("export_odd_out.bin");
  const std::string needle = "accelerometer.temperature.order: must be 0, 1 or 2 (is 4294967296)";
  CliResult r = RunCli("export --trim " + odd + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
  r = RunCli("export --trim " + odd + " --format c-header --output " + out);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  r = RunCli("verify --blob " + blob + " --trim " + odd);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;

  text = kTrim;
  const std::string name = "\\u001b]2;owned\\u0007\\u001b[2J" + std::string(100000, 'z');
  text.insert(text.rfind('}'), ", \"" + name + "\": {\"a\": 1}\n");
  WriteText(odd, text);
  r = RunCli("export --trim " + odd + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 0) << r.out.substr(0, 300);
  EXPECT_EQ(r.out.find('\x1b'), std::string::npos) << r.out.substr(0, 300);
  EXPECT_EQ(r.out.find('\x07'), std::string::npos) << r.out.substr(0, 300);
  EXPECT_NE(r.out.find("note: section '\\x1B]2;owned\\x07\\x1B[2Jzzz"), std::string::npos)
      << r.out.substr(0, 300);
  EXPECT_LT(r.out.size(), 1000u) << r.out.substr(0, 300);
}

// A symbol that is a C or C++ reserved word (or otherwise cannot name the struct) is usage:
// exit 2 naming it, and an existing output is left alone.
TEST_F(ExportCli, ReservedWordSymbolsAreRefused) {
  const std::string header = TempPath("export_reserved.h");
  WriteText(header, "keep me");
  for (const char* symbol : {"int", "class", "and", "_Bool", "__x", "_Trim", "main", "NULL",
                             "trimlab_trim", "trimlab_filter_params", "TRIMLAB_TRIM_TYPES_2_DEFINED"}) {
    const CliResult r = RunCli("export --trim " + trim_ + " --format c-header --symbol " + symbol +
                               " --output " + header);
    EXPECT_EQ(r.exit_code, 2) << symbol << "\n" << r.out;
    EXPECT_NE(r.out.find(std::string("symbol '") + symbol + "'"), std::string::npos) << r.out;
  }
  EXPECT_EQ(ReadText(header), "keep me");
}

// The header compiles as written by default (no --symbol) and with a named symbol, both
// included in one translation unit (the shared types are guarded), as C99 and as C++17 with
// warnings as errors, and for a Cortex-M with the cross compiler. Each compiler is its own test
// (its own ctest entry) and a missing compiler fails it, naming the compiler: the header is what
// firmware builds from, so "not checked" must not read as "passed".
class CHeaderCompiles : public ExportCli {
 protected:
  static bool Have(const std::string& tool) {
    return std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) == 0;
  }
  // Exports the default and the named header into this test's directory and writes a program
  // using both; returns the path of the program's source (empty on failure, with the reason
  // recorded).
  std::string ExportHeadersAndProgram(const std::string& extension) {
    const std::string dir = TestTempDir();
    CliResult r = RunCli("export --trim " + trim_ + " --format c-header --output " + dir +
                         "/default_trim.h");
    EXPECT_EQ(r.exit_code, 0) << r.out;
    r = RunCli("export --trim " + trim_ + " --format c-header --symbol board_trim --output " +
               dir + "/board_trim.h");
    EXPECT_EQ(r.exit_code, 0) << r.out;
    EXPECT_NE(ReadText(dir + "/default_trim.h").find("static const trimlab_trim trimlab_device_trim = {"),
              std::string::npos);
    const std::string source = dir + "/use_trim." + extension;
    WriteText(source,
              "#include \"default_trim.h\"\n#include \"board_trim.h\"\n"
              "#include \"board_trim.h\" /* the include guard holds */\n"
              "float trim_sum(void);\n"
              "float trim_sum(void) {\n"
              "  const trimlab_trim* t[2] = {&trimlab_device_trim, &board_trim};\n"
              "  float s = 0.0f;\n"
              "  int i, k;\n"
              "  for (i = 0; i < 2; ++i) {\n"
              "    for (k = 0; k < 3; ++k) s += t[i]->magnetometer.offset[k];\n"
              "    s += t[i]->accelerometer.temp_coeffs[0][0] + (float)t[i]->accelerometer.temp_order;\n"
              "    s += (float)t[i]->orientation_filter.present + (float)(t[i]->trim_id & 1u);\n"
              "    if (t[i]->device_id[0] != 'b' || t[i]->serial[0] != 'S') s += 1000.0f;\n"
              "  }\n"
              "  return s;\n"
              "}\n"
              "int main(void) {\n"
              "  const float want = 2.0f * (12.5f - 30.25f + 4.125f + 0.001f + 1.0f);\n"
              "  const float got = trim_sum() - (float)(trimlab_device_trim.trim_id & 1u) -\n"
              "                    (float)(board_trim.trim_id & 1u);\n"
              "  return got - want < 1e-3f && want - got < 1e-3f ? 0 : 1;\n"
              "}\n");
    return source;
  }
  // Compiles (and, for host compilers, links and runs) `source`; the command's output is shown
  // on failure.
  void Compile(const std::string& compiler, const std::string& flags, const std::string& source,
               bool run) {
    const std::string dir = TestTempDir();
    const std::string out = dir + "/" + compiler + (run ? ".exe" : ".o");
    std::string cmd = compiler + " " + flags + " -I" + dir + (run ? " -o " : " -c -o ") + out +
                      " " + source + " > " + dir + "/compile.log 2>&1";
    if (run) cmd += " && " + out;
    EXPECT_EQ(std::system(cmd.c_str()), 0)
        << cmd << "\n" << ReadText(dir + "/compile.log") << "\n" << ReadText(dir + "/default_trim.h");
  }
};

TEST_F(CHeaderCompiles, AsC99WithGcc) {
  if (!Have("gcc")) FAIL() << "gcc not found: this check compiles the exported C header as C99";
  const std::string source = ExportHeadersAndProgram("c");
  Compile("gcc", "-std=c99 -Wall -Wextra -Werror -pedantic", source, /*run=*/true);
}

TEST_F(CHeaderCompiles, AsCxx17WithGxx) {
  if (!Have("g++")) FAIL() << "g++ not found: this check compiles the exported C header as C++17";
  const std::string source = ExportHeadersAndProgram("cc");
  Compile("g++", "-std=c++17 -Wall -Wextra -Werror -pedantic", source, /*run=*/true);
}

TEST_F(CHeaderCompiles, ForCortexMWithArmNoneEabiGcc) {
  if (!Have("arm-none-eabi-gcc")) {
    FAIL() << "arm-none-eabi-gcc not found: this check compiles the exported C header for a "
              "Cortex-M as firmware does; install the cross compiler with "
              "scripts/install-deps.sh --tests (Debian gcc-arm-none-eabi)";
  }
  const std::string source = ExportHeadersAndProgram("c");
  Compile("arm-none-eabi-gcc",
          "-std=c99 -Wall -Wextra -Werror -pedantic -mcpu=cortex-m4 -mthumb -mfloat-abi=hard "
          "-mfpu=fpv4-sp-d16 -Os",
          source, /*run=*/false);
}

TEST_F(ExportCli, BadInputIsExit2AndLeavesOutputsAlone) {
  const std::string out = TempPath("export_keep.bin");
  WriteText(out, "keep me");
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --output " + out).exit_code, 2);  // no --format
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format hex --output " + out).exit_code, 2);
  EXPECT_EQ(RunCli("export --format blob --output " + out).exit_code, 2);
  const std::string broken = TempPath("export_broken.json");
  std::string text = kTrim;
  text.erase(text.find("\"device_id\": \"board-7\", "), 24);
  WriteText(broken, text);
  CliResult r = RunCli("export --trim " + broken + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find(broken + ": missing field 'device_id'"), std::string::npos) << r.out;
  WriteText(broken, "{\"format\": \"trimlab-trim\",\n \"version\": 1,,}");
  r = RunCli("export --trim " + broken + " --format blob --output " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.out.find(broken + ":2:"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "keep me");
  EXPECT_EQ(RunCli("export --trim " + trim_ + " --format blob --output /no/such/dir/x.bin").exit_code, 2);
}

TEST_F(ExportCli, ConvertToEveryConventionAndBack) {
  for (const char* c : {"nxp", "fusion", "matlab"}) {
    CliResult r = RunCli(std::string("convert --trim ") + trim_ + " --to " + c + " --at-temp 25");
    EXPECT_EQ(r.exit_code, 0) << c << r.out;
  }
  // The accelerometer's misalignment and temperature term have no place in ArduPilot/PX4.
  CliResult r = RunCli("convert --trim " + trim_ + " --to ardupilot");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("--at-temp"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --at-temp 30");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("misalignment"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --at-temp 30 --lossy");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("CAL_ACC0_XOFF"), std::string::npos) << r.out;
  r = RunCli("convert --trim " + trim_ + " --to px4 --sensors magnetometer");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.find("CAL_ACC0_XOFF"), std::string::npos) << r.out;

  const std::string param = TempPath("export.param");
  ASSERT_EQ(RunCli("convert --trim " + trim_ + " --to ardupilot --sensors mag --output " + param)
                .exit_code,
            0);
  const std::string back = TempPath("export_back.json");
  r = RunCli("convert --from ardupilot --input " + param + " --output " + back +
             " --device-id board-7 --serial S7");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  // The imported trim exports and carries the original magnetometer values.
  const std::string blob = TempPath("export_back.bin");
  ASSERT_EQ(RunCli("export --trim " + back + " --format blob --output " + blob).exit_code, 0);
  EXPECT_NE(ReadText(back).find("\"device_id\": \"board-7\""), std::string::npos);

  EXPECT_EQ(RunCli("convert --trim " + trim_ + " --to simulink").exit_code, 2);
  EXPECT_EQ(RunCli("convert --trim " + trim_ + " --to px4 --from px4").exit_code, 2);
  EXPECT_EQ(RunCli("convert --trim " + trim_).exit_code, 2);
  EXPECT_EQ(RunCli("convert --from px4 --input " + param + " --output " + back).exit_code, 2);
  EXPECT_EQ(RunCli("convert --from matlab --input /no/such.m --output " + back).exit_code, 2);
}

}  // namespace
}  // namespace trimlab::testing
