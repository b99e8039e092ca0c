// The orientation filter's parameters (estimators/orientation_filter.h), listed once.
//
// TRIMLAB_ORIENTATION_FILTER_PARAMS is the one table of them; everything else is generated from
// it: the members and defaults of OrientationFilterParams<T>, the per-id arrays below (names,
// units, members, ranges) that the trim blob's section 0x0100 (estimators/trim_blob.h), FILTER.json
// (calib/trim/filter_params.cc), the C header and the documentation tables (docs/filters.md,
// docs/trim-format.md, checked by tests/calib/filter_params_test.cc) use.
//
// Columns: X(id, name, unit, default, min, max, deg, description)
//   id           blob parameter id: the row's position, assigned once and never reused or
//                reordered; a new parameter is appended with the next id
//   name         member of OrientationFilterParams and key in FILTER.json
//   unit         canonical unit (SI, radians), as FILTER.json writes it
//   default      default value, in `unit`, or in degrees when deg is 1
//   min, max     inclusive range the filter accepts (values outside it are refused by FILTER.json,
//                the trim loader, the blob writer and the blob reader), in `unit` or degrees
//   deg          1: default and range are written in degrees (the unit starts with "rad")
//   description  one line for the documentation
// Every range is finite with a positive minimum where the filter divides by the value or takes
// its root, and small enough that squares and inverses stay finite in float.
//
// Header-only, no heap, no exceptions; the names and descriptions are only used where they are
// printed (tools, documentation), so they cost a device nothing.
#pragma once

#include <cmath>
#include <cstdint>

// clang-format off
#define TRIMLAB_ORIENTATION_FILTER_PARAMS(X)                                                       \
  X(0, gyro_noise_density, "rad/s/sqrt(Hz)", 7.0e-4, 1e-9, 1, 0,                                   \
    "attitude process noise: gyroscope white noise density plus unmodelled scale and alignment "   \
    "errors (larger than a datasheet's angle random walk)")                                        \
  X(1, gyro_rate_noise, "sqrt(s)", 1.0e-4, 0, 1, 0,                                                \
    "rate-proportional part: adds (gyro_rate_noise * omega)^2 to the density squared (scale, "     \
    "misalignment)")                                                                               \
  X(2, gyro_bias_random_walk, "rad/s^2/sqrt(Hz)", 1.0e-5, 0, 1, 0,                                 \
    "gyroscope bias random walk density (bias instability as a random walk)")                      \
  X(3, gyro_bias_sigma_init, "rad/s", 0.5, 0, 100, 1, "initial bias uncertainty (1 sigma)")        \
  X(4, gyro_bias_max, "rad/s", 2, 0, 100, 1,                                                       \
    "bias clip; rest needs the low-passed rate below it")                                          \
  X(5, accel_noise, "m/s^2", 0.01, 1e-6, 100, 0,                                                   \
    "1 sigma error per update of the low-passed specific force against gravity (residual linear "  \
    "acceleration and noise after the low-pass)")                                                  \
  X(6, accel_filter_tau, "s", 2.5, 0, 100, 0,                                                      \
    "lag (low-frequency group delay) of the second-order Butterworth low-pass in the almost "      \
    "inertial frame (0: none, then accel_noise is the raw noise)")                                 \
  X(7, accel_gate, "m/s^2", 10, 1e-3, 1e6, 0,                                                      \
    "gating scale: the accelerometer noise is inflated by 1 + (d / accel_gate)^2, d the "          \
    "low-passed RMS of norm(f) - gravity")                                                         \
  X(8, gravity, "m/s^2", 9.80665, 1, 100, 0, "magnitude of gravity")                               \
  X(9, mag_noise, "uT", 5.0, 1e-6, 1e6, 0,                                                         \
    "1 sigma magnetometer error per update (heading noise = mag_noise / horizontal field)")        \
  X(10, declination, "rad", 0, -180, 180, 1,                                                       \
    "east of true north; 0 keeps the earth frame on magnetic north")                               \
  X(11, rest_gyro_threshold, "rad/s", 2, 0, 1000, 1,                                               \
    "rest detection: gyroscope deviation from its low-pass")                                       \
  X(12, rest_accel_threshold, "m/s^2", 0.5, 0, 100, 0,                                             \
    "rest detection: accelerometer deviation from its low-pass")                                   \
  X(13, rest_filter_tau, "s", 0.5, 0, 100, 0, "rest detection low-pass time constant")             \
  X(14, rest_min_time, "s", 1.5, 0, 86400, 0, "rest detection: below the thresholds this long")    \
  X(15, mag_norm_threshold, "1", 0.1, 0, 10, 0, "relative norm deviation for a disturbance")       \
  X(16, mag_dip_threshold, "rad", 10, 0, 180, 1, "dip deviation for a disturbance")                \
  X(17, mag_current_tau, "s", 0.05, 0, 100, 0, "smoothing of the current norm and dip")            \
  X(18, mag_ref_tau, "s", 20, 0, 86400, 0, "adaptation of the reference")                          \
  X(19, mag_new_time, "s", 20, 0, 86400, 0,                                                        \
    "a new homogeneous field is accepted after this much motion")                                  \
  X(20, mag_new_first_time, "s", 5, 0, 86400, 0, "the first field is accepted after this")         \
  X(21, mag_new_min_gyro, "rad/s", 20, 0, 1000, 1, "motion needed to count towards mag_new_time")  \
  X(22, mag_min_undisturbed_time, "s", 0.5, 0, 86400, 0,                                           \
    "within thresholds this long to clear a disturbance")                                          \
  X(23, mag_max_rejection_time, "s", 60, 0, 86400, 0,                                              \
    "longest full rejection of a disturbed field")                                                 \
  X(24, mag_rejection_factor, "1", 2, 1e-3, 1e3, 0,                                                \
    "heading noise factor after that; drain rate of the rejection budget")
// clang-format on

namespace trimlab {

namespace filter_params_detail {
inline constexpr double kDegToRad = 0.017453292519943295;
// A table value in the parameter's unit (degrees converted to radians).
constexpr double InUnit(double v, int deg) { return deg ? v * kDegToRad : v; }
}  // namespace filter_params_detail

// Tuning values of the orientation filter, with units and defaults from the table above
// (docs/filters.md, "Parameters", explains each).
template <typename T>
struct OrientationFilterParams {
#define TRIMLAB_FILTER_PARAM_MEMBER(id, name, unit, def, lo, hi, deg, doc) \
  T name = T(filter_params_detail::InUnit(def, deg));
  TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_MEMBER)
#undef TRIMLAB_FILTER_PARAM_MEMBER

  template <typename U>
  OrientationFilterParams<U> cast() const {
    OrientationFilterParams<U> o;
#define TRIMLAB_FILTER_PARAM_CAST(id, name, unit, def, lo, hi, deg, doc) o.name = U(name);
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_CAST)
#undef TRIMLAB_FILTER_PARAM_CAST
    return o;
  }

  static const OrientationFilterParams& Default() {
    static const OrientationFilterParams kDefault{};
    return kDefault;
  }
};

// One row of the table, for tools and documentation.
struct OrientationFilterParamSpec {
  uint16_t id;
  const char* name;
  const char* unit;
  double default_value;  // in `unit`
  double min, max;       // inclusive, in `unit`
  bool degrees;          // documented in degrees (default_text, min_text, max_text)
  const char* default_text;  // the table's default as written (degrees when `degrees`)
  const char* min_text;
  const char* max_text;
  const char* description;
};

#define TRIMLAB_FILTER_PARAM_SPEC(id, name, unit, def, lo, hi, deg, doc)                       \
  OrientationFilterParamSpec{id, #name, unit, filter_params_detail::InUnit(def, deg),          \
                             filter_params_detail::InUnit(lo, deg),                            \
                             filter_params_detail::InUnit(hi, deg), deg != 0, #def, #lo, #hi, doc},
inline constexpr OrientationFilterParamSpec kOrientationFilterParamSpecs[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_SPEC)};
#undef TRIMLAB_FILTER_PARAM_SPEC

inline constexpr uint16_t kOrientationFilterParamCount =
    sizeof(kOrientationFilterParamSpecs) / sizeof(kOrientationFilterParamSpecs[0]);

namespace filter_params_detail {
constexpr bool IdsAreRowNumbers() {
  for (uint16_t i = 0; i < kOrientationFilterParamCount; ++i) {
    if (kOrientationFilterParamSpecs[i].id != i) return false;
  }
  return true;
}
constexpr bool DefaultsInRange() {
  for (const auto& s : kOrientationFilterParamSpecs) {
    if (!(s.min <= s.default_value && s.default_value <= s.max)) return false;
  }
  return true;
}
}  // namespace filter_params_detail
static_assert(filter_params_detail::IdsAreRowNumbers(),
              "filter parameter ids must be 0, 1, 2, ... in table order");
static_assert(filter_params_detail::DefaultsInRange(), "a filter parameter default is out of range");
static_assert(sizeof(OrientationFilterParams<float>) == 4 * kOrientationFilterParamCount,
              "OrientationFilterParams<float> has members outside the parameter table");

// Per id: names, units, members, range limits.
#define TRIMLAB_FILTER_PARAM_NAME(id, name, unit, def, lo, hi, deg, doc) #name,
inline constexpr const char* kOrientationFilterParamNames[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_NAME)};
#undef TRIMLAB_FILTER_PARAM_NAME

#define TRIMLAB_FILTER_PARAM_UNIT(id, name, unit, def, lo, hi, deg, doc) unit,
inline constexpr const char* kOrientationFilterParamUnits[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_UNIT)};
#undef TRIMLAB_FILTER_PARAM_UNIT

#define TRIMLAB_FILTER_PARAM_POINTER(id, name, unit, def, lo, hi, deg, doc) \
  &OrientationFilterParams<T>::name,
template <typename T>
inline constexpr T OrientationFilterParams<T>::*kOrientationFilterParamMembers[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_POINTER)};
#undef TRIMLAB_FILTER_PARAM_POINTER

// The range limits in T (float on a device: the limits rounded to float, so a double in range
// stays in range in float; rounding is monotonic).
#define TRIMLAB_FILTER_PARAM_MIN(id, name, unit, def, lo, hi, deg, doc) \
  T(filter_params_detail::InUnit(lo, deg)),
#define TRIMLAB_FILTER_PARAM_MAX(id, name, unit, def, lo, hi, deg, doc) \
  T(filter_params_detail::InUnit(hi, deg)),
template <typename T>
inline constexpr T kOrientationFilterParamMin[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_MIN)};
template <typename T>
inline constexpr T kOrientationFilterParamMax[] = {
    TRIMLAB_ORIENTATION_FILTER_PARAMS(TRIMLAB_FILTER_PARAM_MAX)};
#undef TRIMLAB_FILTER_PARAM_MIN
#undef TRIMLAB_FILTER_PARAM_MAX

// Whether `v` is a value the filter accepts for parameter `id` (finite, within [min, max]); ids
// beyond the table have no range (false). T is float or double.
template <typename T>
inline bool OrientationFilterParamInRange(uint16_t id, const T& v) {
  if (id >= kOrientationFilterParamCount) return false;
  return std::isfinite(v) && v >= kOrientationFilterParamMin<T>[id] &&
         v <= kOrientationFilterParamMax<T>[id];
}

// Whether every parameter is in range; `bad_id` (if given) receives the first that is not.
template <typename T>
inline bool OrientationFilterParamsInRange(const OrientationFilterParams<T>& p,
                                           uint16_t* bad_id = nullptr) {
  for (uint16_t i = 0; i < kOrientationFilterParamCount; ++i) {
    if (!OrientationFilterParamInRange(i, p.*(kOrientationFilterParamMembers<T>[i]))) {
      if (bad_id != nullptr) *bad_id = i;
      return false;
    }
  }
  return true;
}

}  // namespace trimlab
