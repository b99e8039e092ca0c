// RobustLoss onto Ceres (private to trimlab::calib: public headers stay free of Ceres).
#pragma once

#include <memory>

#include <ceres/loss_function.h>

#include "trimlab/calib/robust_loss.h"

namespace trimlab::calib {

// A new ceres::LossFunction for `loss` with scale loss.ScaleOr(default_scale); nullptr for kNone
// (Ceres' plain squared loss). The caller (or the ceres::Problem it is given to) owns it.
ceres::LossFunction* NewCeresLoss(const RobustLoss& loss, double default_scale);

}  // namespace trimlab::calib
