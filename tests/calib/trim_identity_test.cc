// Device identity when writing trim sections: a given id that matches or fills an unidentified
// file is taken, one that differs is refused naming the file (untouched) unless replaced, and
// fields not given keep the file's; each case leaves a note where the user should know.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;

std::string TempPath(const std::string& name) {
  return trimlab::testing::TempPath("trim_identity_test_" + name);
}

json Section(double offset_x) {
  SensorTrim<double> t;
  t.present = true;
  t.offset = Eigen::Vector3d(offset_x, 0.0, 0.0);
  return SensorTrimToJson(t);
}

TrimSectionInfo Info(const std::string& device_id, const std::string& serial = "",
                     bool replace = false) {
  TrimSectionInfo info;
  info.identity = {device_id, serial};
  info.replace_identity = replace;
  info.provenance = {"mag", "cap.csv", "ellipsoid", json::object()};
  return info;
}

bool Contains(const std::vector<std::string>& notes, const std::string& needle) {
  for (const auto& n : notes) {
    if (n.find(needle) != std::string::npos) return true;
  }
  return false;
}

json Load(const std::string& path) {
  json t;
  const Status s = LoadTrimFile(path, &t);
  EXPECT_TRUE(s.ok()) << s.message();
  return t;
}

std::string Text(const std::string& path) {
  std::string text;
  EXPECT_TRUE(ReadFileToString(path, &text).ok());
  return text;
}

TEST(TrimIdentity, MergeRules) {
  const json base = NewTrim({"board-7", "S7"}, "2024-05-01T12:34:56Z");
  std::vector<std::string> notes;
  // Same identity, or only one of the fields: taken, no note.
  json t = base;
  EXPECT_TRUE(MergeTrimIdentity({"board-7", "S7"}, false, "T.json", "x", &t, &notes).ok());
  EXPECT_TRUE(MergeTrimIdentity({"board-7", ""}, false, "T.json", "x", &t, &notes).ok());
  EXPECT_TRUE(MergeTrimIdentity({"", "S7"}, false, "T.json", "x", &t, &notes).ok());
  EXPECT_EQ(t, base);
  // Nothing given: kept, with a note naming the device.
  notes.clear();
  EXPECT_TRUE(MergeTrimIdentity({}, false, "T.json", "x", &t, &notes).ok());
  EXPECT_EQ(t, base);
  EXPECT_TRUE(Contains(notes, "no --device-id given: T.json keeps device 'board-7'")) << notes[0];

  // Another device, or another serial: refused naming the file and both identities.
  Status s = MergeTrimIdentity({"board-8", ""}, false, "T.json", "the magnetometer section", &t,
                               &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.exit_code(), 2);
  EXPECT_NE(s.message().find("T.json: belongs to device 'board-7' (serial 'S7'); refusing to "
                             "write the magnetometer section for device 'board-8'"),
            std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("--force"), std::string::npos) << s.message();
  s = MergeTrimIdentity({"board-7", "S8"}, false, "T.json", "x", &t, &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("serial 'S8'"), std::string::npos) << s.message();
  EXPECT_EQ(t, base);  // a refusal changes nothing

  // Replacing: the new identity, and a note that the old sections were another device's.
  notes.clear();
  ASSERT_TRUE(MergeTrimIdentity({"board-8", "S8"}, true, "T.json", "x", &t, &notes).ok());
  EXPECT_EQ(t["device_id"], "board-8");
  EXPECT_EQ(t["serial"], "S8");
  EXPECT_TRUE(Contains(notes, "re-assigned to device 'board-8' (serial 'S8')")) << notes[0];

  // An unidentified file is adopted by the first id given, with a note.
  json u = NewTrim({}, "2024-05-01T12:34:56Z");
  notes.clear();
  ASSERT_TRUE(MergeTrimIdentity({"board-9", ""}, false, "U.json", "x", &u, &notes).ok());
  EXPECT_EQ(u["device_id"], "board-9");
  EXPECT_FALSE(u.contains("serial"));
  EXPECT_TRUE(Contains(notes, "U.json was \"unidentified\": it now belongs to device 'board-9'"));
  // A serial fills a file without one.
  ASSERT_TRUE(MergeTrimIdentity({"board-9", "S9"}, false, "U.json", "x", &u, &notes).ok());
  EXPECT_EQ(u["serial"], "S9");
  // Still unidentified: a note says how to name it.
  json v = NewTrim({}, "2024-05-01T12:34:56Z");
  notes.clear();
  ASSERT_TRUE(MergeTrimIdentity({}, false, "V.json", "x", &v, &notes).ok());
  EXPECT_TRUE(Contains(notes, "V.json is \"unidentified\""));
}

TEST(TrimIdentity, GivenStringsAreChecked) {
  EXPECT_TRUE(CheckTrimIdentity({}).ok());
  EXPECT_TRUE(CheckTrimIdentity({"imu-board-07", "SN 0042"}).ok());
  Status s = CheckTrimIdentity({"board\t7", ""}, "--device-id", "--serial");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--device-id: may hold printable ASCII only"), std::string::npos)
      << s.message();
  s = CheckTrimIdentity({"b", std::string(65, 's')}, "--device-id", "--serial");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--serial: must have 1 to 64 characters (has 65)"), std::string::npos)
      << s.message();
  s = CheckTrimIdentity({kUnidentifiedDevice, ""}, "--device-id");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("reserved"), std::string::npos) << s.message();
  EXPECT_FALSE(CheckTrimIdentity({"a\"b", ""}).ok());
}

TEST(TrimIdentity, WritesKeepRefuseOrReassignTheFile) {
  const std::string path = TempPath("write.json");
  std::remove(path.c_str());
  std::vector<std::string> notes;
  // A new file without an id: "unidentified", and a note.
  ASSERT_TRUE(WriteTrimSection(path, "magnetometer", Section(1.0), Info(""), &notes).ok());
  EXPECT_EQ(Load(path)["device_id"], kUnidentifiedDevice);
  EXPECT_TRUE(Contains(notes, "is \"unidentified\""));
  // Naming it adopts the file (the magnetometer section stays).
  notes.clear();
  ASSERT_TRUE(WriteTrimSection(path, "gyroscope", Section(2.0), Info("board-7", "S7"), &notes).ok());
  json t = Load(path);
  EXPECT_EQ(t["device_id"], "board-7");
  EXPECT_EQ(t["serial"], "S7");
  EXPECT_TRUE(t.contains("magnetometer"));
  EXPECT_TRUE(Contains(notes, "it now belongs to device 'board-7'"));

  // The ahead-of-time check and the write both refuse another device; the file stays as it was.
  const std::string before = Text(path);
  Status s = CheckTrimWriteIdentity(path, "the accelerometer section", Info("board-8"), nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path + ": belongs to device 'board-7'"), std::string::npos)
      << s.message();
  s = WriteTrimSections(path, json{{"accelerometer", Section(3.0)}, {"gyroscope", Section(4.0)}},
                        Info("board-8"), &notes);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("the accelerometer and gyroscope sections for device 'board-8'"),
            std::string::npos)
      << s.message();
  EXPECT_EQ(Text(path), before);

  // With replace, both sections land in one write and the file is board-8's; the serial given
  // before is kept (not given now), the older sections too.
  notes.clear();
  ASSERT_TRUE(WriteTrimSections(path, json{{"accelerometer", Section(3.0)}, {"gyroscope", Section(4.0)}},
                                Info("board-8", "", true), &notes)
                  .ok());
  t = Load(path);
  EXPECT_EQ(t["device_id"], "board-8");
  EXPECT_EQ(t["serial"], "S7");
  EXPECT_EQ(t["gyroscope"]["offset"][0], 4.0);
  EXPECT_EQ(t["accelerometer"]["provenance"]["capture"], "cap.csv");
  EXPECT_TRUE(t.contains("magnetometer"));
  EXPECT_TRUE(Contains(notes, "re-assigned to device 'board-8'"));

  // A missing file and a file that is no trim pass the ahead-of-time check (the write refuses
  // the latter itself).
  EXPECT_TRUE(CheckTrimWriteIdentity(TempPath("none.json"), "x", Info("board-8"), nullptr).ok());
  const std::string other = TempPath("other.json");
  ASSERT_TRUE(WriteFileAtomically(other, "not a trim\n").ok());
  EXPECT_TRUE(CheckTrimWriteIdentity(other, "x", Info("board-8"), nullptr).ok());
  EXPECT_FALSE(WriteTrimSection(other, "gyroscope", Section(1.0), Info("board-8")).ok());
  EXPECT_EQ(Text(other), "not a trim\n");
  // Bad identity strings never reach a file.
  std::remove(path.c_str());
  s = WriteTrimSection(path, "gyroscope", Section(1.0), Info("bad\x01id"));
  EXPECT_FALSE(s.ok());
  std::string text;
  EXPECT_FALSE(ReadFileToString(path, &text).ok());
}

// Companion files (the job's report) are written with the trim or not at all: a refused trim
// write leaves an existing report untouched, an accepted one replaces both.
TEST(TrimIdentity, CompanionFilesAreWrittenWithTheTrimOrNotAtAll) {
  const std::string trim = TempPath("companion.json"), report = TempPath("companion.html");
  std::remove(trim.c_str());
  ASSERT_TRUE(WriteTrimSection(trim, "magnetometer", Section(1.0), Info("board-1")).ok());
  ASSERT_TRUE(WriteFileAtomically(report, "old report").ok());
  TrimSectionInfo other = Info("board-2");
  other.companions.push_back({report, "new report"});
  EXPECT_FALSE(WriteTrimSection(trim, "magnetometer", Section(2.0), other).ok());
  std::string text;
  ASSERT_TRUE(ReadFileToString(report, &text).ok());
  EXPECT_EQ(text, "old report");
  TrimSectionInfo same = Info("board-1");
  same.companions.push_back({report, "new report"});
  ASSERT_TRUE(WriteTrimSection(trim, "magnetometer", Section(2.0), same).ok());
  ASSERT_TRUE(ReadFileToString(report, &text).ok());
  EXPECT_EQ(text, "new report");
  json t;
  ASSERT_TRUE(LoadTrimFile(trim, &t).ok());
  EXPECT_EQ(t["magnetometer"]["offset"][0], 2.0);
  std::remove(trim.c_str());
  std::remove(report.c_str());
}

}  // namespace
}  // namespace trimlab::calib
