// The magnetometer's maximum-likelihood solver: Levenberg-Marquardt over the compressed normal
// equations of the per-sample orthogonal distances (docs/mag-calibration.md, "The solver").
//
// Every sample i has the whitened residual x_i = r_i / sigma (r_i the first-order orthogonal
// distance, problems/mag_ellipsoid.h MagEllipsoidAnalyticResidual) with ambient Jacobian row
// j_i = dx_i / dparams over [V0 V1 V2 w00 w01 w02 w11 w12 w22 B], and the robust loss rho of
// s = x^2 (calib's RobustLoss, evaluated as MagLoss: the values of the ceres::LossFunction
// NewCeresLoss makes). One pass over the samples, a block of 128 at a time in plain loops the
// compiler vectorises, accumulates
//
//   cost = sum rho(s_i),   g = sum rho'(s_i) x_i j_i   (half the gradient of cost),
//   H    = sum omega_i j_i j_i',  omega = rho' + 2 s rho'' where that is positive, else rho'
//
// (H is the Gauss-Newton matrix with Ceres' robust correction for a scalar residual; J'J without a
// loss). Nothing per sample is kept but its distance. The solver projects H and g onto the tangent
// space of the model (V, the 5 or 2 tangent coordinates of W on the det W = 1 manifold, B; W fixed
// for hard iron), takes damped Gauss-Newton steps (H_t + lambda diag H_t) delta = -g_t, accepts a
// step when the cost falls, and stops once the Newton decrement g_t' H_t^-1 g_t is below
// decrement_stop^2: the point is then within decrement_stop standard deviations of the optimum in
// the metric of the Fisher information. A candidate is evaluated with cost and gradient only; once
// accepted, its decrement is judged with the previous point's H (a chord step: the gradient is
// exact, so is the optimum), and H is summed afresh only when that does not stop the solve.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/robust_loss.h"
#include "trimlab/datasets/status.h"

namespace trimlab::calib {

struct MagNormalEquations {
  Eigen::Matrix<double, 10, 10> h = Eigen::Matrix<double, 10, 10>::Zero();
  Eigen::Matrix<double, 10, 1> g = Eigen::Matrix<double, 10, 1>::Zero();
  double cost = 0;
  bool finite = true;  // false when some residual or derivative was not finite
};

// The robust loss as the solver's kernel evaluates it: rho(s), rho'(s) and rho''(s) at s = e^2
// for the whitened residual e, the values of ceres::HuberLoss / ceres::CauchyLoss::Evaluate
// written out (no virtual call; Huber's sqrt(s) is |e|). The kernel sums Cauchy's cost without a
// logarithm per sample (the logarithm of a product); Evaluate takes the logarithm, as Ceres does.
struct MagLoss {
  explicit MagLoss(const RobustLoss& loss, double default_scale = 3.0)
      : kind(loss.kind), a(loss.ScaleOr(default_scale)), b(a * a), c(1.0 / b) {}
  void Evaluate(double e, double rho[3]) const;

  RobustLoss::Kind kind;
  double a, b, c;  // the scale (sigmas), its square and 1 / its square
};

// One pass over `raw` at `params` with the noise `sigma` (units of raw) and the loss (its scale in
// sigmas; 0 takes 3). With jacobian = false only the cost. `skip` (optional, size of raw) leaves
// out the samples marked 1; `distances` (optional) receives every sample's r (skipped ones too).
void AccumulateMagNormalEquations(const std::vector<Eigen::Vector3d>& raw, const MagParams& params,
                                  double sigma, const RobustLoss& loss, bool jacobian,
                                  const std::vector<uint8_t>* skip, MagNormalEquations* ne,
                                  std::vector<double>* distances);

// The ambient-from-tangent basis of a model at `params` (10 x tangent size, columns V, W's
// tangent, B): the derivative of the manifold's Plus at zero.
Eigen::MatrixXd MagTangentBasis(MagModel model, const MagParams& params);

struct MagSolverOptions {
  int max_iterations = 50;
  double decrement_stop = 0.15;  // in standard deviations (Newton decrement below its square)
  double initial_lambda = 1e-8;  // relative to diag H_t
};

struct MagSolverSummary {
  int iterations = 0;       // accepted steps
  int evaluations = 0;      // passes over the samples
  bool converged = false;   // stopped on the decrement (or on a vanishing step)
  double cost = 0;          // at the final point
  double decrement = 0;     // g_t' H_t^-1 g_t at the final point
  std::string message;      // why it stopped
};

// Minimises the robust cost of `model` from *params (W on det W = 1, W = I for hard iron) and
// leaves the final point in *params and its distances in *distances. kInvalidInput when the
// start is not finite or the normal equations cannot be solved at it.
Status SolveMagModel(const std::vector<Eigen::Vector3d>& raw, MagModel model, double sigma,
                     const RobustLoss& loss, const MagSolverOptions& options, MagParams* params,
                     std::vector<double>* distances, MagSolverSummary* summary);

// The parameter covariance [V, W upper (6), B] of `model` at `params` from the inlier samples
// (skip: 1 = rejected) without a loss, whitened by `noise`: P (P' H P)^-1 P' with P the tangent
// basis. False (and a note) when the tangent information is rank-deficient.
bool MagCovarianceAt(const std::vector<Eigen::Vector3d>& raw, MagModel model,
                     const MagParams& params, double noise, const std::vector<uint8_t>* skip,
                     MagCovariance* covariance, std::string* note);

}  // namespace trimlab::calib
