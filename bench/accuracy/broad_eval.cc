// Accuracy of the orientation filters on the BROAD recordings (Laidig, Caruso, Cereatti, Seel,
// "BROAD - A Benchmark for Robust Inertial Orientation Estimation", Data 6(7):72, 2021).
//
//   bench_broad_eval [--filter-params FILTER.json] [--trials 01,24] [--nooffline]
//                    [--settle-time S] [BROAD_DIR]
//
// For every trial (*.hdf5 in BROAD_DIR, default ../shared/datasets/broad) the 9-axis (MARG) and
// the 6-axis (IMU) filter run over the whole recording with one parameter set, and beside them
// the offline smoother (calib/orientation_smoother.h: the same filter forward and over the
// mirrored log, fused by covariance; `trimlab fuse --offline`). The error metric
// follows the paper: the error quaternion in the earth frame e = q_est (x) q_ref^-1; a constant
// heading offset between the filter's earth frame (magnetic north, or an arbitrary heading in 6D)
// and the optical frame is removed (circular mean of the heading part of e over the evaluated
// samples); then, over the samples flagged `movement` with a visible reference,
//   total       = 2 acos(|e_w|)
//   heading     = 2 atan(|e_z / e_w|)
//   inclination = 2 acos(sqrt(e_w^2 + e_z^2))
// and the RMSE of each. Groups (undisturbed, disturbed, all_trials from trials.json) average the
// per-trial RMSEs, as the paper does.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <dirent.h>
#include <map>
#include <string>
#include <vector>

#include <gflags/gflags.h>
#include <nlohmann/json.hpp>

#include "trimlab/calib/filter_params.h"
#include "trimlab/calib/orientation_smoother.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/hdf5.h"
#include "trimlab/estimators/orientation_filter.h"
#include "trimlab/estimators/types.h"

DEFINE_string(filter_params, "", "FILTER.json with the filter parameters (defaults otherwise)");
DEFINE_string(trials, "", "comma-separated trial name prefixes to run (all when empty)");
DEFINE_bool(float_filter, false, "run the filters in single precision");
DEFINE_bool(offline, true, "also run the offline smoother (forward-backward) and print its errors");
DEFINE_double(trace_every, 0.0,
              "with the smoother: print a 9D trace (signed heading errors, sigmas, flags of forward, "
              "backward and smoothed) every this many seconds (0: none)");
DEFINE_double(settle_time, -1.0,
              "smoother settling time, s (negative: from the filter parameters; 0: no ramp)");

namespace {

using Quat = Eigen::Matrix<double, 4, 1>;

struct Errors {
  double total = NAN, heading = NAN, inclination = NAN;
};

Quat Mul(const Quat& p, const Quat& q) { return trimlab::orientation_internal::Mul(p, q); }
Quat Conj(const Quat& q) { return Quat(q[0], -q[1], -q[2], -q[3]); }

Errors Evaluate(const std::vector<Quat>& est, const std::vector<Quat>& ref,
                const std::vector<double>& movement) {
  std::vector<Quat> e;
  e.reserve(est.size());
  double s = 0.0, c = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    if (!(movement[i] > 0.5) || !ref[i].allFinite()) continue;
    Quat d = Mul(est[i], Conj(ref[i].normalized())).normalized();
    if (d[0] < 0) d = -d;
    e.push_back(d);
    const double heading = 2.0 * std::atan2(d[3], d[0]);
    s += std::sin(heading);
    c += std::cos(heading);
  }
  Errors out;
  if (e.empty()) return out;
  const double offset = std::atan2(s, c);
  const Quat undo(std::cos(-0.5 * offset), 0, 0, std::sin(-0.5 * offset));
  double st = 0, sh = 0, si = 0;
  for (const Quat& d0 : e) {
    Quat d = Mul(undo, d0);
    if (d[0] < 0) d = -d;
    const double total = 2.0 * std::acos(std::min(1.0, std::abs(d[0])));
    const double heading = 2.0 * std::atan(std::abs(d[3] / d[0]));
    const double incl = 2.0 * std::acos(std::min(1.0, std::sqrt(d[0] * d[0] + d[3] * d[3])));
    st += total * total;
    sh += heading * heading;
    si += incl * incl;
  }
  const double n = static_cast<double>(e.size()), deg = trimlab::kDegPerRad;
  out.total = std::sqrt(st / n) * deg;
  out.heading = std::sqrt(sh / n) * deg;
  out.inclination = std::sqrt(si / n) * deg;
  return out;
}

// CPU time spent in the smoother and samples smoothed, per mode (0: 9D, 1: 6D).
double g_smoother_seconds[2] = {0, 0};
double g_smoother_samples[2] = {0, 0};

struct Track {
  std::vector<Quat> forward, offline;
  // For --trace-every: the smoother's two directions, heading sigmas (deg) and flags.
  std::vector<Quat> inner_forward, backward;
  std::vector<double> sigma_f, sigma_b, sigma_s, weight_f, weight_b;
  std::vector<uint32_t> flags_f, flags_b;
};

// The heading offset (rad) that Evaluate removes.
double HeadingOffset(const std::vector<Quat>& est, const std::vector<Quat>& ref,
                     const std::vector<double>& movement) {
  double s = 0.0, c = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    if (!(movement[i] > 0.5) || !ref[i].allFinite() || !est[i].allFinite()) continue;
    Quat d = Mul(est[i], Conj(ref[i].normalized())).normalized();
    if (d[0] < 0) d = -d;
    const double heading = 2.0 * std::atan2(d[3], d[0]);
    s += std::sin(heading);
    c += std::cos(heading);
  }
  return std::atan2(s, c);
}

// Signed heading and unsigned inclination error (deg) of one sample after removing `offset`.
std::pair<double, double> SampleError(const Quat& est, const Quat& ref, double offset) {
  const Quat undo(std::cos(-0.5 * offset), 0, 0, std::sin(-0.5 * offset));
  Quat d = Mul(undo, Mul(est, Conj(ref.normalized())).normalized());
  if (d[0] < 0) d = -d;
  const double deg = trimlab::kDegPerRad;
  return {2.0 * std::atan(d[3] / d[0]) * deg,
          2.0 * std::acos(std::min(1.0, std::sqrt(d[0] * d[0] + d[3] * d[3]))) * deg};
}

void PrintTrace(const std::string& name, const Track& tr, const std::vector<double>& t,
                const std::vector<Quat>& ref, const std::vector<double>& movement) {
  const double of = HeadingOffset(tr.inner_forward, ref, movement);
  const double ob = HeadingOffset(tr.backward, ref, movement);
  const double os = HeadingOffset(tr.offline, ref, movement);
  std::printf("trace %s (9D; heading error deg signed, inclination deg, heading sigma deg, "
              "weights, flags hex)\n%8s %3s | %7s %7s %7s | %5s %5s %5s | %6s %6s %6s | %4s %4s | %4s %4s\n",
              name.c_str(), "t", "mv", "head_f", "head_b", "head_s", "inc_f", "inc_b", "inc_s",
              "sig_f", "sig_b", "sig_s", "w_f", "w_b", "fl_f", "fl_b");
  double next = t.front();
  for (size_t i = 0; i < t.size(); ++i) {
    if (t[i] < next || !ref[i].allFinite()) continue;
    next = t[i] + FLAGS_trace_every;
    const auto ef = SampleError(tr.inner_forward[i], ref[i], of);
    const auto eb = SampleError(tr.backward[i], ref[i], ob);
    const auto es = SampleError(tr.offline[i], ref[i], os);
    std::printf("%8.2f %3d | %7.2f %7.2f %7.2f | %5.2f %5.2f %5.2f | %6.3f %6.3f %6.3f | %4.2f %4.2f | %4x %4x\n",
                t[i], movement[i] > 0.5 ? 1 : 0, ef.first, eb.first, es.first, ef.second,
                eb.second, es.second, tr.sigma_f[i], tr.sigma_b[i], tr.sigma_s[i], tr.weight_f[i],
                tr.weight_b[i], tr.flags_f[i], tr.flags_b[i]);
  }
}

// The forward (runtime) filter's quaternions and, with `offline`, the smoother's.
template <typename T>
Track Run(const trimlab::Capture& cap, const trimlab::OrientationFilterParams<double>& p, bool marg,
          bool offline) {
  using V = Eigen::Matrix<T, 3, 1>;
  const trimlab::OrientationFilterParams<T> pt = p.template cast<T>();
  const auto& t = cap.Column("t");
  const trimlab::Triad a = cap.GetTriad('a'), g = cap.GetTriad('g'), m = cap.GetTriad('m');
  Track out;
  out.forward.resize(t.size());
  if (offline) {
    const size_t n = t.size();
    out.offline.resize(n);
    out.backward.resize(n);
    out.inner_forward.resize(n);
    out.sigma_f.resize(n), out.sigma_b.resize(n), out.sigma_s.resize(n);
    out.weight_f.resize(n), out.weight_b.resize(n);
    out.flags_f.resize(n), out.flags_b.resize(n);
    trimlab::calib::SmootherInput in;
    in.t = &t;
    in.gyro = g;
    in.accel = a;
    if (marg) in.mag = m;
    trimlab::calib::SmootherOptions options;
    options.marg = marg;
    options.settle_time_s = FLAGS_settle_time;
    const std::clock_t start = std::clock();
    const trimlab::Status s = trimlab::calib::SmoothOrientation<T>(
        in, pt, options, [&](const trimlab::calib::SmoothedSample<T>& x) {
          const size_t i = x.index;
          const double deg = trimlab::kDegPerRad;
          out.offline[i] = x.smoothed.q_earth_sensor.template cast<double>();
          out.inner_forward[i] = x.forward.q_earth_sensor.template cast<double>();
          out.backward[i] = x.backward.q_earth_sensor.template cast<double>();
          out.sigma_f[i] = std::sqrt(static_cast<double>(x.forward.covariance(2, 2))) * deg;
          out.sigma_b[i] = std::sqrt(static_cast<double>(x.backward.covariance(2, 2))) * deg;
          out.sigma_s[i] = std::sqrt(static_cast<double>(x.smoothed.covariance(2, 2))) * deg;
          out.weight_f[i] = static_cast<double>(x.forward_weight);
          out.weight_b[i] = static_cast<double>(x.backward_weight);
          out.flags_f[i] = x.forward.flags;
          out.flags_b[i] = x.backward.flags;
        });
    g_smoother_seconds[marg ? 0 : 1] +=
        static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC;
    g_smoother_samples[marg ? 0 : 1] += static_cast<double>(n);
    if (!s.ok()) {
      std::fprintf(stderr, "%s: %s\n", cap.source.c_str(), s.message().c_str());
      out.offline.assign(n, Quat::Constant(NAN));
    }
  }
  const T dt0 = static_cast<T>(t.size() > 1 ? t[1] - t[0] : 0.01);
  trimlab::OrientationFilter<T> f(pt, dt0);
  for (size_t i = 0; i < t.size(); ++i) {
    const T dt = i == 0 ? dt0 : static_cast<T>(t[i] - t[i - 1]);
    const V gi = g[i].cast<T>(), ai = a[i].cast<T>();
    if (marg) {
      f.UpdateMarg(gi, ai, m[i].cast<T>(), dt);
    } else {
      f.UpdateImu(gi, ai, dt);
    }
    out.forward[i] = f.quaternion().template cast<double>();
  }
  return out;
}

std::vector<std::string> ListTrials(const std::string& dir) {
  std::vector<std::string> names;
  if (DIR* d = opendir(dir.c_str())) {
    while (dirent* e = readdir(d)) {
      std::string n = e->d_name;
      if (n.size() > 5 && n.substr(n.size() - 5) == ".hdf5") names.push_back(n.substr(0, n.size() - 5));
    }
    closedir(d);
  }
  std::sort(names.begin(), names.end());
  return names;
}

bool Selected(const std::string& name) {
  if (FLAGS_trials.empty()) return true;
  size_t start = 0;
  while (start <= FLAGS_trials.size()) {
    size_t end = FLAGS_trials.find(',', start);
    if (end == std::string::npos) end = FLAGS_trials.size();
    const std::string prefix = FLAGS_trials.substr(start, end - start);
    if (!prefix.empty() && name.rfind(prefix, 0) == 0) return true;
    start = end + 1;
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "bench_broad_eval [--filter-params FILTER.json] [--trials 01,24] [--nooffline] "
      "[--settle-time S] [BROAD_DIR]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  const std::string dir = argc > 1 ? argv[1] : "../shared/datasets/broad";
  trimlab::OrientationFilterParams<double> params;
  if (!FLAGS_filter_params.empty()) {
    trimlab::Status s = trimlab::calib::LoadFilterParams(FLAGS_filter_params, &params);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.message().c_str());
      return 2;
    }
  }
  nlohmann::json info;
  {
    std::string text;
    if (trimlab::ReadFileToString(dir + "/trials.json", &text).ok()) {
      info = nlohmann::json::parse(text, nullptr, false);
    }
  }
  const std::vector<std::string> trials = ListTrials(dir);
  if (trials.empty()) {
    std::fprintf(stderr, "no *.hdf5 trials in %s\n", dir.c_str());
    return 2;
  }
  struct Row {
    std::string name;
    Errors marg, imu, marg_off, imu_off;
  };
  const bool offline = FLAGS_offline;
  std::vector<Row> rows;
  std::printf("%-44s | %20s | %20s", "trial", "9D total head  incl", "6D total head  incl");
  if (offline) std::printf(" | %20s | %6s", "offline 9D tot head incl", "6D inc");
  std::printf("\n");
  for (const std::string& name : trials) {
    if (!Selected(name)) continue;
    trimlab::Capture cap;
    trimlab::Status s = trimlab::ReadCaptureHdf5(dir + "/" + name + ".hdf5", &cap);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.message().c_str());
      return 2;
    }
    const size_t n = cap.num_samples();
    std::vector<Quat> ref(n);
    const auto &qw = cap.Column("ref_qw"), &qx = cap.Column("ref_qx"), &qy = cap.Column("ref_qy"),
               &qz = cap.Column("ref_qz");
    for (size_t i = 0; i < n; ++i) ref[i] = Quat(qw[i], qx[i], qy[i], qz[i]);
    const auto& movement = cap.Column("movement");
    Row row;
    row.name = name;
    const Track marg = FLAGS_float_filter ? Run<float>(cap, params, true, offline)
                                          : Run<double>(cap, params, true, offline);
    const Track imu = FLAGS_float_filter ? Run<float>(cap, params, false, offline)
                                         : Run<double>(cap, params, false, offline);
    row.marg = Evaluate(marg.forward, ref, movement);
    row.imu = Evaluate(imu.forward, ref, movement);
    std::printf("%-44s | %6.2f %6.2f %6.2f | %6.2f %6.2f %6.2f", name.c_str(), row.marg.total,
                row.marg.heading, row.marg.inclination, row.imu.total, row.imu.heading,
                row.imu.inclination);
    if (offline) {
      row.marg_off = Evaluate(marg.offline, ref, movement);
      row.imu_off = Evaluate(imu.offline, ref, movement);
      std::printf(" | %6.2f %6.2f %6.2f | %6.2f", row.marg_off.total, row.marg_off.heading,
                  row.marg_off.inclination, row.imu_off.inclination);
      if (FLAGS_trace_every > 0) {
        std::printf("\n");
        PrintTrace(name, marg, cap.Column("t"), ref, movement);
      }
    }
    std::printf("\n");
    std::fflush(stdout);
    rows.push_back(row);
  }
  std::printf("\n%-14s %3s | %20s | %7s", "group", "n", "9D total head  incl", "6D incl");
  if (offline) std::printf(" | %20s | %7s", "offline 9D tot head incl", "6D incl");
  std::printf("\n");
  double all_9d_total = -1, all_6d_inclination = -1;
  for (const char* group : {"undisturbed", "disturbed", "all_trials"}) {
    Errors sum{0, 0, 0}, sum_off{0, 0, 0};
    double imu_incl = 0, imu_incl_off = 0;
    int count = 0;
    for (const Row& r : rows) {
      bool in = std::string(group) == "all_trials";
      if (info.is_object() && info.contains("trials") && info["trials"].contains(r.name)) {
        for (const auto& gname : info["trials"][r.name]["groups"]) {
          if (gname == group) in = true;
        }
      } else if (!in) {
        in = r.name.find(group) != std::string::npos &&
             !(std::string(group) == "disturbed" && r.name.find("undisturbed") != std::string::npos);
      }
      if (!in) continue;
      sum.total += r.marg.total;
      sum.heading += r.marg.heading;
      sum.inclination += r.marg.inclination;
      imu_incl += r.imu.inclination;
      sum_off.total += r.marg_off.total;
      sum_off.heading += r.marg_off.heading;
      sum_off.inclination += r.marg_off.inclination;
      imu_incl_off += r.imu_off.inclination;
      ++count;
    }
    if (count == 0) continue;
    if (std::string(group) == "all_trials") {
      all_9d_total = sum.total / count;
      all_6d_inclination = imu_incl / count;
    }
    std::printf("%-14s %3d | %6.2f %6.2f %6.2f | %7.2f", group, count, sum.total / count,
                sum.heading / count, sum.inclination / count, imu_incl / count);
    if (offline) {
      std::printf(" | %6.2f %6.2f %6.2f | %7.2f", sum_off.total / count, sum_off.heading / count,
                  sum_off.inclination / count, imu_incl_off / count);
    }
    std::printf("\n");
  }
  if (offline && g_smoother_samples[0] > 0) {
    std::printf("\nsmoother CPU time (%s, all passes and the fusion, sink included): 9D %.0f ns/sample, "
                "6D %.0f ns/sample\n",
                FLAGS_float_filter ? "float" : "double",
                1e9 * g_smoother_seconds[0] / g_smoother_samples[0],
                1e9 * g_smoother_seconds[1] / g_smoother_samples[1]);
  }
  // Goal: at least as accurate as VQF 2.1.1 with its defaults on the same 15 trials (published
  // figures: 9D total undisturbed 1.93, disturbed 3.33, all 2.58 deg; 6D inclination 0.77 deg).
  // Defined on the whole set only; a --trials selection just prints.
  constexpr double kVqf9dAll = 2.58, kVqf6dInclination = 0.77;
  std::printf("\nVQF 2.1.1 defaults on the same 15 trials: 9D total undisturbed 1.93, "
              "disturbed 3.33, all %.2f; 6D inclination %.2f (deg)\n", kVqf9dAll, kVqf6dInclination);
  if (!FLAGS_trials.empty() || rows.size() < 15) return 0;
  const bool met = all_9d_total <= kVqf9dAll && all_6d_inclination <= kVqf6dInclination;
  std::printf("goal (9D total <= %.2f and 6D inclination <= %.2f deg over all trials): %s\n",
              kVqf9dAll, kVqf6dInclination, met ? "met" : "NOT met");
  return met ? 0 : 1;
}
