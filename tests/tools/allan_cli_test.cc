// trimlab allan: a synthetic static log through the CLI (noise densities recovered, NOISE.json and
// the report written), count conversion, and exit 2 without touching the outputs for logs that
// are too short, broken by a gap, without static columns, or asked for taus they cannot give.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "trimlab/estimators/types.h"

namespace trimlab::testing {
namespace {

// White noise of density `gyro_density` (rad/s/sqrt(Hz)) and `accel_density` (m/s^2/sqrt(Hz))
// at 100 Hz, `rows` samples; `gap_at` >= 0 skips 0.3 s of time there; `scale` divides the
// samples (raw counts when > 1).
std::string StaticLog(const std::string& name, int rows, double gyro_density,
                      double accel_density, int gap_at = -1, double scale = 1.0) {
  std::mt19937_64 rng(99);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double rate = 100.0;
  std::string text = "t,gx,gy,gz,ax,ay,az\n";
  char line[256];
  double t = 0;
  for (int i = 0; i < rows; ++i) {
    if (i == gap_at) t += 0.3;
    double v[6];
    for (int k = 0; k < 6; ++k) {
      const double d = k < 3 ? gyro_density : accel_density;
      v[k] = (d * std::sqrt(rate) * n01(rng) + (k == 5 ? 9.81 : 0.0)) / scale;
    }
    std::snprintf(line, sizeof(line), "%.4f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", t, v[0], v[1], v[2],
                  v[3], v[4], v[5]);
    text += line;
    t += 1 / rate;
  }
  const std::string path = TempPath(name);
  WriteText(path, text);
  return path;
}

TEST(AllanCliTest, RecoversTheNoiseDensitiesAndWritesBothFiles) {
  const std::string cap = StaticLog("static.csv", 60000, 3e-3, 2e-3);
  const std::string out = TempPath("noise.json"), report = TempPath("noise.html");
  const CliResult r =
      RunCli("allan --input '" + cap + "' --output '" + out + "' --report '" + report + "'");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json doc = nlohmann::json::parse(ReadText(out));
  EXPECT_EQ(doc["format"], "trimlab-noise");
  EXPECT_EQ(doc["samples"], 60000);
  EXPECT_NEAR(doc["duration_s"].get<double>(), 600.0, 0.1);
  const double truth[2] = {3e-3, 2e-3};
  const char* sections[2] = {"gyroscope", "accelerometer"};
  for (int s = 0; s < 2; ++s) {
    const auto& n = doc[sections[s]]["noise_density"];
    for (int k = 0; k < 3; ++k) {
      const double v = n["value"][k], sigma = n["sigma"][k];
      EXPECT_LT(std::fabs(v - truth[s]), 3 * sigma) << sections[s] << k << ": " << v;
      EXPECT_EQ(n["tau_range_s"][k].size(), 2u);
    }
    EXPECT_FALSE(doc[sections[s]]["random_walk"]["supported"][0].get<bool>());
  }
  EXPECT_EQ(doc["accelerometer"]["noise_density"]["unit"], "m/s^2/sqrt(Hz)");
  const std::string html = ReadText(report);
  EXPECT_NE(html.find("Allan"), std::string::npos);
  EXPECT_NE(html.find("not supported by this log"), std::string::npos);
}

TEST(AllanCliTest, SimulatedStaticLogGivesTheSimulatorsNoise) {
  const std::string cap = TempPath("sim.csv"), truth = TempPath("truth.json");
  const std::string out = TempPath("sim_noise.json");
  ASSERT_EQ(RunCli("simulate --scenario static-long --seed 5 --output '" + cap + "' --truth '" +
                   truth + "'").exit_code, 0);
  const CliResult r = RunCli("allan --input '" + cap + "' --output '" + out + "'");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json t = nlohmann::json::parse(ReadText(truth));
  const nlohmann::json doc = nlohmann::json::parse(ReadText(out));
  for (const char* s : {"gyroscope", "accelerometer"}) {
    const nlohmann::json& sensor = t["sensors"][s];
    for (int k = 0; k < 3; ++k) {
      const auto& n = doc[s]["noise_density"];
      const double n_true = sensor["noise_density"].is_array() ? sensor["noise_density"][k].get<double>()
                                                               : sensor["noise_density"].get<double>();
      EXPECT_LT(std::fabs(n["value"][k].get<double>() - n_true), 3 * n["sigma"][k].get<double>())
          << s << k << " N " << n["value"][k] << " truth " << n_true;
      const auto& w = doc[s]["random_walk"];
      if (!w["supported"][k].get<bool>()) continue;  // a 10 min log may not show the walk
      const double k_true = sensor["bias_random_walk"].is_array()
                                ? sensor["bias_random_walk"][k].get<double>()
                                : sensor["bias_random_walk"].get<double>();
      EXPECT_LT(std::fabs(w["value"][k].get<double>() - k_true), 3 * w["sigma"][k].get<double>())
          << s << k << " K " << w["value"][k] << " truth " << k_true;
    }
  }
}

TEST(AllanCliTest, ConvertsCountsWithTheSensitivities) {
  // 131 counts per deg/s and 16384 counts per g, as an MPU-6050 at its finest ranges.
  const double gyro_count = trimlab::kRadPerDeg / 131.0, accel_count = 9.80665 / 16384;
  const std::string cap = StaticLog("counts.csv", 30000, 3e-3, 2e-3, -1, 1.0);
  const std::string raw = TempPath("raw.csv");
  {
    // The same log in counts: gyro columns divided by the gyro count, accel by the accel count.
    std::string text = ReadText(cap), outt;
    std::istringstream in(text);
    std::string row;
    std::getline(in, row);
    outt = "t,gx[counts],gy[counts],gz[counts],ax[counts],ay[counts],az[counts]\n";
    while (std::getline(in, row)) {
      double v[7];
      if (std::sscanf(row.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3],
                      &v[4], &v[5], &v[6]) != 7) {
        continue;
      }
      char line[256];
      std::snprintf(line, sizeof(line), "%.4f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", v[0],
                    v[1] / gyro_count, v[2] / gyro_count, v[3] / gyro_count, v[4] / accel_count,
                    v[5] / accel_count, v[6] / accel_count);
      outt += line;
    }
    WriteText(raw, outt);
  }
  const std::string si = TempPath("si.json"), counts = TempPath("counts.json");
  ASSERT_EQ(RunCli("allan --input '" + cap + "' --output '" + si + "'").exit_code, 0);
  const CliResult r = RunCli("allan --input '" + raw + "' --output '" + counts +
                             "' --gyro-lsb-per-dps 131 --accel-lsb-per-g 16384");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json a = nlohmann::json::parse(ReadText(si));
  const nlohmann::json b = nlohmann::json::parse(ReadText(counts));
  EXPECT_EQ(b["gyroscope"]["rate_unit"], "rad/s");
  for (const char* s : {"gyroscope", "accelerometer"}) {
    const double va = a[s]["noise_density"]["value"][0], vb = b[s]["noise_density"]["value"][0];
    EXPECT_NEAR(vb / va, 1.0, 1e-4) << s;
  }
  // Without the sensitivities the figures stay in counts, and say so.
  const std::string plain = TempPath("plain.json");
  ASSERT_EQ(RunCli("allan --input '" + raw + "' --output '" + plain + "'").exit_code, 0);
  const nlohmann::json c = nlohmann::json::parse(ReadText(plain));
  EXPECT_EQ(c["gyroscope"]["noise_density"]["unit"], "counts/sqrt(Hz)");
}

// Each bad log exits 2 naming the file, leaves an existing NOISE.json as it was, writes no report.
void ExpectRefused(const std::string& cap, const std::string& extra, const std::string& needle) {
  const std::string out = TempPath("kept.json"), report = TempPath("never.html");
  WriteText(out, "previous contents\n");
  const CliResult r = RunCli("allan --input '" + cap + "' --output '" + out + "' --report '" +
                             report + "' " + extra);
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find(cap), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(out), "previous contents\n");
  EXPECT_FALSE(Exists(report));
}

TEST(AllanCliTest, TooShortLogExits2AndWritesNothing) {
  ExpectRefused(StaticLog("short.csv", 60, 3e-3, 2e-3), "", "too few");
}

TEST(AllanCliTest, LogWithAGapExits2AndWritesNothing) {
  ExpectRefused(StaticLog("gap.csv", 20000, 3e-3, 2e-3, 12345), "", "gap");
}

TEST(AllanCliTest, TauRangeBeyondTheLogExits2AndWritesNothing) {
  ExpectRefused(StaticLog("range.csv", 20000, 3e-3, 2e-3), "--tau-max 150", "tau up to");
}

TEST(AllanCliTest, LogWithoutStaticColumnsExits2AndWritesNothing) {
  const std::string cap = TempPath("mag.csv");
  std::string text = "t,mx,my,mz\n";
  for (int i = 0; i < 500; ++i) text += std::to_string(i * 0.01) + ",20,5,-40\n";
  WriteText(cap, text);
  ExpectRefused(cap, "", "gx gy gz");
}

}  // namespace
}  // namespace trimlab::testing
