// The pipeline contract. Every pipeline in calib/<name>/ (mag, imu, align, filter, and the ones to
// come: tune, batch, learn) has this shape, so a new one is written by copying an old one and the
// batch runs any of them:
//
//   struct <Name>Options { ... };                 // plain values with defaults; units in names
//   struct <Name>Result : PipelineResult { ... }; // parameters, covariance, quality figures
//
//   // Runs the job. Ok whenever it ran, passed or not: the gate's outcome is data
//   // (result->checks), not an error. kInvalidInput only for input or options the job cannot
//   // use (too few samples, degenerate geometry, contradictory flags), with a message a user can
//   // act on. Never prints, prompts or exits.
//   Status Run<Name>(const Capture& capture, const <Name>Options& options, <Name>Result* result);
//
//   // The trim file section(s) of the result, keyed by section name ("magnetometer", ...).
//   nlohmann::json <Name>TrimSections(const <Name>Result& result);
//
//   // The HTML report: opens with AddVerdictAndChecks (below), then plots.
//   Report Build<Name>Report(const Capture& capture, const <Name>Result& result);
//
// Tools then do the rest: parse flags into Options, load the capture (LoadCaptureWithTrim,
// capture_trim.h), call Run<Name>, print, and write the section(s) and report in one atomic step;
// the exit code is GateExitCode(result) (0 passed, 1 a check failed).
//
// A check judges the result, never the sensor: a predicted error from the covariance, or the
// model's adequacy against the capture's own noise floor. A check that passes must mean the result
// is right (a false accept is worse than a refusal).
#pragma once

#include <string>
#include <vector>

#include "trimlab/datasets/status.h"

namespace trimlab::calib {

// One quality check: `value` compared with `limit` in the direction `sense`.
struct Check {
  enum class Sense { kAtMost, kAtLeast };
  std::string name;   // stable identifier, snake_case with the unit last ("direction_error_deg")
  double value = 0;
  double limit = 0;
  Sense sense = Sense::kAtMost;
  bool passed = false;
  std::string unit;   // for display: "deg", "%", "" (a ratio)
  std::string hint;   // what to do when it fails, in the user's words ("tumble through ...")

  // Signed distance from the limit, positive when inside it (limit - value for kAtMost).
  double margin() const { return sense == Sense::kAtMost ? limit - value : value - limit; }
};

// The checks of one result, in the order they are reported.
class Checks {
 public:
  // Adds a check judged here: passed when value <= limit (kAtMost) or >= limit (kAtLeast); a
  // non-finite value never passes.
  const Check& AtMost(std::string name, double value, double limit, std::string unit,
                      std::string hint);
  const Check& AtLeast(std::string name, double value, double limit, std::string unit,
                       std::string hint);
  // Adds a check whose outcome was decided elsewhere (for example "converged").
  const Check& Add(Check check);

  bool passed() const;  // true when every check passed (and vacuously when there are none)
  const std::vector<Check>& items() const { return items_; }
  const Check* Find(const std::string& name) const;
  // One line per failed check: "<name> <value> <unit> exceeds the limit <limit>: <hint>".
  std::vector<std::string> Failures() const;

 private:
  std::vector<Check> items_;
};

// What every pipeline result carries besides its own figures.
struct PipelineResult {
  Checks checks;
  std::vector<std::string> notes;  // what the user should know (what was assumed, skipped, used)
  bool passed() const { return checks.passed(); }
};

// kQualityFailed naming the failed checks ("<what> failed its quality checks: ..."), else Ok.
Status GateStatus(const PipelineResult& result, const std::string& what);
// The CLI exit code of a pipeline that ran: 0 when every check passed, 1 otherwise.
int GateExitCode(const PipelineResult& result);
// "value unit" with 4 significant digits, as reports and terminals print a check.
std::string FormatCheckValue(double value, const std::string& unit);

class Report;
// Every report's opening (calib/report's AddChecksSection): the verdict, then one row per check
// with value, limit, margin and, for a failed one, its hint.
void AddVerdictAndChecks(const PipelineResult& result, Report* report);

}  // namespace trimlab::calib
