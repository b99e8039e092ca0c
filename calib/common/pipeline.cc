// The pipeline contract's shared pieces: checks, the gate's status, the robust loss.
#include "trimlab/calib/pipeline.h"

#include <cmath>
#include <cstdio>

#include "ceres_loss.h"
#include "trimlab/calib/report_checks.h"
#include "trimlab/calib/robust_loss.h"

namespace trimlab::calib {

namespace {
Check Judge(std::string name, double value, double limit, Check::Sense sense, std::string unit,
            std::string hint) {
  Check c;
  c.name = std::move(name);
  c.value = value;
  c.limit = limit;
  c.sense = sense;
  c.unit = std::move(unit);
  c.hint = std::move(hint);
  c.passed = std::isfinite(value) &&
             (sense == Check::Sense::kAtMost ? value <= limit : value >= limit);
  return c;
}
}  // namespace

const Check& Checks::AtMost(std::string name, double value, double limit, std::string unit,
                            std::string hint) {
  return Add(Judge(std::move(name), value, limit, Check::Sense::kAtMost, std::move(unit),
                   std::move(hint)));
}

const Check& Checks::AtLeast(std::string name, double value, double limit, std::string unit,
                             std::string hint) {
  return Add(Judge(std::move(name), value, limit, Check::Sense::kAtLeast, std::move(unit),
                   std::move(hint)));
}

const Check& Checks::Add(Check check) {
  items_.push_back(std::move(check));
  return items_.back();
}

bool Checks::passed() const {
  for (const Check& c : items_) {
    if (!c.passed) return false;
  }
  return true;
}

const Check* Checks::Find(const std::string& name) const {
  for (const Check& c : items_) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

std::string FormatCheckValue(double value, const std::string& unit) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.4g", value);
  return unit.empty() ? std::string(buf) : std::string(buf) + " " + unit;
}

std::vector<std::string> Checks::Failures() const {
  std::vector<std::string> out;
  for (const Check& c : items_) {
    if (c.passed) continue;
    const char* verb = c.sense == Check::Sense::kAtMost ? "exceeds the limit" : "is below the limit";
    std::string line = c.name + " " + FormatCheckValue(c.value, c.unit) + " " + verb + " " +
                       FormatCheckValue(c.limit, c.unit);
    if (!c.hint.empty()) line += ": " + c.hint;
    out.push_back(line);
  }
  return out;
}

Status GateStatus(const PipelineResult& result, const std::string& what) {
  if (result.passed()) return Status::Ok();
  std::string msg = what + " failed its quality checks";
  const char* sep = ": ";
  for (const std::string& f : result.checks.Failures()) {
    msg += sep + f;
    sep = "; ";
  }
  return Status::QualityFailed(msg);
}

int GateExitCode(const PipelineResult& result) { return result.passed() ? 0 : 1; }

void AddVerdictAndChecks(const PipelineResult& result, Report* report) {
  std::vector<ReportCheck> rows;
  for (const Check& c : result.checks.items()) {
    rows.push_back({c.name, c.value, c.limit, c.sense == Check::Sense::kAtMost, c.unit, c.passed,
                    c.hint});
  }
  AddChecksSection(report, rows);
}

const char* RobustLossName(RobustLoss::Kind kind) {
  switch (kind) {
    case RobustLoss::Kind::kNone: return "none";
    case RobustLoss::Kind::kHuber: return "huber";
    case RobustLoss::Kind::kCauchy: return "cauchy";
  }
  return "none";
}

Status ParseRobustLoss(const std::string& name, RobustLoss::Kind* kind) {
  for (RobustLoss::Kind k :
       {RobustLoss::Kind::kNone, RobustLoss::Kind::kHuber, RobustLoss::Kind::kCauchy}) {
    if (name == RobustLossName(k)) {
      *kind = k;
      return Status::Ok();
    }
  }
  return Status::InvalidInput("unknown loss '" + name + "' (choose none, huber or cauchy)");
}

Status CheckLossScale(double scale) {
  if (!(scale >= 0) || !std::isfinite(scale)) {
    return Status::InvalidInput("--loss-scale must be 0 (the default for the loss) or a positive number");
  }
  return Status::Ok();
}

ceres::LossFunction* NewCeresLoss(const RobustLoss& loss, double default_scale) {
  const double s = loss.ScaleOr(default_scale);
  switch (loss.kind) {
    case RobustLoss::Kind::kNone: return nullptr;
    case RobustLoss::Kind::kHuber: return new ceres::HuberLoss(s);
    case RobustLoss::Kind::kCauchy: return new ceres::CauchyLoss(s);
  }
  return nullptr;
}

}  // namespace trimlab::calib
