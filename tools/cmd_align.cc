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

DEFINE_string(poses, "", "POSES.csv: start,end (s), ux,uy,uz (up in the product frame), optional mx,my,mz");
DEFINE_double(max_pose_residual, 1.0, "quality gate: largest up residual of a pose (deg)");
DEFINE_double(max_field_residual, 5.0, "quality gate: largest field residual of a pose (deg)");
DEFINE_double(max_align_sigma, 1.0, "quality gate: largest 1-sigma rotation angle (deg)");
DEFINE_double(max_static_std, 0.01,
              "an interval is static when the accelerometer's standard deviation is at most this share of |a|");
DEFINE_double(pose_up_sigma, 0.1, "how well the poses' up directions are known (deg, 1 sigma per axis)");
DEFINE_double(pose_field_sigma, 1.0, "how well the poses' field directions are known (deg, 1 sigma per axis)");
DEFINE_double(min_pose_spread, 5.0, "refuse poses whose reference directions all lie within this angle of one line (deg)");
DEFINE_string(align_loss, "huber", "none | huber | cauchy: robust loss, starting at 3 sigma");

namespace trimlab::tools {
namespace {

Status Options(calib::AlignOptions* o) {
  TRIMLAB_RETURN_IF_ERROR(calib::ParseAlignLoss(FLAGS_align_loss, &o->loss));
  const double values[] = {FLAGS_max_pose_residual, FLAGS_max_field_residual, FLAGS_max_align_sigma,
                           FLAGS_pose_up_sigma,     FLAGS_pose_field_sigma};
  for (double v : values) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return Status::InvalidInput("angles and thresholds must be non-negative numbers of degrees");
    }
  }
  if (!(FLAGS_max_static_std > 0) || !(FLAGS_max_static_std < 1)) {
    return Status::InvalidInput("--max-static-std must be a share in (0, 1), e.g. 0.01");
  }
  if (!(FLAGS_min_pose_spread > 0) || !(FLAGS_min_pose_spread < 90)) {
    return Status::InvalidInput("--min-pose-spread must be in (0, 90) degrees");
  }
  o->max_up_residual_deg = FLAGS_max_pose_residual;
  o->max_field_residual_deg = FLAGS_max_field_residual;
  o->max_sigma_deg = FLAGS_max_align_sigma;
  o->max_static_std = FLAGS_max_static_std;
  o->up_sigma_deg = FLAGS_pose_up_sigma;
  o->field_sigma_deg = FLAGS_pose_field_sigma;
  o->min_spread_deg = FLAGS_min_pose_spread;
  return Status::Ok();
}

void PrintResult(const calib::AlignResult& r) {
  if (FLAGS_quiet) return;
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
  for (const auto& f : r.gate_failures) Info("quality: " + f);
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
  s = LoadCapture(input, {"t", "ax", "ay", "az"}, "trimlab align", &capture);
  if (s.ok() && !FLAGS_trim.empty()) {
    TrimBundle<double> bundle;
    s = calib::LoadTrimBundle(FLAGS_trim, &bundle);
    std::vector<std::string> notes;
    if (s.ok()) s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, &capture, &notes);
    for (const auto& n : notes) Info(n);
  }
  std::vector<calib::AlignPose> poses;
  if (s.ok()) s = calib::ReadPosesCsv(FLAGS_poses, &poses);
  calib::AlignResult result;
  if (s.ok()) s = calib::AlignMounting(capture, poses, FLAGS_poses, options, &result);
  if (!s.ok()) return Report("align", s);
  if (FLAGS_trim.empty()) Info("note: no --trim given: the accelerometer is used as recorded");
  PrintResult(result);

  const Status quality = calib::AlignQualityStatus(result);
  if (!quality.ok() && !FLAGS_force) {
    // The report shows why the checks failed; ALIGN.json is written only with --force.
    if (!FLAGS_report.empty()) {
      s = WriteFileAtomically(FLAGS_report, calib::BuildAlignReport(input, FLAGS_poses, result).ToHtml());
      if (!s.ok()) return Report("align", s);
      Info("wrote " + FLAGS_report + "; no ALIGN.json written (use --force to write it anyway)");
    } else {
      Info("nothing written (use --force to write ALIGN.json anyway)");
    }
    return Report("align", quality);
  }
  const nlohmann::json inputs = {{"capture", input},
                                 {"poses", FLAGS_poses},
                                 {"trim", FLAGS_trim.empty() ? nlohmann::json(nullptr)
                                                             : nlohmann::json(FLAGS_trim)}};
  const std::string json = calib::AlignResultToJson(result, inputs).dump(2) + "\n";
  std::string html;
  if (!FLAGS_report.empty()) html = calib::BuildAlignReport(input, FLAGS_poses, result).ToHtml();
  // ALIGN.json and the report land together or not at all.
  std::vector<OutputFile> files = {{FLAGS_output, json}};
  if (!FLAGS_report.empty()) files.push_back({FLAGS_report, html});
  s = WriteFilesAtomically(files);
  if (!s.ok()) return Report("align", s);
  Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
  if (!quality.ok()) {
    Info("written despite the failed quality checks (--force)");
    return Report("align", quality);
  }
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    align, "align", "mounting alignment: rotation sensor -> product frame from static poses",
    "Usage: trimlab align --input CAP.csv --poses POSES.csv --output ALIGN.json [--trim TRIM.json]\n"
    "                     [--report REPORT.html] [--max-pose-residual DEG] [--force]\n"
    "Finds R with v_product = R * v_sensor from static poses whose up direction (and optionally\n"
    "field direction) in the product frame is known. POSES.csv has one row per pose:\n"
    "start,end (s, a static interval of the capture), ux,uy,uz (up in the product frame: where a\n"
    "calibrated accelerometer points at rest), optionally mx,my,mz (field direction in the product\n"
    "frame; 0,0,0 for none). Closed-form Wahba solution (SVD), refined on Ceres with a robust loss,\n"
    "covariance from Ceres. ALIGN.json holds rotation_matrix (3x3 row-major), quaternion [w,x,y,z],\n"
    "sigma_deg (1 sigma about the product axes) and the per-pose residuals.\n"
    "Poses that do not constrain all three axes, intervals outside the capture or not static, and\n"
    "malformed POSES.csv exit 2; residuals or sigmas over the gate exit 1 and write nothing unless\n"
    "--force. See docs/alignment.md.",
    "cmd_align.cc", {"input", "output", "report", "trim", "force"}, &RunAlign);

}  // namespace trimlab::tools
