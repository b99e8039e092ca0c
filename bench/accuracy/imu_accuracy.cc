// Accuracy of the accelerometer / gyroscope calibration against the Cramér–Rao bound, Monte Carlo
// on simulated imu_tk-style captures (the imu-poses scenario: 100 Hz, 50 s rest, poses held 4 s,
// 60-150 deg turns over 1.5-2.5 s, accel noise 0.01 m/s^2 and gyro noise 0.003 rad/s per sample,
// scales +-3 %, misalignments +-2 mrad, biases +-0.2 m/s^2 and +-0.02 rad/s).
//
//   bench_imu_accuracy [--runs 100] [--poses 36,14] [--seed 1]
//
// The bound is computed per run from the simulated motion and noise, independently of the
// estimator's code: the measurements are the mean raw accelerometer and gyroscope of each true
// static interval and the gyroscope integrated over each true motion (with the noise of every
// sample propagated to the end of the motion); the unknowns are the 21 sensor parameters and the
// orientation of every pose (3 each; the global heading is a gauge). Fisher information
// J^T W J from numeric Jacobians at the truth, inverted, marginal blocks of the sensor parameters.
// This is the bound for an estimator that knows the exact static intervals and uses every sample
// of them. Printed per figure: our RMS error, the RMS bound, the ratio (goal <= 1.3), imu_tk's
// published figure on the same kind of capture, and the mean of our reported 1-sigma values
// against the observed RMS (calibration of the covariance).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "trimlab/calib/imu_calibration.h"
#include "trimlab/datasets/sim/simulator.h"
#include "trimlab/estimators/types.h"

namespace {

using trimlab::kPi;
constexpr double kDeg = kPi / 180.0;

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

Mat3 Skew(const Vec3& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}
Mat3 Exp(const Vec3& w) {
  const double t = w.norm();
  if (t < 1e-12) return Mat3::Identity() + Skew(w);
  return Eigen::AngleAxisd(t, w / t).toRotationMatrix();
}
Vec3 Log(const Mat3& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

// Sensor parameters in the truth's layout: T * diag(k) * (raw - b).
struct Params {
  Vec3 ba, ka, ta;              // accel: offset, scales, T01 T02 T12
  Vec3 bg, kg;                  // gyro: offset, scales
  Eigen::Matrix<double, 6, 1> tg;  // T01 T02 T10 T12 T20 T21
  static constexpr int kSize = 21;
  Eigen::Matrix<double, kSize, 1> Vector() const {
    Eigen::Matrix<double, kSize, 1> v;
    v << ba, ka, ta, bg, kg, tg;
    return v;
  }
  static Params From(const Eigen::Matrix<double, kSize, 1>& v) {
    Params p;
    p.ba = v.segment<3>(0);
    p.ka = v.segment<3>(3);
    p.ta = v.segment<3>(6);
    p.bg = v.segment<3>(9);
    p.kg = v.segment<3>(12);
    p.tg = v.segment<6>(15);
    return p;
  }
  Mat3 AccelMatrix() const {
    Mat3 t = Mat3::Identity();
    t(0, 1) = ta[0];
    t(0, 2) = ta[1];
    t(1, 2) = ta[2];
    return t * ka.asDiagonal();
  }
  Mat3 GyroMatrix() const {
    Mat3 t = Mat3::Identity();
    t(0, 1) = tg[0];
    t(0, 2) = tg[1];
    t(1, 0) = tg[2];
    t(1, 2) = tg[3];
    t(2, 0) = tg[4];
    t(2, 1) = tg[5];
    return t * kg.asDiagonal();
  }
};

Params FromTrims(const trimlab::SensorTrim<double>& a, const trimlab::SensorTrim<double>& g) {
  Params p;
  p.ba = a.offset;
  p.ka = a.matrix.diagonal();
  const Mat3 ta = a.matrix * p.ka.cwiseInverse().asDiagonal();
  p.ta << ta(0, 1), ta(0, 2), ta(1, 2);
  p.bg = g.offset;
  p.kg = g.matrix.diagonal();
  const Mat3 tg = g.matrix * p.kg.cwiseInverse().asDiagonal();
  p.tg << tg(0, 1), tg(0, 2), tg(1, 0), tg(1, 2), tg(2, 0), tg(2, 1);
  return p;
}

// ---- the bound

struct Motion {
  std::size_t first, last;  // samples, inclusive (last static sample before, first after)
  std::vector<Vec3> raw;    // noiseless raw gyro
  std::vector<double> dt;
  Mat3 noise_cov;           // covariance of the integrated rotation error (end body frame)
};

Mat3 Integrate(const Params& p, const Motion& m) {
  const Mat3 mg = p.GyroMatrix();
  Mat3 r = Mat3::Identity();
  for (std::size_t k = 0; k + 1 < m.raw.size(); ++k) {
    const Vec3 w = mg * (0.5 * (m.raw[k] + m.raw[k + 1]) - p.bg);
    r = r * Exp(w * m.dt[k]);
  }
  return r;
}

// CRB covariance of the 21 parameters for one simulated capture.
Eigen::Matrix<double, 21, 21> Bound(const trimlab::Capture& capture,
                                     const trimlab::sim::SimTruth& truth, const Params& p_true,
                                     double sigma_a, double sigma_g, double gravity) {
  const std::vector<double>& t = capture.Column("t");
  const std::size_t n = t.size();
  // True static intervals as sample ranges.
  std::vector<std::pair<std::size_t, std::size_t>> iv;
  for (const auto& [t0, t1] : truth.static_intervals) {
    const auto b = static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), t0) - t.begin());
    const auto e = static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), t1) - t.begin());
    if (e > b + 1) iv.emplace_back(b, std::min(e, n));
  }
  const int poses = static_cast<int>(iv.size());
  std::vector<Mat3> r_pose(poses);
  for (int i = 0; i < poses; ++i) {
    r_pose[i] = truth.q_earth_sensor[(iv[i].first + iv[i].second) / 2].toRotationMatrix();
  }
  const Mat3 g_inv = p_true.GyroMatrix().inverse();
  std::vector<Motion> motions;
  for (int i = 0; i + 1 < poses; ++i) {
    Motion m;
    m.first = iv[i].second - 1;
    m.last = iv[i + 1].first;
    for (std::size_t k = m.first; k <= m.last; ++k) {
      m.raw.push_back(g_inv * truth.omega_sensor[k] + p_true.bg);
      if (k < m.last) m.dt.push_back(t[k + 1] - t[k]);
    }
    const Mat3 r_end = truth.q_earth_sensor[m.last].toRotationMatrix();
    const Mat3 mg = p_true.GyroMatrix();
    m.noise_cov.setZero();
    for (std::size_t k = m.first; k <= m.last; ++k) {
      const double dt = k < m.last ? t[k + 1] - t[k] : t[k] - t[k - 1];
      const double w = (k == m.first || k == m.last) ? 0.5 : 1.0;
      const Mat3 a = r_end.transpose() * truth.q_earth_sensor[k].toRotationMatrix() * mg;
      m.noise_cov += (w * dt) * (w * dt) * sigma_g * sigma_g * a * a.transpose();
    }
    motions.push_back(std::move(m));
  }
  const int np = Params::kSize + 3 * poses;
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(np, np);
  const Eigen::Matrix<double, 21, 1> theta0 = p_true.Vector();
  const double h = 1e-6;
  auto pose_cols = [&](int i) { return Params::kSize + 3 * i; };
  const Vec3 up(0, 0, gravity);

  for (int i = 0; i < poses; ++i) {
    const double count = static_cast<double>(iv[i].second - iv[i].first);
    // Accelerometer mean: (Ta Ka)^-1 R_i^T g + ba, perturbed in theta (accel part) and R_i.
    auto accel = [&](const Eigen::Matrix<double, 21, 1>& th, const Vec3& d) {
      const Params p = Params::From(th);
      return Vec3(p.AccelMatrix().inverse() * (r_pose[i] * Exp(d)).transpose() * up + p.ba);
    };
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(3, np);
    for (int k = 0; k < 9; ++k) {
      Eigen::Matrix<double, 21, 1> a = theta0, b = theta0;
      const double step = h * std::max(1.0, std::fabs(theta0[k]));
      a[k] += step;
      b[k] -= step;
      j.col(k) = (accel(a, Vec3::Zero()) - accel(b, Vec3::Zero())) / (2 * step);
    }
    for (int k = 0; k < 3; ++k) {
      Vec3 d = Vec3::Zero();
      d[k] = h;
      j.col(pose_cols(i) + k) = (accel(theta0, d) - accel(theta0, -d)) / (2 * h);
    }
    info += j.transpose() * j * (count / (sigma_a * sigma_a));
    // Gyroscope mean at rest: bg.
    for (int k = 0; k < 3; ++k) info(9 + k, 9 + k) += count / (sigma_g * sigma_g);
  }
  for (int i = 0; i + 1 < poses; ++i) {
    const Motion& m = motions[i];
    auto res = [&](const Eigen::Matrix<double, 21, 1>& th, const Vec3& di, const Vec3& dj) {
      const Mat3 dr = Integrate(Params::From(th), m);
      return Log(dr.transpose() * (r_pose[i] * Exp(di)).transpose() * r_pose[i + 1] * Exp(dj));
    };
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(3, np);
    for (int k = 9; k < 21; ++k) {
      Eigen::Matrix<double, 21, 1> a = theta0, b = theta0;
      const double step = h * std::max(1.0, std::fabs(theta0[k]));
      a[k] += step;
      b[k] -= step;
      j.col(k) = (res(a, Vec3::Zero(), Vec3::Zero()) - res(b, Vec3::Zero(), Vec3::Zero())) /
                 (2 * step);
    }
    for (int k = 0; k < 3; ++k) {
      Vec3 d = Vec3::Zero();
      d[k] = h;
      j.col(pose_cols(i) + k) =
          (res(theta0, d, Vec3::Zero()) - res(theta0, -d, Vec3::Zero())) / (2 * h);
      j.col(pose_cols(i + 1) + k) =
          (res(theta0, Vec3::Zero(), d) - res(theta0, Vec3::Zero(), -d)) / (2 * h);
    }
    info += j.transpose() * m.noise_cov.inverse() * j;
  }
  // The global heading is unobservable: information on that direction leaves the sensor
  // parameters' marginal covariance unchanged and makes the matrix invertible.
  Eigen::VectorXd gauge = Eigen::VectorXd::Zero(np);
  for (int i = 0; i < poses; ++i) gauge.segment<3>(pose_cols(i)) = r_pose[i].transpose() * Vec3::UnitZ();
  gauge.normalize();
  info += info.diagonal().maxCoeff() * gauge * gauge.transpose();
  const Eigen::MatrixXd cov = info.ldlt().solve(Eigen::MatrixXd::Identity(np, np));
  return cov.topLeftCorner<21, 21>();
}

// ---- figures

struct Figure {
  const char* name;
  const char* unit;
  double scale;       // to the printed unit
  bool relative;      // scale errors: relative to the true scale
  int first, count;   // parameter indices
  double imu_tk_36, imu_tk_14;  // published imu_tk figures (0: none)
};

const Figure kFigures[] = {
    {"accel misalignment", "urad", 1e6, false, 6, 3, 68, 171},
    {"accel scale", "ppm", 1e6, true, 3, 3, 32, 140},
    {"accel bias", "mm/s^2", 1e3, false, 0, 3, 0.41, 0},
    {"gyro misalignment", "urad", 1e6, false, 15, 6, 114, 236},
    {"gyro scale", "ppm", 1e6, true, 12, 3, 96, 252},
    {"gyro bias", "mdeg/s", 1e3 / kDeg, false, 9, 3, 3.5, 0},
};

struct Accumulator {
  double err2 = 0, crb = 0, sigma2 = 0;
  int n = 0;
};

std::vector<int> ParseList(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::atoi(item.c_str()));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 100;
  std::vector<int> pose_counts = {36, 14};
  uint64_t seed0 = 1;
  double worst = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--runs") {
      runs = std::max(1, std::atoi(argv[i + 1]));
    } else if (flag == "--poses") {
      pose_counts = ParseList(argv[i + 1]);
    } else if (flag == "--seed") {
      seed0 = std::strtoull(argv[i + 1], nullptr, 10);
    } else {
      std::fprintf(stderr, "usage: %s [--runs N] [--poses 36,14] [--seed S]\n", argv[0]);
      return 2;
    }
  }
  for (const int poses : pose_counts) {
    std::vector<Accumulator> acc(std::size(kFigures));
    int ok = 0, failed = 0;
    double ms = 0;
    for (int run = 0; run < runs; ++run) {
      trimlab::sim::SimConfig config;
      if (!trimlab::sim::ScenarioConfig("imu-poses", seed0 + run, &config).ok()) return 2;
      config.motion.num_poses = poses;
      trimlab::Capture capture;
      trimlab::sim::SimTruth truth;
      if (!trimlab::sim::Simulate(config, &capture, &truth).ok()) return 2;
      capture.source = "imu-poses seed " + std::to_string(seed0 + run);
      trimlab::calib::ImuCalibrationOptions options;
      options.warn_poses = std::min(options.warn_poses, poses);
      trimlab::calib::ImuCalibrationResult result;
      const trimlab::Status s = trimlab::calib::CalibrateImu(capture, options, &result);
      if (s.code() == trimlab::StatusCode::kInvalidInput || !result.gyro_fitted) {
        ++failed;
        std::fprintf(stderr, "run %d: %s\n", run, s.message().c_str());
        continue;
      }
      ++ok;
      ms += result.elapsed_ms;
      const Params p_true =
          FromTrims(trimlab::sim::CaptureTrim(config.accel), trimlab::sim::CaptureTrim(config.gyro));
      const Params p_est = FromTrims(result.accel, result.gyro);
      const double sigma_a = trimlab::sim::WhiteNoiseSigma(config.accel.noise_density,
                                                           config.motion.rate_hz);
      const double sigma_g = trimlab::sim::WhiteNoiseSigma(config.gyro.noise_density,
                                                           config.motion.rate_hz);
      const Eigen::Matrix<double, 21, 21> crb =
          Bound(capture, truth, p_true, sigma_a, sigma_g, config.motion.gravity);
      // Our reported sigmas in the same layout (named parameters, same order).
      Eigen::Matrix<double, 21, 1> sig = Eigen::Matrix<double, 21, 1>::Zero();
      {
        auto find = [](const std::vector<trimlab::calib::ImuParameter>& v, const std::string& n) {
          for (const auto& p : v) {
            if (p.name == n) return p.sigma;
          }
          return 0.0;
        };
        const char* an[9] = {"offset_x", "offset_y", "offset_z", "scale_x", "scale_y",
                             "scale_z", "misalignment_xy", "misalignment_xz", "misalignment_yz"};
        const char* gn[12] = {"offset_x", "offset_y", "offset_z", "scale_x", "scale_y",
                              "scale_z", "misalignment_xy", "misalignment_xz", "misalignment_yx",
                              "misalignment_yz", "misalignment_zx", "misalignment_zy"};
        for (int k = 0; k < 9; ++k) sig[k] = find(result.accel_params, an[k]);
        for (int k = 0; k < 12; ++k) sig[9 + k] = find(result.gyro_params, gn[k]);
      }
      const auto vt = p_true.Vector(), ve = p_est.Vector();
      for (std::size_t f = 0; f < std::size(kFigures); ++f) {
        const Figure& fig = kFigures[f];
        for (int k = fig.first; k < fig.first + fig.count; ++k) {
          const double norm = fig.relative ? vt[k] : 1.0;
          const double e = (ve[k] - vt[k]) / norm;
          acc[f].err2 += e * e;
          acc[f].crb += crb(k, k) / (norm * norm);
          acc[f].sigma2 += sig[k] * sig[k] / (norm * norm);
          acc[f].n += 1;
        }
      }
    }
    std::printf("\n%d poses, %d runs (%d refused), mean calibration time %.1f ms\n", poses, runs,
                failed, ok > 0 ? ms / ok : 0.0);
    std::printf("  %-20s %10s %10s %8s %12s %14s\n", "figure", "RMS error", "RMS CRB", "ratio",
                "imu_tk", "mean sigma/RMS");
    for (std::size_t f = 0; f < std::size(kFigures); ++f) {
      const Figure& fig = kFigures[f];
      const Accumulator& a = acc[f];
      if (a.n == 0) continue;
      const double rms = std::sqrt(a.err2 / a.n) * fig.scale;
      const double crb = std::sqrt(a.crb / a.n) * fig.scale;
      const double sig = std::sqrt(a.sigma2 / a.n) * fig.scale;
      const double tk = poses == 36 ? fig.imu_tk_36 : poses == 14 ? fig.imu_tk_14 : 0.0;
      char tks[32] = "-";
      if (tk > 0) std::snprintf(tks, sizeof(tks), "%.3g", tk);
      std::printf("  %-20s %10.3g %10.3g %8.2f %12s %14.2f   %s\n", fig.name, rms, crb, rms / crb,
                  tks, sig / rms, fig.unit);
      worst = std::max(worst, rms / crb);
    }
  }
  // Goal: every figure within 1.3x its Cramer-Rao bound.
  const bool met = worst <= 1.3;
  std::printf("\nworst ratio to the bound %.2f (goal <= 1.3): %s\n", worst, met ? "met" : "NOT met");
  return met ? 0 : 1;
}
