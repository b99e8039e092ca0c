// Magnetometer fit accuracy against the Cramer-Rao bound: Monte Carlo over random
// devices (sigma = 0.3 uT, B = 25-65 uT, soft-iron eigenvalues 0.8-1.25 with det W = 1, offsets
// +-40 uT per axis), field directions uniform over a full sphere, a hemisphere, or a sphere
// missing a 60-degree cap (half-angle 60 degrees, a quarter of the sphere), N = 60, 300, 1000.
//
// For each case: RMSE of the offset V (uT) and of W (Frobenius, all 9 entries) over the trials,
// divided by the square root of the mean trace of the Cramer-Rao bound of the same model. The
// bound is computed here from its definition, independently of the cost functions: with the
// noise-free samples mu_i = V + B W^-1 u_i, the unit normals n_i = W u_i / |W u_i| and
// a_i = n_i' d mu_i / d theta (theta = V, the 5 tangent coordinates of W, B; the tangential
// nuisance directions drop out), the Fisher information is sum_i a_i a_i' / sigma^2 and the bound
// its inverse. Beside the ML fit (default Cauchy loss, as `trimlab mag` runs it, and without a
// loss) the closed-form Li-Griffiths fit's ratio; then 5 % outliers (spikes of 15-60 uT in random
// directions) against the outlier-free bound. Goal: ML <= 1.1 x CRB; robust <= 1.5 x.
//
// Usage: bench_mag_accuracy [trials per case, default 300] [seed]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/estimators/types.h"

DEFINE_int32(trials, 300, "Monte Carlo trials per case");
DEFINE_uint64(seed, 2024, "random seed");
DEFINE_bool(outliers, true, "also run the 5 % outlier cases and their goal");

namespace {

using trimlab::calib::MagFit;
using trimlab::calib::RobustLoss;
using trimlab::calib::MagModel;
using trimlab::calib::MagParams;
using trimlab::calib::MagRefineOptions;

using trimlab::kPi;
constexpr double kSigma = 0.3;

struct Device {
  MagParams truth;
  Eigen::Matrix3d chol;  // W = L L' (for the tangent directions of the bound)
};

Device RandomDevice(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> log_e(std::log(0.8), std::log(1.25));
  std::uniform_real_distribution<double> off(-40.0, 40.0), field(25.0, 65.0);
  std::normal_distribution<double> n01;
  Eigen::Vector3d ev;
  do {
    ev = Eigen::Vector3d(std::exp(log_e(*rng)), std::exp(log_e(*rng)), 1.0);
    ev(2) = 1.0 / (ev(0) * ev(1));  // det 1 with every eigenvalue in [0.8, 1.25]
  } while (ev(2) < 0.8 || ev(2) > 1.25);
  const Eigen::Matrix3d r =
      Eigen::Quaterniond(n01(*rng), n01(*rng), n01(*rng), n01(*rng)).normalized().toRotationMatrix();
  Device d;
  d.truth.matrix = r * ev.asDiagonal() * r.transpose();
  d.truth.offset = Eigen::Vector3d(off(*rng), off(*rng), off(*rng));
  d.truth.field = field(*rng);
  d.chol = Eigen::LLT<Eigen::Matrix3d>(d.truth.matrix).matrixL();
  return d;
}

// Field directions uniform over the sphere minus a cap of half-angle `missing_cap_deg` around a
// random axis (0: full sphere, 90: hemisphere, 60: the 60-degree cap).
std::vector<Eigen::Vector3d> Directions(int n, double missing_cap_deg, std::mt19937_64* rng) {
  std::normal_distribution<double> n01;
  const Eigen::Vector3d axis = Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
  const double limit = std::cos(missing_cap_deg * kPi / 180.0);
  std::vector<Eigen::Vector3d> out;
  while (static_cast<int>(out.size()) < n) {
    const Eigen::Vector3d u = Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
    if (missing_cap_deg > 0 && u.dot(axis) > limit) continue;
    out.push_back(u);
  }
  return out;
}

// Cramer-Rao bound of (V, tangent of W, B); returns the traces for V and for W's 9 entries.
void CramerRao(const Device& d, const std::vector<Eigen::Vector3d>& dirs, double* trace_v,
               double* trace_w) {
  const Eigen::Matrix3d& w = d.truth.matrix;
  const Eigen::Matrix3d w_inv = w.inverse();
  const double b = d.truth.field;
  Eigen::Matrix3d dw[5];  // dW / d delta_k = L E_k L'
  for (int k = 0; k < 5; ++k) {
    double unit[5] = {0, 0, 0, 0, 0};
    unit[k] = 1.0;
    dw[k] = d.chol * trimlab::SymmetricTracelessFromTangent(unit, 5) * d.chol.transpose();
  }
  Eigen::Matrix<double, 9, 9> info = Eigen::Matrix<double, 9, 9>::Zero();
  for (const auto& u : dirs) {
    const Eigen::Vector3d n = (w * u).normalized();
    Eigen::Matrix<double, 9, 1> a;
    a.head<3>() = n;                                                  // d mu / dV = I
    for (int k = 0; k < 5; ++k) a(3 + k) = n.dot(-b * w_inv * dw[k] * w_inv * u);
    a(8) = n.dot(w_inv * u);                                          // d mu / dB
    info += a * a.transpose() / (kSigma * kSigma);
  }
  const Eigen::Matrix<double, 9, 9> crb = info.inverse();
  *trace_v = crb.block<3, 3>(0, 0).trace();
  double tw = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      Eigen::Matrix<double, 5, 1> g;
      for (int k = 0; k < 5; ++k) g(k) = dw[k](i, j);
      tw += g.dot(crb.block<5, 5>(3, 3) * g);
    }
  }
  *trace_w = tw;
}

struct Accumulator {
  double se_v = 0, se_w = 0;
  int count = 0, failures = 0;
  void Add(const MagParams& est, const MagParams& truth) {
    se_v += (est.offset - truth.offset).squaredNorm();
    se_w += (est.matrix - truth.matrix).squaredNorm();
    ++count;
  }
  double RmseV() const { return std::sqrt(se_v / count); }
  double RmseW() const { return std::sqrt(se_w / count); }
};

struct CaseResult {
  double crb_v = 0, crb_w = 0;
  Accumulator ml, ml_plain, algebraic;
};

CaseResult RunCase(int n, double missing_cap_deg, double outlier_share, int trials,
                   std::mt19937_64* rng) {
  CaseResult res;
  double tv = 0, tw = 0;
  std::normal_distribution<double> n01;
  std::normal_distribution<double> noise(0.0, kSigma);
  std::uniform_real_distribution<double> uni(0.0, 1.0), spike(15.0, 60.0);
  for (int t = 0; t < trials; ++t) {
    const Device d = RandomDevice(rng);
    const std::vector<Eigen::Vector3d> dirs = Directions(n, missing_cap_deg, rng);
    double cv, cw;
    CramerRao(d, dirs, &cv, &cw);
    tv += cv;
    tw += cw;
    const Eigen::Matrix3d w_inv = d.truth.matrix.inverse();
    std::vector<Eigen::Vector3d> raw;
    for (const auto& u : dirs) {
      Eigen::Vector3d m = d.truth.offset + d.truth.field * (w_inv * u) +
                          Eigen::Vector3d(noise(*rng), noise(*rng), noise(*rng));
      if (outlier_share > 0 && uni(*rng) < outlier_share) {
        m += spike(*rng) * Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
      }
      raw.push_back(m);
    }
    MagRefineOptions o;
    o.compute_covariance = false;
    MagFit fit;
    if (trimlab::calib::FitMagModel(raw, MagModel::kEllipsoid, o, &fit).ok()) {
      res.ml.Add(fit.params, d.truth);
      res.algebraic.Add(fit.initial, d.truth);
    } else {
      ++res.ml.failures;
    }
    o.loss = outlier_share > 0 ? RobustLoss::Huber() : RobustLoss::None();
    if (trimlab::calib::FitMagModel(raw, MagModel::kEllipsoid, o, &fit).ok()) {
      res.ml_plain.Add(fit.params, d.truth);
    } else {
      ++res.ml_plain.failures;
    }
  }
  res.crb_v = std::sqrt(tv / trials);
  res.crb_w = std::sqrt(tw / trials);
  return res;
}

const char* CoverageName(double cap) {
  return cap == 0 ? "full sphere" : cap == 90 ? "hemisphere" : "missing 60 cap";
}

}  // namespace

// Goals: the ML fit within 10 % of the bound without outliers (Monte Carlo spread at 300 trials
// is about +-4 %), and the robust fit within 1.5x the outlier-free bound with 5 % outliers.
constexpr double kMlGoal = 1.1, kRobustGoal = 1.5;

int main(int argc, char** argv) {
  gflags::SetUsageMessage("bench_mag_accuracy [--trials 300] [--seed 2024] [--nooutliers]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  if (argc > 1 || FLAGS_trials < 1) {
    std::fprintf(stderr, "usage: bench_mag_accuracy [--trials N] [--seed S] [--nooutliers]\n");
    return 2;
  }
  const int trials = FLAGS_trials;
  const unsigned long long seed = FLAGS_seed;
  std::mt19937_64 rng(seed);
  std::printf("Magnetometer ellipsoid fit vs the Cramer-Rao bound: %d trials per case, sigma %.1f uT\n",
              trials, kSigma);
  std::printf("ratios are RMSE / sqrt(mean CRB trace); ML = Cauchy loss (the default), LS = no loss\n\n");
  std::printf("%-15s %5s | %9s %7s %7s %7s | %9s %7s %7s %7s\n", "coverage", "N", "CRB V uT",
              "ML", "LS", "alg", "CRB W", "ML", "LS", "alg");
  double worst_ml = 0;
  for (double cap : {0.0, 90.0, 60.0}) {
    for (int n : {60, 300, 1000}) {
      const CaseResult r = RunCase(n, cap, 0.0, trials, &rng);
      const double mv = r.ml.RmseV() / r.crb_v, mw = r.ml.RmseW() / r.crb_w;
      worst_ml = std::max({worst_ml, mv, mw});
      std::printf("%-15s %5d | %9.4f %7.3f %7.3f %7.3f | %9.5f %7.3f %7.3f %7.3f%s\n",
                  CoverageName(cap), n, r.crb_v, mv, r.ml_plain.RmseV() / r.crb_v,
                  r.algebraic.RmseV() / r.crb_v, r.crb_w, mw, r.ml_plain.RmseW() / r.crb_w,
                  r.algebraic.RmseW() / r.crb_w,
                  r.ml.failures + r.ml_plain.failures ? "  (fits failed)" : "");
      std::fflush(stdout);
    }
  }
  const bool ml_met = worst_ml <= kMlGoal;
  std::printf("\nworst ML ratio %.3f (goal <= %.1f): %s\n", worst_ml, kMlGoal,
              ml_met ? "met" : "NOT met");
  if (!FLAGS_outliers) return ml_met ? 0 : 1;

  std::printf("\n5 %% outliers (spikes 15-60 uT): RMSE / outlier-free CRB; Cauchy (default), Huber, closed form\n");
  std::printf("%-15s %5s | %7s %7s %7s | %7s %7s %7s\n", "coverage", "N", "V cau", "V hub", "V alg",
              "W cau", "W hub", "W alg");
  double worst_robust = 0;
  for (double cap : {0.0, 90.0, 60.0}) {
    for (int n : {60, 300, 1000}) {
      const CaseResult r = RunCase(n, cap, 0.05, trials, &rng);
      const double mv = r.ml.RmseV() / r.crb_v, mw = r.ml.RmseW() / r.crb_w;
      worst_robust = std::max({worst_robust, mv, mw});
      std::printf("%-15s %5d | %7.3f %7.3f %7.3f | %7.3f %7.3f %7.3f\n", CoverageName(cap), n, mv,
                  r.ml_plain.RmseV() / r.crb_v, r.algebraic.RmseV() / r.crb_v, mw,
                  r.ml_plain.RmseW() / r.crb_w, r.algebraic.RmseW() / r.crb_w);
      std::fflush(stdout);
    }
  }
  const bool robust_met = worst_robust <= kRobustGoal;
  std::printf("\nworst robust (Cauchy) ratio %.3f (goal <= %.1f): %s\n", worst_robust, kRobustGoal,
              robust_met ? "met" : "NOT met");
  return ml_met && robust_met ? 0 : 1;
}
