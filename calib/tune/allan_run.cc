// trimlab allan's pipeline: a static capture in, the Allan deviation and noise terms of every
// gyroscope and accelerometer axis out, with the checks (docs/allan.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "trimlab/calib/allan.h"

namespace trimlab::calib {
namespace {

constexpr size_t kMinSamples = 100;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

Status CheckOptions(const AllanOptions& o) {
  if (o.taus_per_octave < 1 || o.taus_per_octave > 32) {
    return Status::InvalidInput("taus per octave must be 1 to 32");
  }
  if (!(o.confidence > 0 && o.confidence < 1)) {
    return Status::InvalidInput("the confidence level must lie strictly between 0 and 1");
  }
  const double values[] = {o.gyro_scale, o.accel_scale};
  for (double v : values) {
    if (!(v > 0) || !std::isfinite(v)) return Status::InvalidInput("scales must be positive numbers");
  }
  if (!(o.tau_min_s >= 0) || !(o.tau_max_s >= 0) || !std::isfinite(o.tau_min_s) ||
      !std::isfinite(o.tau_max_s)) {
    return Status::InvalidInput("tau limits must be non-negative numbers of seconds");
  }
  if (o.tau_max_s > 0 && o.tau_min_s > o.tau_max_s) {
    return Status::InvalidInput("the smallest tau exceeds the largest");
  }
  if (!(o.max_gap_ratio > 1)) return Status::InvalidInput("the gap ratio must exceed 1");
  return Status::Ok();
}

// The capture's time base: a regular sample period without gaps.
Status CheckTime(const Capture& capture, double gap_ratio, double* period_s) {
  if (!capture.Has("t")) {
    return Status::InvalidInput(capture.source + ": no time column 't' (the Allan deviation needs "
                                "the sample period)");
  }
  const auto& t = capture.Column("t");
  for (size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      return Status::InvalidInput(capture.source + ": sample " + std::to_string(i) +
                                  ": t is not a finite number");
    }
  }
  const double rate = capture.SampleRateHz();
  if (!(rate > 0) || !std::isfinite(rate)) {
    return Status::InvalidInput(capture.source + ": cannot find a sample rate in column t");
  }
  *period_s = 1.0 / rate;
  for (size_t i = 1; i < t.size(); ++i) {
    const double dt = t[i] - t[i - 1];
    if (dt <= 0 || dt > gap_ratio * *period_s) {
      return Status::InvalidInput(
          capture.source + ": sample " + std::to_string(i) + " (t = " + Num(t[i]) + " s): " +
          (dt <= 0 ? "time does not increase" : "a gap of " + Num(dt) + " s against the sample "
                                                "period " + Num(*period_s) + " s") +
          "; the Allan deviation needs an unbroken log");
    }
  }
  return Status::Ok();
}

// Which triads to analyse: complete ones only.
Status PickSensors(const Capture& capture, bool* gyro, bool* accel) {
  *gyro = capture.HasTriad('g');
  *accel = capture.HasTriad('a');
  if (*gyro || *accel) return Status::Ok();
  return Status::InvalidInput(capture.source + ": no static columns to analyse: trimlab allan needs "
                              "gx gy gz and/or ax ay az");
}

std::string RateUnit(const Capture& capture, char prefix, double scale, const std::string& given) {
  if (!given.empty()) return given;
  if (scale != 1.0) return prefix == 'g' ? "rad/s" : "m/s^2";
  const std::string u = capture.UnitOf(std::string(1, prefix) + "x");
  return u.empty() ? Capture::DefaultUnit(std::string(1, prefix) + "x") : u;
}

Status AnalyseSensor(const Capture& capture, char prefix, double period_s,
                     const std::vector<int>& cluster, const AllanOptions& o, AllanSensor* sensor) {
  sensor->present = true;
  const double scale = prefix == 'g' ? o.gyro_scale : o.accel_scale;
  sensor->rate_unit = RateUnit(capture, prefix, scale, prefix == 'g' ? o.gyro_unit : o.accel_unit);
  const char* axes[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    AllanAxis& axis = sensor->axes[k];
    axis.column = std::string(1, prefix) + axes[k];
    const std::vector<double>& column = capture.Column(axis.column);
    std::vector<double> scaled;
    if (scale != 1.0) {
      scaled = column;
      for (double& v : scaled) v *= scale;
    }
    const std::string where = capture.source + ": column " + axis.column;
    TRIMLAB_RETURN_IF_ERROR(ComputeAllanDeviation(scale != 1.0 ? scaled : column, period_s,
                                                  cluster, o, &axis.curve)
                                .WithPrefix(where));
    TRIMLAB_RETURN_IF_ERROR(FitAllanTerms(o, &axis).WithPrefix(where));
  }
  return Status::Ok();
}

// The cluster sizes of the asked tau range, or why the log cannot give them.
Status TauRange(const Capture& capture, const AllanOptions& o, double period_s, size_t n,
                std::vector<int>* cluster) {
  if (n < kMinSamples) {
    return Status::InvalidInput(capture.source + ": " + std::to_string(n) +
                                " samples are too few for even the white-noise term (at least " +
                                std::to_string(kMinSamples) + ")");
  }
  const double duration = n * period_s;
  if (o.tau_max_s > duration / 2) {
    return Status::InvalidInput(capture.source + ": tau up to " + Num(o.tau_max_s) +
                                " s was asked, but a log of " + Num(duration) +
                                " s gives tau up to " + Num(duration / 2) + " s");
  }
  const int m_max = o.tau_max_s > 0 ? int(std::floor(o.tau_max_s / period_s + 1e-9))
                                    : int(n / 10);
  const int m_min = std::max(1, int(std::round(o.tau_min_s / period_s)));
  *cluster = AllanClusterSizes(o.taus_per_octave, m_min, m_max);
  if (cluster->size() < 3) {
    return Status::InvalidInput(capture.source + ": the tau range " + Num(m_min * period_s) +
                                " to " + Num(m_max * period_s) +
                                " s holds fewer than 3 cluster times");
  }
  return Status::Ok();
}

void AddChecks(const AllanSensor& s, const char* name, const AllanOptions& o, AllanResult* r) {
  double worst_sigma = 0, worst_rms = 0, least_edf = 1e300;
  for (const AllanAxis& a : s.axes) {
    const AllanTermFit& n = a.term(AllanTerm::kWhiteNoise);
    worst_sigma = std::max(worst_sigma, 100 * n.sigma / n.value);
    worst_rms = std::max(worst_rms, a.fit_rms_sigma);
    least_edf = std::min(least_edf, a.curve.edf.back());
    for (int j = 0; j < kAllanTerms; ++j) {
      const AllanTermFit& t = a.terms[j];
      if (!t.supported) {
        r->notes.push_back(a.column + " " + AllanTermKey(AllanTerm(j)) +
                           ": not supported by this log (" + t.reason + ")");
      }
    }
  }
  const std::string n(name);
  r->checks.AtMost(n + "_noise_density_sigma_percent", worst_sigma,
                   o.max_noise_density_sigma_percent, "%",
                   "record a longer static log (the white-noise uncertainty falls as 1/sqrt(T))");
  r->checks.AtMost(n + "_fit_rms_sigma", worst_rms, o.max_fit_rms_sigma, "",
                   "the curve has features the five terms do not describe: check that the "
                   "device lay still, away from vibration and temperature changes");
  r->checks.AtLeast(n + "_edf_at_tau_max", least_edf, 2.0, "",
                    "the largest tau rests on fewer than 2 degrees of freedom: lower the largest "
                    "tau or record longer");
}

}  // namespace

Status RunAllan(const Capture& capture, const AllanOptions& options, AllanResult* result) {
  TRIMLAB_RETURN_IF_ERROR(CheckOptions(options));
  bool gyro = false, accel = false;
  TRIMLAB_RETURN_IF_ERROR(PickSensors(capture, &gyro, &accel));
  double period_s = 0;
  TRIMLAB_RETURN_IF_ERROR(CheckTime(capture, options.max_gap_ratio, &period_s));
  const size_t n = capture.num_samples();
  std::vector<int> cluster;
  TRIMLAB_RETURN_IF_ERROR(TauRange(capture, options, period_s, n, &cluster));

  AllanResult r;
  r.input = capture.source;
  r.samples = n;
  r.sample_rate_hz = 1.0 / period_s;
  r.duration_s = n * period_s;
  r.taus_per_octave = options.taus_per_octave;
  r.confidence = options.confidence;
  if (gyro) {
    TRIMLAB_RETURN_IF_ERROR(AnalyseSensor(capture, 'g', period_s, cluster, options, &r.gyroscope));
    AddChecks(r.gyroscope, "gyro", options, &r);
  }
  if (accel) {
    TRIMLAB_RETURN_IF_ERROR(
        AnalyseSensor(capture, 'a', period_s, cluster, options, &r.accelerometer));
    AddChecks(r.accelerometer, "accel", options, &r);
  }
  if (!gyro) r.notes.push_back("no gyroscope columns (gx gy gz): accelerometer only");
  if (!accel) r.notes.push_back("no accelerometer columns (ax ay az): gyroscope only");
  *result = std::move(r);
  return Status::Ok();
}

namespace {

nlohmann::json TermJson(const AllanSensor& s, AllanTerm term) {
  nlohmann::json value = nlohmann::json::array(), sigma = nlohmann::json::array(),
                 range = nlohmann::json::array(), supported = nlohmann::json::array(),
                 notes = nlohmann::json::array();
  for (const AllanAxis& a : s.axes) {
    const AllanTermFit& t = a.term(term);
    supported.push_back(t.supported);
    value.push_back(t.supported ? nlohmann::json(t.value) : nlohmann::json(nullptr));
    sigma.push_back(t.supported ? nlohmann::json(t.sigma) : nlohmann::json(nullptr));
    range.push_back(t.supported ? nlohmann::json({t.tau_min_s, t.tau_max_s})
                                : nlohmann::json(nullptr));
    notes.push_back(t.supported ? "" : "not supported by this log: " + t.reason);
  }
  return {{"unit", AllanTermUnit(term, s.rate_unit)}, {"value", value}, {"sigma", sigma},
          {"tau_range_s", range}, {"supported", supported}, {"note", notes}};
}

nlohmann::json SensorJson(const AllanSensor& s) {
  nlohmann::json j = {{"rate_unit", s.rate_unit},
                      {"axes", {s.axes[0].column, s.axes[1].column, s.axes[2].column}}};
  for (int k = 0; k < kAllanTerms; ++k) {
    const AllanTerm term = AllanTerm(k);
    const bool optional = term == AllanTerm::kQuantization || term == AllanTerm::kRateRamp;
    bool any = false;
    for (const AllanAxis& a : s.axes) any = any || a.term(term).supported;
    if (!optional || any) j[AllanTermKey(term)] = TermJson(s, term);
  }
  nlohmann::json curves = nlohmann::json::array();
  for (const AllanAxis& a : s.axes) {
    curves.push_back({{"tau_s", a.curve.tau_s}, {"adev", a.curve.adev},
                      {"adev_low", a.curve.adev_low}, {"adev_high", a.curve.adev_high},
                      {"edf", a.curve.edf}, {"fit_rms_sigma", a.fit_rms_sigma}});
  }
  j["allan_deviation"] = curves;
  return j;
}

}  // namespace

nlohmann::json AllanNoiseDocument(const AllanResult& r) {
  nlohmann::json doc = {{"format", "trimlab-noise"},     {"version", 1},
                        {"input", r.input},              {"sample_rate_hz", r.sample_rate_hz},
                        {"samples", r.samples},          {"duration_s", r.duration_s},
                        {"taus_per_octave", r.taus_per_octave},
                        {"confidence", r.confidence},    {"passed", r.passed()}};
  if (r.gyroscope.present) doc["gyroscope"] = SensorJson(r.gyroscope);
  if (r.accelerometer.present) doc["accelerometer"] = SensorJson(r.accelerometer);
  nlohmann::json checks = nlohmann::json::array();
  for (const Check& c : r.checks.items()) {
    checks.push_back({{"name", c.name}, {"value", c.value}, {"limit", c.limit},
                      {"passed", c.passed}, {"unit", c.unit}});
  }
  doc["checks"] = checks;
  doc["notes"] = r.notes;
  return doc;
}

}  // namespace trimlab::calib
