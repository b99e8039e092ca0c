// Trims for firmware: JSON -> blob -> device reader gives exactly the floats of the JSON; the C
// header holds the same floats (parsed back, and compiled with the system C compiler); blobs
// verify against their JSON to float precision.
#include "trimlab/calib/trim_export.h"

#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "trimlab/calib/trim_file.h"
#include "common/temp_dir.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;

json Provenance(const char* pipeline) {
  return {{"pipeline", pipeline}, {"capture", "cap.csv"}, {"model", "ellipsoid"},
          {"options", json::object()}, {"created", "2024-05-01T12:34:56Z"},
          {"tool_version", "0.1.0"}};
}

// A trim with awkward values: not representable in float, tiny, negative, temperature terms.
json SampleTrim() {
  json t = NewTrim({"imu-board-07", "SN0042"}, "2024-05-01T12:34:56Z");
  t["magnetometer"] = {
      {"matrix", {1.0213456789012, 0.0123, -0.0201, 0.0123, 0.9712345678, 0.0301, -0.0201, 0.0301,
                  1.0099999999}},
      {"offset", {12.345678901, -30.5, 4.2500000001}},
      {"field_strength", 48.5},
      {"provenance", Provenance("mag")}};
  t["accelerometer"] = {
      {"matrix", {0.00059876543, 1.2e-6, -3.4e-7, 0, 0.00061234567, 2.2e-6, 0, 0, 0.0006}},
      {"offset", {32768.25, 32770.5, 32761.125}},
      {"temperature",
       {{"order", 2}, {"ref_c", 25.3}, {"coeffs", {0.1, 1e-3, -0.2, 2e-4, 0.05, -1e-38}}}},
      {"provenance", Provenance("imu")}};
  t["gyroscope"] = {{"matrix", {1.002, 0.001, -0.002, -0.001, 0.998, 0.003, 0.002, -0.003, 1.001}},
                    {"offset", {0.0123, -0.0045, 1e-40}},
                    {"temperature", {{"order", 1}, {"ref_c", -5.0}, {"coeffs", {1e-4, 2e-4, 3e-4}}}},
                    {"provenance", Provenance("imu")}};
  return t;
}

void ExpectFloatOf(float got, double want, const std::string& what) {
  const float f = static_cast<float>(want);
  uint32_t a, b;
  std::memcpy(&a, &got, 4);
  std::memcpy(&b, &f, 4);
  EXPECT_EQ(a, b) << what << ": got " << got << ", want float(" << want << ") = " << f;
}

void ExpectBundleIsFloatOf(const TrimBundle<float>& got, const TrimBundle<double>& want) {
  const SensorTrim<float>* g[] = {&got.accelerometer, &got.gyroscope, &got.magnetometer};
  const SensorTrim<double>* w[] = {&want.accelerometer, &want.gyroscope, &want.magnetometer};
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(g[i]->present, w[i]->present) << i;
    ASSERT_EQ(g[i]->temp_order, w[i]->temp_order) << i;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) ExpectFloatOf(g[i]->matrix(r, c), w[i]->matrix(r, c), "matrix");
      ExpectFloatOf(g[i]->offset(r), w[i]->offset(r), "offset");
      for (int k = 0; k < w[i]->temp_order; ++k) {
        ExpectFloatOf(g[i]->temp_coeffs(r, k), w[i]->temp_coeffs(r, k), "coeffs");
      }
    }
    if (w[i]->temp_order > 0) ExpectFloatOf(g[i]->temp_ref, w[i]->temp_ref, "ref");
  }
}

TEST(TrimExport, BlobRoundTripGivesTheFloatsOfTheJson) {
  const json t = SampleTrim();
  std::string blob;
  std::vector<std::string> notes;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, &notes).ok());
  EXPECT_TRUE(notes.empty());
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  TrimBundle<double> want;
  ASSERT_TRUE(TrimBundleFromJson(t, "T.json", &want).ok());
  ExpectBundleIsFloatOf(c.trims, want);
  ASSERT_TRUE(c.has_identity);
  EXPECT_EQ(std::string(c.identity.device_id, c.identity.device_id_size), "imu-board-07");
  EXPECT_EQ(std::string(c.identity.serial, c.identity.serial_size), "SN0042");
  EXPECT_EQ(c.identity.created_unix_s, 1714566896);
  std::string canonical;
  ASSERT_TRUE(CanonicalTrimJson(t, "T.json", &canonical).ok());
  EXPECT_EQ(c.identity.trim_id, TrimIdOf(canonical));
  // 16 container + identity (8 + 16 + 12 + 6, padded to 44) + 88 + 76 + 60.
  EXPECT_EQ(blob.size(), 16u + 44 + 88 + 76 + 60);
  // Applying the device trims agrees with the double workbench to float precision.
  const Eigen::Vector3d raw(32800.0, 32700.0, 33000.0);
  const Eigen::Vector3d a = want.accelerometer.Apply(raw, 31.0);
  const Eigen::Vector3f af = c.trims.accelerometer.Apply(raw.cast<float>(), 31.0f);
  EXPECT_LT((af.cast<double>() - a).norm(), 1e-5 * a.norm() + 1e-4);
}

TEST(TrimExport, BlobCarriesExtraSectionsAndNotesWhatItCannot) {
  json t = SampleTrim();
  t["classifier"] = {{"kind", "tree"}};
  std::string blob;
  std::vector<std::string> notes;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, &notes, {{kTrimBlobClassifierModel, "abcde"}}).ok());
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("'classifier'"), std::string::npos);
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  ASSERT_TRUE(c.classifier_model.present);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(c.classifier_model.data),
                        c.classifier_model.size),
            "abcde");
  EXPECT_FALSE(c.has_filter_params);
  EXPECT_FALSE(TrimToBlob(t, "T.json", &blob, &notes, {{kTrimBlobMagnetometer, "x"}}).ok());
}

TEST(TrimExport, ValuesThatDoNotFitAFloatAreRefused) {
  json t = SampleTrim();
  t["gyroscope"]["offset"][1] = 1e39;
  std::string blob;
  const Status s = TrimToBlob(t, "T.json", &blob, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("gyroscope.offset: value 1e+39 does not fit a float"),
            std::string::npos)
      << s.message();
  // A matrix that is regular in double but singular once in float is caught by the read-back.
  t = SampleTrim();
  t["accelerometer"]["matrix"] = {1e-20, 0, 0, 0, 1e-20, 0, 0, 0, 1e-20};
  EXPECT_FALSE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  // An invalid trim never reaches the encoder.
  t = SampleTrim();
  t.erase("device_id");
  EXPECT_FALSE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
}

TEST(TrimExport, CanonicalJsonIsStable) {
  const json t = SampleTrim();
  std::string a, b;
  ASSERT_TRUE(CanonicalTrimJson(t, "T", &a).ok());
  // Same document written with other spacing and key order.
  json shuffled = json::parse(t.dump());
  ASSERT_TRUE(CanonicalTrimJson(shuffled, "T", &b).ok());
  EXPECT_EQ(a, b);
  EXPECT_EQ(json::parse(a), t);
  EXPECT_EQ(a.back(), '\n');
  json changed = t;
  changed["magnetometer"]["provenance"]["capture"] = "other.csv";
  ASSERT_TRUE(CanonicalTrimJson(changed, "T", &b).ok());
  EXPECT_NE(TrimIdOf(a), TrimIdOf(b));
}

TEST(TrimExport, FormatFloatExactRoundTrips) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<uint32_t> bits;
  int checked = 0;
  std::vector<float> values = {0.0f, -0.0f, 1.0f, -2.5f, 0.1f, 1.02f, FLT_MAX, -FLT_MAX,
                               FLT_MIN, FLT_TRUE_MIN, 16777217.0f, 1e-40f};
  for (int i = 0; i < 20000; ++i) {
    const uint32_t u = bits(rng);
    float f;
    std::memcpy(&f, &u, 4);
    if (std::isfinite(f)) values.push_back(f);
  }
  for (float f : values) {
    const std::string s = FormatFloatExact(f);
    const float back = std::strtof(s.c_str(), nullptr);
    uint32_t a, b;
    std::memcpy(&a, &f, 4);
    std::memcpy(&b, &back, 4);
    ASSERT_EQ(a, b) << s;
    ASSERT_NE(s.find_first_of(".e"), std::string::npos) << s;
    ++checked;
  }
  EXPECT_EQ(FormatFloatExact(1.02f), "1.02");
  EXPECT_EQ(FormatFloatExact(2.0f), "2.0");
  EXPECT_EQ(FormatFloatExact(-0.0f), "-0.0");
  EXPECT_GT(checked, 19000);
}

// Collects the float literals of the static initializer in order.
std::vector<float> FloatLiterals(const std::string& header) {
  std::vector<float> out;
  const size_t start = header.find("= {");
  size_t at = start;
  while ((at = header.find('f', at)) != std::string::npos) {
    // A literal ends in 'f' preceded by a digit or '.'.
    if (at > 0 && (std::isdigit(static_cast<unsigned char>(header[at - 1])) || header[at - 1] == '.')) {
      size_t b = at;
      while (b > 0 && std::strchr("0123456789.-+e", header[b - 1]) != nullptr) --b;
      out.push_back(std::strtof(header.substr(b, at - b).c_str(), nullptr));
    }
    ++at;
  }
  return out;
}

// The floats of the C initializer in order: the three sensor trims, then the orientation-filter
// parameters by id (zeros when the blob has none).
std::vector<float> BundleFloats(const TrimBlobContents& c) {
  std::vector<float> out;
  const TrimBundle<float>& b = c.trims;
  for (const SensorTrim<float>* t : {&b.accelerometer, &b.gyroscope, &b.magnetometer}) {
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) out.push_back(t->matrix(r, k));
    for (int r = 0; r < 3; ++r) out.push_back(t->offset(r));
    out.push_back(t->temp_ref);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 2; ++k) out.push_back(t->temp_coeffs(r, k));
  }
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    out.push_back(c.has_filter_params ? c.filter_params.*(kTrimBlobFilterParamMembers<float>[i])
                                      : 0.0f);
  }
  return out;
}

TEST(TrimExport, CHeaderPrintsTheBlobFloatsExactly) {
  const json t = SampleTrim();
  std::string header, blob;
  ASSERT_TRUE(TrimToCHeader(t, "T.json", "board_trim", &header, nullptr).ok());
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  const std::vector<float> want = BundleFloats(c);
  const std::vector<float> got = FloatLiterals(header);
  ASSERT_EQ(got.size(), want.size()) << header;
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(std::memcmp(&got[i], &want[i], 4), 0) << i << ": " << got[i] << " vs " << want[i];
  }
  EXPECT_NE(header.find("static const trimlab_trim board_trim = {"), std::string::npos);
  EXPECT_NE(header.find("\"imu-board-07\", \"SN0042\", \"2024-05-01T12:34:56Z\""), std::string::npos);
  EXPECT_FALSE(TrimToCHeader(t, "T.json", "9lives", &header, nullptr).ok());
  EXPECT_FALSE(TrimToCHeader(t, "T.json", "a-b", &header, nullptr).ok());
  // Reserved words of C and C++, implementation-reserved names, standard macros, main and the
  // header's own names cannot name the struct; the default can.
  for (const char* bad : {"int", "_Bool", "restrict", "class", "and", "xor_eq", "requires",
                          "_x", "_X", "a__b", "main", "NULL", "errno", "trimlab_trim",
                          "trimlab_sensor_trim", "trimlab_filter_params", "TRIMLAB_TRIM_X_H_"}) {
    const Status s = TrimToCHeader(t, "T.json", bad, &header, nullptr);
    EXPECT_EQ(s.code(), StatusCode::kInvalidInput) << bad;
    EXPECT_NE(s.message().find(std::string("symbol '") + bad + "'"), std::string::npos) << s.message();
  }
  EXPECT_TRUE(CheckCHeaderSymbol(kDefaultCHeaderSymbol).ok());
  for (const char* good : {"board_trim", "Int", "trim7", "integer", "classic"}) {
    EXPECT_TRUE(CheckCHeaderSymbol(good).ok()) << good;
  }
  // An odd symbol is echoed escaped and cut short.
  const Status s = CheckCHeaderSymbol("\x1b[2J" + std::string(1000, 'a'));
  EXPECT_EQ(s.message().find('\x1b'), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("\\x1B[2J"), std::string::npos) << s.message();
  EXPECT_LT(s.message().size(), 300u) << s.message();
}

// A temperature order of 2^32 (0 to a 32-bit read) is refused by every export and by verify.
TEST(TrimExport, TemperatureOrderBeyondInt32IsRefused) {
  std::string blob, header, text;
  ASSERT_TRUE(TrimToBlob(SampleTrim(), "T.json", &blob, nullptr).ok());
  json t = SampleTrim();
  t["gyroscope"]["temperature"]["order"] = 4294967296LL;
  const std::string needle = "gyroscope.temperature.order: must be 0, 1 or 2 (is 4294967296)";
  std::string out = "untouched";
  Status s = TrimToBlob(t, "T.json", &out, nullptr);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  EXPECT_EQ(out, "untouched");
  s = TrimToCHeader(t, "T.json", "board_trim", &header, nullptr);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  s = CanonicalTrimJson(t, "T.json", &text);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  s = VerifyBlobAgainstTrim(blob, "B.bin", t, "T.json", nullptr);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
}

// Sections without an encoding are listed in the notes by name, escaped and cut short.
TEST(TrimExport, NotesEscapeAndShortenSectionNames) {
  json t = SampleTrim();
  const std::string name = "\x1b[31mred\x1b[0m" + std::string(1 << 20, 'k');
  t[name] = {{"x", 1}};
  std::string blob;
  std::vector<std::string> notes;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, &notes).ok());
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0].find('\x1b'), std::string::npos) << notes[0].substr(0, 100);
  EXPECT_EQ(notes[0].rfind("section '\\x1B[31mred\\x1B[0mkkk", 0), 0u) << notes[0].substr(0, 100);
  EXPECT_NE(notes[0].find("... (" + std::to_string(name.size()) + " bytes)' has no blob encoding"),
            std::string::npos)
      << notes[0].substr(0, 200);
  EXPECT_LT(notes[0].size(), 200u);
}

// Compiles the header with the system C compiler, as C99 with warnings as errors, and has the
// program print the bits of every float; they must equal the blob's.
TEST(TrimExport, CHeaderCompilesAndHoldsTheBlobFloats) {
  if (std::system("command -v cc >/dev/null 2>&1") != 0) {
    FAIL() << "no C compiler (cc) found: this check compiles the exported header";
  }
  const json t = SampleTrim();
  std::string header, blob;
  ASSERT_TRUE(TrimToCHeader(t, "T.json", "board_trim", &header, nullptr).ok());
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  const std::string dir = trimlab::testing::TempPath("trim_export_test_c");
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  std::ofstream(dir + "/board_trim.h") << header;
  std::ofstream(dir + "/main.c")
      << "#include <stdio.h>\n#include <string.h>\n#include \"board_trim.h\"\n"
         "#include \"board_trim.h\" /* the include guard holds */\n"
         "static void dump(const trimlab_sensor_trim* t) {\n"
         "  const float* f[] = {&t->matrix[0][0], &t->offset[0], &t->temp_ref_c, &t->temp_coeffs[0][0]};\n"
         "  const int n[] = {9, 3, 1, 6};\n"
         "  for (int g = 0; g < 4; ++g) for (int i = 0; i < n[g]; ++i) {\n"
         "    unsigned u; memcpy(&u, f[g] + i, 4); printf(\"%08x\\n\", u); }\n"
         "  printf(\"%d %d\\n\", t->present, t->temp_order);\n}\n"
         "int main(void) {\n"
         "  printf(\"%s %s %s %08lx\\n\", board_trim.device_id, board_trim.serial, board_trim.created, board_trim.trim_id);\n"
         "  dump(&board_trim.accelerometer); dump(&board_trim.gyroscope); dump(&board_trim.magnetometer);\n"
         "  return 0;\n}\n";
  const std::string cmd = "cc -std=c99 -Wall -Wextra -Werror -pedantic -o " + dir + "/dump " + dir +
                          "/main.c && " + dir + "/dump > " + dir + "/out.txt";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << header;
  std::ifstream in(dir + "/out.txt");
  std::string line;
  std::getline(in, line);
  TrimBlobContents c;
  ASSERT_TRUE(ReadBlob(blob, "blob", &c).ok());
  char first[128];
  std::snprintf(first, sizeof(first), "imu-board-07 SN0042 2024-05-01T12:34:56Z %08x",
                c.identity.trim_id);
  EXPECT_EQ(line, first);
  for (const SensorTrim<float>* s :
       {&c.trims.accelerometer, &c.trims.gyroscope, &c.trims.magnetometer}) {
    std::vector<float> want;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) want.push_back(s->matrix(r, k));
    for (int r = 0; r < 3; ++r) want.push_back(s->offset(r));
    want.push_back(s->temp_ref);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 2; ++k) want.push_back(s->temp_coeffs(r, k));
    for (float w : want) {
      uint32_t u;
      std::memcpy(&u, &w, 4);
      char hex[16];
      std::snprintf(hex, sizeof(hex), "%08x", u);
      ASSERT_TRUE(std::getline(in, line));
      EXPECT_EQ(line, hex);
    }
    ASSERT_TRUE(std::getline(in, line));
    EXPECT_EQ(line, std::to_string(s->present ? 1 : 0) + " " + std::to_string(s->temp_order));
  }
}

TEST(TrimExport, VerifyMatchesToFloatPrecisionAndFindsDifferences) {
  const json t = SampleTrim();
  std::string blob;
  ASSERT_TRUE(TrimToBlob(t, "T.json", &blob, nullptr).ok());
  std::vector<std::string> notes;
  Status s = VerifyBlobAgainstTrim(blob, "B.bin", t, "T.json", &notes);
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(notes.empty());

  // A change below float precision still matches (the trim id note says the JSON changed).
  json tiny = t;
  tiny["magnetometer"]["offset"][0] = 12.345678901 * (1.0 + 1e-9);
  notes.clear();
  s = VerifyBlobAgainstTrim(blob, "B.bin", tiny, "T.json", &notes);
  EXPECT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("trim id differs"), std::string::npos);

  // Two float ulps away is a mismatch that names the value.
  json off = t;
  const float f = static_cast<float>(12.345678901);
  off["magnetometer"]["offset"][0] = std::nextafter(std::nextafter(f, 100.0f), 100.0f);
  s = VerifyBlobAgainstTrim(blob, "B.bin", off, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("magnetometer.offset[0]"), std::string::npos) << s.message();

  json fewer = t;
  fewer.erase("gyroscope");
  s = VerifyBlobAgainstTrim(blob, "B.bin", fewer, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("gyroscope is in the blob but not in the trim"), std::string::npos);

  json other = t;
  other["device_id"] = "imu-board-08";
  s = VerifyBlobAgainstTrim(blob, "B.bin", other, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("device_id"), std::string::npos);

  std::string corrupt = blob;
  corrupt[30] ^= 0x10;
  s = VerifyBlobAgainstTrim(corrupt, "B.bin", t, "T.json", nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.exit_code(), 2);
  EXPECT_NE(s.message().find("B.bin: corrupt trim blob: CRC-32 mismatch"), std::string::npos)
      << s.message();
}

TEST(TrimExport, DescribeListsSectionsAndSizes) {
  std::string blob;
  ASSERT_TRUE(TrimToBlob(SampleTrim(), "T.json", &blob, nullptr).ok());
  const std::string d = DescribeBlob(blob);
  EXPECT_NE(d.find("284 bytes, 4 sections"), std::string::npos) << d;
  EXPECT_NE(d.find("0x0003 magnetometer"), std::string::npos) << d;
  EXPECT_NE(d.find("body   80 bytes,   88 with header"), std::string::npos) << d;
  EXPECT_NE(d.find("device imu-board-07, serial SN0042"), std::string::npos) << d;
}

}  // namespace
}  // namespace trimlab::calib
