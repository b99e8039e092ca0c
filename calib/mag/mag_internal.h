// Internal pieces of the magnetometer pipeline shared between its translation units.
#pragma once

#include <cstdint>
#include <vector>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/mag_solver.h"
#include "trimlab/datasets/capture.h"

namespace trimlab::calib::internal {

// Rest poses of the accelerometer (runs of low variance) and, for each, the mean gravity
// direction and the mean calibrated magnetometer direction; then the rotation and dip angle that
// make up . field constant (problems/mag_accel_dip.h). Fills `alignment` (estimated = false with
// a note when the capture does not allow it).
void EstimateMagAccelAlignment(const Capture& capture, const MagParams& params,
                               const std::vector<uint8_t>& rejected, const MagOptions& options,
                               MagAlignment* alignment);

// The closed-form fit of `model` (not kAuto) over the samples not marked 1 in `skip` (null: all).
Status FitMagAlgebraicMasked(const std::vector<Eigen::Vector3d>& raw,
                             const std::vector<uint8_t>* skip, MagModel model, MagParams* params);

// AccumulateMagNormalEquations (mag_solver.h) with the parts chosen: the gradient and, with
// `hessian`, H (without either, the cost alone). The solver's chord steps take the gradient alone.
void AccumulateMag(const std::vector<Eigen::Vector3d>& raw, const MagParams& params, double sigma,
                   const RobustLoss& loss, bool gradient, bool hessian,
                   const std::vector<uint8_t>* skip, MagNormalEquations* ne,
                   std::vector<double>* distances);

// 1.4826 * median |r| (the noise standard deviation for Gaussian residuals, robust to outliers),
// from an evenly strided subset of at most 512 residuals.
double RobustSigma(const std::vector<double>& residuals);

}  // namespace trimlab::calib::internal
