// Allan variance (trimlab/calib/allan.h) against ground truth: synthetic white noise, random walk
// and Gauss-Markov bias made here from seeded streams; the estimator against a direct sum; the
// EDF and chi-square pieces against known values; bad captures refused.
#include "trimlab/calib/allan.h"
#include "trimlab/estimators/types.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace trimlab::calib {
namespace {

using trimlab::kPi;

std::vector<double> WhiteNoise(size_t n, double density, double rate_hz, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> out(n);
  for (double& v : out) v = density * std::sqrt(rate_hz) * n01(rng);
  return out;
}

// A rate random walk of coefficient k (AVAR = k^2 tau / 3).
std::vector<double> RandomWalk(size_t n, double k, double rate_hz, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> out(n);
  double b = 0;
  for (double& v : out) {
    b += k * std::sqrt(1.0 / rate_hz) * n01(rng);
    v = b;
  }
  return out;
}

// First-order Gauss-Markov processes of standard deviation sigma[i] and correlation time tc[i].
std::vector<double> GaussMarkov(size_t n, const std::vector<double>& sigma,
                                const std::vector<double>& tc, double rate_hz, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> out(n, 0.0);
  for (size_t p = 0; p < sigma.size(); ++p) {
    const double phi = std::exp(-1.0 / (rate_hz * tc[p]));
    double b = sigma[p] * n01(rng);
    for (double& v : out) {
      v += b;
      b = phi * b + sigma[p] * std::sqrt(1 - phi * phi) * n01(rng);
    }
  }
  return out;
}

// The Allan variance of a Gauss-Markov process (sigma, T):
// (2 sigma^2 T / tau) - (sigma T / tau)^2 (3 - 4 e^(-tau/T) + e^(-2 tau/T)).
double GaussMarkovAvar(double sigma, double tc, double tau) {
  const double x = tau / tc;
  return 2 * sigma * sigma * tc / tau -
         std::pow(sigma * tc / tau, 2) * (3 - 4 * std::exp(-x) + std::exp(-2 * x));
}

// Least-squares slope of ln adev against ln tau over taus in [lo, hi].
double LogSlope(const AllanCurve& c, double lo, double hi) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0, n = 0;
  for (size_t i = 0; i < c.tau_s.size(); ++i) {
    if (c.tau_s[i] < lo || c.tau_s[i] > hi) continue;
    const double x = std::log(c.tau_s[i]), y = std::log(c.adev[i]);
    sx += x, sy += y, sxx += x * x, sxy += x * y, n += 1;
  }
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

// A capture whose three axes are made by `make(seed)` with seeds seed, seed + 1, seed + 2.
template <typename Make>
Capture MakeCapture(Make make, uint64_t seed, double rate_hz, bool accel = false) {
  Capture c;
  c.source = "synthetic.csv";
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    std::vector<double> v = make(seed + k);
    if (k == 0) {
      std::vector<double> t(v.size());
      for (size_t i = 0; i < t.size(); ++i) t[i] = i / rate_hz;
      c.SetColumn("t", t, "s");
    }
    c.SetColumn(std::string(accel ? "a" : "g") + names[k], v, accel ? "m/s^2" : "rad/s");
  }
  return c;
}

Capture WhiteCapture(size_t n, double density, double rate_hz, uint64_t seed) {
  return MakeCapture([&](uint64_t s) { return WhiteNoise(n, density, rate_hz, s); }, seed,
                     rate_hz);
}

TEST(AllanCurveTest, MatchesDirectOverlappingSum) {
  const std::vector<double> y = WhiteNoise(2000, 0.01, 100.0, 7);
  AllanOptions o;
  o.full_overlap_below = 1 << 30;  // every m fully overlapping: the textbook sum
  AllanCurve c;
  ASSERT_TRUE(ComputeAllanDeviation(y, 0.01, {1, 3, 10, 64, 300}, o, &c).ok());
  for (size_t i = 0; i < c.cluster.size(); ++i) {
    const int m = c.cluster[i];
    double sum = 0;
    int count = 0;
    for (size_t k = 0; k + 2 * m <= y.size(); ++k) {
      double a = 0, b = 0;
      for (int j = 0; j < m; ++j) a += y[k + j], b += y[k + m + j];
      sum += std::pow(b / m - a / m, 2);
      ++count;
    }
    EXPECT_NEAR(c.adev[i], std::sqrt(sum / (2.0 * count)), 1e-12 * c.adev[i]) << "m = " << m;
  }
}

TEST(AllanCurveTest, StridedSumsStayCloseToFullOverlap) {
  const std::vector<double> y = WhiteNoise(200000, 0.01, 100.0, 8);
  AllanOptions full, strided;
  full.full_overlap_below = 1 << 30;
  AllanCurve a, b;
  const std::vector<int> m = AllanClusterSizes(4, 32, 20000);
  ASSERT_TRUE(ComputeAllanDeviation(y, 0.01, m, full, &a).ok());
  ASSERT_TRUE(ComputeAllanDeviation(y, 0.01, m, strided, &b).ok());
  // The strided sum differs from the full one by a small part of the estimate's own spread
  // (1 / sqrt(2 EDF) relative, white noise), and by well under 1 % where the EDF is large.
  for (size_t i = 0; i < m.size(); ++i) {
    const double spread = 1 / std::sqrt(2 * AllanEdf(y.size(), m[i], -1));
    EXPECT_NEAR(b.adev[i] / a.adev[i], 1.0, std::max(0.005, 0.2 * spread)) << "m = " << m[i];
  }
}

TEST(AllanStatisticsTest, ChiSquareQuantileAndEdf) {
  // Tabulated chi-square quantiles.
  EXPECT_NEAR(ChiSquareQuantile(0.95, 10), 18.307, 0.05);
  EXPECT_NEAR(ChiSquareQuantile(0.05, 10), 3.940, 0.05);
  EXPECT_NEAR(ChiSquareQuantile(0.5, 100), 99.334, 0.05);
  // White FM at m = 1 has about 2/3 of the samples as degrees of freedom; flicker FM far fewer;
  // more samples never give fewer.
  EXPECT_NEAR(AllanEdf(30000, 1, -1) / 20000.0, 1.0, 0.01);
  EXPECT_LT(AllanEdf(30000, 100, 0), AllanEdf(30000, 100, -1));
  EXPECT_GT(AllanEdf(60000, 100, 1), AllanEdf(30000, 100, 1));
}

TEST(AllanTest, WhiteNoiseGivesSlopeMinusHalfAndItsDensity) {
  const double density = 2e-3, rate = 100.0;  // rad/s/sqrt(Hz)
  const Capture c = WhiteCapture(360000, density, rate, 11);
  AllanResult r;
  ASSERT_TRUE(RunAllan(c, {}, &r).ok());
  for (const AllanAxis& a : r.gyroscope.axes) {
    EXPECT_NEAR(LogSlope(a.curve, 0.01, 1e9), -0.5, 0.03) << a.column;
    const AllanTermFit& n = a.term(AllanTerm::kWhiteNoise);
    ASSERT_TRUE(n.supported);
    EXPECT_LT(n.sigma / n.value, 0.02) << a.column;
    EXPECT_LT(std::fabs(n.value - density), 3 * n.sigma) << a.column << " N " << n.value;
    // Nothing else is in this log. (A bias plateau is reported on about 1 white-noise log in 20,
    // as the gx axis of this one shows: see WhiteNoiseRarelyInventsTermsAndItsSigmaIsHonest.)
    EXPECT_FALSE(a.term(AllanTerm::kRandomWalk).supported) << a.column;
    EXPECT_FALSE(a.term(AllanTerm::kRateRamp).supported) << a.column;
  }
  EXPECT_TRUE(r.passed());
  EXPECT_FALSE(r.accelerometer.present);
}

// Over many white-noise logs, terms that are not there are rarely reported (the support rule
// asks for 3 sigma on correlated taus), and the white-noise sigma is honest.
TEST(AllanTest, WhiteNoiseRarelyInventsTermsAndItsSigmaIsHonest) {
  int invented = 0, runs = 30;
  double z2 = 0;
  for (int run = 0; run < runs; ++run) {
    AllanAxis a;
    const std::vector<double> y = WhiteNoise(100000, 2e-3, 100.0, 500 + run);
    ASSERT_TRUE(
        ComputeAllanDeviation(y, 0.01, AllanClusterSizes(4, 1, 10000), {}, &a.curve).ok());
    ASSERT_TRUE(FitAllanTerms({}, &a).ok());
    for (int j = 0; j < kAllanTerms; ++j) {
      if (j != int(AllanTerm::kWhiteNoise) && a.terms[j].supported) ++invented;
    }
    const AllanTermFit& n = a.term(AllanTerm::kWhiteNoise);
    z2 += std::pow((n.value - 2e-3) / n.sigma, 2);
  }
  EXPECT_LE(invented, 3) << "terms reported on pure white noise in " << runs << " logs";
  // The mean squared normalised error is about 1 when the sigma is right (0.4..1.8 holds 99 %).
  EXPECT_LT(z2 / runs, 1.8);
  EXPECT_GT(z2 / runs, 0.2);
}

TEST(AllanTest, RandomWalkGivesSlopePlusHalf) {
  const double k = 1e-3, rate = 100.0;
  AllanCurve c;
  const std::vector<double> y = RandomWalk(200000, k, rate, 12);
  ASSERT_TRUE(ComputeAllanDeviation(y, 1 / rate, AllanClusterSizes(4, 4, 20000), {}, &c).ok());
  EXPECT_NEAR(LogSlope(c, 0.04, 200), 0.5, 0.06);
}

TEST(AllanTest, WhiteNoiseAndRandomWalkRecoverBoth) {
  const double n = 1e-3, k = 2e-4, rate = 100.0;
  const auto make = [&](uint64_t seed) {
    std::vector<double> y = WhiteNoise(360000, n, rate, seed);
    const std::vector<double> w = RandomWalk(y.size(), k, rate, seed + 100);
    for (size_t i = 0; i < y.size(); ++i) y[i] += w[i];
    return y;
  };
  AllanResult r;
  ASSERT_TRUE(RunAllan(MakeCapture(make, 13, rate, true), {}, &r).ok());
  const AllanAxis& a = r.accelerometer.axes[0];
  const AllanTermFit& fn = a.term(AllanTerm::kWhiteNoise);
  const AllanTermFit& fk = a.term(AllanTerm::kRandomWalk);
  ASSERT_TRUE(fn.supported);
  ASSERT_TRUE(fk.supported);
  EXPECT_LT(std::fabs(fn.value - n), 3 * fn.sigma) << fn.value;
  EXPECT_LT(std::fabs(fk.value - k), 3 * fk.sigma) << fk.value << " +- " << fk.sigma;
  EXPECT_LT(fk.sigma / fk.value, 0.5);
  EXPECT_GT(fk.tau_max_s, 10 * fn.tau_max_s);  // the walk is supported at the long taus
  EXPECT_GT(fk.tau_min_s, fn.tau_min_s);
}

TEST(AllanTest, GaussMarkovBiasGivesBiasInstabilityWithin30Percent) {
  const double n = 1e-4, rate = 100.0;
  // Three Gauss-Markov processes a decade apart: a flicker-like plateau from about 1 to 100 s.
  const std::vector<double> sigma = {2e-5, 2e-5, 2e-5}, tc = {1.0, 10.0, 100.0};
  const auto make = [&](uint64_t seed) {
    std::vector<double> y = WhiteNoise(720000, n, rate, seed);
    const std::vector<double> b = GaussMarkov(y.size(), sigma, tc, rate, seed + 100);
    for (size_t i = 0; i < y.size(); ++i) y[i] += b[i];
    return y;
  };
  double peak = 0;  // the bias part's Allan variance at its highest
  for (double tau = 0.1; tau < 1e3; tau *= 1.05) {
    double v = 0;
    for (size_t p = 0; p < sigma.size(); ++p) v += GaussMarkovAvar(sigma[p], tc[p], tau);
    peak = std::max(peak, v);
  }
  const double b_true = std::sqrt(peak / (2 * std::log(2.0) / kPi));
  AllanResult r;
  ASSERT_TRUE(RunAllan(MakeCapture(make, 15, rate), {}, &r).ok());
  for (const AllanAxis& a : r.gyroscope.axes) {
    const AllanTermFit& fb = a.term(AllanTerm::kBiasInstability);
    ASSERT_TRUE(fb.supported) << a.column << ": " << fb.reason;
    EXPECT_NEAR(fb.value / b_true, 1.0, 0.3) << a.column << " B " << fb.value;
  }
}

TEST(AllanTest, RefusesTooShortGappedAndNonFiniteLogs) {
  AllanResult r;
  // Too short for even the white-noise term.
  Status s = RunAllan(WhiteCapture(50, 1e-3, 100, 1), {}, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("synthetic.csv"), std::string::npos) << s.message();
  // A tau range the log cannot give.
  AllanOptions o;
  o.tau_max_s = 100;
  s = RunAllan(WhiteCapture(10000, 1e-3, 100, 2), o, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("tau"), std::string::npos) << s.message();
  // A gap in time.
  Capture c = WhiteCapture(10000, 1e-3, 100, 3);
  std::vector<double>& t = c.MutableColumn("t");
  for (size_t i = 5000; i < t.size(); ++i) t[i] += 0.5;
  s = RunAllan(c, {}, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("gap"), std::string::npos) << s.message();
  // A non-finite sample.
  c = WhiteCapture(10000, 1e-3, 100, 4);
  c.MutableColumn("gy")[77] = std::nan("");
  s = RunAllan(c, {}, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("gy"), std::string::npos) << s.message();
  // No static columns.
  Capture m;
  m.source = "mag.csv";
  m.SetColumn("t", {0, 0.01, 0.02}, "s");
  m.SetColumn("mx", {1, 2, 3}, "uT");
  s = RunAllan(m, {}, &r);
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("gx gy gz"), std::string::npos) << s.message();
}

TEST(AllanTest, NoiseDocumentHasTheSectionsAndUnits) {
  const Capture c = WhiteCapture(60000, 2e-3, 100, 21);
  AllanResult r;
  ASSERT_TRUE(RunAllan(c, {}, &r).ok());
  const nlohmann::json doc = AllanNoiseDocument(r);
  ASSERT_TRUE(doc.contains("gyroscope"));
  EXPECT_FALSE(doc.contains("accelerometer"));
  const auto& g = doc["gyroscope"];
  EXPECT_EQ(g["noise_density"]["unit"], "rad/s/sqrt(Hz)");
  EXPECT_EQ(g["bias_instability"]["unit"], "rad/s");
  EXPECT_EQ(g["random_walk"]["unit"], "rad/s^2/sqrt(Hz)");
  EXPECT_EQ(g["noise_density"]["value"].size(), 3u);
  EXPECT_TRUE(g["random_walk"]["value"][0].is_null());
  EXPECT_EQ(doc["samples"], 60000);
  EXPECT_NEAR(doc["sample_rate_hz"].get<double>(), 100.0, 1e-6);
  const Report report = BuildAllanReport(c, r);
  EXPECT_EQ(report.plot_count(), 3u);
}

}  // namespace
}  // namespace trimlab::calib
