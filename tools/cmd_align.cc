// trimlab align: mounting alignment, the rotation sensor -> product from static poses
// (docs/alignment.md).
#include <cmath>
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/alignment.h"
#include "trimlab/calib/capture_trim.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/poses.h"

DEFINE_string(poses, "", "POSES.csv: start,end (s), ux,uy,uz (up in the product frame), optional mx,my,mz");
DEFINE_double(max_pose_residual_deg, 1.0, "quality gate: largest up residual of a pose (deg)");
DEFINE_double(max_field_residual_deg, 5.0, "quality gate: largest field residual of a pose (deg)");
DEFINE_double(max_align_sigma_deg, 1.0, "quality gate: largest 1-sigma rotation angle (deg)");
DEFINE_double(max_static_std, 0.01,
              "an interval is static when the accelerometer's standard deviation is at most this share of |a|");
DEFINE_double(pose_up_sigma_deg, 0.1, "how well the poses' up directions are known (deg, 1 sigma per axis, > 0)");
DEFINE_double(pose_field_sigma_deg, 1.0, "how well the poses' field directions are known (deg, 1 sigma per axis, > 0)");
DEFINE_double(min_pose_spread_deg, 5.0, "refuse poses whose reference directions all lie within this angle of one line (deg)");
// Old names, one release.
DEFINE_double(max_pose_residual, 1.0, "deprecated: use --max-pose-residual-deg");
DEFINE_double(max_field_residual, 5.0, "deprecated: use --max-field-residual-deg");
DEFINE_double(max_align_sigma, 1.0, "deprecated: use --max-align-sigma-deg");
DEFINE_double(pose_up_sigma, 0.1, "deprecated: use --pose-up-sigma-deg");
DEFINE_double(pose_field_sigma, 1.0, "deprecated: use --pose-field-sigma-deg");
DEFINE_double(min_pose_spread, 5.0, "deprecated: use --min-pose-spread-deg");
DEFINE_string(align_loss, "huber", "deprecated: use --loss");

namespace trimlab::tools {
namespace {

constexpr const char* kDefaultLoss = "huber";

TRIMLAB_COMMAND_FLAG_HELP(align_loss_help, "align", "loss",
                          "none | huber | cauchy: robust loss on the whitened direction residuals",
                          kDefaultLoss);
TRIMLAB_COMMAND_FLAG_HELP(align_loss_scale_help, "align", "loss_scale",
                          "where the robust loss starts, in sigmas of each direction pair (0: 3)",
                          "");
TRIMLAB_COMMAND_FLAG_HELP(align_force_help, "align", "force",
                          "write ALIGN.json even when it fails the quality checks (exit code stays 1)",
                          "");

Status ResolveOldNames() {
  const char* renamed[][2] = {{"max_pose_residual_deg", "max_pose_residual"},
                              {"max_field_residual_deg", "max_field_residual"},
                              {"max_align_sigma_deg", "max_align_sigma"},
                              {"pose_up_sigma_deg", "pose_up_sigma"},
                              {"pose_field_sigma_deg", "pose_field_sigma"},
                              {"min_pose_spread_deg", "min_pose_spread"},
                              {"loss", "align_loss"}};
  for (const auto& r : renamed) TRIMLAB_RETURN_IF_ERROR(ResolveRenamedFlag(r[0], r[1]));
  return Status::Ok();
}

Status Options(calib::AlignOptions* o) {
  TRIMLAB_RETURN_IF_ERROR(ResolveOldNames());
  TRIMLAB_RETURN_IF_ERROR(LossFromFlags(kDefaultLoss, &o->loss));
  const double gates[] = {FLAGS_max_pose_residual_deg, FLAGS_max_field_residual_deg,
                          FLAGS_max_align_sigma_deg};
  for (double v : gates) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return Status::InvalidInput("quality thresholds must be non-negative numbers of degrees");
    }
  }
  const double sigmas[] = {FLAGS_pose_up_sigma_deg, FLAGS_pose_field_sigma_deg};
  for (double v : sigmas) {
    if (!(v > 0) || !std::isfinite(v) || v > 90) {
      return Status::InvalidInput("--pose-up-sigma-deg and --pose-field-sigma-deg must be positive "
                                  "numbers of degrees (a sigma of 0 would give a noise-free "
                                  "reading an infinite weight)");
    }
  }
  if (!(FLAGS_max_static_std > 0) || !(FLAGS_max_static_std < 1)) {
    return Status::InvalidInput("--max-static-std must be a share in (0, 1), e.g. 0.01");
  }
  if (!(FLAGS_min_pose_spread_deg > 0) || !(FLAGS_min_pose_spread_deg < 90)) {
    return Status::InvalidInput("--min-pose-spread-deg must be in (0, 90) degrees");
  }
  o->max_up_residual_deg = FLAGS_max_pose_residual_deg;
  o->max_field_residual_deg = FLAGS_max_field_residual_deg;
  o->max_sigma_deg = FLAGS_max_align_sigma_deg;
  o->max_static_std = FLAGS_max_static_std;
  o->up_sigma_deg = FLAGS_pose_up_sigma_deg;
  o->field_sigma_deg = FLAGS_pose_field_sigma_deg;
  o->min_spread_deg = FLAGS_min_pose_spread_deg;
  return Status::Ok();
}

void PrintChecks(const calib::PipelineResult& r) {
  std::printf("quality          %s\n", r.passed() ? "passed" : "FAILED");
  for (const calib::Check& c : r.checks.items()) {
    std::printf("  %-24s %-14s limit %-12s margin %-12s %s\n", c.name.c_str(),
                calib::FormatCheckValue(c.value, c.unit).c_str(),
                calib::FormatCheckValue(c.limit, c.unit).c_str(),
                calib::FormatCheckValue(c.margin(), c.unit).c_str(), c.passed ? "ok" : "FAILED");
  }
}

void PrintResult(const calib::AlignResult& r) {
  if (FLAGS_quiet) return;
  PrintChecks(r);
  const Eigen::Matrix3d& m = r.r_product_sensor;
  for (int row = 0; row < 3; ++row) {
    std::printf("%s [%11.8f %11.8f %11.8f]\n", row == 0 ? "R_product_sensor" : "                ",
                m(row, 0), m(row, 1), m(row, 2));
  }
  const Eigen::Vector4d& q = r.q_product_sensor;
  std::printf("quaternion       [%.9f, %.9f, %.9f, %.9f] (w, x, y, z)\n", q[0], q[1], q[2], q[3]);
  std::printf("rotation angle   %.4f deg\n", r.rotation_angle_deg);
  std::printf("1-sigma          %.3g %.3g %.3g deg (about product x, y, z)\n", r.sigma_deg[0],
              r.sigma_deg[1], r.sigma_deg[2]);
  std::printf("residuals        up: max %.3g deg, RMS %.3g deg", r.max_up_residual_deg,
              r.rms_up_residual_deg);
  if (r.field_pairs > 0) std::printf("; field: max %.3g deg", r.max_field_residual_deg);
  std::printf(" (chi2/dof %.3g)\n", r.variance_factor);
  for (const auto& p : r.poses) {
    std::printf("  pose %-3d line %-4d %9.3f - %9.3f s  %5d samples  up %.3g deg", p.index + 1,
                p.line, p.start_s, p.end_s, p.samples, p.up_residual_deg);
    if (p.has_field) std::printf("  field %.3g deg", p.field_residual_deg);
    std::printf("\n");
  }
  for (const auto& n : r.notes) Info("note: " + n);
  for (const auto& f : r.checks.Failures()) Info("quality: " + f);
}

// Flags, then the capture (with --trim applied) and the poses.
Status LoadAlignInputs(const std::string& input, Capture* capture,
                       std::vector<calib::AlignPose>* poses) {
  Status s = LoadCapture(input, {"t", "ax", "ay", "az"}, "trimlab align", capture);
  if (s.ok() && !FLAGS_trim.empty()) {
    TrimBundle<double> bundle;
    s = calib::LoadTrimBundle(FLAGS_trim, &bundle);
    std::vector<std::string> notes;
    if (s.ok()) s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, capture, &notes);
    for (const auto& n : notes) Info(n);
  }
  if (s.ok()) s = datasets::ReadPosesCsv(FLAGS_poses, poses);
  return s;
}

// ALIGN.json (and the report) in one all-or-nothing write; with a failed gate only the report,
// unless --force.
int WriteAlignOutputs(const std::string& input, const calib::AlignResult& result) {
  const Status quality = calib::AlignQualityStatus(result);
  std::string html;
  if (!FLAGS_report.empty()) html = calib::BuildAlignReport(input, FLAGS_poses, result).ToHtml();
  std::vector<OutputFile> files;
  if (quality.ok() || FLAGS_force) {
    const nlohmann::json inputs = {{"capture", input},
                                   {"poses", FLAGS_poses},
                                   {"trim", FLAGS_trim.empty() ? nlohmann::json(nullptr)
                                                               : nlohmann::json(FLAGS_trim)}};
    files.push_back({FLAGS_output, calib::AlignResultToJson(result, inputs).dump(2) + "\n"});
  }
  if (!FLAGS_report.empty()) files.push_back({FLAGS_report, html});
  if (!files.empty()) {
    const Status s = WriteFilesAtomically(files);
    if (!s.ok()) return Report("align", s);
  }
  if (!quality.ok() && !FLAGS_force) {
    Info(FLAGS_report.empty() ? "nothing written (use --force to write ALIGN.json anyway)"
                              : "wrote " + FLAGS_report +
                                    "; no ALIGN.json written (use --force to write it anyway)");
  } else {
    Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
    if (!quality.ok()) Info("written despite the failed quality checks (--force)");
  }
  if (!quality.ok()) Report("align", quality);
  return calib::GateExitCode(result);
}

int RunAlign(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("align", a);
  }
  calib::AlignOptions options;
  Status s = Options(&options);
  if (s.ok()) s = RequireFlag(FLAGS_poses, "poses");
  if (s.ok()) s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckWritable(FLAGS_output);
  if (s.ok() && !FLAGS_report.empty()) s = CheckWritable(FLAGS_report);
  if (!s.ok()) return Report("align", s);
  Capture capture;
  std::vector<calib::AlignPose> poses;
  s = LoadAlignInputs(input, &capture, &poses);
  calib::AlignResult result;
  if (s.ok()) s = calib::AlignMounting(capture, poses, FLAGS_poses, options, &result);
  if (!s.ok()) return Report("align", s);
  if (FLAGS_trim.empty()) Info("note: no --trim given: the accelerometer is used as recorded");
  PrintResult(result);
  return WriteAlignOutputs(input, result);
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    align, "align", "mounting alignment: rotation sensor -> product frame from static poses",
    "Usage: trimlab align --input CAP.csv --poses POSES.csv --output ALIGN.json [--trim TRIM.json]\n"
    "                     [--report REPORT.html] [--max-pose-residual-deg DEG] [--loss huber]\n"
    "                     [--force]\n"
    "Finds R with v_product = R * v_sensor from static poses whose up direction (and optionally\n"
    "field direction) in the product frame is known. POSES.csv has one row per pose:\n"
    "start,end (s, a static interval of the capture), ux,uy,uz (up in the product frame: where a\n"
    "calibrated accelerometer points at rest), optionally mx,my,mz (field direction in the product\n"
    "frame; 0,0,0 for none). Closed-form Wahba solution (SVD), refined on Ceres with a robust loss,\n"
    "covariance from Ceres. ALIGN.json holds rotation_matrix (3x3 row-major), quaternion [w,x,y,z],\n"
    "sigma_deg (1 sigma about the product axes), the per-pose residuals and the quality checks.\n"
    "Poses that do not constrain all three axes, intervals outside the capture or not static (the\n"
    "accelerometer, and the gyroscope when the capture has one), bad options and malformed\n"
    "POSES.csv exit 2; residuals or sigmas over the gate exit 1 and write only the report unless\n"
    "--force. Old flag names (--max-pose-residual, --pose-up-sigma, ..., --align-loss) are read\n"
    "for one more release with a deprecation note. See docs/alignment.md.",
    "cmd_align.cc", {"input", "output", "report", "trim", "force", "loss", "loss_scale"},
    &RunAlign);

}  // namespace trimlab::tools
