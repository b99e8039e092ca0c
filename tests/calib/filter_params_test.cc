// FILTER.json: every parameter round-trips by name with its unit; degrees convert; unknown
// names, wrong units, wrong format and impossible values are errors naming the problem.
#include "trimlab/calib/filter_params.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"

namespace trimlab::calib {
namespace {

TEST(FilterParams, RoundTripsEveryParameter) {
  OrientationFilterParams<double> p;
  double v = 0.5;
  for (const auto& e : FilterParamTable()) {
    p.*(e.member) = v;  // distinct positive values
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
  EXPECT_NEAR(p.mag_dip_threshold, 15.0 * M_PI / 180.0, 1e-15);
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
