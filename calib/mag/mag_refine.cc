// Magnetometer maximum-likelihood refinement: a robust start (trimmed closed-form fits, least
// median of squares for disturbed data), the solver rounds (SolveMagModel, mag_solver.h) with the
// loss re-scaled from the noise estimate, rejection, noise and the covariance.
#include <algorithm>
#include <cmath>
#include <random>

#include "mag_internal.h"
#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/mag_solver.h"

namespace trimlab::calib {
namespace {

double Median(std::vector<double>* v) {
  if (v->empty()) return 0;
  const size_t mid = v->size() / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  return (*v)[mid];
}

void Distances(const std::vector<Eigen::Vector3d>& raw, const MagParams& p, std::vector<double>* r) {
  MagNormalEquations unused;
  AccumulateMagNormalEquations(raw, p, 1.0, RobustLoss::None(), false, nullptr, &unused, r);
}

// The loss with its scale resolved (noise sigmas).
RobustLoss ResolvedLoss(const MagRefineOptions& options) {
  RobustLoss loss = options.loss;
  loss.scale = loss.ScaleOr(kDefaultMagLossScale);
  return loss;
}

// The start's W projected onto the model (identity, or its diagonal) and onto det W = 1 (B scaled
// with it, so the ellipsoid is the same).
Status ProjectStart(const MagParams& start, MagModel model, MagParams* current) {
  if (!(start.field > 0) || !start.offset.allFinite() || !start.matrix.allFinite()) {
    return Status::InvalidInput("invalid start for the magnetometer refinement");
  }
  Eigen::Matrix3d w0 = start.matrix;
  if (model == MagModel::kHardIron) w0.setIdentity();
  if (model == MagModel::kDiagonal) w0 = Eigen::Matrix3d(w0.diagonal().cwiseAbs().asDiagonal());
  const double det = w0.determinant();
  if (!(det > 0)) return Status::InvalidInput("invalid start for the magnetometer refinement");
  current->offset = start.offset;
  current->matrix = w0 / std::cbrt(det);
  current->field = start.field * std::cbrt(det);
  return Status::Ok();
}

// The solver from *current until the noise estimate settles: a robust fit started from a
// disturbed closed-form guess over-estimates the noise at first; once the fit settles the scale
// shrinks, and the loss is re-scaled from the new estimate. On return *residuals are the final
// distances and *sigma their RobustSigma (without the floor).
Status SolveRounds(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                   const MagRefineOptions& options, double sigma_floor, MagParams* current,
                   std::vector<double>* residuals, double* sigma, MagFit* out) {
  const RobustLoss loss = ResolvedLoss(options);
  MagSolverOptions so;
  so.max_iterations = options.max_iterations;
  double scale = std::max(*sigma, sigma_floor);
  for (int round = 0; round < 4; ++round) {
    MagSolverSummary summary;
    TRIMLAB_RETURN_IF_ERROR(
        SolveMagModel(raw, model, scale, loss, so, current, residuals, &summary));
    out->iterations += summary.iterations;
    out->converged = summary.converged;
    *sigma = internal::RobustSigma(*residuals);
    const double scale_new = std::max(*sigma, sigma_floor);
    const bool rescale = loss.robust() && scale_new < 0.7 * scale;
    scale = scale_new;
    if (!rescale) break;
  }
  if (!(current->field > 0)) {
    return Status::InvalidInput("the magnetometer refinement gave a non-positive field");
  }
  return Status::Ok();
}

// Rejected samples (beyond reject_sigmas robust sigmas), the inlier RMS and the noise estimate.
void Classify(const std::vector<double>& residuals, double residual_sigma, int p,
              const MagRefineOptions& options, MagFit* out) {
  const double threshold = options.reject_sigmas * residual_sigma;
  const size_t n = residuals.size();
  out->rejected_mask.assign(n, 0);
  double ss = 0;
  int inliers = 0;
  for (size_t i = 0; i < n; ++i) {
    if (std::fabs(residuals[i]) > threshold && threshold > 0) {
      out->rejected_mask[i] = 1;
      ++out->rejected;
    } else {
      ss += residuals[i] * residuals[i];
      ++inliers;
    }
  }
  out->residual_rms = inliers > 0 ? std::sqrt(ss / inliers) : 0.0;
  out->noise_sigma = inliers > p ? std::sqrt(ss / (inliers - p)) : out->residual_rms;
}

// The covariance of the inlier least-squares problem at the solution, with the residuals
// whitened by the noise estimate. (The robust problem's own Gauss-Newton Hessian would scale each
// sample's information by the loss weight < 1 and overstate the variance: for an M-estimator the
// asymptotic covariance is sigma^2 E[psi^2] / E[psi']^2 (J'J)^-1, which for the scales used here
// is within a few percent of the inlier least-squares one.)
void Covariance(const std::vector<Eigen::Vector3d>& raw, double sigma_floor, MagFit* out) {
  const int inliers = static_cast<int>(raw.size()) - out->rejected;
  if (inliers <= MagModelParameters(out->model)) {
    out->covariance_note = "the parameters are not determined by the data (rank-deficient Jacobian)";
    return;
  }
  const double noise = std::max(out->noise_sigma, sigma_floor);
  MagCovariance c;
  out->has_covariance = MagCovarianceAt(raw, out->model, out->params, noise, &out->rejected_mask,
                                        &c, &out->covariance_note);
  if (out->has_covariance) out->covariance = 0.5 * (c + c.transpose());
}

// The refinement; `start_residuals`, when given, are the distances at `start` (taken over) and
// `start_sigma` their RobustSigma (saves a pass).
Status RefineImpl(const std::vector<Eigen::Vector3d>& raw, MagModel model, const MagParams& start,
                  const MagRefineOptions& options, std::vector<double>* start_residuals,
                  double start_sigma, MagFit* fit) {
  const int p = MagModelParameters(model);
  const int n = static_cast<int>(raw.size());
  if (n <= p) {
    return Status::InvalidInput("the " + std::string(MagModelName(model)) + " model needs more than " +
                                std::to_string(p) + " samples, got " + std::to_string(n));
  }
  MagFit out;
  out.model = model;
  out.initial = start;
  MagParams current;
  TRIMLAB_RETURN_IF_ERROR(ProjectStart(start, model, &current));
  std::vector<double> residuals;
  const bool start_unchanged = (current.matrix - start.matrix).cwiseAbs().maxCoeff() < 1e-12 &&
                               std::fabs(current.field - start.field) <= 1e-12 * start.field;
  double sigma = start_sigma;
  if (start_residuals != nullptr && start_unchanged) {
    residuals = std::move(*start_residuals);
  } else {
    Distances(raw, current, &residuals);
    sigma = internal::RobustSigma(residuals);
  }
  const double sigma_floor = 1e-9 * current.field;
  TRIMLAB_RETURN_IF_ERROR(
      SolveRounds(raw, model, options, sigma_floor, &current, &residuals, &sigma, &out));
  Classify(residuals, sigma, p, options, &out);
  out.params = current;
  out.residuals = std::move(residuals);
  if (options.compute_covariance) Covariance(raw, sigma_floor, &out);
  *fit = std::move(out);
  return Status::Ok();
}

struct Start {
  MagParams params;
  std::vector<double> r;  // distances at params
  double sigma = 0;       // RobustSigma(r)
};

void SetStart(const std::vector<Eigen::Vector3d>& raw, const MagParams& params, Start* start) {
  start->params = params;
  Distances(raw, params, &start->r);
  start->sigma = internal::RobustSigma(start->r);
}

// Refits the closed-form start without the samples beyond algebraic_trim_sigmas robust sigmas
// until the kept set no longer changes (clean data: no sample is beyond, nothing is refitted).
// Returns true when some samples were dropped.
bool TrimStart(const std::vector<Eigen::Vector3d>& raw, MagModel model,
               const MagRefineOptions& options, Start* start) {
  const int p = MagModelParameters(model);
  std::vector<uint8_t> skip(raw.size(), 0);
  bool dropped = false;
  for (int round = 0; round < 6; ++round) {
    const double limit = options.algebraic_trim_sigmas * start->sigma;
    bool changed = false;
    size_t kept = 0;
    for (size_t i = 0; i < raw.size(); ++i) {
      const uint8_t drop = std::fabs(start->r[i]) <= limit ? 0 : 1;
      changed |= drop != skip[i];
      skip[i] = drop;
      kept += drop ? 0 : 1;
    }
    if (!changed || kept < raw.size() / 2 || static_cast<int>(kept) <= 2 * p) break;
    MagParams trimmed;
    if (!internal::FitMagAlgebraicMasked(raw, &skip, model, &trimmed).ok()) break;
    SetStart(raw, trimmed, start);
    dropped = true;
  }
  return dropped;
}

// Least median of squares over random subsets: a start that a few heavy disturbances did not
// pull (they can pull a closed-form fit so far that trimming keeps them, their residuals hidden
// in the inflated spread).
void LeastMedianStart(const std::vector<Eigen::Vector3d>& raw, MagModel model, Start* start) {
  const int p = MagModelParameters(model);
  std::mt19937_64 rng(0x6d6167);  // fixed: the same capture gives the same start
  const size_t n = raw.size();
  const size_t m = std::min(n, static_cast<size_t>(std::max(4 * p, 24)));
  auto median_abs = [](const std::vector<double>& r) {
    std::vector<double> a(r.size());
    for (size_t i = 0; i < r.size(); ++i) a[i] = std::fabs(r[i]);
    return Median(&a);
  };
  double best = median_abs(start->r);
  MagParams best_start = start->params;
  std::vector<size_t> index(n);
  for (size_t i = 0; i < n; ++i) index[i] = i;
  std::vector<Eigen::Vector3d> subset(m);
  std::vector<double> rs;
  for (int k = 0; k < 24; ++k) {
    for (size_t j = 0; j < m; ++j) {  // partial Fisher-Yates: m distinct samples
      std::uniform_int_distribution<size_t> pick(j, n - 1);
      std::swap(index[j], index[pick(rng)]);
      subset[j] = raw[index[j]];
    }
    MagParams candidate;
    if (!FitMagAlgebraic(subset, model, &candidate).ok()) continue;
    Distances(raw, candidate, &rs);
    const double med = median_abs(rs);
    if (med < best) {
      best = med;
      best_start = candidate;
    }
  }
  SetStart(raw, best_start, start);
}

}  // namespace

double internal::RobustSigma(const std::vector<double>& residuals) {
  // 1.4826 * median |r|: the noise standard deviation for Gaussian residuals, robust to
  // outliers. Beyond 512 residuals an evenly strided subset of 512 is used (the estimate's own
  // relative error is about 1.2 / sqrt(count), ~5 %, plenty for a loss scale and a rejection
  // threshold; the reported noise comes from the inlier RMS).
  const size_t n = residuals.size();
  const size_t count = std::min<size_t>(n, 512);
  std::vector<double> a(count);
  for (size_t i = 0; i < count; ++i) a[i] = std::fabs(residuals[i * n / count]);
  return 1.482602218505602 * Median(&a);
}

Status RefineMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                      const MagParams& start, const MagRefineOptions& options, MagFit* fit) {
  if (model == MagModel::kAuto) model = MagModel::kEllipsoid;
  return RefineImpl(raw, model, start, options, nullptr, 0.0, fit);
}

Status FitMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                   const MagRefineOptions& options, MagFit* fit) {
  if (model == MagModel::kAuto) model = MagModel::kEllipsoid;
  MagParams algebraic;
  TRIMLAB_RETURN_IF_ERROR(FitMagAlgebraic(raw, model, &algebraic));
  if (static_cast<int>(raw.size()) <= MagModelParameters(model)) {
    return RefineMagModel(raw, model, algebraic, options, fit);  // refuses with a message
  }
  Start start;
  SetStart(raw, algebraic, &start);
  // Disturbances pull a closed-form fit much more than the refinement, and a start far from the
  // truth also inflates the noise estimate that scales the robust loss: trim it, and for data
  // that look disturbed (some samples dropped, or a spread above 2 % of the field, far beyond
  // sensor noise of 0.3-1 %) restart from least median of squares and trim again.
  if (options.loss.robust() && options.algebraic_trim_sigmas > 0) {
    const bool dropped = TrimStart(raw, model, options, &start);
    if (dropped || start.sigma > 0.02 * start.params.field) {
      LeastMedianStart(raw, model, &start);
      TrimStart(raw, model, options, &start);
    }
  }
  return RefineImpl(raw, model, start.params, options, &start.r, start.sigma, fit);
}

}  // namespace trimlab::calib
