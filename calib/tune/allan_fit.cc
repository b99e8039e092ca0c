// The IEEE Std 952/1293 noise terms fitted to an Allan variance curve by weighted least squares on
// Ceres, with the confidence band from the dominant term's EDF (docs/allan.md).
#include <ceres/ceres.h>

#include <Eigen/Core>
#include <Eigen/SVD>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include "trimlab/calib/allan.h"

namespace trimlab::calib {
namespace {

using Active = std::array<bool, kAllanTerms>;

// The AVAR slope of each term's power law (for the EDF of the tau where it dominates).
constexpr int kSlope[kAllanTerms] = {-2, -1, 0, 1, 2};
// A term "carries" a tau where it holds at least this share of the fitted variance.
constexpr double kSupportShare = 0.25;
// A term is reported when its coefficient exceeds 3 standard deviations.
constexpr double kMaxRelativeSigma = 1.0 / 3.0;
// Allan variances within about two octaves of each other share most of their information (at
// long taus the same few slow excursions of the log drive all of them): the fit counts the taus
// of two octaves as one independent point by widening each sigma by sqrt(2 * taus per octave).
constexpr double kCorrelatedOctaves = 2.0;

// The model's basis: AVAR(tau) = sum_j c_j^2 * Basis(j, tau).
double Basis(int j, double tau) { return AllanTermVariance(AllanTerm(j), 1.0, tau); }

// One tau of the fit. Parameters p_j = ln(c_j^2) keep every coefficient non-negative; the
// residual is the log misfit whitened by the 1-sigma spread of ln AVAR at that tau:
//   r = (ln sum_j exp(p_j) Basis_j(tau) - ln AVAR_measured) / sigma_ln.
struct LogAvarResidual {
  LogAvarResidual(double tau, double ln_avar, double sigma_ln, const Active& active)
      : ln_avar(ln_avar), sigma_ln(sigma_ln), active(active) {
    for (int j = 0; j < kAllanTerms; ++j) basis[j] = Basis(j, tau);
  }
  template <typename T>
  bool operator()(const T* q, const T* n, const T* b, const T* k, const T* r, T* residual) const {
    const T* p[kAllanTerms] = {q, n, b, k, r};
    T model(0.0);
    for (int j = 0; j < kAllanTerms; ++j) {
      if (active[j]) model += exp(p[j][0]) * basis[j];
    }
    residual[0] = (log(model) - ln_avar) / sigma_ln;
    return true;
  }
  static ceres::CostFunction* Create(double tau, double ln_avar, double sigma_ln,
                                     const Active& active) {
    return new ceres::AutoDiffCostFunction<LogAvarResidual, 1, 1, 1, 1, 1, 1>(
        new LogAvarResidual(tau, ln_avar, sigma_ln, active));
  }
  const double ln_avar;
  const double sigma_ln;
  const Active active;
  double basis[kAllanTerms];
};

struct FitState {
  std::array<double, kAllanTerms> p{};
  std::array<double, kAllanTerms> sigma_p{};
  Active active{};
  double rms = 0;
  bool covariance_ok = false;
};

// The largest c_j^2 the curve allows: the term alone nowhere above the measured variance.
double CoefficientBound(const AllanCurve& c, int j) {
  double bound = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < c.tau_s.size(); ++i) {
    bound = std::min(bound, c.adev[i] * c.adev[i] / Basis(j, c.tau_s[i]));
  }
  return bound;
}

// Each term starts at a third of that bound.
void InitialGuess(const AllanCurve& c, FitState* s) {
  for (int j = 0; j < kAllanTerms; ++j) s->p[j] = std::log(CoefficientBound(c, j) / 3.0);
}

// Whether the active terms are jointly determined: the reciprocal condition number of J^T J,
// with the residual's Jacobian dr_i/dp_j = share_ij / sigma_i, well above round-off.
bool WellPosed(const AllanCurve& c, const std::vector<double>& sigma_ln, const FitState& s) {
  std::vector<int> idx;
  for (int j = 0; j < kAllanTerms; ++j) {
    if (s.active[j]) idx.push_back(j);
  }
  Eigen::MatrixXd jac(c.tau_s.size(), idx.size());
  for (size_t i = 0; i < c.tau_s.size(); ++i) {
    double total = 0;
    for (int j : idx) total += std::exp(s.p[j]) * Basis(j, c.tau_s[i]);
    for (size_t k = 0; k < idx.size(); ++k) {
      jac(i, k) = std::exp(s.p[idx[k]]) * Basis(idx[k], c.tau_s[i]) / total / sigma_ln[i];
    }
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(jac);
  const auto& sv = svd.singularValues();
  return sv.size() > 0 && sv(sv.size() - 1) > 1e-6 * sv(0);
}

// Solves for the active terms and their covariance. `sigma_ln` is the weight of each tau.
void Solve(const AllanCurve& c, const std::vector<double>& sigma_ln, FitState* s) {
  ceres::Problem problem;
  double* p = s->p.data();
  for (size_t i = 0; i < c.tau_s.size(); ++i) {
    problem.AddResidualBlock(LogAvarResidual::Create(c.tau_s[i], 2 * std::log(c.adev[i]),
                                                     sigma_ln[i], s->active),
                             nullptr, p, p + 1, p + 2, p + 3, p + 4);
  }
  // Each ln c_j^2 stays where the term is between 1e-8 and 100 times the measured variance at
  // every tau: a term the data do not want sinks to the floor (and is dropped), none runs off.
  int fixed = 0;
  for (int j = 0; j < kAllanTerms; ++j) {
    if (!s->active[j]) {
      problem.SetParameterBlockConstant(p + j);
      ++fixed;
      continue;
    }
    const double bound = std::log(CoefficientBound(c, j));
    s->p[j] = std::clamp(s->p[j], bound - std::log(1e8), bound + std::log(100.0));
    problem.SetParameterLowerBound(p + j, 0, bound - std::log(1e8));
    problem.SetParameterUpperBound(p + j, 0, bound + std::log(100.0));
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 200;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-12;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  const double points = double(c.tau_s.size());
  s->rms = std::sqrt(2 * summary.final_cost / points);

  s->sigma_p.fill(std::numeric_limits<double>::infinity());
  s->covariance_ok = false;
  const int free = int(points) - (kAllanTerms - fixed);
  if (!WellPosed(c, sigma_ln, *s)) return;  // Ceres would refuse (and log) a singular one
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> blocks;
  for (int j = 0; j < kAllanTerms; ++j) {
    if (s->active[j]) blocks.push_back({p + j, p + j});
  }
  s->covariance_ok = covariance.Compute(blocks, &problem);
  double cov[kAllanTerms] = {0, 0, 0, 0, 0};
  for (int j = 0; j < kAllanTerms && s->covariance_ok; ++j) {
    if (s->active[j]) s->covariance_ok = covariance.GetCovarianceBlock(p + j, p + j, &cov[j]);
  }
  if (!s->covariance_ok) return;
  // Beyond the weights' own spread, a misfit widens the uncertainty (never narrows it).
  const double inflate = free > 0 ? std::max(1.0, 2 * summary.final_cost / free) : 1.0;
  for (int j = 0; j < kAllanTerms; ++j) {
    if (s->active[j]) s->sigma_p[j] = std::sqrt(std::max(cov[j] * inflate, 0.0));
  }
}

// The share of the fitted variance term j holds at tau i.
double Share(const FitState& s, int j, double tau) {
  double total = 0;
  for (int k = 0; k < kAllanTerms; ++k) {
    if (s.active[k]) total += std::exp(s.p[k]) * Basis(k, tau);
  }
  return s.active[j] && total > 0 ? std::exp(s.p[j]) * Basis(j, tau) / total : 0;
}

int SupportCount(const AllanCurve& c, const FitState& s, int j) {
  int count = 0;
  for (double tau : c.tau_s) count += Share(s, j, tau) >= kSupportShare ? 1 : 0;
  return count;
}

// Fits with every term, then drops, one at a time, the term that dominates fewer than two taus
// or is the least determined beyond its own value (relative sigma of c_j = sigma(p_j) / 2 > 1),
// refitting after each drop.
void FitSupported(const AllanCurve& c, const std::vector<double>& sigma_ln,
                  std::array<std::string, kAllanTerms>* reasons, FitState* s) {
  s->active.fill(true);
  InitialGuess(c, s);
  for (int round = 0; round <= kAllanTerms; ++round) {
    Solve(c, sigma_ln, s);
    int drop = -1;
    double worst = 0;
    int fewest = 2;  // the term carrying the fewest taus goes first, if it carries fewer than 2
    for (int j = 0; j < kAllanTerms; ++j) {
      const int count = s->active[j] ? SupportCount(c, *s, j) : 2;
      if (count < fewest) fewest = count, drop = j;
    }
    if (drop >= 0) (*reasons)[drop] = "dominates no tau range of this log";
    for (int j = 0; j < kAllanTerms && drop < 0 && !s->covariance_ok; ++j) {
      // Not jointly determined: drop the term with the fewest taus behind it.
      if (!s->active[j]) continue;
      const double weakness = 1.0 / SupportCount(c, *s, j);
      if (weakness > worst) worst = weakness, drop = j;
    }
    if (drop >= 0 && !s->covariance_ok && (*reasons)[drop].empty()) {
      (*reasons)[drop] = "not separable from the other terms on this log";
    }
    for (int j = 0; j < kAllanTerms && drop < 0; ++j) {
      const double rel = s->active[j] ? s->sigma_p[j] / 2 : 0;
      if (rel > kMaxRelativeSigma && rel > worst) worst = rel, drop = j;
    }
    if (drop >= 0 && (*reasons)[drop].empty()) {
      (*reasons)[drop] = "not distinguishable from zero at 3 sigma";
    }
    if (drop < 0) return;
    s->active[drop] = false;
    if (std::none_of(s->active.begin(), s->active.end(), [](bool a) { return a; })) return;
  }
}

// The EDF of each tau from the term that dominates it, and the band at `confidence`.
void SetBand(const FitState& s, double confidence, AllanCurve* c, std::vector<double>* sigma_ln) {
  const double lo_p = 0.5 * (1 - confidence), hi_p = 1 - lo_p;
  const double one_lo = 0.5 * std::erfc(1 / std::sqrt(2.0)), one_hi = 1 - one_lo;
  c->edf.assign(c->tau_s.size(), 0);
  c->adev_low.assign(c->tau_s.size(), 0);
  c->adev_high.assign(c->tau_s.size(), 0);
  sigma_ln->assign(c->tau_s.size(), 0);
  for (size_t i = 0; i < c->tau_s.size(); ++i) {
    int dominant = int(AllanTerm::kWhiteNoise);
    for (int j = 0; j < kAllanTerms; ++j) {
      if (Share(s, j, c->tau_s[i]) > Share(s, dominant, c->tau_s[i])) dominant = j;
    }
    const double edf = AllanEdf(c->samples, c->cluster[i], kSlope[dominant]);
    c->edf[i] = edf;
    c->adev_low[i] = c->adev[i] * std::sqrt(edf / ChiSquareQuantile(hi_p, edf));
    c->adev_high[i] = c->adev[i] * std::sqrt(edf / ChiSquareQuantile(lo_p, edf));
    (*sigma_ln)[i] =
        0.5 * (std::log(ChiSquareQuantile(one_hi, edf)) - std::log(ChiSquareQuantile(one_lo, edf)));
  }
}

}  // namespace

Status FitAllanTerms(const AllanOptions& options, AllanAxis* axis) {
  AllanCurve& c = axis->curve;
  if (c.tau_s.size() < 3) {
    return Status::InvalidInput("the Allan deviation holds fewer than 3 cluster times");
  }
  for (double a : c.adev) {
    if (!(a > 0) || !std::isfinite(a)) {
      return Status::InvalidInput("the Allan deviation is zero or not finite (a constant signal?)");
    }
  }
  // Pass 1 weighs every tau as white noise; pass 2 with the EDF of the term found dominant there.
  FitState s;
  std::array<std::string, kAllanTerms> reasons;
  std::vector<double> sigma_ln;
  s.active.fill(false);
  s.active[int(AllanTerm::kWhiteNoise)] = true;
  s.p[int(AllanTerm::kWhiteNoise)] = 0;
  for (int pass = 0; pass < 2; ++pass) {
    SetBand(s, options.confidence, &c, &sigma_ln);
    for (double& w : sigma_ln) w *= std::sqrt(kCorrelatedOctaves * options.taus_per_octave);
    reasons.fill("");
    FitSupported(c, sigma_ln, &reasons, &s);
  }
  SetBand(s, options.confidence, &c, &sigma_ln);
  axis->fit_rms_sigma = s.rms * std::sqrt(kCorrelatedOctaves * options.taus_per_octave);
  for (int j = 0; j < kAllanTerms; ++j) {
    AllanTermFit& t = axis->terms[j];
    t = AllanTermFit();
    t.supported = s.active[j];
    if (!t.supported) {
      t.reason = reasons[j].empty() ? "not supported by this log" : reasons[j];
      continue;
    }
    t.value = std::exp(0.5 * s.p[j]);
    t.sigma = t.value * 0.5 * s.sigma_p[j];  // c = exp(p / 2): dc = c dp / 2
    t.tau_min_s = std::numeric_limits<double>::infinity();
    for (double tau : c.tau_s) {
      if (Share(s, j, tau) < kSupportShare) continue;
      t.tau_min_s = std::min(t.tau_min_s, tau);
      t.tau_max_s = std::max(t.tau_max_s, tau);
    }
  }
  if (!axis->term(AllanTerm::kWhiteNoise).supported) {
    return Status::InvalidInput("the log does not support even the white-noise term (" +
                                axis->term(AllanTerm::kWhiteNoise).reason + ")");
  }
  return Status::Ok();
}

}  // namespace trimlab::calib
