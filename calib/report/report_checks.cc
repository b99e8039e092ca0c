// The checks table of a pipeline report (trimlab/calib/report_checks.h).
#include "trimlab/calib/report_checks.h"

#include <utility>

namespace trimlab::calib {
namespace {

std::string WithUnit(double value, const std::string& unit) {
  const std::string v = FormatNumber(value, 4);
  return unit.empty() ? v : v + " " + unit;
}

}  // namespace

void AddChecksSection(Report* report, const std::vector<ReportCheck>& checks) {
  int failed = 0;
  for (const ReportCheck& c : checks) failed += c.passed ? 0 : 1;
  report->AddSummary("result", failed == 0 ? "passed the quality checks"
                                           : "FAILED " + std::to_string(failed) + " of " +
                                                 std::to_string(checks.size()) +
                                                 " quality checks");
  for (const ReportCheck& c : checks) {
    if (c.passed) continue;
    report->AddWarning("quality check failed: " + c.name + " " + WithUnit(c.value, c.unit) +
                       (c.at_most ? " exceeds the limit " : " is below the limit ") +
                       WithUnit(c.limit, c.unit) + (c.hint.empty() ? "" : ": " + c.hint));
  }
  report->AddSection("Quality checks");
  Table table;
  table.title = failed == 0 ? "every check passed" : "checks (failed ones first in the warnings)";
  table.headers = {"check", "value", "limit", "margin", "outcome", "hint"};
  for (const ReportCheck& c : checks) {
    const double margin = c.at_most ? c.limit - c.value : c.value - c.limit;
    table.rows.push_back({c.name, WithUnit(c.value, c.unit),
                          std::string(c.at_most ? "<= " : ">= ") + WithUnit(c.limit, c.unit),
                          WithUnit(margin, c.unit), c.passed ? "passed" : "FAILED",
                          c.passed ? "" : c.hint});
  }
  table.caption = "margin: distance from the limit, positive when the check passes";
  report->AddTable(std::move(table));
}

}  // namespace trimlab::calib
