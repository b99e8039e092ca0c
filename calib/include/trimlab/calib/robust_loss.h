// One robust loss for every fit (`--loss`, `--loss-scale` on every command with a robust fit).
// The pipelines map it onto a ceres::LossFunction in calib/common/ceres_loss.h (private to
// trimlab::calib, so this public header stays free of Ceres). Definitions: docs/models.md.
#pragma once

#include <string>

#include "trimlab/datasets/status.h"

namespace trimlab::calib {

struct RobustLoss {
  enum class Kind { kNone, kHuber, kCauchy };
  Kind kind = Kind::kNone;
  // Residual size (in units of the whitened residual, i.e. noise sigmas) where the loss starts to
  // discount a sample. 0 = the pipeline's own default for this kind.
  double scale = 0;

  static RobustLoss None() { return {Kind::kNone, 0}; }
  static RobustLoss Huber(double s = 0) { return {Kind::kHuber, s}; }
  static RobustLoss Cauchy(double s = 0) { return {Kind::kCauchy, s}; }
  bool robust() const { return kind != Kind::kNone; }
  // The scale to use: `scale` when set, else `default_scale`.
  double ScaleOr(double default_scale) const { return scale > 0 ? scale : default_scale; }
};

const char* RobustLossName(RobustLoss::Kind kind);  // "none", "huber", "cauchy"
// Parses "none" | "huber" | "cauchy" (kInvalidInput naming the choices otherwise).
Status ParseRobustLoss(const std::string& name, RobustLoss::Kind* kind);
// Validates a --loss-scale value: 0 (the default) or a positive finite number.
Status CheckLossScale(double scale);

}  // namespace trimlab::calib
