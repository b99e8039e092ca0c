// Device identity through `trimlab mag` and `trimlab imu`: --device-id/--serial reach the trim
// file (and the blob), another device's file is refused with exit 2 before the fit and left
// untouched unless --force re-assigns it, and a run without an id keeps the file's with a note.
#include <cstdio>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::testing {
namespace {

std::string Simulated(const std::string& scenario, uint64_t seed, double duration_s, int poses) {
  sim::SimConfig config;
  EXPECT_TRUE(sim::ScenarioConfig(scenario, seed, &config).ok());
  if (duration_s > 0) config.motion.duration_s = duration_s;
  if (poses > 0) {
    config.motion.num_poses = poses;
    config.motion.initial_rest_s = 30.0;
  }
  Capture capture;
  sim::SimTruth truth;
  EXPECT_TRUE(sim::Simulate(config, &capture, &truth).ok());
  const std::string path = TempPath("identity_" + scenario + ".csv");
  EXPECT_TRUE(WriteCaptureCsv(path, capture).ok());
  return path;
}

const std::string& MagCapture() {
  static const std::string path = Simulated("mag-tumble", 31, 20.0, 0);
  return path;
}

const std::string& ImuCapture() {
  static const std::string path = Simulated("imu-poses-counts", 2, 0.0, 20);
  return path;
}

nlohmann::json Load(const std::string& path) {
  nlohmann::json j;
  const Status s = calib::LoadTrimFile(path, &j);
  EXPECT_TRUE(s.ok()) << s.message();
  return j;
}

TEST(TrimIdentityCli, MagWritesKeepsRefusesAndReassigns) {
  const std::string out = TempPath("identity_mag.json");
  std::remove(out.c_str());
  CliResult r = RunCli("mag --input " + MagCapture() + " --output " + out +
                       " --device-id board-7 --serial SN0007");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out.find("no --device-id"), std::string::npos) << r.out;
  nlohmann::json t = Load(out);
  EXPECT_EQ(t["device_id"], "board-7");
  EXPECT_EQ(t["serial"], "SN0007");

  // The identity reaches the blob.
  const std::string blob = TempPath("identity_mag.bin");
  ASSERT_EQ(RunCli("export --trim " + out + " --format blob --output " + blob).exit_code, 0);
  r = RunCli("verify --blob " + blob + " --trim " + out);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("device board-7, serial SN0007"), std::string::npos) << r.out;

  // No id: the file's is kept, and a note says so.
  r = RunCli("mag --input " + MagCapture() + " --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("note: no --device-id given: " + out + " keeps device 'board-7'"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(Load(out)["device_id"], "board-7");

  // Another device: exit 2 before the fit, naming the file; the file is untouched.
  const std::string before = ReadText(out);
  r = RunCli("mag --input " + MagCapture() + " --output " + out + " --device-id board-8");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(out + ": belongs to device 'board-7' (serial 'SN0007'); refusing to write "
                             "the magnetometer section for device 'board-8'"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("fit error"), std::string::npos) << "the fit ran first:\n" << r.out;
  EXPECT_EQ(ReadText(out), before);
  // Another serial of the same device id is another device too.
  r = RunCli("mag --input " + MagCapture() + " --output " + out +
             " --device-id board-7 --serial SN0008");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_EQ(ReadText(out), before);

  // --force re-assigns the file, with a note.
  r = RunCli("mag --input " + MagCapture() + " --output " + out + " --device-id board-8 --force");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("re-assigned to device 'board-8'"), std::string::npos) << r.out;
  t = Load(out);
  EXPECT_EQ(t["device_id"], "board-8");
  EXPECT_EQ(t["serial"], "SN0007");  // not given: kept

  // Malformed ids are usage errors.
  r = RunCli("mag --input " + MagCapture() + " --output " + out + " --device-id 'a\"b'");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("--device-id: may hold printable ASCII only"), std::string::npos) << r.out;
  r = RunCli("mag --input " + MagCapture() + " --output " + out + " --device-id unidentified");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  r = RunCli("mag --input " + MagCapture() + " --output " + out + " --serial " +
             std::string(65, 's'));
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_EQ(Load(out)["device_id"], "board-8");
}

TEST(TrimIdentityCli, ImuJoinsTheDevicesFileAndRefusesAnother) {
  const std::string out = TempPath("identity_imu.json");
  std::remove(out.c_str());
  // A new file without an id is "unidentified", with a note.
  CliResult r = RunCli("imu --input " + ImuCapture() + " --output " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("no --device-id given: " + out + " is \"unidentified\""), std::string::npos)
      << r.out;
  EXPECT_EQ(Load(out)["device_id"], calib::kUnidentifiedDevice);

  // Naming it adopts the file (the note says the earlier sections come along).
  r = RunCli("imu --input " + ImuCapture() + " --output " + out + " --device-id board-7");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("was \"unidentified\": it now belongs to device 'board-7'"),
            std::string::npos)
      << r.out;
  nlohmann::json t = Load(out);
  EXPECT_EQ(t["device_id"], "board-7");
  EXPECT_TRUE(t.contains("accelerometer") && t.contains("gyroscope"));

  // Another device: exit 2 before the fit, file untouched.
  const std::string before = ReadText(out);
  r = RunCli("imu --input " + ImuCapture() + " --output " + out + " --device-id board-9");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(out + ": belongs to device 'board-7'; refusing to write the accelerometer "
                             "and gyroscope sections for device 'board-9'"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("static intervals"), std::string::npos) << "the fit ran first:\n" << r.out;
  EXPECT_EQ(ReadText(out), before);

  // --force re-assigns it.
  r = RunCli("imu --quiet --input " + ImuCapture() + " --output " + out +
             " --device-id board-9 --serial S9 --force");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  t = Load(out);
  EXPECT_EQ(t["device_id"], "board-9");
  EXPECT_EQ(t["serial"], "S9");
}

TEST(TrimIdentityCli, ConvertTakesTheSharedFlags) {
  const std::string param = TempPath("identity.param");
  WriteText(param, "COMPASS_OFS_X,10\nCOMPASS_OFS_Y,-20\nCOMPASS_OFS_Z,5\n");
  const std::string out = TempPath("identity_convert.json");
  CliResult r = RunCli("convert --from ardupilot --input " + param + " --output " + out +
                       " --device-id board-3 --serial S3");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json t = Load(out);
  EXPECT_EQ(t["device_id"], "board-3");
  EXPECT_EQ(t["serial"], "S3");
  r = RunCli("convert --from ardupilot --input " + param + " --output " + out +
             " --device-id ' board'");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("--device-id: must not start or end with a space"), std::string::npos)
      << r.out;
  // The identity flags belong to commands that write trims.
  EXPECT_EQ(RunCli("export --trim " + out + " --format json --output " + out + " --device-id x")
                .exit_code,
            2);
}

// convert --from replaces the whole output file: another device's trim file is refused (exit 2,
// file untouched) unless --force, as mag and imu refuse; the same device, an unidentified trim
// and a new file pass; without --device-id a named device's file is refused too.
TEST(TrimIdentityCli, ConvertFromRefusesAnotherDevicesFile) {
  const std::string param = TempPath("identity_from.param");
  WriteText(param, "COMPASS_OFS_X,10\nCOMPASS_OFS_Y,-20\nCOMPASS_OFS_Z,5\n");
  const std::string out = TempPath("identity_from.json");
  CliResult r = RunCli("convert --from ardupilot --input " + param + " --output " + out +
                       " --device-id board-3 --serial S3");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string before = ReadText(out);
  // Another device, another serial, or no device at all: refused, the file left as it was.
  for (const std::string flags : {" --device-id board-4", " --device-id board-3 --serial S4", ""}) {
    r = RunCli("convert --from ardupilot --input " + param + " --output " + out + flags);
    EXPECT_EQ(r.exit_code, 2) << flags << "\n" << r.out;
    EXPECT_NE(r.out.find(out + ": belongs to device 'board-3' (serial 'S3'); refusing to replace it"),
              std::string::npos)
        << r.out;
    EXPECT_EQ(ReadText(out), before);
  }
  // The same device: replaced.
  r = RunCli("convert --from ardupilot --input " + param + " --output " + out +
             " --device-id board-3 --serial S3");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  // --force replaces another device's file, saying so.
  r = RunCli("convert --from ardupilot --input " + param + " --output " + out +
             " --device-id board-4 --force");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("belonged to device 'board-3' (serial 'S3') and is replaced by a trim for "
                       "device 'board-4' (--force)"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(Load(out)["device_id"], "board-4");
  // An unidentified trim may be replaced by anyone.
  const std::string anon = TempPath("identity_from_anon.json");
  ASSERT_EQ(RunCli("convert --from ardupilot --input " + param + " --output " + anon).exit_code, 0);
  r = RunCli("convert --from ardupilot --input " + param + " --output " + anon + " --device-id b5");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(Load(anon)["device_id"], "b5");
}

}  // namespace
}  // namespace trimlab::testing
