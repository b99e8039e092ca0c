// trimlab mag: magnetometer hard/soft-iron calibration (docs/mag-calibration.md).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/mag_report.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"

DEFINE_string(model, "auto", "auto | hard_iron | diagonal | ellipsoid (auto: the richest model the data support)");
DEFINE_double(field_strength, 0.0,
              "local geomagnetic field strength in uT (> 0: the trim maps onto a sphere of this "
              "radius, output in uT)");
DEFINE_bool(joint, true, "estimate the magnetometer-to-accelerometer rotation when ax ay az with rest poses exist");
DEFINE_double(dip, 60.0, "dip angle (deg) the predicted heading error assumes when it is not measured");
DEFINE_double(max_fit_error, 2.0, "quality gate: largest fit error (RMS residual / B, percent)");
DEFINE_double(min_coverage, 0.4, "quality gate: smallest share of equal-area sphere bins visited");
DEFINE_double(max_empty_cap, 110.0, "quality gate: largest cap without data (deg; 90 = a hemisphere)");
DEFINE_double(max_direction_error, 1.0, "quality gate: largest predicted direction error (deg, 1 sigma RMS)");
DEFINE_double(max_axis_ratio, 2.5, "quality gate: largest soft-iron axis ratio (largest / smallest eigenvalue of W)");
DEFINE_double(min_field, 20.0, "quality gate: smallest plausible field strength (uT data only)");
DEFINE_double(max_field, 70.0, "quality gate: largest plausible field strength (uT data only)");

namespace trimlab::tools {
namespace {

constexpr const char* kDefaultLoss = "cauchy";

TRIMLAB_COMMAND_FLAG_HELP(mag_loss_help, "mag", "loss",
                          "none | huber | cauchy: robust loss of the magnetometer fit on the "
                          "orthogonal distances, its scale set by --loss-scale", kDefaultLoss);
TRIMLAB_COMMAND_FLAG_HELP(mag_loss_scale_help, "mag", "loss_scale",
                          "robust loss scale in noise sigmas, the noise estimated from the "
                          "capture's own residuals (0: 3 sigmas)", "");

Status Options(calib::MagOptions* o) {
  TRIMLAB_RETURN_IF_ERROR(calib::ParseMagModel(FLAGS_model, &o->model));
  TRIMLAB_RETURN_IF_ERROR(LossFromFlags(kDefaultLoss, &o->refine.loss));
  if (!(FLAGS_field_strength >= 0) || !std::isfinite(FLAGS_field_strength) ||
      FLAGS_field_strength > 1e4) {
    return Status::InvalidInput("--field-strength must be a field strength in uT (e.g. 48.5)");
  }
  if (!(std::fabs(FLAGS_dip) <= 89)) return Status::InvalidInput("--dip must be in [-89, 89] degrees");
  const double gates[] = {FLAGS_max_fit_error, FLAGS_min_coverage, FLAGS_max_empty_cap,
                          FLAGS_max_direction_error, FLAGS_min_field, FLAGS_max_field,
                          FLAGS_max_axis_ratio};
  for (double g : gates) {
    if (!(g >= 0) || !std::isfinite(g)) {
      return Status::InvalidInput("quality thresholds must be non-negative numbers");
    }
  }
  if (FLAGS_min_field > FLAGS_max_field) {
    return Status::InvalidInput("--min-field must not exceed --max-field");
  }
  o->field_strength_ut = FLAGS_field_strength;
  o->joint_alignment = FLAGS_joint;
  o->assumed_dip_deg = FLAGS_dip;
  o->gate.max_fit_error_percent = FLAGS_max_fit_error;
  o->gate.min_bin_share = FLAGS_min_coverage;
  o->gate.max_empty_cap_deg = FLAGS_max_empty_cap;
  o->gate.max_direction_error_deg = FLAGS_max_direction_error;
  if (!(FLAGS_max_axis_ratio >= 1)) return Status::InvalidInput("--max-axis-ratio must be at least 1");
  o->gate.max_axis_ratio = FLAGS_max_axis_ratio;
  o->gate.min_field_ut = FLAGS_min_field;
  o->gate.max_field_ut = FLAGS_max_field;
  return Status::Ok();
}

void PrintResult(const calib::MagResult& r) {
  if (FLAGS_quiet) return;
  const std::string u = r.output_units;
  std::printf("model            %s\n", calib::MagModelName(r.model));
  std::printf("samples          %d (%d rejected as disturbances)\n", r.samples, r.rejected);
  std::printf("field strength   %.6g %s\n", r.field_strength, u.c_str());
  std::printf("fit error        %.3g %% (residual RMS %.3g %s)\n", r.fit_error_percent,
              r.residual_rms, r.input_units.c_str());
  std::printf("soft iron        axis ratio %.4g\n", r.axis_ratio);
  std::printf("coverage         %.0f %% of the sphere, largest empty cap %.0f deg\n",
              100.0 * r.coverage.bin_share, r.coverage.largest_empty_cap_deg);
  std::printf("predicted error  direction %.3g deg, heading %.3g deg (1 sigma)\n",
              r.direction_error.rms_deg, r.heading_error_deg);
  for (int row = 0; row < 3; ++row) {
    std::printf("%s [%10.6f %10.6f %10.6f]\n", row == 0 ? "matrix          " : "                ",
                r.trim.matrix(row, 0), r.trim.matrix(row, 1), r.trim.matrix(row, 2));
  }
  std::printf("offset           [%.6g, %.6g, %.6g] %s (1 sigma %.2g, %.2g, %.2g)\n",
              r.trim.offset(0), r.trim.offset(1), r.trim.offset(2), r.input_units.c_str(),
              r.sigma_offset(0), r.sigma_offset(1), r.sigma_offset(2));
  if (r.alignment.estimated) std::printf("dip angle        %.3f deg\n", r.alignment.dip_deg);
  for (const auto& n : r.notes) Info("note: " + n);
  for (const auto& w : r.warnings) Info("warning: " + w);
}

// What the trim section records about this run.
void SetProvenance(const std::string& input, const calib::MagResult& result,
                   calib::TrimSectionInfo* info) {
  info->provenance.pipeline = "mag";
  info->provenance.capture = input;
  info->provenance.model = calib::MagModelName(result.model);
  info->provenance.options = {{"model", FLAGS_model},
                              {"loss", LossNameFromFlags(kDefaultLoss)},
                              {"loss_scale", FLAGS_loss_scale},
                              {"field_strength_ut", FLAGS_field_strength},
                              {"joint", FLAGS_joint},
                              {"max_fit_error_percent", FLAGS_max_fit_error},
                              {"min_coverage", FLAGS_min_coverage},
                              {"max_empty_cap_deg", FLAGS_max_empty_cap},
                              {"max_direction_error_deg", FLAGS_max_direction_error},
                              {"max_axis_ratio", FLAGS_max_axis_ratio},
                              {"field_range_ut", {FLAGS_min_field, FLAGS_max_field}}};
}

// Checks failed without --force: the report (which shows why) is written, the trim is not.
int WriteReportOnly(const std::string& html, const Status& quality) {
  if (!FLAGS_report.empty()) {
    const Status s = WriteFileAtomically(FLAGS_report, html);
    if (!s.ok()) return Report("mag", s);
    Info("wrote " + FLAGS_report + "; no trim written (use --force to write it anyway)");
  } else {
    Info("nothing written (use --force to write the trim anyway)");
  }
  return Report("mag", quality);
}

int RunMag(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("mag", a);
  }
  calib::MagOptions options;
  calib::TrimSectionInfo info;
  Status s = Options(&options);
  if (s.ok()) s = TrimOutputFromFlags(&info);
  if (!s.ok()) return Report("mag", s);

  // Ceres reports recoverable solver trouble (a rejected step on a degenerate capture) as glog
  // warnings; the outcome reaches the user through the result, so keep them for --verbose.
  if (!FLAGS_verbose) FLAGS_minloglevel = std::max(FLAGS_minloglevel, 2);
  Capture capture;
  s = LoadCapture(input, {"mx", "my", "mz"}, "trimlab mag", &capture);
  // Refuse another device's trim file (or one that is no trim) before the fit, not after it.
  if (s.ok()) s = calib::CheckTrimWriteIdentity(FLAGS_output, "the magnetometer section", info, nullptr);
  if (!s.ok()) return Report("mag", s);
  calib::MagResult result;
  s = calib::CalibrateMagnetometer(capture, options, &result);
  if (!s.ok()) return Report("mag", s);
  PrintResult(result);

  const Status quality = calib::GateStatus(result, "the magnetometer calibration");
  // Render the report before writing anything, so a failure cannot leave half the outputs.
  std::string html;
  if (!FLAGS_report.empty()) html = calib::BuildMagReport(capture, result).ToHtml();
  if (!quality.ok() && !FLAGS_force) return WriteReportOnly(html, quality);
  SetProvenance(input, result, &info);
  // The trim and the report in one all-or-nothing write.
  if (!FLAGS_report.empty()) info.companions.push_back({FLAGS_report, html});
  std::vector<std::string> notes;
  s = calib::WriteTrimSections(FLAGS_output, calib::MagTrimSections(result), info, &notes);
  if (!s.ok()) return Report("mag", s);
  for (const auto& n : notes) Info("note: " + n);
  Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
  if (!quality.ok()) {
    Info("written despite the failed quality checks (--force)");
    return Report("mag", quality);
  }
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    mag, "mag", "magnetometer hard/soft-iron calibration (ellipsoid fit, ML, with uncertainties)",
    "Usage: trimlab mag --input CAP.csv --output TRIM.json [--device-id ID [--serial S]]\n"
    "                   [--model auto|hard_iron|diagonal|ellipsoid] [--loss none|huber|cauchy]\n"
    "                   [--loss-scale SIGMAS]\n"
    "                   [--field-strength UT] [--report REPORT.html] [--force]\n"
    "Fits calibrated = matrix * (raw - offset) to a capture with mx my mz rotated through many\n"
    "orientations: closed-form ellipsoid fit, then the maximum-likelihood (orthogonal distance) fit\n"
    "with a robust loss, the parameter covariance, sphere coverage and the predicted heading error.\n"
    "Readings far off every other (a corrupted sample) are set aside first, with a note.\n"
    "With ax ay az and rest poses it also aligns the magnetometer to the accelerometer frame.\n"
    "Captures that cannot support the model (planar motion, too few samples, ...) exit 2 naming the\n"
    "missing motion; a fit failing the quality checks exits 1 and writes only the report (which\n"
    "shows why) unless --force writes the trim too.\n"
    "The magnetometer section is merged into TRIM.json (other sections are kept). The trim is\n"
    "for the device named by --device-id/--serial; an existing TRIM.json of another device is\n"
    "refused (exit 2, the file untouched) unless --force re-assigns it. Without --device-id the\n"
    "file keeps its device, or is \"unidentified\" (a note says so).",
    "cmd_mag.cc", {"input", "output", "report", "force", "device_id", "serial", "loss", "loss_scale"},
    &RunMag);

}  // namespace trimlab::tools
