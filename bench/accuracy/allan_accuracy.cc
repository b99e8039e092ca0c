// Allan variance noise identification against known truth, and on a real static log by path.
//
// Simulated static gyroscope logs (three axes, independent seeds): white noise N, a bias
// instability B made of first-order Gauss-Markov processes one per decade of correlation time
// (--tc-min to a tenth of the log, at most 1000 s: the flicker-like plateau of a bias instability), and a rate random
// walk K. Truth for N and K are the generator's figures; for B the level of the Gauss-Markov sum's
// own Allan variance at its highest, read as (2 ln 2 / pi) B^2. Goals (exit 1 when one fails):
//   - N and K inside their 3-sigma bands (the fit's sigma) on every axis;
//   - N and K within 5 % of the truth for logs of 10 h or more;
//   - B within 30 % of the truth;
//   - N and B supported on every log, K on logs of 10 h or more (a shorter log may say "not
//     supported", which is then printed, not counted as a failure).
//
// Usage: bench_allan_accuracy [--cases 1@1000,3@100,10@200] [--seed S] [REAL.csv
//        [--gyro-lsb-per-dps C --accel-lsb-per-g C]]
// A case is HOURS@RATE_HZ. With REAL.csv (a static log) it prints what that log supports, and
// fails when its white-noise terms are not determined within 10 %.
#include <gflags/gflags.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "trimlab/calib/allan.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/types.h"

DEFINE_string(cases, "1@1000,3@100,10@200", "simulated logs: HOURS@RATE_HZ, comma-separated");
DEFINE_uint64(seed, 1, "first random seed");
DEFINE_double(gyro_lsb_per_dps, 0.0, "real log in counts: gyroscope counts per deg/s");
DEFINE_double(accel_lsb_per_g, 0.0, "real log in counts: accelerometer counts per g");

namespace {

using trimlab::calib::AllanTerm;
using trimlab::kPi;
// The default sensor: a good MEMS gyroscope (0.003 deg/s/sqrt(Hz), 4 deg/h, 20 deg/h/sqrt(h)),
// whose white noise meets the bias plateau near 14 s and the walk near 200 s.
DEFINE_double(n, 5e-5, "simulated white noise N, rad/s/sqrt(Hz)");
DEFINE_double(b, 2e-5, "simulated bias instability B, rad/s (the Gauss-Markov sum's plateau)");
DEFINE_double(k, 1.6e-6, "simulated rate random walk K, rad/s^2/sqrt(Hz)");
DEFINE_double(tc_min, 1.0, "shortest Gauss-Markov correlation time, s");
DEFINE_double(tc_max_share, 0.1, "longest Gauss-Markov correlation time as a share of the log");

double GaussMarkovAvar(double sigma, double tc, double tau) {
  const double x = tau / tc;
  return 2 * sigma * sigma * tc / tau -
         std::pow(sigma * tc / tau, 2) * (3 - 4 * std::exp(-x) + std::exp(-2 * x));
}

// Correlation times one per decade from 0.1 s to a tenth of the log, and the common sigma that
// puts the peak of their summed Allan variance at (2 ln 2 / pi) kB^2.
void BiasModel(double duration_s, std::vector<double>* tc, double* sigma) {
  for (double t = FLAGS_tc_min; t <= FLAGS_tc_max_share * duration_s; t *= 10) tc->push_back(t);
  double peak = 0;
  for (double tau = 0.01; tau < duration_s; tau *= 1.02) {
    double v = 0;
    for (double t : *tc) v += GaussMarkovAvar(1.0, t, tau);
    peak = std::max(peak, v);
  }
  *sigma = std::sqrt(2 * std::log(2.0) / kPi * FLAGS_b * FLAGS_b / peak);
}

std::vector<double> Simulate(size_t n, double rate, const std::vector<double>& tc, double sigma,
                             uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> y(n);
  double walk = 0;
  for (double& v : y) {
    v = FLAGS_n * std::sqrt(rate) * n01(rng) + walk;
    walk += FLAGS_k / std::sqrt(rate) * n01(rng);
  }
  for (double t : tc) {
    const double phi = std::exp(-1.0 / (rate * t)), q = sigma * std::sqrt(1 - phi * phi);
    double b = sigma * n01(rng);
    for (double& v : y) {
      v += b;
      b = phi * b + q * n01(rng);
    }
  }
  return y;
}

struct Goal {
  bool ok = true;
  void Expect(bool cond, const std::string& what) {
    if (!cond) std::printf("    GOAL FAILED: %s\n", what.c_str());
    ok = ok && cond;
  }
};

void RunCase(double hours, double rate, uint64_t seed, Goal* goal) {
  const size_t n = size_t(hours * 3600 * rate);
  std::vector<double> tc;
  double sigma = 0;
  BiasModel(n / rate, &tc, &sigma);
  trimlab::Capture c;
  c.source = "simulated";
  std::vector<double> t(n);
  for (size_t i = 0; i < n; ++i) t[i] = i / rate;
  c.SetColumn("t", std::move(t), "s");
  const char* names[3] = {"gx", "gy", "gz"};
  for (int k = 0; k < 3; ++k) c.SetColumn(names[k], Simulate(n, rate, tc, sigma, seed + k), "rad/s");
  const auto start = std::chrono::steady_clock::now();
  trimlab::calib::AllanResult r;
  const trimlab::Status s = trimlab::calib::RunAllan(c, {}, &r);
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%.3g h at %.4g Hz (%zu samples per axis, %.2f s for 3 axes)\n", hours, rate, n, secs);
  goal->Expect(s.ok(), "the run failed: " + s.message());
  if (!s.ok()) return;
  const double truth[3] = {FLAGS_n, FLAGS_b, FLAGS_k};
  const AllanTerm terms[3] = {AllanTerm::kWhiteNoise, AllanTerm::kBiasInstability,
                              AllanTerm::kRandomWalk};
  for (const auto& a : r.gyroscope.axes) {
    for (int j = 0; j < 3; ++j) {
      const auto& f = a.term(terms[j]);
      const std::string what = a.column + " " + trimlab::calib::AllanTermKey(terms[j]);
      if (!f.supported) {
        std::printf("  %-22s not supported (%s)\n", what.c_str(), f.reason.c_str());
        // A short log may honestly not show the walk; from 10 h on it must.
        if (j != 2 || hours >= 10) goal->Expect(false, what + " supported");
        continue;
      }
      const double err = f.value / truth[j] - 1;
      std::printf("  %-22s %.4g +- %.2g (truth %.4g): error %+.2f %%, %.2f sigma, tau %.3g-%.3g s\n",
                  what.c_str(), f.value, f.sigma, truth[j], 100 * err,
                  (f.value - truth[j]) / f.sigma, f.tau_min_s, f.tau_max_s);
      if (j == 1) {
        goal->Expect(std::fabs(err) <= 0.30, what + " within 30 %");
      } else {
        goal->Expect(std::fabs(f.value - truth[j]) <= 3 * f.sigma, what + " inside its 3-sigma band");
        if (hours >= 10) goal->Expect(std::fabs(err) <= 0.05, what + " within 5 %");
      }
    }
  }
}

void PrintSensor(const trimlab::calib::AllanSensor& s, const char* name) {
  if (!s.present) return;
  std::printf("  %s (%s)\n", name, s.rate_unit.c_str());
  for (const auto& a : s.axes) {
    for (int j = 0; j < trimlab::calib::kAllanTerms; ++j) {
      const auto& f = a.terms[j];
      const auto term = AllanTerm(j);
      if (f.supported) {
        std::printf("    %s %-17s %.4g +- %.2g %s (%.2f %%), tau %.3g-%.3g s\n", a.column.c_str(),
                    trimlab::calib::AllanTermKey(term), f.value, f.sigma,
                    trimlab::calib::AllanTermUnit(term, s.rate_unit).c_str(),
                    100 * f.sigma / f.value, f.tau_min_s, f.tau_max_s);
      } else {
        std::printf("    %s %-17s not supported by this log (%s)\n", a.column.c_str(),
                    trimlab::calib::AllanTermKey(term), f.reason.c_str());
      }
    }
    std::printf("    %s fit residual RMS %.3g sigma\n", a.column.c_str(), a.fit_rms_sigma);
  }
}

int RunReal(const std::string& path, Goal* goal) {
  trimlab::Capture c;
  trimlab::Status s = trimlab::ReadCaptureCsv(path, {}, &c);
  trimlab::calib::AllanOptions o;
  if (FLAGS_gyro_lsb_per_dps > 0) o.gyro_scale = kPi / 180 / FLAGS_gyro_lsb_per_dps;
  if (FLAGS_accel_lsb_per_g > 0) o.accel_scale = 9.80665 / FLAGS_accel_lsb_per_g;
  trimlab::calib::AllanResult r;
  if (s.ok()) s = trimlab::calib::RunAllan(c, o, &r);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return 2;
  }
  std::printf("%s: %zu samples at %.4g Hz (%.4g s)\n", path.c_str(), r.samples, r.sample_rate_hz,
              r.duration_s);
  PrintSensor(r.gyroscope, "gyroscope");
  PrintSensor(r.accelerometer, "accelerometer");
  for (const auto& check : r.checks.items()) {
    std::printf("  check %-40s %.4g (limit %.4g) %s\n", check.name.c_str(), check.value,
                check.limit, check.passed ? "passed" : "FAILED");
  }
  for (const auto* sensor : {&r.gyroscope, &r.accelerometer}) {
    if (!sensor->present) continue;
    for (const auto& a : sensor->axes) {
      const auto& f = a.term(AllanTerm::kWhiteNoise);
      goal->Expect(f.supported && f.sigma <= 0.1 * f.value, a.column + " noise density within 10 %");
    }
  }
  return goal->ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  Goal goal;
  if (argc > 1) return RunReal(argv[1], &goal);
  std::stringstream cases(FLAGS_cases);
  std::string item;
  uint64_t seed = FLAGS_seed;
  while (std::getline(cases, item, ',')) {
    double hours = 0, rate = 0;
    if (std::sscanf(item.c_str(), "%lf@%lf", &hours, &rate) != 2 || !(hours > 0) || !(rate > 0)) {
      std::fprintf(stderr, "bad case '%s' (HOURS@RATE_HZ)\n", item.c_str());
      return 2;
    }
    RunCase(hours, rate, seed, &goal);
    seed += 3;
  }
  std::printf("%s\n", goal.ok ? "all goals met" : "some goals FAILED");
  return goal.ok ? 0 : 1;
}
