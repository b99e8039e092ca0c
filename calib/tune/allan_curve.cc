// The overlapping Allan deviation from cumulative sums, its equivalent degrees of freedom and the
// chi-square quantiles of its confidence band (docs/allan.md).
#include <algorithm>
#include <cmath>
#include <string>

#include "trimlab/calib/allan.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;

// The standard normal quantile: bisection on the complementary error function (the band needs a
// few digits, and this needs no table).
double NormalQuantile(double p) {
  double lo = -40, hi = 40;
  for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
    const double mid = 0.5 * (lo + hi);
    const double cdf = 0.5 * std::erfc(-mid / std::sqrt(2.0));
    (cdf < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// "rad/s" * s = "rad", "m/s^2" * s = "m/s", "counts" * s = "counts*s".
std::string TimesSecond(const std::string& u) {
  if (EndsWith(u, "/s")) return u.substr(0, u.size() - 2);
  if (EndsWith(u, "/s^2")) return u.substr(0, u.size() - 2);
  return u + "*s";
}

// "rad/s" / s = "rad/s^2", "m/s^2" / s = "m/s^3", "counts" / s = "counts/s".
std::string PerSecond(const std::string& u) {
  if (EndsWith(u, "/s")) return u + "^2";
  if (EndsWith(u, "/s^2")) return u.substr(0, u.size() - 1) + "3";
  return u + "/s";
}

// The fully overlapping sums of squared second differences s[k+2m] - 2 s[k+m] + s[k] for every
// m below `below`, in one sweep over the log in cache-sized blocks (all these m read the same
// few kilobytes, so the log streams through memory once instead of once per m).
void SmallClusterSums(const std::vector<double>& s, const std::vector<int>& cluster, int below,
                      std::vector<double>* sums, std::vector<size_t>* counts) {
  constexpr size_t kBlock = 4096;
  const size_t n = s.size() - 1;
  for (size_t begin = 0; begin < n; begin += kBlock) {
    for (size_t i = 0; i < cluster.size() && cluster[i] < below; ++i) {
      const size_t m = size_t(cluster[i]);
      const size_t terms = n - 2 * m + 1;
      const size_t end = std::min(begin + kBlock, terms);
      if (begin >= end) continue;
      const double* a = s.data();
      const double* b = a + m;
      const double* c = a + 2 * m;
      double acc[4] = {0, 0, 0, 0};
      size_t k = begin;
      for (; k + 4 <= end; k += 4) {
        for (int j = 0; j < 4; ++j) {
          const double d = c[k + j] - 2 * b[k + j] + a[k + j];
          acc[j] += d * d;
        }
      }
      for (; k < end; ++k) {
        const double d = c[k] - 2 * b[k] + a[k];
        acc[0] += d * d;
      }
      (*sums)[i] += (acc[0] + acc[1]) + (acc[2] + acc[3]);
      (*counts)[i] += end - begin;
    }
  }
}

}  // namespace

const char* AllanTermKey(AllanTerm term) {
  switch (term) {
    case AllanTerm::kQuantization: return "quantization";
    case AllanTerm::kWhiteNoise: return "noise_density";
    case AllanTerm::kBiasInstability: return "bias_instability";
    case AllanTerm::kRandomWalk: return "random_walk";
    case AllanTerm::kRateRamp: return "rate_ramp";
  }
  return "?";
}

std::string AllanTermUnit(AllanTerm term, const std::string& rate_unit) {
  switch (term) {
    case AllanTerm::kQuantization: return TimesSecond(rate_unit);
    case AllanTerm::kWhiteNoise: return rate_unit + "/sqrt(Hz)";
    case AllanTerm::kBiasInstability: return rate_unit;
    case AllanTerm::kRandomWalk: return PerSecond(rate_unit) + "/sqrt(Hz)";
    case AllanTerm::kRateRamp: return PerSecond(rate_unit);
  }
  return rate_unit;
}

double AllanTermVariance(AllanTerm term, double value, double tau_s) {
  const double v2 = value * value;
  switch (term) {
    case AllanTerm::kQuantization: return 3 * v2 / (tau_s * tau_s);
    case AllanTerm::kWhiteNoise: return v2 / tau_s;
    case AllanTerm::kBiasInstability: return 2 * std::log(2.0) / kPi * v2;
    case AllanTerm::kRandomWalk: return v2 * tau_s / 3;
    case AllanTerm::kRateRamp: return v2 * tau_s * tau_s / 2;
  }
  return 0;
}

std::vector<int> AllanClusterSizes(int taus_per_octave, int m_min, int m_max) {
  std::vector<int> out;
  m_min = std::max(1, m_min);
  for (int k = 0;; ++k) {
    const double m = std::round(std::pow(2.0, double(k) / taus_per_octave));
    if (m > m_max || m > 1e9) break;
    if (m < m_min || (!out.empty() && int(m) == out.back())) continue;
    out.push_back(int(m));
  }
  return out;
}

Status ComputeAllanDeviation(const std::vector<double>& rate, double sample_period_s,
                             const std::vector<int>& cluster, const AllanOptions& options,
                             AllanCurve* curve) {
  const size_t n = rate.size();
  if (cluster.empty()) return Status::InvalidInput("no cluster times to evaluate");
  if (n < 2 * size_t(cluster.back()) + 1) {
    return Status::InvalidInput("the log holds " + std::to_string(n) + " samples; tau = " +
                                std::to_string(cluster.back() * sample_period_s) +
                                " s needs at least " + std::to_string(2 * cluster.back() + 1));
  }
  // Phase (in units of sample periods) as the running sum of the rate minus its mean: the mean
  // cancels in every second difference (so it need not be exact), and removing it keeps the sums
  // small, their round-off far below the differences.
  double mean = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(rate[i])) {
      return Status::InvalidInput("sample " + std::to_string(i) + " is not a finite number");
    }
    mean += rate[i];
  }
  mean /= double(n);
  std::vector<double> s(n + 1);
  s[0] = 0;
  for (size_t i = 0; i < n; ++i) s[i + 1] = s[i] + (rate[i] - mean);
  *curve = AllanCurve();
  curve->sample_period_s = sample_period_s;
  curve->samples = n;
  std::vector<double> sums(cluster.size(), 0.0);
  std::vector<size_t> counts(cluster.size(), 0);
  SmallClusterSums(s, cluster, options.full_overlap_below, &sums, &counts);
  for (size_t i = 0; i < cluster.size(); ++i) {
    const int m = cluster[i];
    if (m >= options.full_overlap_below) {
      const size_t terms = n - 2 * size_t(m) + 1;
      const size_t step = size_t(std::max(1, m / std::max(1, options.stride_divisor)));
      for (size_t k = 0; k < terms; k += step, ++counts[i]) {
        const double d = s[k + 2 * m] - 2 * s[k + m] + s[k];
        sums[i] += d * d;
      }
    }
    curve->cluster.push_back(m);
    curve->tau_s.push_back(m * sample_period_s);
    curve->adev.push_back(std::sqrt(sums[i] / (2.0 * m * m * double(counts[i]))));
  }
  return Status::Ok();
}

// Howe, Allan and Barnes' approximations for the overlapping estimator (as tabulated in NIST SP
// 1065, Riley 2008), with Np = samples + 1 phase points.
double AllanEdf(size_t samples, int m, int mu) {
  const double np = double(samples) + 1, mm = m;
  double edf = 0;
  if (mu <= -2) {  // white PM (quantisation)
    edf = (np + 1) * (np - 2 * mm) / (2 * (np - mm));
  } else if (mu == -1) {  // white FM
    edf = (3 * (np - 1) / (2 * mm) - 2 * (np - 2) / np) * 4 * mm * mm / (4 * mm * mm + 5);
  } else if (mu == 0) {  // flicker FM
    edf = m == 1 ? 2 * (np - 2) / (2.3 * np - 4.9) : 5 * np * np / (4 * mm * (np + 3 * mm));
  } else {  // random-walk FM (and rate ramp, which has no figure of its own)
    edf = (np - 2) / mm * ((np - 1) * (np - 1) - 3 * mm * (np - 1) + 4 * mm * mm) /
          ((np - 3) * (np - 3));
  }
  return std::clamp(edf, 1.0, np - 2 * mm);
}

double ChiSquareQuantile(double p, double dof) {
  const double z = NormalQuantile(p);
  const double h = 2.0 / (9.0 * dof);
  const double cube = std::max(1.0 - h + z * std::sqrt(h), 1e-3);
  return dof * cube * cube * cube;
}

}  // namespace trimlab::calib
