// Consistency of the orientation filter's covariance (docs/filters.md, "Consistency"): Monte Carlo
// runs on simulated motion with the filter's parameters matched to the simulated sensors, and the
// normalised estimation error squared (NEES) e' P^-1 e of its error state against the chi-square
// distribution.
//
//   bench_filter_consistency [--runs 200] [--duration 60] [--rate 100] [--bias_walk 1e-4]
//
// The motion and sensors come from tests/estimators/orientation_motion.h: smooth random rotation,
// the gyroscope sampled at the middle of each interval (what the filter's strapdown step
// assumes), white noise given as densities, a constant bias plus a random walk, a 50 uT field at
// 60 deg dip. Matched parameters: gyro_noise_density, gyro_bias_random_walk, accel_noise and
// mag_noise from the simulated densities, no accelerometer low-pass, no rate noise, no gating:
// the filter's model is then the simulation's, and a consistent filter has, at every time,
// mean NEES over the runs in the two-sided 95% band of chi-square(k * runs) / runs (k the
// dimension of the error block).
//
// Blocks: 9-axis attitude (3: tilt x, y and heading, earth frame), tilt (2), heading (1), gyro
// bias (3, sensor frame), full state (6); 6-axis tilt (2, the heading frame's offset removed,
// since 6-axis heading is unobservable) and bias (3).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <gflags/gflags.h>

#include "estimators/orientation_motion.h"
#include "trimlab/estimators/orientation_filter.h"
#include "trimlab/estimators/types.h"

DEFINE_int32(runs, 200, "Monte Carlo runs");
DEFINE_double(duration, 60.0, "seconds per run");
DEFINE_double(rate, 100.0, "sample rate, Hz");
DEFINE_double(bias_walk, 1e-4, "simulated gyroscope bias random walk, rad/s^2/sqrt(Hz)");
DEFINE_double(checkpoint_every, 5.0, "seconds between checkpoints (the first at 2 checkpoints)");

namespace {

using trimlab_test::ChiSquareQuantile;
using trimlab_test::MotionConfig;
using trimlab_test::MotionGenerator;
using trimlab_test::Sample;

constexpr double kDeg = trimlab::kRadPerDeg;

trimlab::OrientationFilterParams<double> MatchedParams(const MotionConfig& c) {
  trimlab::OrientationFilterParams<double> p;
  p.gyro_noise_density = c.gyro_noise_density;
  p.gyro_rate_noise = 0.0;
  p.gyro_bias_random_walk = c.bias_random_walk;
  p.gyro_bias_sigma_init = 0.5 * kDeg;
  p.accel_noise = c.accel_noise_density * std::sqrt(c.rate_hz);
  p.accel_filter_tau = 0.0;
  p.accel_gate = 1e3;
  p.mag_noise = c.mag_noise_density * std::sqrt(c.rate_hz);
  return p;
}

// e' P^-1 e for the sub-block of the 6-state error given by `idx`.
template <int K>
double Nees(const Eigen::Matrix<double, 6, 1>& e, const Eigen::Matrix<double, 6, 6>& p,
            const int (&idx)[K]) {
  Eigen::Matrix<double, K, 1> ek;
  Eigen::Matrix<double, K, K> pk;
  for (int i = 0; i < K; ++i) {
    ek[i] = e[idx[i]];
    for (int j = 0; j < K; ++j) pk(i, j) = p(idx[i], idx[j]);
  }
  return ek.dot(pk.ldlt().solve(ek));
}

struct Block {
  const char* name;
  int dof;
  std::vector<double> sum;  // per checkpoint, over runs
};

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage("bench_filter_consistency [--runs N] [--duration S] [--rate HZ]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  const int runs = FLAGS_runs;
  const int samples = static_cast<int>(std::lround(FLAGS_duration * FLAGS_rate));
  const int every = static_cast<int>(std::lround(FLAGS_checkpoint_every * FLAGS_rate));
  if (runs < 1 || samples < 1 || every < 1) {
    std::fprintf(stderr, "--runs, --duration, --rate and --checkpoint_every must be positive\n");
    return 2;
  }
  std::vector<int> checkpoints;
  for (int k = 2 * every; k <= samples; k += every) checkpoints.push_back(k);
  const size_t nc = checkpoints.size();
  std::vector<Block> blocks = {{"9D attitude", 3, {}}, {"9D tilt", 2, {}},  {"9D heading", 1, {}},
                               {"9D bias", 3, {}},     {"9D full", 6, {}},  {"6D tilt", 2, {}},
                               {"6D bias", 3, {}}};
  for (Block& b : blocks) b.sum.assign(nc, 0.0);
  const int kAtt[3] = {0, 1, 2}, kTilt[2] = {0, 1}, kHead[1] = {2}, kBias[3] = {3, 4, 5};
  const int kFull[6] = {0, 1, 2, 3, 4, 5};

  for (int run = 0; run < runs; ++run) {
    MotionConfig c;
    c.seed = 1000 + static_cast<unsigned>(run);
    c.rate_hz = FLAGS_rate;
    c.bias_random_walk = FLAGS_bias_walk;
    c.bias = Eigen::Vector3d(0.3, -0.2, 0.1) * kDeg;
    MotionGenerator gen(c);
    const trimlab::OrientationFilterParams<double> p = MatchedParams(c);
    trimlab::OrientationFilter<double> marg(p, gen.dt()), imu(p, gen.dt());
    size_t next = 0;
    for (int i = 1; i <= samples && next < nc; ++i) {
      const Sample s = gen.Next();
      marg.UpdateMarg(s.gyro, s.accel, s.mag, gen.dt());
      imu.UpdateImu(s.gyro, s.accel, gen.dt());
      if (i != checkpoints[next]) continue;
      Eigen::Matrix<double, 6, 1> e;
      e << trimlab_test::ErrorEarth(s.q_true, marg.quaternion()), s.bias_true - marg.gyro_bias();
      blocks[0].sum[next] += Nees(e, marg.covariance(), kAtt);
      blocks[1].sum[next] += Nees(e, marg.covariance(), kTilt);
      blocks[2].sum[next] += Nees(e, marg.covariance(), kHead);
      blocks[3].sum[next] += Nees(e, marg.covariance(), kBias);
      blocks[4].sum[next] += Nees(e, marg.covariance(), kFull);
      // 6-axis: remove the heading part of E = q_true (x) q_est^-1 on the earth side (the offset
      // between the true and the filter's arbitrary heading frame), keep the tilt.
      Eigen::Vector4d err = trimlab_test::QMul(s.q_true, trimlab_test::QConj(imu.quaternion()));
      const double psi = 2.0 * std::atan2(err[3], err[0]);
      const Eigen::Vector4d undo(std::cos(0.5 * psi), 0, 0, -std::sin(0.5 * psi));
      err = trimlab_test::QMul(undo, err);
      Eigen::Matrix<double, 6, 1> e6;
      e6 << trimlab_test::ErrorEarth(err, Eigen::Vector4d(1, 0, 0, 0)),
          s.bias_true - imu.gyro_bias();
      blocks[5].sum[next] += Nees(e6, imu.covariance(), kTilt);
      blocks[6].sum[next] += Nees(e6, imu.covariance(), kBias);
      ++next;
    }
  }

  std::printf("orientation filter NEES: %d Monte Carlo runs of %.0f s at %.0f Hz, matched "
              "parameters\n(mean over runs; two-sided 95%% band of chi-square(k runs) / runs)\n\n",
              runs, FLAGS_duration, FLAGS_rate);
  std::printf("%-12s %3s %17s |", "block", "k", "95% band");
  for (size_t j = 0; j < nc; ++j) std::printf(" %5.0fs", checkpoints[j] / FLAGS_rate);
  std::printf(" | in band  mean\n");
  std::vector<std::string> failed;
  for (const Block& b : blocks) {
    const double dof = static_cast<double>(b.dof) * runs;
    const double lo = ChiSquareQuantile(0.025, dof) / runs;
    const double hi = ChiSquareQuantile(0.975, dof) / runs;
    std::printf("%-12s %3d   [%6.3f, %6.3f] |", b.name, b.dof, lo, hi);
    int in = 0;
    double mean = 0;
    for (size_t j = 0; j < nc; ++j) {
      const double m = b.sum[j] / runs;
      mean += m / nc;
      if (m > lo && m < hi) ++in;
      std::printf(" %6.3f", m);
    }
    std::printf(" | %3d/%zu  %5.3f\n", in, nc, mean);
    // Goal per block: most checkpoints inside the 95 % band (a consistent filter has about 95 %)
    // and the time-averaged mean NEES within 20 % of the block's dimension.
    const bool block_ok = in >= static_cast<int>(std::ceil(0.75 * static_cast<double>(nc))) &&
                          mean >= 0.8 * b.dof && mean <= 1.2 * b.dof;
    if (!block_ok) failed.push_back(b.name);
  }
  std::printf("\ngoal (every block: >= 75 %% of checkpoints in the 95 %% band, mean NEES within "
              "20 %% of k): %s", failed.empty() ? "met\n" : "NOT met:");
  for (const std::string& f : failed) std::printf(" %s;", f.c_str());
  if (!failed.empty()) std::printf("\n");
  return failed.empty() ? 0 : 1;
}
