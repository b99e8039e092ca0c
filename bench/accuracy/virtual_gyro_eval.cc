// Accuracy of the virtual gyroscope (estimators/virtual_gyro.h): the body rate from successive
// accelerometer + magnetometer attitudes against a real gyroscope.
//
//   bench_virtual_gyro_eval [--trials 01,03] [--slow_max_rad_s 1.0] [BROAD_DIR]
//
// Part 1, BROAD (Laidig, Caruso, Cereatti, Seel, "BROAD - A Benchmark for Robust Inertial
// Orientation Estimation", Data 6(7):72, 2021; CC BY 4.0), default ../shared/datasets/broad: for
// every trial the virtual rate is compared with the trial's own gyroscope (its bias taken from
// the rest before the first `movement` sample). Both go through the same first-order low-pass, and
// the gyroscope is averaged over each sample step (the virtual rate is the mean rate between two
// samples), so the comparison measures the virtual gyro, not the filter's lag. RMS of the vector
// error |w_virtual - w_gyro| over the `movement` samples whose reference rate is at most
// --slow_max_rad_s ("slow motion"), and over all `movement` samples.
//
// Part 2, simulation (scenario marg-motion of trimlab/datasets/sim): the same against the true
// body rate, with the scenario's sensors (noise, 1.5 m/s^2 linear acceleration, mag-accel
// misalignment removed with the truth), without linear acceleration, and noise-free at decreasing
// sample rates to separate the large-angle (log map) and small-angle forms, unfiltered.
#include <dirent.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/hdf5.h"
#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/virtual_gyro.h"
#include "trimlab/estimators/types.h"

DEFINE_string(trials, "", "comma-separated trial name prefixes to run (all when empty)");
DEFINE_double(slow_max_rad_s, 1.0, "slow motion: reference rate at most this (rad/s)");
DEFINE_int32(sim_seeds, 3, "simulated captures per variant");

namespace {

using Vec3 = Eigen::Vector3d;
using trimlab::kPi;

struct Series {
  std::vector<Vec3> rate;
  std::vector<uint8_t> have;
};

// The virtual gyro over a capture's calibrated accelerometer and magnetometer (time from t).
Series VirtualRates(const std::vector<double>& t, const std::vector<Vec3>& acc,
                    const std::vector<Vec3>& mag, double cutoff_hz, bool large_angle) {
  trimlab::VirtualGyroParams<double> params;
  params.cutoff_hz = cutoff_hz;
  params.large_angle = large_angle;
  const double dt = t.size() > 1 ? (t.back() - t.front()) / (t.size() - 1) : 0.01;
  trimlab::VirtualGyro<double> vg(params, dt);
  Series s;
  s.rate.assign(t.size(), Vec3::Zero());
  s.have.assign(t.size(), 0);
  double t_prev = 0.0;
  bool have_prev = false;
  for (size_t k = 0; k < t.size(); ++k) {
    trimlab::Quat<double> q;
    if (!trimlab::AccelMagQuat<double>(acc[k], mag[k], &q, params.min_sin_angle)) continue;
    const bool ok = have_prev ? vg.UpdateWithDt(q, t[k] - t_prev) : vg.Update(q);
    t_prev = t[k];
    have_prev = true;
    if (ok) {
      s.rate[k] = vg.rate();
      s.have[k] = 1;
    }
  }
  return s;
}

// The reference: the gyroscope's mean over each step, (w[k-1] + w[k]) / 2, through the same
// first-order low-pass (alpha = 1 - exp(-2 pi fc dt), started at the first value).
std::vector<Vec3> ReferenceRates(const std::vector<double>& t, const std::vector<Vec3>& gyro,
                                 double cutoff_hz) {
  std::vector<Vec3> out(t.size(), Vec3::Zero());
  Vec3 y = Vec3::Zero();
  for (size_t k = 1; k < t.size(); ++k) {
    const Vec3 x = 0.5 * (gyro[k - 1] + gyro[k]);
    const double alpha = cutoff_hz > 0 ? 1.0 - std::exp(-2 * kPi * cutoff_hz * (t[k] - t[k - 1])) : 1.0;
    y = k == 1 ? x : Vec3(y + alpha * (x - y));
    out[k] = y;
  }
  return out;
}

struct Rms {
  double sum2 = 0.0;
  size_t n = 0;
  void Add(const Vec3& e) {
    sum2 += e.squaredNorm();
    ++n;
  }
  double value() const { return n ? std::sqrt(sum2 / n) : NAN; }
};

struct Errors {
  Rms slow, all;
};

// `use[k]`: the sample counts (movement); slow when |reference| <= slow_max.
Errors Compare(const Series& v, const std::vector<Vec3>& ref, const std::vector<uint8_t>& use,
               double slow_max) {
  Errors e;
  for (size_t k = 1; k < ref.size(); ++k) {
    if (!v.have[k] || !use[k]) continue;
    const Vec3 d = v.rate[k] - ref[k];
    e.all.Add(d);
    if (ref[k].norm() <= slow_max) e.slow.Add(d);
  }
  return e;
}

std::vector<Vec3> Triad(const trimlab::Capture& c, char prefix) {
  const trimlab::Triad tr = c.GetTriad(prefix);
  std::vector<Vec3> out(tr.size());
  for (size_t i = 0; i < tr.size(); ++i) out[i] = tr[i];
  return out;
}

bool Selected(const std::string& name) {
  if (FLAGS_trials.empty()) return true;
  size_t start = 0;
  while (start <= FLAGS_trials.size()) {
    const size_t comma = FLAGS_trials.find(',', start);
    const std::string p = FLAGS_trials.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (!p.empty() && name.rfind(p, 0) == 0) return true;
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return false;
}

void RunBroad(const std::string& dir) {
  std::vector<std::string> files;
  if (DIR* d = opendir(dir.c_str())) {
    while (dirent* e = readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 5 && n.substr(n.size() - 5) == ".hdf5" && Selected(n)) files.push_back(n);
    }
    closedir(d);
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::printf("BROAD: no trials in %s (give the folder as the argument)\n\n", dir.c_str());
    return;
  }
  const double cutoffs[] = {0.5, 1.0, 2.0, 5.0};
  std::printf("BROAD: RMS rate error |virtual - gyro| (rad/s), large-angle form unless noted;\n"
              "slow = movement samples with |w_gyro| <= %g rad/s\n",
              FLAGS_slow_max_rad_s);
  std::printf("%-40s %5s | %-15s | %-15s | %-15s | %-15s | %6s %6s | %6s\n", "", "", "fc = 0.5 Hz",
              "fc = 1 Hz", "fc = 2 Hz", "fc = 5 Hz", "2 Hz", "2 Hz", "");
  std::printf("%-40s %5s | %7s %7s | %7s %7s | %7s %7s | %7s %7s | %6s %6s | %6s\n", "trial",
              "slow%", "rest", "slow", "rest", "slow", "rest", "slow", "rest", "slow", "small",
              "all", "gyro");
  for (const std::string& f : files) {
    trimlab::Capture c;
    const trimlab::Status s = trimlab::ReadCaptureHdf5(dir + "/" + f, &c);
    if (!s.ok() || !c.HasTriad('a') || !c.HasTriad('g') || !c.HasTriad('m') || !c.Has("t")) {
      std::printf("%-46s skipped: %s\n", f.c_str(), s.ok() ? "missing columns" : s.message().c_str());
      continue;
    }
    const std::vector<double>& t = c.Column("t");
    const auto acc = Triad(c, 'a'), mag = Triad(c, 'm');
    auto gyro = Triad(c, 'g');
    std::vector<uint8_t> use(t.size(), 1);
    if (c.Has("movement")) {
      const auto& m = c.Column("movement");
      for (size_t k = 0; k < t.size(); ++k) use[k] = m[k] > 0.5;
    }
    // Gyro bias from the rest before the first movement sample; that rest also gives the
    // virtual gyro's noise floor.
    size_t first = 0;
    while (first < use.size() && !use[first]) ++first;
    std::vector<uint8_t> rest(t.size(), 0);
    if (first >= 100 && first < use.size()) {
      Vec3 bias = Vec3::Zero();
      for (size_t k = 0; k < first; ++k) bias += gyro[k];
      bias /= static_cast<double>(first);
      for (auto& g : gyro) g -= bias;
      // Skip the filter's start-up (1 s).
      for (size_t k = std::min(first, static_cast<size_t>(285)); k < first; ++k) rest[k] = 1;
    }
    double slow_rms[4], rest_rms[4];
    double small_rms = NAN, all_rms = NAN, slow_share = 0.0, gyro_rms = NAN;
    for (int ci = 0; ci < 4; ++ci) {
      const auto ref = ReferenceRates(t, gyro, cutoffs[ci]);
      const Series large = VirtualRates(t, acc, mag, cutoffs[ci], true);
      const Errors e = Compare(large, ref, use, FLAGS_slow_max_rad_s);
      slow_rms[ci] = e.slow.value();
      rest_rms[ci] = Compare(large, ref, rest, 1e9).all.value();
      if (cutoffs[ci] != 2.0) continue;
      all_rms = e.all.value();
      slow_share = e.all.n ? double(e.slow.n) / e.all.n : 0.0;
      small_rms = Compare(VirtualRates(t, acc, mag, cutoffs[ci], false), ref, use,
                          FLAGS_slow_max_rad_s).slow.value();
      Rms g;
      for (size_t k = 1; k < t.size(); ++k) {
        if (use[k] && ref[k].norm() <= FLAGS_slow_max_rad_s) g.Add(ref[k]);
      }
      gyro_rms = g.value();
    }
    std::string name = f.substr(0, f.size() - 5);
    if (name.size() > 40) name = name.substr(0, 40);
    std::printf("%-40s %4.0f%% | %7.3f %7.3f | %7.3f %7.3f | %7.3f %7.3f | %7.3f %7.3f | %6.3f %6.3f | %6.3f\n",
                name.c_str(), 100 * slow_share, rest_rms[0], slow_rms[0], rest_rms[1], slow_rms[1],
                rest_rms[2], slow_rms[2], rest_rms[3], slow_rms[3], small_rms, all_rms, gyro_rms);
  }
  std::printf("(slow%%: share of movement samples that are slow; rest: the rest before the first\n"
              " movement, the noise floor; gyro RMS: the reference rate's own RMS during slow motion,\n"
              " for scale; small: small-angle form; all: every movement sample)\n\n");
}

struct SimVariant {
  const char* name;
  bool linear_accel;
  bool noise;
  double rate_hz;
  double cutoff_hz;
};

void RunSim() {
  const SimVariant variants[] = {
      {"marg-motion as specified, fc 2 Hz", true, true, 100, 2.0},
      {"marg-motion as specified, fc 5 Hz", true, true, 100, 5.0},
      {"no linear acceleration, fc 2 Hz", false, true, 100, 2.0},
      {"no linear acceleration, fc 5 Hz", false, true, 100, 5.0},
      {"noise-free, no lin. acc., 100 Hz, unfiltered", false, false, 100, 0.0},
      {"noise-free, no lin. acc., 20 Hz, unfiltered", false, false, 20, 0.0},
      {"noise-free, no lin. acc., 5 Hz, unfiltered", false, false, 5, 0.0},
  };
  std::printf("Simulation (marg-motion, %d seeds): RMS rate error |virtual - true| (rad/s)\n",
              FLAGS_sim_seeds);
  std::printf("%-46s %11s %11s %11s %11s\n", "variant", "slow large", "slow small", "all large",
              "all small");
  for (const SimVariant& v : variants) {
    Errors large, small;
    for (int seed = 1; seed <= FLAGS_sim_seeds; ++seed) {
      trimlab::sim::SimConfig config;
      if (!trimlab::sim::ScenarioConfig("marg-motion", seed, &config).ok()) return;
      config.motion.rate_hz = v.rate_hz;
      if (!v.linear_accel) config.motion.linear_accel_m_s2 = 0.0;
      if (!v.noise) {
        config.accel.noise_density = 0.0;
        config.mag.noise_density = 0.0;
        config.gyro.noise_density = 0.0;
        config.gyro.bias_random_walk = 0.0;
      }
      config.pressure_p0_pa = 0.0;
      trimlab::Capture c;
      trimlab::sim::SimTruth truth;
      const trimlab::Status s = trimlab::sim::Simulate(config, &c, &truth);
      if (!s.ok()) {
        std::printf("simulation failed: %s\n", s.message().c_str());
        return;
      }
      // Calibrate with the true trims and turn the magnetometer into the accelerometer frame.
      const auto at = trimlab::sim::CaptureTrim(config.accel);
      const auto mt = trimlab::sim::CaptureTrim(config.mag);
      const Eigen::Matrix3d r_accel_mag = config.q_accel_mag.normalized().toRotationMatrix();
      const std::vector<double>& t = c.Column("t");
      auto acc = Triad(c, 'a'), mag = Triad(c, 'm');
      for (size_t k = 0; k < t.size(); ++k) {
        acc[k] = at.Apply(acc[k]);
        mag[k] = r_accel_mag * mt.Apply(mag[k]);
      }
      const auto ref = ReferenceRates(t, truth.omega_sensor, v.cutoff_hz);
      const std::vector<uint8_t> use(t.size(), 1);
      for (int form = 0; form < 2; ++form) {
        const Errors e = Compare(VirtualRates(t, acc, mag, v.cutoff_hz, form == 0), ref, use,
                                 FLAGS_slow_max_rad_s);
        Errors& dst = form == 0 ? large : small;
        dst.slow.sum2 += e.slow.sum2;
        dst.slow.n += e.slow.n;
        dst.all.sum2 += e.all.sum2;
        dst.all.n += e.all.n;
      }
    }
    std::printf("%-46s %11.3g %11.3g %11.3g %11.3g\n", v.name, large.slow.value(),
                small.slow.value(), large.all.value(), small.all.value());
  }
  std::printf("(slow: |true rate| <= %g rad/s; the reference is the true rate averaged over each step and\n"
              " filtered like the virtual rate, so the noise-free rows show the difference formulas alone)\n",
              FLAGS_slow_max_rad_s);
}

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage("bench_virtual_gyro_eval [--trials 01,03] [BROAD_DIR]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  const std::string dir = argc > 1 ? argv[1] : "../shared/datasets/broad";
  RunBroad(dir);
  RunSim();
  return 0;
}
