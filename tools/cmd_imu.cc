// trimlab imu: accelerometer and gyroscope calibration from static poses (docs/models.md,
// "Accelerometer and gyroscope", with its "Command line" section).
#include <cmath>
#include <cstdio>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/imu_calibration.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/poses.h"
#include "trimlab/estimators/types.h"

DEFINE_double(rest_s, 30.0, "length of the rest period the capture starts with (s)");
DEFINE_double(gravity, 9.80665, "local gravity in m/s^2 (the calibrated accelerometer norm at rest)");
DEFINE_string(fixture, "",
              "fixture mode: 'six-position', or POSES.csv (start,end,ux,uy,uz: the interval of "
              "each static pose and the direction the accelerometer reads there, fixture frame, "
              "one row per static interval in time order, the initial rest first); empty: "
              "multi-position without a rig");
DEFINE_bool(gyro, true, "also calibrate the gyroscope (--nogyro: the accelerometer alone)");
DEFINE_string(raw_units, "auto", "auto | si | counts: units of the raw accelerometer and gyroscope");
DEFINE_double(accel_lsb_per_g, 0.0,
              "nominal accelerometer sensitivity in counts per g, 1 to 1e7 (count data: checks "
              "the scale; 0: none)");
DEFINE_double(gyro_lsb_per_dps, 0.0,
              "nominal gyroscope sensitivity in counts per deg/s, 1e-3 to 1e7 (count data: checks "
              "the scale; 0: none)");
DEFINE_double(max_misalignment_deg, 3.0, "quality gate: largest misalignment term (deg)");
DEFINE_double(max_scale_error, 0.10,
              "quality gate: largest |scale / nominal - 1| (SI data, or with a nominal sensitivity)");
DEFINE_double(window_s, 1.0, "moving-variance window of the static detection (s, at least 5 samples)");
DEFINE_double(min_temp_span_c, 3.0,
              "fit temperature-dependent offsets when the capture's temp spans more (degC)");
// Old names, one release.
DEFINE_double(rest_seconds, 30.0, "deprecated: use --rest-s");
DEFINE_double(window_seconds, 1.0, "deprecated: use --window-s");
DEFINE_double(min_temp_span, 3.0, "deprecated: use --min-temp-span-c");
DEFINE_string(robust_loss, "none", "deprecated: use --loss");

namespace trimlab::tools {
namespace {

constexpr const char* kDefaultLoss = "none";

TRIMLAB_COMMAND_FLAG_HELP(imu_loss_help, "imu", "loss",
                          "none | huber | cauchy: robust loss on the whitened residuals of both "
                          "sensors", kDefaultLoss);
TRIMLAB_COMMAND_FLAG_HELP(imu_loss_scale_help, "imu", "loss_scale",
                          "where the robust loss starts, in standard deviations of each residual "
                          "(0: 3)", "");
TRIMLAB_COMMAND_FLAG_HELP(imu_force_help, "imu", "force",
                          "write the trim even when it fails the quality checks (exit code stays "
                          "1), and re-assign a trim file of another device to "
                          "--device-id/--serial", "");

Status ResolveOldNames() {
  const char* renamed[][2] = {{"rest_s", "rest_seconds"},
                              {"window_s", "window_seconds"},
                              {"min_temp_span_c", "min_temp_span"},
                              {"loss", "robust_loss"}};
  for (const auto& r : renamed) TRIMLAB_RETURN_IF_ERROR(ResolveRenamedFlag(r[0], r[1]));
  return Status::Ok();
}

bool Positive(double v) { return v > 0.0 && std::isfinite(v); }

// Numbers a capture can be calibrated with: refused (exit 2) before any work.
Status CheckNumbers() {
  if (!Positive(FLAGS_rest_s)) return Status::InvalidInput("--rest-s must be positive");
  if (!Positive(FLAGS_gravity) || FLAGS_gravity > 100.0) {
    return Status::InvalidInput("--gravity must be the local gravity in m/s^2 (e.g. 9.80665)");
  }
  if (!Positive(FLAGS_window_s)) return Status::InvalidInput("--window-s must be positive");
  if (!Positive(FLAGS_max_misalignment_deg) || !Positive(FLAGS_max_scale_error)) {
    return Status::InvalidInput("quality thresholds must be positive numbers");
  }
  // A sensitivity of 0 means "none"; otherwise it must be one a sensor can have.
  const double a = FLAGS_accel_lsb_per_g, g = FLAGS_gyro_lsb_per_dps;
  if (!(a == 0.0 || (a >= 1.0 && a <= 1e7))) {
    return Status::InvalidInput("--accel-lsb-per-g must be 0 (none) or a sensitivity from 1 to "
                                "1e7 counts per g (e.g. 16384)");
  }
  if (!(g == 0.0 || (g >= 1e-3 && g <= 1e7))) {
    return Status::InvalidInput("--gyro-lsb-per-dps must be 0 (none) or a sensitivity from 1e-3 "
                                "to 1e7 counts per deg/s (e.g. 131)");
  }
  if (!(FLAGS_min_temp_span_c >= 0.0) || !std::isfinite(FLAGS_min_temp_span_c)) {
    return Status::InvalidInput("--min-temp-span-c must be a non-negative number");
  }
  return Status::Ok();
}

// --fixture: 'six-position', or POSES.csv (the old form without start,end read with a note).
Status FixtureFromFlags(calib::ImuCalibrationOptions* o) {
  if (FLAGS_fixture.empty()) {
    o->fixture = calib::ImuFixture::kNone;
    return Status::Ok();
  }
  if (FLAGS_fixture == "six-position") {
    o->fixture = calib::ImuFixture::kSixPosition;
    return Status::Ok();
  }
  o->fixture = calib::ImuFixture::kPoseFile;
  datasets::PosesReadOptions read;
  read.allow_without_interval = true;
  std::vector<datasets::Pose> poses;
  std::vector<std::string> notes;
  TRIMLAB_RETURN_IF_ERROR(
      datasets::ReadPosesCsv(FLAGS_fixture, &poses, read, &notes).WithPrefix("--fixture"));
  for (const auto& n : notes) Info("note: " + n);
  if (poses.size() < 4) {
    return Status::InvalidInput("--fixture: " + FLAGS_fixture +
                                ": a pose file needs at least 4 poses");
  }
  o->fixture_name = FLAGS_fixture;
  for (const datasets::Pose& p : poses) {
    o->fixture_directions.push_back(p.up);
    o->fixture_lines.push_back(p.line);
    if (p.has_interval) o->fixture_intervals.emplace_back(p.start_s, p.end_s);
  }
  return Status::Ok();
}

Status Options(calib::ImuCalibrationOptions* o) {
  TRIMLAB_RETURN_IF_ERROR(ResolveOldNames());
  TRIMLAB_RETURN_IF_ERROR(CheckNumbers());
  TRIMLAB_RETURN_IF_ERROR(LossFromFlags(kDefaultLoss, &o->loss));
  o->rest_seconds = FLAGS_rest_s;
  o->gravity = FLAGS_gravity;
  o->window_seconds = FLAGS_window_s;
  o->fit_gyro = FLAGS_gyro;
  o->max_misalignment_deg = FLAGS_max_misalignment_deg;
  o->scale_tolerance = FLAGS_max_scale_error;
  o->temp_min_span_c = FLAGS_min_temp_span_c;
  if (FLAGS_accel_lsb_per_g > 0.0) o->accel_nominal_scale = FLAGS_gravity / FLAGS_accel_lsb_per_g;
  if (FLAGS_gyro_lsb_per_dps > 0.0) o->gyro_nominal_scale = trimlab::kRadPerDeg / FLAGS_gyro_lsb_per_dps;
  if (FLAGS_raw_units == "auto") {
    o->accel_units = o->gyro_units = calib::RawUnits::kAuto;
  } else if (FLAGS_raw_units == "si") {
    o->accel_units = o->gyro_units = calib::RawUnits::kSi;
  } else if (FLAGS_raw_units == "counts") {
    o->accel_units = o->gyro_units = calib::RawUnits::kCounts;
  } else {
    return Status::InvalidInput("--raw-units must be auto, si or counts (not '" + FLAGS_raw_units +
                                "')");
  }
  return FixtureFromFlags(o);
}

void PrintParams(const char* sensor, const std::vector<calib::ImuParameter>& params) {
  for (const auto& p : params) {
    std::printf("  %-13s %-18s %16.9g  +- %-10.3g %s\n", sensor, p.name.c_str(), p.value,
                p.sigma, p.unit.c_str());
  }
}

void PrintChecks(const calib::PipelineResult& r) {
  std::printf("quality           %s (%zu checks)\n", r.passed() ? "passed" : "FAILED",
              r.checks.items().size());
  for (const calib::Check& c : r.checks.items()) {
    if (c.passed && !FLAGS_verbose) continue;
    std::printf("  %-44s %-12s limit %-12s margin %-12s %s\n", c.name.c_str(),
                calib::FormatCheckValue(c.value, c.unit).c_str(),
                calib::FormatCheckValue(c.limit, c.unit).c_str(),
                calib::FormatCheckValue(c.margin(), c.unit).c_str(), c.passed ? "ok" : "FAILED");
  }
}

void PrintResult(const calib::ImuCalibrationResult& r) {
  if (FLAGS_quiet) return;
  PrintChecks(r);
  std::printf("static intervals  %zu at %.3g x the rest variance (%d distinct poses, spread %.2f)\n",
              r.intervals.size(), r.chosen_multiplier, r.distinct_poses, r.pose_spread);
  std::printf("accelerometer     |a| - g RMS %.4g -> %.4g m/s^2 (chi2/dof %.3g)\n",
              r.accel_rms_before, r.accel_rms_after, r.accel_cost_per_dof);
  if (r.gyro_fitted) {
    std::printf("gyroscope         direction RMS %.4g -> %.4g deg over %zu motions (chi2/dof %.3g)\n",
                r.gyro_rms_before_deg, r.gyro_rms_after_deg, r.segments.size(),
                r.gyro_cost_per_dof);
  }
  if (r.temperature_used) {
    std::printf("temperature       span %.3g degC: offset polynomials of order %d (accel), %d (gyro)\n",
                r.temp_span_c, r.accel_temp_order, r.gyro_temp_order);
  }
  std::printf("parameters (1 sigma):\n");
  PrintParams("accelerometer", r.accel_params);
  PrintParams("gyroscope", r.gyro_params);
  PrintParams("fixture", r.fixture_params);
  for (const auto& n : r.notes) Info("note: " + n);
  for (const auto& w : r.warnings) Info("warning: " + w);
}

nlohmann::json ProvenanceOptions() {
  return {{"rest_s", FLAGS_rest_s},
          {"gravity", FLAGS_gravity},
          {"fixture", FLAGS_fixture},
          {"gyro", FLAGS_gyro},
          {"raw_units", FLAGS_raw_units},
          {"accel_lsb_per_g", FLAGS_accel_lsb_per_g},
          {"gyro_lsb_per_dps", FLAGS_gyro_lsb_per_dps},
          {"max_misalignment_deg", FLAGS_max_misalignment_deg},
          {"max_scale_error", FLAGS_max_scale_error},
          {"loss", LossNameFromFlags(kDefaultLoss)},
          {"loss_scale", FLAGS_loss_scale},
          {"window_s", FLAGS_window_s},
          {"min_temp_span_c", FLAGS_min_temp_span_c}};
}

// The report alone when the gate failed (unless --force), else the trim sections and the
// report in one all-or-nothing write.
int WriteImuOutputs(const std::string& input, const Capture& capture,
                    const calib::ImuCalibrationOptions& options,
                    const calib::ImuCalibrationResult& result, calib::TrimSectionInfo info) {
  const Status quality = calib::GateStatus(result, capture.source);
  std::string html;
  if (!FLAGS_report.empty()) html = calib::BuildImuReport(capture, result, options).ToHtml();
  if (!quality.ok() && !FLAGS_force) {
    if (!FLAGS_report.empty()) {
      const Status w = WriteFileAtomically(FLAGS_report, html);
      if (!w.ok()) return Report("imu", w);
      Info("wrote " + FLAGS_report + "; no trim written (use --force to write it anyway)");
    } else {
      Info("nothing written (use --force to write the trim anyway)");
    }
    Report("imu", quality);
    return calib::GateExitCode(result);
  }
  info.provenance.capture = input;
  info.provenance.options = ProvenanceOptions();
  if (info.provenance.pipeline.empty()) info.provenance.pipeline = "imu";
  if (info.provenance.model.empty()) info.provenance.model = calib::ImuMethodName(result.fixture);
  if (!FLAGS_report.empty()) info.companions.push_back({FLAGS_report, html});
  std::vector<std::string> notes;
  const Status s = calib::WriteTrimSections(FLAGS_output, calib::ImuTrimSections(result, options),
                                            info, &notes);
  if (!s.ok()) return Report("imu", s);
  for (const auto& n : notes) Info("note: " + n);
  Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
  if (!quality.ok()) {
    Info("written despite the failed quality checks (--force)");
    Report("imu", quality);
  }
  return calib::GateExitCode(result);
}

int RunImu(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("imu", a);
  }
  calib::ImuCalibrationOptions options;
  calib::TrimSectionInfo info;
  Status s = Options(&options);
  if (s.ok()) s = TrimOutputFromFlags(&info);
  if (!s.ok()) return Report("imu", s);
  Capture capture;
  std::vector<std::string> columns = {"t", "ax", "ay", "az"};
  if (options.fit_gyro) columns.insert(columns.end(), {"gx", "gy", "gz"});
  s = LoadCapture(input, columns, "trimlab imu", &capture);
  // Refuse another device's trim file (or one that is no trim) before the fit, not after it.
  if (s.ok()) {
    s = calib::CheckTrimWriteIdentity(FLAGS_output, "the accelerometer and gyroscope sections",
                                      info, nullptr);
  }
  calib::ImuCalibrationResult result;
  if (s.ok()) s = calib::CalibrateImu(capture, options, &result);
  if (!s.ok()) return Report("imu", s);
  PrintResult(result);
  return WriteImuOutputs(input, capture, options, result, info);
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    imu, "imu", "accelerometer and gyroscope calibration from static poses (no rig, or a fixture)",
    "Usage: trimlab imu --input CAP.csv --output TRIM.json [--device-id ID [--serial S]]\n"
    "                   [--rest-s 30] [--gravity 9.80665] [--fixture six-position|POSES.csv]\n"
    "                   [--loss none|huber|cauchy] [--report REPORT.html] [--force]\n"
    "The capture (t, ax ay az, gx gy gz; SI units or raw counts; optional temp) starts with a\n"
    "rest, then holds the sensor still in many orientations joined by rotations (Tedaldi et al.,\n"
    "ICRA 2014). Static intervals are found by a sweep over multiples of the rest variance; the\n"
    "accelerometer is fitted to |a| = g per interval (a = Ta*Ka*(raw - offset), Ta upper\n"
    "unit-triangular), the gyroscope (w = Tg*Kg*(raw - offset)) by integrating each rotation and\n"
    "matching the next gravity direction; both with 1-sigma values. With --fixture the expected\n"
    "gravity direction of every pose is known and the fixture rotation is estimated as well.\n"
    "Too few poses, no rest, no rotation about an axis, clipped samples and bad options exit 2\n"
    "saying what to record or give; a fit failing its quality checks (plausible ranges) exits 1\n"
    "and writes only the report (which shows why) unless --force writes the trim too.\n"
    "The accelerometer and gyroscope sections are merged into TRIM.json (other sections kept).\n"
    "Device identity as for 'trimlab mag': another device's TRIM.json is refused (exit 2, the\n"
    "file untouched) unless --force re-assigns it; without --device-id the file keeps its device,\n"
    "or is \"unidentified\" (a note says so). Old flag names (--rest-seconds, --window-seconds,\n"
    "--min-temp-span, --robust-loss) are read for one more release with a deprecation note.",
    "cmd_imu.cc",
    {"input", "output", "report", "force", "device_id", "serial", "loss", "loss_scale"}, &RunImu);

}  // namespace trimlab::tools
