// Allan variance noise identification of a static log (docs/allan.md).
//
// For each gyroscope and accelerometer axis: the overlapping Allan deviation from cumulative sums,
// at `taus_per_octave` cluster times per octave, with a chi-square confidence band from the
// equivalent degrees of freedom (EDF) of the noise type that dominates each tau; then a weighted
// least-squares fit (Ceres, log-parameters so every coefficient stays non-negative) of the IEEE
// Std 952 / 1293 model
//
//   AVAR(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
//
// with Q quantisation (rate unit * s), N white noise (angle / velocity random walk: rate unit /
// sqrt(Hz)), B bias instability (rate unit), K rate random walk (rate unit / s / sqrt(Hz)) and
// R rate ramp (rate unit / s); tau in seconds.
// Each term comes with its 1-sigma uncertainty (Ceres covariance) and the tau range where it
// carries at least a quarter of the fitted variance; a term the log cannot support (it dominates
// nowhere, or it is not above 3 standard deviations) is reported as not supported, never invented.
//
// The rate unit is the capture's (rad/s and m/s^2 in SI; raw counts give counts-based figures),
// times AllanOptions::gyro_scale / accel_scale when those convert counts to SI.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trimlab/calib/pipeline.h"
#include "trimlab/calib/report.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"

namespace trimlab::calib {

// The five terms, in model order.
enum class AllanTerm { kQuantization = 0, kWhiteNoise, kBiasInstability, kRandomWalk, kRateRamp };
constexpr int kAllanTerms = 5;
// NOISE.json key of a term: "quantization", "noise_density", "bias_instability", "random_walk",
// "rate_ramp".
const char* AllanTermKey(AllanTerm term);
// The unit of a term's coefficient for a sensor whose samples are in `rate_unit` ("rad/s").
std::string AllanTermUnit(AllanTerm term, const std::string& rate_unit);
// The term's contribution to AVAR(tau) for coefficient `value` (the bracketed model above).
double AllanTermVariance(AllanTerm term, double value, double tau_s);

struct AllanOptions {
  int taus_per_octave = 4;     // cluster-time spacing (1..32)
  double tau_min_s = 0;        // smallest tau; 0 = one sample period
  double tau_max_s = 0;        // largest tau; 0 = a tenth of the log (at most half of it)
  double confidence = 0.683;   // two-sided level of the band (0.683 = 1 sigma)
  double gyro_scale = 1;       // multiplies gx gy gz (e.g. rad/s per count); 1 = as recorded
  double accel_scale = 1;      // multiplies ax ay az (e.g. m/s^2 per count)
  std::string gyro_unit;       // the rate unit after scaling; empty = the capture's column unit
  std::string accel_unit;
  double max_gap_ratio = 1.5;  // a time step longer than this many median steps is a gap
  // From this cluster size on, the sums skip along the log in steps of m / stride_divisor (every
  // term is still an overlapping second difference; the estimate moves by a small part of its
  // own uncertainty): O(N / step) per tau, a few passes over the log for the whole curve.
  int full_overlap_below = 32;
  int stride_divisor = 16;
  // Quality gates (checks about the result):
  double max_noise_density_sigma_percent = 10;  // 1-sigma relative uncertainty of N, worst axis
  double max_fit_rms_sigma = 3;  // RMS of the weighted log residuals of the fit (model adequacy)
};

// The Allan deviation of one axis at its cluster sizes.
struct AllanCurve {
  double sample_period_s = 0;
  size_t samples = 0;
  std::vector<int> cluster;      // m: tau = m * sample_period_s
  std::vector<double> tau_s;
  std::vector<double> adev;      // overlapping Allan deviation (rate unit)
  std::vector<double> edf;       // equivalent degrees of freedom used for the band
  std::vector<double> adev_low;  // confidence band (AllanOptions::confidence)
  std::vector<double> adev_high;
};

struct AllanTermFit {
  bool supported = false;
  double value = 0;   // the coefficient (see the model); 0 when not supported
  double sigma = 0;   // its 1-sigma uncertainty
  double tau_min_s = 0;  // where the term carries >= 1/4 of the fitted variance
  double tau_max_s = 0;
  std::string reason;  // why it is not supported ("dominates no tau of this log", ...)
};

struct AllanAxis {
  std::string column;  // "gx", ...
  AllanCurve curve;
  std::array<AllanTermFit, kAllanTerms> terms;
  double fit_rms_sigma = 0;  // RMS of the weighted residuals (ln AVAR / its sigma)
  const AllanTermFit& term(AllanTerm t) const { return terms[static_cast<int>(t)]; }
};

struct AllanSensor {
  bool present = false;
  std::string rate_unit;  // of the (scaled) samples: "rad/s", "m/s^2", "counts"
  std::array<AllanAxis, 3> axes;
};

struct AllanResult : PipelineResult {
  std::string input;  // the capture's source
  size_t samples = 0;
  double sample_rate_hz = 0;
  double duration_s = 0;
  int taus_per_octave = 0;
  double confidence = 0;
  AllanSensor gyroscope;
  AllanSensor accelerometer;
};

// Cluster sizes m for a log of `samples` samples: round(2^(k / taus_per_octave)), distinct,
// within [m_min, m_max].
std::vector<int> AllanClusterSizes(int taus_per_octave, int m_min, int m_max);

// The overlapping Allan deviation of `rate` (samples at `sample_period_s`) at the given cluster
// sizes, from cumulative sums, without the band (edf, adev_low, adev_high stay empty).
// kInvalidInput for fewer than 2 m + 1 samples at the largest m or a non-finite sample.
Status ComputeAllanDeviation(const std::vector<double>& rate, double sample_period_s,
                             const std::vector<int>& cluster, const AllanOptions& options,
                             AllanCurve* curve);

// Equivalent degrees of freedom of the overlapping Allan variance at cluster size m for N samples
// and power-law noise of AVAR slope `mu` (-2 white PM/quantisation, -1 white FM, 0 flicker FM,
// +1 random-walk FM; +2, rate ramp, uses the random-walk figure).
double AllanEdf(size_t samples, int m, int mu);

// The p-quantile of the chi-square distribution with `dof` > 0 degrees of freedom
// (Wilson-Hilferty approximation).
double ChiSquareQuantile(double p, double dof);

// Fits the five terms to a curve (edf and band are set here from the dominant term, two passes).
// kInvalidInput when not even the white-noise term is supported.
Status FitAllanTerms(const AllanOptions& options, AllanAxis* axis);

// Runs the job on a static capture with gx gy gz and/or ax ay az and a time column t.
// kInvalidInput: no static columns, gaps in time, non-finite values, a log too short for the
// asked tau range or for the white-noise term. Never prints.
Status RunAllan(const Capture& capture, const AllanOptions& options, AllanResult* result);

// The NOISE.json document (docs/allan.md).
nlohmann::json AllanNoiseDocument(const AllanResult& result);

// The HTML report: verdict and checks, then per sensor a log-log plot of each axis' Allan
// deviation with its band, each supported term's line and their sum.
Report BuildAllanReport(const Capture& capture, const AllanResult& result);

}  // namespace trimlab::calib
