// FILTER.json: every parameter round-trips by name with its unit; degrees convert; unknown
// names, wrong units, wrong format and impossible values are errors naming the problem.
#include "trimlab/calib/filter_params.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

TEST(FilterParams, RoundTripsEveryParameter) {
  OrientationFilterParams<double> p;
  double v = 0.5;
  for (const auto& e : FilterParamTable()) {
    p.*(e.member) = std::min(v, e.spec->max);  // distinct positive values, within the range
    v += 0.25;
  }
  const nlohmann::json j = FilterParamsToJson(p);
  OrientationFilterParams<double> q;
  ASSERT_TRUE(FilterParamsFromJson(j, "mem", &q).ok());
  for (const auto& e : FilterParamTable()) EXPECT_EQ(q.*(e.member), p.*(e.member)) << e.name;
  EXPECT_EQ(j["params"]["gyro_noise_density"]["unit"], "rad/s/sqrt(Hz)");
  EXPECT_EQ(j["params"]["mag_noise"]["unit"], "uT");
  EXPECT_EQ(FilterParamTable().size(), j["params"].size());
}

TEST(FilterParams, UnitsNumbersAndDefaults) {
  const nlohmann::json j = nlohmann::json::parse(R"js({"format": "trimlab-filter", "version": 1,
    "params": {"mag_dip_threshold": {"value": 15, "unit": "deg"}, "accel_noise": 0.4,
               "gyro_noise_density": {"value": 0.001, "unit": "rad/s/sqrt(Hz)"}}})js");
  OrientationFilterParams<double> p;
  ASSERT_TRUE(FilterParamsFromJson(j, "f.json", &p).ok());
  EXPECT_NEAR(p.mag_dip_threshold, 15.0 * trimlab::kRadPerDeg, 1e-15);
  EXPECT_EQ(p.accel_noise, 0.4);
  EXPECT_EQ(p.gyro_noise_density, 0.001);
  EXPECT_EQ(p.mag_noise, OrientationFilterParams<double>().mag_noise);  // untouched default
}

TEST(FilterParams, ErrorsNameTheProblem) {
  OrientationFilterParams<double> p;
  auto check = [&](const char* text, const char* needle) {
    const Status s = FilterParamsFromJson(nlohmann::json::parse(text), "f.json", &p);
    EXPECT_FALSE(s.ok()) << text;
    EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  };
  check(R"js({"format": "trimlab-trim", "version": 1})js", "format");
  check(R"js({"format": "trimlab-filter", "version": 2})js", "version");
  check(R"js({"format": "trimlab-filter", "version": 1, "params": {"gyro_noise": 1}})js", "gyro_noise");
  check(R"js({"format": "trimlab-filter", "version": 1, "params": {"mag_noise": {"value": 1, "unit": "G"}}})js",
        "unit");
  check(R"js({"format": "trimlab-filter", "version": 1, "params": {"accel_noise": -1}})js", "accel_noise");
  check(R"js({"format": "trimlab-filter", "version": 1, "params": {"accel_noise": "big"}})js", "accel_noise");
}

// Every parameter has a finite range from the one table; a value outside it is refused naming
// the parameter, the value and the range (1e300 was accepted once and made fuse write NaN).
TEST(FilterParams, ValuesOutsideTheRangeAreRefused) {
  OrientationFilterParams<double> p;
  const OrientationFilterParams<double> before = p;
  Status s = FilterParamsFromJson(nlohmann::json::parse(R"js({"format": "trimlab-filter",
    "version": 1, "params": {"gyro_noise_density": 1e300}})js"), "f.json", &p);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("f.json: params.gyro_noise_density: value 1e+300 is outside its "
                             "range [1e-09, 1] rad/s/sqrt(Hz)"),
            std::string::npos)
      << s.message();
  EXPECT_EQ(p.gyro_noise_density, before.gyro_noise_density);
  // Angles name the range in degrees too; a value in degrees is checked after conversion.
  s = FilterParamsFromJson(nlohmann::json::parse(R"js({"format": "trimlab-filter", "version": 1,
    "params": {"declination": {"value": 181, "unit": "deg"}}})js"), "f.json", &p);
  EXPECT_NE(s.message().find("declination: value 3.159045946 is outside its range "
                             "[-3.141592654, 3.141592654] rad ([-180, 180] deg)"),
            std::string::npos)
      << s.message();
  EXPECT_TRUE(FilterParamsFromJson(nlohmann::json::parse(R"js({"format": "trimlab-filter",
    "version": 1, "params": {"declination": {"value": 180, "unit": "deg"}}})js"), "f.json", &p).ok());
  // Each parameter at its limits is accepted and just beyond them refused.
  for (const auto& e : FilterParamTable()) {
    for (double v : {e.spec->min, e.spec->max}) {
      OrientationFilterParams<double> q;
      EXPECT_TRUE(FilterParamsFromJson({{"format", kFilterFormat}, {"version", kFilterVersion},
                                        {"params", {{e.name, v}}}}, "f", &q).ok())
          << e.name << " = " << v;
      EXPECT_EQ(q.*(e.member), v);
    }
    for (double v : {e.spec->min - 1e-3 * (1 + std::fabs(e.spec->min)),
                     e.spec->max + 1e-3 * (1 + std::fabs(e.spec->max)), 1e300, -1e300}) {
      OrientationFilterParams<double> q;
      const Status bad = FilterParamsFromJson(
          {{"format", kFilterFormat}, {"version", kFilterVersion}, {"params", {{e.name, v}}}}, "f", &q);
      EXPECT_FALSE(bad.ok()) << e.name << " = " << v;
      EXPECT_NE(bad.message().find(std::string("params.") + e.name + ": value"), std::string::npos)
          << bad.message();
    }
  }
}

// A name echoed from the file is escaped and cut short: no terminal escape sequence reaches the
// terminal, and a huge key does not become a huge message.
TEST(FilterParams, UnknownNamesAreEchoedSafely) {
  OrientationFilterParams<double> p;
  const std::string key = "\x1b]0;owned\x07\x1b[2J" + std::string(1 << 20, 'x');
  nlohmann::json j = {{"format", kFilterFormat}, {"version", kFilterVersion},
                      {"params", {{key, 1}}}};
  const Status s = FilterParamsFromJson(j, "f.json", &p);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().find('\x1b'), std::string::npos);
  EXPECT_EQ(s.message().find('\x07'), std::string::npos);
  EXPECT_NE(s.message().find("params.\\x1B]0;owned\\x07\\x1B[2J"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("... (" + std::to_string(key.size()) + " bytes): unknown parameter"),
            std::string::npos)
      << s.message();
  EXPECT_LT(s.message().size(), 200u);
}

// The documentation tables are the parameter table: docs/filters.md ("Parameters") and
// docs/trim-format.md (parameter ids) hold exactly what FilterParamDocTable and
// FilterParamBlobIdDocTable generate from it. On a change, paste the table printed here.
TEST(FilterParams, DocsTablesAreGeneratedFromTheTable) {
  const auto read = [](const std::string& rel) {
    std::string text;
    EXPECT_TRUE(ReadFileToString(std::string(TRIMLAB_SOURCE_DIR) + "/" + rel, &text).ok()) << rel;
    return text;
  };
  const std::string filters = read("docs/filters.md"), format = read("docs/trim-format.md");
  EXPECT_NE(filters.find(FilterParamDocTable()), std::string::npos)
      << "docs/filters.md: replace the parameter table with\n" << FilterParamDocTable();
  EXPECT_NE(format.find(FilterParamBlobIdDocTable()), std::string::npos)
      << "docs/trim-format.md: replace the parameter id table with\n" << FilterParamBlobIdDocTable();
  // One row per parameter, in id order, each with its range.
  const std::string t = FilterParamDocTable();
  size_t at = 0;
  for (const auto& e : FilterParamTable()) {
    at = t.find(std::string("\n| ") + e.name + " | `" + e.unit + "` | ", at);
    ASSERT_NE(at, std::string::npos) << e.name;
  }
  EXPECT_NE(t.find("| gyro_bias_sigma_init | `rad/s` | 0.5°/s | 0°/s … 100°/s | "), std::string::npos) << t;
}

// The file loader is strict like the trim loader: a syntax error names line and column, and a
// duplicate key (which JSON libraries resolve silently) is refused.
TEST(FilterParams, LoaderNamesLineColumnAndDuplicateKeys) {
  const std::string path = trimlab::testing::TempPath("filter_params_loader_test.json");
  OrientationFilterParams<double> p;
  ASSERT_TRUE(WriteFileAtomically(path, "{\"format\": \"trimlab-filter\",\n \"version\": 1,\n"
                                        " \"params\": {\"accel_noise\": 0.4,,}}\n").ok());
  Status s = LoadFilterParams(path, &p);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find(path + ":3:"), std::string::npos) << s.message();
  ASSERT_TRUE(WriteFileAtomically(path, R"js({"format": "trimlab-filter", "version": 1,
    "params": {"accel_noise": 0.4, "accel_noise": 0.5}})js").ok());
  s = LoadFilterParams(path, &p);
  EXPECT_NE(s.message().find("duplicate key 'params.accel_noise'"), std::string::npos) << s.message();
  ASSERT_TRUE(WriteFileAtomically(path, R"js({"format": "trimlab-filter", "version": 1,
    "params": {"accel_noise": 0.4}})js").ok());
  EXPECT_TRUE(LoadFilterParams(path, &p).ok());
  EXPECT_EQ(p.accel_noise, 0.4);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace trimlab::calib
