// The POSES.csv reader: the schema, line-numbered errors, the old imu form (ux,uy,uz without
// start,end) read only when allowed and with a deprecation note.
#include "trimlab/datasets/poses.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "common/temp_dir.h"
#include "trimlab/datasets/atomic_file.h"

namespace trimlab::datasets {
namespace {

TEST(ParsePosesCsv, RefusesMalformedTablesNamingTheLine) {
  std::vector<Pose> poses;
  struct Case {
    const char* text;
    const char* expect;
  };
  const Case cases[] = {
      {"start,end,ux,uy\n0,1,0,0\n", "missing column 'uz'"},
      {"start,end,ux,uy,uz,name\n0,1,0,0,1,2\n", "P.csv:1: unknown column 'name'"},
      {"start,end,ux,uy,uz,mx\n0,1,0,0,1,2\n", "P.csv:1: a field direction needs all three"},
      {"start,end,ux,uy,uz\n0,1,0,0,1\n\n2,1,0,0,1\n", "P.csv:4: the interval must have end > start"},
      {"start,end,ux,uy,uz\n# c\n0,1,0,0,0\n", "P.csv:3: the up direction ux,uy,uz is zero"},
      {"start,end,ux,uy,uz\n0,1,0,0,x\n", "P.csv:2: column 'uz': 'x' is not a number"},
      {"start,end,ux,uy,uz\n0,1,0,0\n", "P.csv:2: expected 5 fields"},
      {"start,end,ux,uy,uz,mx,my,mz\n0,1,0,0,1,0,0,-2\n", "P.csv:2: the field direction mx,my,mz is parallel"},
      {"start,end,ux,uy,uz\n", "header only"},
  };
  for (const Case& c : cases) {
    const Status s = ParsePosesCsv(c.text, "P.csv", &poses);
    EXPECT_EQ(s.code(), StatusCode::kInvalidInput) << c.text;
    EXPECT_NE(s.message().find(c.expect), std::string::npos) << s.message();
  }
  ASSERT_TRUE(ParsePosesCsv("start,end,ux,uy,uz,mx,my,mz\n0,1,0,0,2,0,0,0\n1,2,1,0,0,0,1,-1\n",
                            "P.csv", &poses).ok());
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_FALSE(poses[0].has_field);
  EXPECT_TRUE(poses[1].has_field);
  EXPECT_LT((poses[0].up - Eigen::Vector3d::UnitZ()).norm(), 1e-15);
  EXPECT_LT((poses[1].field - Eigen::Vector3d(0, 1, -1).normalized()).norm(), 1e-15);
}

TEST(ParsePosesCsv, ReadsIntervalsDirectionsAndLinesPastComments) {
  std::vector<Pose> poses;
  std::vector<std::string> notes;
  ASSERT_TRUE(ParsePosesCsv("# fixture A\nstart,end,ux,uy,uz\n\n0.5,2.5,0,0,-3\n4,6,0,1,0\n",
                            "P.csv", &poses, {}, &notes)
                  .ok());
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_TRUE(notes.empty());
  EXPECT_EQ(poses[0].line, 4);
  EXPECT_EQ(poses[1].line, 5);
  EXPECT_TRUE(poses[0].has_interval);
  EXPECT_DOUBLE_EQ(poses[0].start_s, 0.5);
  EXPECT_DOUBLE_EQ(poses[1].end_s, 6.0);
  EXPECT_LT((poses[0].up - Eigen::Vector3d(0, 0, -1)).norm(), 1e-15);
  EXPECT_FALSE(poses[1].has_field);
}

TEST(ParsePosesCsv, OldFormWithoutIntervalsOnlyWhenAllowedAndWithANote) {
  const std::string old_form = "ux,uy,uz\n0,0,1\n1,0,0\n";
  std::vector<Pose> poses;
  const Status refused = ParsePosesCsv(old_form, "P.csv", &poses);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidInput);
  EXPECT_NE(refused.message().find("P.csv:1: the interval of each pose needs both columns start,end"),
            std::string::npos)
      << refused.message();
  PosesReadOptions allow;
  allow.allow_without_interval = true;
  std::vector<std::string> notes;
  ASSERT_TRUE(ParsePosesCsv(old_form, "P.csv", &poses, allow, &notes).ok());
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_FALSE(poses[0].has_interval);
  EXPECT_LT((poses[1].up - Eigen::Vector3d::UnitX()).norm(), 1e-15);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("deprecated"), std::string::npos) << notes[0];
  // Only one of start,end is an error even when the old form is allowed.
  const Status half = ParsePosesCsv("start,ux,uy,uz\n0,0,0,1\n", "P.csv", &poses, allow);
  EXPECT_EQ(half.code(), StatusCode::kInvalidInput);
  EXPECT_NE(half.message().find("P.csv:1:"), std::string::npos) << half.message();
}

TEST(ReadPosesCsv, ReadsAFileAndNamesItInErrors) {
  const std::string path = trimlab::testing::TempPath("poses.csv");
  ASSERT_TRUE(WriteFileAtomically(path, "start,end,ux,uy,uz\n0,1,0,0,1\n2,1,1,0,0\n").ok());
  std::vector<Pose> poses;
  const Status s = ReadPosesCsv(path, &poses);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find(path + ":3: the interval must have end > start"), std::string::npos)
      << s.message();
  const Status missing = ReadPosesCsv(trimlab::testing::TempPath("absent.csv"), &poses);
  EXPECT_EQ(missing.code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace trimlab::datasets
