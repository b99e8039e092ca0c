// Offline orientation smoother (calib/orientation_smoother.h) on simulated motion with known
// truth (datasets/sim): lower error than the forward filter, no start-up transient, a consistent
// combined covariance (Monte Carlo NEES), 6-axis heading kept in the forward's frame, magnetic
// disturbances, block-size independence, float vs double, the fusion step itself, altitude.
#include "trimlab/calib/orientation_smoother.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "trimlab/calib/fuse.h"
#include "trimlab/datasets/sim/motion.h"
#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/altimeter.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

constexpr double kDeg = trimlab::kRadPerDeg;

Eigen::Vector4d Q(const Eigen::Quaterniond& q) { return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()); }
Eigen::Vector4d Conj(const Eigen::Vector4d& q) { return Eigen::Vector4d(q[0], -q[1], -q[2], -q[3]); }
Eigen::Vector4d Mul(const Eigen::Vector4d& a, const Eigen::Vector4d& b) {
  return orientation_internal::Mul<double>(a, b);
}

// Earth-frame error rotation vector of q_est against q_true (q_est = Exp(e) (x) q_true).
Eigen::Vector3d ErrorEarth(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  Eigen::Vector4d e = Mul(q_est, Conj(q_true));
  if (e[0] < 0) e = -e;
  const double s = e.tail<3>().norm();
  if (s < 1e-15) return 2.0 * e.tail<3>();
  return e.tail<3>() * (2.0 * std::atan2(s, e[0]) / s);
}
double InclinationDeg(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  const Eigen::Vector4d e = Mul(q_est, Conj(q_true));
  return 2.0 * std::acos(std::min(1.0, std::sqrt(e[0] * e[0] + e[3] * e[3]))) / kDeg;
}
double HeadingDeg(const Eigen::Vector4d& q_est, const Eigen::Vector4d& q_true) {
  const Eigen::Vector4d e = Mul(q_est, Conj(q_true));
  return 2.0 * std::atan(e[3] / e[0]) / kDeg;
}

// Free 3-D motion from the first sample (no initial rest), white noise, a constant gyroscope
// bias (the trim offset: raw = true + offset) plus random walk.
sim::SimConfig FreeMotion(uint64_t seed, double duration_s, double linear_accel,
                          const Eigen::Vector3d& gyro_bias) {
  sim::SimConfig c;
  c.seed = seed;
  c.motion.kind = sim::MotionKind::kFreeMotion;
  c.motion.rate_hz = 100.0;
  c.motion.duration_s = duration_s;
  c.motion.initial_rest_s = 0.0;
  c.motion.tumble_rate_rad_s = 1.0;
  c.motion.linear_accel_m_s2 = linear_accel;
  c.gyro.noise_density = 1.5e-4;      // rad/s/sqrt(Hz)
  c.gyro.bias_random_walk = 1e-5;     // rad/s^2/sqrt(Hz)
  c.gyro.trim.present = true;
  c.gyro.trim.offset = gyro_bias;     // rad/s
  c.accel.noise_density = 1.5e-3;     // m/s^2/sqrt(Hz)
  c.mag.noise_density = sim::WhiteNoiseDensity(0.3, 100.0);  // 0.3 uT per sample
  c.field_ut = 50.0;
  c.dip_deg = 60.0;
  return c;
}

struct SimRun {
  Capture cap;
  sim::SimTruth truth;
  std::vector<Eigen::Vector4d> q_true;
  std::vector<Eigen::Vector3d> bias_true;
};

// The simulator samples the rate at each instant; the filter's model takes gyro[k] as the rate
// over [t[k-1], t[k]]. For a model-exact test the true part of each reading is replaced by the
// exact rotation of that interval (the sensor errors, noise and bias, stay as drawn).
SimRun Simulate(const sim::SimConfig& c) {
  SimRun r;
  EXPECT_TRUE(sim::Simulate(c, &r.cap, &r.truth).ok());
  const std::vector<double>& t = r.cap.Column("t");
  const char* axes[3] = {"gx", "gy", "gz"};
  for (size_t k = r.truth.q_earth_sensor.size(); k-- > 1;) {
    const Eigen::Quaterniond dq =
        r.truth.q_earth_sensor[k - 1].conjugate() * r.truth.q_earth_sensor[k];
    const Eigen::Vector3d w = sim::LogQuat(dq) / (t[k] - t[k - 1]) - r.truth.omega_sensor[k];
    for (int a = 0; a < 3; ++a) r.cap.MutableColumn(axes[a])[k] += w[a];
  }
  for (size_t i = 0; i < r.truth.q_earth_sensor.size(); ++i) {
    r.q_true.push_back(Q(r.truth.q_earth_sensor[i]));
    Eigen::Vector3d b = c.gyro.trim.offset;
    if (!r.truth.gyro_bias_walk.empty()) b += r.truth.gyro_bias_walk[i];
    r.bias_true.push_back(b);
  }
  return r;
}

// Filter parameters for the simulated sensors of FreeMotion, set here rather than taken from the
// defaults (tuned on BROAD): the raw accelerometer (no low-pass) with its error, mostly the
// 1 m/s^2 RMS linear acceleration, as the accelerometer noise; the rest as the defaults.
OrientationFilterParams<double> SimParams() {
  OrientationFilterParams<double> p;
  p.accel_filter_tau = 0.0;
  p.accel_noise = 1.0;
  return p;
}

SmootherInput Input(const Capture& cap, bool marg) {
  SmootherInput in;
  in.t = &cap.Column("t");
  in.gyro = cap.GetTriad('g');
  in.accel = cap.GetTriad('a');
  if (marg) in.mag = cap.GetTriad('m');
  return in;
}

template <typename T = double>
std::vector<SmoothedSample<T>> Smooth(const Capture& cap, bool marg,
                                      const OrientationFilterParams<double>& p,
                                      size_t block_size = 4096) {
  std::vector<SmoothedSample<T>> out;
  SmootherOptions o;
  o.marg = marg;
  o.block_size = block_size;
  const Status s = SmoothOrientation<T>(Input(cap, marg), p.template cast<T>(), o,
                                        [&](const SmoothedSample<T>& x) { out.push_back(x); });
  EXPECT_TRUE(s.ok()) << s.message();
  return out;
}

// The runtime filter alone over the capture (what `trimlab fuse` writes): quaternion, bias, flags.
struct Forward {
  std::vector<Eigen::Vector4d> q;
  std::vector<Eigen::Vector3d> bias;
  std::vector<uint32_t> flags;
};
Forward RunForward(const Capture& cap, bool marg, const OrientationFilterParams<double>& p) {
  Forward out;
  const std::vector<double>& t = cap.Column("t");
  const Triad g = cap.GetTriad('g'), a = cap.GetTriad('a'), m = cap.GetTriad('m');
  OrientationFilter<double> f(p, t[1] - t[0]);
  for (size_t i = 0; i < t.size(); ++i) {
    const double dt = i == 0 ? t[1] - t[0] : t[i] - t[i - 1];
    if (marg) {
      f.UpdateMarg(g[i], a[i], m[i], dt);
    } else {
      f.UpdateImu(g[i], a[i], dt);
    }
    out.q.push_back(f.quaternion());
    out.bias.push_back(f.gyro_bias());
    out.flags.push_back(f.flags());
  }
  return out;
}

// RMS of f(i) over samples [begin, end).
template <typename F>
double Rms(size_t begin, size_t end, F f) {
  double s = 0;
  for (size_t i = begin; i < end; ++i) s += f(i) * f(i);
  return std::sqrt(s / static_cast<double>(end - begin));
}

// The smoother over a log that starts in motion with an unknown gyroscope bias: the forward
// filter needs seconds to learn the bias (and the 9-axis heading), the smoothed track does not.
TEST(OrientationSmoother, BeatsForwardAndRemovesTheStartTransient9D) {
  const SimRun r = Simulate(FreeMotion(11, 40.0, 1.0, Eigen::Vector3d(0.8, -0.6, 0.5) * kDeg));
  const auto out = Smooth(r.cap, true, SimParams());
  const Forward fw = RunForward(r.cap, true, SimParams());
  ASSERT_EQ(out.size(), r.q_true.size());
  auto fwd = [&](size_t i) { return ErrorEarth(fw.q[i], r.q_true[i]).norm() / kDeg; };
  auto smo = [&](size_t i) { return ErrorEarth(out[i].smoothed.q_earth_sensor, r.q_true[i]).norm() / kDeg; };
  const size_t n = out.size(), first = 500, mid_lo = 1000, mid_hi = 3000;
  const double fwd_all = Rms(0, n, fwd), smo_all = Rms(0, n, smo);
  const double fwd_first = Rms(0, first, fwd), smo_first = Rms(0, first, smo);
  const double smo_mid = Rms(mid_lo, mid_hi, smo), smo_last = Rms(n - first, n, smo);
  std::printf("9D RMS deg: all fwd %.3f smo %.3f | first 5 s fwd %.3f smo %.3f | mid smo %.3f | "
              "last 5 s smo %.3f fwd %.3f\n",
              fwd_all, smo_all, fwd_first, smo_first, smo_mid, smo_last, Rms(n - first, n, fwd));
  EXPECT_LT(smo_all, 0.5 * fwd_all);
  EXPECT_LT(smo_first, 0.3 * fwd_first);
  // The start is no worse than the middle of the log (the transient has vanished); at the end,
  // where the backward filter is fresh, the smoothed track keeps to the forward one.
  EXPECT_LT(smo_first, 2.0 * smo_mid);
  EXPECT_LT(smo_last, 1.5 * Rms(n - first, n, fwd));
  // The bias is known from the first sample on.
  const Eigen::Vector3d db = out[50].smoothed.gyro_bias - r.bias_true[50];
  const Eigen::Vector3d sb = out[50].smoothed.covariance.diagonal().tail<3>().cwiseSqrt();
  std::printf("bias error at 0.5 s (deg/s): %.4f %.4f %.4f, sigma %.4f %.4f %.4f, forward %.4f\n",
              db.x() / kDeg, db.y() / kDeg, db.z() / kDeg, sb.x() / kDeg, sb.y() / kDeg,
              sb.z() / kDeg, (fw.bias[50] - r.bias_true[50]).norm() / kDeg);
  for (int a = 0; a < 3; ++a) EXPECT_LT(std::abs(db[a]), 4.0 * sb[a] + 1e-4);
  EXPECT_LT(db.norm(), 0.25 * (fw.bias[50] - r.bias_true[50]).norm());
}

// 6-axis: inclination improves the same way; the heading stays in the forward's frame (the
// backward's own heading frame is arbitrary and is not mixed in).
TEST(OrientationSmoother, BeatsForwardInInclination6D) {
  const SimRun r = Simulate(FreeMotion(12, 40.0, 1.0, Eigen::Vector3d(0.8, -0.6, 0.5) * kDeg));
  const auto out = Smooth(r.cap, false, SimParams());
  const Forward fw = RunForward(r.cap, false, SimParams());
  ASSERT_EQ(out.size(), r.q_true.size());
  auto fwd = [&](size_t i) { return InclinationDeg(fw.q[i], r.q_true[i]); };
  auto smo = [&](size_t i) { return InclinationDeg(out[i].smoothed.q_earth_sensor, r.q_true[i]); };
  const size_t n = out.size(), first = 500;
  const double fwd_all = Rms(0, n, fwd), smo_all = Rms(0, n, smo);
  const double fwd_first = Rms(0, first, fwd), smo_first = Rms(0, first, smo);
  const double smo_mid = Rms(1000, 3000, smo);
  // Heading relative to the true heading at the first sample (the 6-axis frame's origin).
  const double h0 = HeadingDeg(fw.q[0], r.q_true[0]);
  auto fwd_h = [&](size_t i) { return HeadingDeg(fw.q[i], r.q_true[i]) - h0; };
  auto smo_h = [&](size_t i) { return HeadingDeg(out[i].smoothed.q_earth_sensor, r.q_true[i]) - h0; };
  std::printf("6D inclination RMS deg: all fwd %.3f smo %.3f | first 5 s fwd %.3f smo %.3f | mid smo "
              "%.3f | heading drift RMS fwd %.3f smo %.3f\n",
              fwd_all, smo_all, fwd_first, smo_first, smo_mid, Rms(0, n, fwd_h), Rms(0, n, smo_h));
  EXPECT_LT(smo_all, 0.5 * fwd_all);
  EXPECT_LT(smo_first, 0.3 * fwd_first);
  EXPECT_LT(smo_first, 2.0 * smo_mid);
  // Same heading frame as the forward filter at the start, and the heading drift no larger.
  EXPECT_LT(std::abs(HeadingDeg(out[0].smoothed.q_earth_sensor, fw.q[0])), 0.1);
  EXPECT_LT(Rms(0, n, smo_h), Rms(0, n, fwd_h) + 0.05);
}

// Parameters matched to the simulated sensors (white noise, no linear acceleration, no
// accelerometer low-pass): the filter's model is then exact and its covariance consistent.
OrientationFilterParams<double> MatchedParams(const sim::SimConfig& c) {
  OrientationFilterParams<double> p;
  p.gyro_noise_density = c.gyro.noise_density;
  p.gyro_rate_noise = 0.0;
  p.gyro_bias_random_walk = c.gyro.bias_random_walk;
  p.accel_noise = sim::WhiteNoiseSigma(c.accel.noise_density, c.motion.rate_hz);
  p.accel_filter_tau = 0.0;
  p.accel_gate = 1e3;
  p.mag_noise = sim::WhiteNoiseSigma(c.mag.noise_density, c.motion.rate_hz);
  p.gyro_bias_sigma_init = 0.5 * kDeg;
  return p;
}

// Monte Carlo NEES of the smoothed attitude (3) and attitude + bias (6) against the combined
// covariance, at checkpoints from the first to the last second: the mean over runs lies in the
// two-sided 95% chi-square band for 3 * runs (6 * runs) degrees of freedom.
TEST(OrientationSmoother, CombinedCovarianceIsConsistent) {
  constexpr int kRuns = 20;
  constexpr int kCheckpoints = 10;
  const size_t kSamples = 2000;  // 20 s at 100 Hz
  std::vector<double> nees3(kCheckpoints, 0.0), nees6(kCheckpoints, 0.0);
  std::vector<double> f3(kCheckpoints, 0.0), b3(kCheckpoints, 0.0);
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int run = 0; run < kRuns; ++run) {
    // The true bias drawn from the filter's prior.
    const Eigen::Vector3d b(normal(rng), normal(rng), normal(rng));
    sim::SimConfig c = FreeMotion(200 + run, kSamples / 100.0, 0.0, 0.5 * kDeg * b);
    const SimRun r = Simulate(c);
    const auto out = Smooth(r.cap, true, MatchedParams(c));
    ASSERT_EQ(out.size(), kSamples);
    for (int j = 0; j < kCheckpoints; ++j) {
      const size_t i = 50 + j * (kSamples - 100) / (kCheckpoints - 1);
      const auto& s = out[i].smoothed;
      const Eigen::Vector3d e = ErrorEarth(r.q_true[i], s.q_earth_sensor);
      nees3[j] += e.dot(s.covariance.topLeftCorner<3, 3>().ldlt().solve(e));
      Eigen::Matrix<double, 6, 1> e6;
      e6 << e, r.bias_true[i] - s.gyro_bias;
      nees6[j] += e6.dot(s.covariance.ldlt().solve(e6));
      {
        const Eigen::Vector3d ef = ErrorEarth(r.q_true[i], out[i].forward.q_earth_sensor);
        f3[j] += ef.dot(out[i].forward.covariance.topLeftCorner<3, 3>().ldlt().solve(ef));
        const Eigen::Vector3d eb = ErrorEarth(r.q_true[i], out[i].backward.q_earth_sensor);
        b3[j] += eb.dot(out[i].backward.covariance.topLeftCorner<3, 3>().ldlt().solve(eb));
      }
      // With both directions settled the fusion is optimal and never loses information.
      if (out[i].forward_weight == 1.0 && out[i].backward_weight == 1.0) {
        EXPECT_LE(s.covariance.trace(), out[i].forward.covariance.trace() * (1 + 1e-9));
        EXPECT_LE(s.covariance.trace(), out[i].backward.covariance.trace() * (1 + 1e-9));
      }
    }
  }
  // chi2(60) 2.5% / 97.5%: 40.48 and 83.30; chi2(120): 91.57 and 152.21.
  int in3 = 0, in6 = 0;
  for (int j = 0; j < kCheckpoints; ++j) {
    in3 += nees3[j] > 40.48 && nees3[j] < 83.30;
    in6 += nees6[j] > 91.57 && nees6[j] < 152.21;
    std::printf("checkpoint %d: NEES(3) mean %.2f  NEES(6) mean %.2f  fwd %.2f bwd %.2f\n", j, nees3[j] / kRuns,
                nees6[j] / kRuns, f3[j] / kRuns, b3[j] / kRuns);
  }
  EXPECT_GE(in3, 8);
  EXPECT_GE(in6, 8);
}

// A magnet near the sensor now and then (earth-frame field added for 3 s), the first one from the
// first sample on: the forward filter aligns its heading on the disturbed field and needs tens
// of seconds to recover; the smoother waits with that alignment (the backward filter, with its
// reference, knows the field is disturbed) and both directions reject the later magnets, each
// with its heading drifting from its own side, so the fused heading stays close. The same with
// the log cut inside a disturbance (the backward filter starts next to the magnet). The
// disturbance flags, each direction late at its trailing edge, are trimmed to where both agree.
TEST(OrientationSmoother, MagneticDisturbances) {
  sim::SimConfig c = FreeMotion(21, 60.0, 0.5, Eigen::Vector3d(0.3, -0.2, 0.4) * kDeg);
  c.disturbance.rate_per_s = 1.0 / 10.0;
  c.disturbance.duration_s = 3.0;
  c.disturbance.min_ut = 30.0;
  c.disturbance.max_ut = 60.0;
  const SimRun full = Simulate(c);
  // The first event covers the start; cut the second log 1 s into the last event after 50 s.
  ASSERT_TRUE(full.truth.disturbed[50]);
  size_t cut = 5000;
  while (cut < full.q_true.size() && !full.truth.disturbed[cut]) ++cut;
  cut += 100;
  ASSERT_LT(cut, full.q_true.size());
  ASSERT_TRUE(full.truth.disturbed[cut - 1]);
  for (size_t end : {full.q_true.size(), cut}) {
    const Capture cap = full.cap.Slice(0, end);
    const auto out = Smooth(cap, true, SimParams());
    const Forward fw = RunForward(cap, true, SimParams());
    ASSERT_EQ(out.size(), end);
    size_t disturbed = 0, fwd_false = 0, smo_false = 0, smo_hit = 0;
    double fwd_h = 0, smo_h = 0;
    for (size_t i = 0; i < end; ++i) {
      const bool truth = full.truth.disturbed[i] != 0;
      const bool f = (fw.flags[i] & kOrientationMagDisturbed) != 0;
      const bool sm = (out[i].smoothed.flags & kOrientationMagDisturbed) != 0;
      if (truth) {
        ++disturbed;
        smo_hit += sm;
        const double ef = HeadingDeg(fw.q[i], full.q_true[i]);
        const double es = HeadingDeg(out[i].smoothed.q_earth_sensor, full.q_true[i]);
        fwd_h += ef * ef;
        smo_h += es * es;
      } else if (i > 1000) {  // after the forward filter has a field reference
        fwd_false += f;
        smo_false += sm;
      }
    }
    ASSERT_GT(disturbed, 500u);
    fwd_h = std::sqrt(fwd_h / disturbed);
    smo_h = std::sqrt(smo_h / disturbed);
    std::printf("%zu samples, %zu disturbed: heading RMS there fwd %.3f smo %.3f deg; smoothed "
                "flags %zu of them; clean samples flagged fwd %zu smo %zu\n",
                end, disturbed, fwd_h, smo_h, smo_hit, fwd_false, smo_false);
    EXPECT_LT(smo_h, 0.5);
    EXPECT_LT(smo_h, 0.1 * fwd_h);
    // Nearly all disturbed samples are flagged, and fewer clean ones than by the forward filter.
    EXPECT_GT(smo_hit, disturbed * 9 / 10);
    EXPECT_LT(smo_false, fwd_false);
  }
}

// The checkpointed backward pass regenerates exactly what one pass gives: any block size, the
// same numbers.
TEST(OrientationSmoother, BlockSizeDoesNotChangeTheResult) {
  const SimRun r = Simulate(FreeMotion(31, 10.0, 1.0, Eigen::Vector3d(0.5, 0.2, -0.3) * kDeg));
  for (bool marg : {true, false}) {
    const auto one = Smooth(r.cap, marg, SimParams(), 100000);
    const auto many = Smooth(r.cap, marg, SimParams(), 77);
    ASSERT_EQ(one.size(), many.size());
    for (size_t i = 0; i < one.size(); ++i) {
      ASSERT_EQ(one[i].smoothed.q_earth_sensor, many[i].smoothed.q_earth_sensor) << i;
      ASSERT_EQ(one[i].smoothed.covariance, many[i].smoothed.covariance) << i;
      ASSERT_EQ(one[i].backward.gyro_bias, many[i].backward.gyro_bias) << i;
      ASSERT_EQ(one[i].smoothed.flags, many[i].smoothed.flags) << i;
    }
  }
}

// Float runs the same smoother: the attitude agrees with double well below the error.
TEST(OrientationSmoother, FloatAgreesWithDouble) {
  const SimRun r = Simulate(FreeMotion(41, 20.0, 1.0, Eigen::Vector3d(0.5, 0.2, -0.3) * kDeg));
  for (bool marg : {true, false}) {
    const auto d = Smooth<double>(r.cap, marg, SimParams());
    const auto f = Smooth<float>(r.cap, marg, SimParams());
    ASSERT_EQ(d.size(), f.size());
    double worst = 0;
    for (size_t i = 0; i < d.size(); ++i) {
      const Eigen::Vector4d qf = f[i].smoothed.q_earth_sensor.cast<double>();
      worst = std::max(worst, ErrorEarth(qf, d[i].smoothed.q_earth_sensor).norm() / kDeg);
    }
    std::printf("%s float vs double: worst %.4f deg\n", marg ? "9D" : "6D", worst);
    EXPECT_LT(worst, 0.02);
  }
}

// The fusion step on hand-made estimates.
TEST(OrientationSmoother, FusionOfTwoEstimates) {
  using E = OrientationEstimate<double>;
  E f, b;
  f.flags = b.flags = kOrientationInitialised;
  f.q_earth_sensor = Eigen::Vector4d(1, 0, 0, 0);
  f.covariance = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
  b.covariance = f.covariance;
  // Backward 2 deg about x and 10 deg about up; bias differs by 0.2 deg/s on z.
  b.q_earth_sensor =
      Mul(Q(Eigen::Quaterniond(Eigen::AngleAxisd(10 * kDeg, Eigen::Vector3d::UnitZ()))),
          Q(Eigen::Quaterniond(Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d::UnitX()))));
  b.gyro_bias = Eigen::Vector3d(0, 0, 0.2 * kDeg);
  // 9-axis, equal covariances: halfway, half the covariance.
  E s = FuseOrientationEstimates(f, b, true);
  const Eigen::Vector3d half = 0.5 * ErrorEarth(b.q_earth_sensor, f.q_earth_sensor);
  EXPECT_LT((ErrorEarth(s.q_earth_sensor, f.q_earth_sensor) - half).norm(), 1e-9);
  EXPECT_NEAR(s.gyro_bias.z(), 0.1 * kDeg, 1e-12);
  EXPECT_LT((s.covariance - 0.5 * f.covariance).norm(), 1e-12);
  // 6-axis: the heading stays the forward's; the tilt goes halfway.
  s = FuseOrientationEstimates(f, b, false);
  EXPECT_NEAR(HeadingDeg(s.q_earth_sensor, f.q_earth_sensor), 0.0, 1e-6);
  EXPECT_NEAR(InclinationDeg(s.q_earth_sensor, f.q_earth_sensor), 1.0, 1e-3);
  EXPECT_NEAR(s.covariance(2, 2), 1e-4, 1e-12);
  EXPECT_NEAR(s.covariance(0, 0), 0.5e-4, 1e-12);
  // Weights: a fresh forward direction (weight 0) gives the backward estimate and covariance; a
  // fresh backward one (weight 0) the forward's.
  s = FuseOrientationEstimates(f, b, true, 0.0, 1.0);
  EXPECT_LT(ErrorEarth(s.q_earth_sensor, b.q_earth_sensor).norm(), 1e-9);
  EXPECT_LT((s.covariance - b.covariance).norm(), 1e-12);
  s = FuseOrientationEstimates(f, b, true, 1.0, 0.0);
  EXPECT_EQ(s.q_earth_sensor, f.q_earth_sensor);
  // An uninitialised direction contributes nothing.
  E none = b;
  none.flags = 0;
  s = FuseOrientationEstimates(f, none, true);
  EXPECT_EQ(s.q_earth_sensor, f.q_earth_sensor);
  s = FuseOrientationEstimates(none, b, true);
  EXPECT_EQ(s.q_earth_sensor, b.q_earth_sensor);
  // Flags: rest from either, disturbed and rejected only when both say so, invalid input from
  // the forward (the sample's own data).
  f.flags = kOrientationInitialised | kOrientationMagDisturbed | kOrientationMagRejected |
            kOrientationInvalidInput;
  b.flags = kOrientationInitialised | kOrientationRest | kOrientationMagDisturbed |
            kOrientationMagUsed | kOrientationMagReference;
  s = FuseOrientationEstimates(f, b, true);
  EXPECT_EQ(s.flags, static_cast<uint32_t>(kOrientationInitialised | kOrientationRest |
                                           kOrientationMagDisturbed | kOrientationMagUsed |
                                           kOrientationMagReference | kOrientationInvalidInput));
}

TEST(OrientationSmoother, BadInputIsAnError) {
  const SimRun r = Simulate(FreeMotion(51, 1.0, 0.0, Eigen::Vector3d::Zero()));
  auto run = [&](const SmootherInput& in, const SmootherOptions& o) {
    return SmoothOrientation<double>(in, SimParams(), o, [](const SmoothedSample<double>&) {});
  };
  SmootherOptions o;
  EXPECT_TRUE(run(Input(r.cap, true), o).ok());
  SmootherInput in = Input(r.cap, false);
  EXPECT_EQ(run(in, o).code(), StatusCode::kInvalidInput);  // 9-axis without magnetometer
  in = Input(r.cap, true);
  in.t = nullptr;
  EXPECT_EQ(run(in, o).code(), StatusCode::kInvalidInput);
  const Capture one = r.cap.Slice(0, 1);
  EXPECT_EQ(run(Input(one, true), o).code(), StatusCode::kInvalidInput);
  const Capture shorter = r.cap.Slice(0, 50);
  in = Input(r.cap, true);
  in.accel = shorter.GetTriad('a');
  EXPECT_EQ(run(in, o).code(), StatusCode::kInvalidInput);
  o.block_size = 0;
  EXPECT_EQ(run(Input(r.cap, true), o).code(), StatusCode::kInvalidInput);
  // Odd values are flags, not errors, and never NaN outputs.
  Capture odd = r.cap;
  odd.MutableColumn("ax")[30] = NAN;
  odd.MutableColumn("gx")[31] = INFINITY;
  std::vector<SmoothedSample<double>> got;
  o.block_size = 4096;
  ASSERT_TRUE(SmoothOrientation<double>(Input(odd, true), SimParams(), o,
                                        [&](const SmoothedSample<double>& x) { got.push_back(x); })
                  .ok());
  EXPECT_TRUE(got[30].smoothed.flags & kOrientationInvalidInput);
  EXPECT_TRUE(got[31].smoothed.flags & kOrientationInvalidInput);
  for (const auto& x : got) EXPECT_TRUE(x.smoothed.q_earth_sensor.allFinite());
}

// The altitude smoother: the same vertical filter forward and over the mirrored log, fused; it
// follows the true altitude better than the forward filter alone.
TEST(OrientationSmoother, SmoothedAltitude) {
  sim::SimConfig c = FreeMotion(61, 30.0, 1.5, Eigen::Vector3d::Zero());
  c.pressure_p0_pa = 101325.0;
  c.pressure_noise_pa = 3.0;
  const SimRun r = Simulate(c);
  const size_t n = r.q_true.size();
  const std::vector<double>& p = r.cap.Column("p");
  std::vector<double> up(n);
  const Triad a = r.cap.GetTriad('a');
  for (size_t i = 0; i < n; ++i) {
    up[i] = VerticalAcceleration<double>(r.q_true[i], a[i], c.motion.gravity);
  }
  const std::vector<double> smooth = SmoothAltitude(up, p, 0.01);
  ASSERT_EQ(smooth.size(), n);
  VerticalKalmanFilter<double> f(VerticalKfParams<double>(), 0.01);
  double ef = 0, es = 0;
  // Altitude is relative to the pressure's own sea level: compare changes from the start.
  const double h0 = PressureToAltitude<double>(c.pressure_p0_pa);
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) f.Predict(up[i]);
    (void)f.UpdatePressure(p[i]);
    const double truth = h0 + r.truth.altitude_m[i];
    ef += (f.altitude() - truth) * (f.altitude() - truth);
    es += (smooth[i] - truth) * (smooth[i] - truth);
  }
  ef = std::sqrt(ef / n);
  es = std::sqrt(es / n);
  std::printf("altitude RMS error: forward %.3f m, smoothed %.3f m\n", ef, es);
  EXPECT_LT(es, 0.8 * ef);
}


// The fuse pipeline (calib/filter/fuse.h) writes the runtime filter's and the smoother's
// estimates as they are, and tracks the true orientation.
TEST(FusePipeline, ColumnsAreTheFilterAndTheSmootherAndTrackTheTruth) {
  const SimRun run = Simulate(FreeMotion(11, 20.0, 0.5, Eigen::Vector3d(0.01, -0.02, 0.005)));
  FuseOptions options;
  options.params = SimParams();
  options.euler_order = EulerOrder::kZYX;
  FuseResult result;
  ASSERT_TRUE(RunFuse(run.cap, options, &result).ok());
  const Forward forward = RunForward(run.cap, true, options.params);
  const Capture& o = result.orientation;
  ASSERT_EQ(o.num_samples(), run.cap.num_samples());
  const size_t n = o.num_samples();
  for (size_t i = 0; i < n; ++i) {
    ASSERT_EQ(o.Column("qw")[i], forward.q[i][0]) << i;
    ASSERT_EQ(o.Column("qz")[i], forward.q[i][3]) << i;
    ASSERT_EQ(o.Column("gyro_bias_y")[i], forward.bias[i].y()) << i;
    ASSERT_EQ(o.Column("flags")[i], static_cast<double>(forward.flags[i])) << i;
  }
  // Euler columns reproduce the quaternion; after settling the estimate follows the truth.
  const size_t last = n - 1;
  const Eigen::Vector3d e(o.Column("euler1_zyx_deg")[last], o.Column("euler2_zyx_deg")[last],
                          o.Column("euler3_zyx_deg")[last]);
  const Eigen::Vector3d want = QuatToEuler<double>(forward.q[last], EulerOrder::kZYX) / kDeg;
  EXPECT_NEAR((e - want).norm(), 0.0, 1e-9);
  const double err = Rms(n / 2, n, [&](size_t i) {
    return ErrorEarth(Eigen::Vector4d(o.Column("qw")[i], o.Column("qx")[i], o.Column("qy")[i],
                                      o.Column("qz")[i]),
                      run.q_true[i]).norm() / kDeg;
  });
  EXPECT_LT(err, 3.0);

  options.offline = true;
  options.euler = false;
  ASSERT_TRUE(RunFuse(run.cap, options, &result).ok());
  const auto smoothed = Smooth(run.cap, true, options.params);
  ASSERT_EQ(smoothed.size(), n);
  EXPECT_FALSE(result.orientation.Has("euler1_zyx_deg"));
  for (size_t i = 0; i < n; i += 97) {
    ASSERT_EQ(result.orientation.Column("qx")[i], smoothed[i].smoothed.q_earth_sensor[1]) << i;
  }
  // 9-axis needs the magnetometer; two samples at least.
  Capture no_mag;
  for (const char* c : {"t", "ax", "ay", "az", "gx", "gy", "gz"}) {
    no_mag.SetColumn(c, run.cap.Column(c));
  }
  EXPECT_EQ(RunFuse(no_mag, FuseOptions(), &result).code(), StatusCode::kInvalidInput);
  Capture one;
  for (const char* c : {"t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"}) {
    one.SetColumn(c, {run.cap.Column(c)[0]});
  }
  EXPECT_EQ(RunFuse(one, FuseOptions(), &result).code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace trimlab::calib
