// The checks table every pipeline report opens with: the verdict, then one row per quality check
// with its value, limit and margin. Plain fields, so the report module needs no pipeline header
// (a pipeline converts its checks; see calib/include/trimlab/calib/pipeline.h).
#pragma once

#include <string>
#include <vector>

#include "trimlab/calib/report.h"

namespace trimlab::calib {

struct ReportCheck {
  std::string name;   // "direction_error_deg"
  double value = 0;
  double limit = 0;
  bool at_most = true;  // passes when value <= limit (else value >= limit)
  std::string unit;   // "deg", "%", "" (a ratio)
  bool passed = false;
  std::string hint;   // what to do when it fails
};

// Adds the summary line "result" (passed / FAILED with the count) and a section "Quality checks"
// with a table: check, value, limit (<= or >=), margin (positive inside the limit), outcome and,
// for failed checks, the hint; each failed check is also a warning under the summary.
void AddChecksSection(Report* report, const std::vector<ReportCheck>& checks);

}  // namespace trimlab::calib
