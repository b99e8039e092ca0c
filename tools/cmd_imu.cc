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

DEFINE_double(rest_seconds, 30.0, "length of the rest period the capture starts with (s)");
DEFINE_double(gravity, 9.80665, "local gravity in m/s^2 (the calibrated accelerometer norm at rest)");
DEFINE_string(fixture, "",
              "fixture mode: 'six-position', or a pose file (CSV with ux,uy,uz: the direction "
              "the accelerometer reads at rest, fixture frame, one row per static interval in "
              "time order, the initial rest first); empty: multi-position without a rig");
DEFINE_bool(gyro, true, "also calibrate the gyroscope (--nogyro: the accelerometer alone)");
DEFINE_string(raw_units, "auto", "auto | si | counts: units of the raw accelerometer and gyroscope");
DEFINE_double(accel_lsb_per_g, 0.0,
              "nominal accelerometer sensitivity in counts per g (count data: checks the scale)");
DEFINE_double(gyro_lsb_per_dps, 0.0,
              "nominal gyroscope sensitivity in counts per deg/s (count data: checks the scale)");
DEFINE_double(max_misalignment_deg, 3.0, "quality gate: largest misalignment term (deg)");
DEFINE_double(max_scale_error, 0.10,
              "quality gate: largest |scale / nominal - 1| (SI data, or with a nominal sensitivity)");
DEFINE_string(robust_loss, "none", "none | huber | cauchy: robust loss on the residuals");
DEFINE_double(window_seconds, 1.0, "moving-variance window of the static detection (s)");
DEFINE_double(min_temp_span, 3.0,
              "fit temperature-dependent offsets when the capture's temp spans more (degC)");

namespace trimlab::tools {
namespace {

Status Options(calib::ImuCalibrationOptions* o) {
  auto positive = [](double v) { return v > 0.0 && std::isfinite(v); };
  if (!positive(FLAGS_rest_seconds)) return Status::InvalidInput("--rest-seconds must be positive");
  if (!positive(FLAGS_gravity) || FLAGS_gravity > 100.0) {
    return Status::InvalidInput("--gravity must be the local gravity in m/s^2 (e.g. 9.80665)");
  }
  if (!positive(FLAGS_window_seconds)) {
    return Status::InvalidInput("--window-seconds must be positive");
  }
  if (!positive(FLAGS_max_misalignment_deg) || !positive(FLAGS_max_scale_error)) {
    return Status::InvalidInput("quality thresholds must be positive numbers");
  }
  if (!(FLAGS_accel_lsb_per_g >= 0.0) || !(FLAGS_gyro_lsb_per_dps >= 0.0) ||
      !std::isfinite(FLAGS_accel_lsb_per_g) || !std::isfinite(FLAGS_gyro_lsb_per_dps)) {
    return Status::InvalidInput("nominal sensitivities must be non-negative numbers");
  }
  if (!(FLAGS_min_temp_span >= 0.0)) {
    return Status::InvalidInput("--min-temp-span must not be negative");
  }
  o->rest_seconds = FLAGS_rest_seconds;
  o->gravity = FLAGS_gravity;
  o->window_seconds = FLAGS_window_seconds;
  o->fit_gyro = FLAGS_gyro;
  o->max_misalignment_deg = FLAGS_max_misalignment_deg;
  o->scale_tolerance = FLAGS_max_scale_error;
  o->temp_min_span_c = FLAGS_min_temp_span;
  if (FLAGS_accel_lsb_per_g > 0.0) o->accel_nominal_scale = FLAGS_gravity / FLAGS_accel_lsb_per_g;
  if (FLAGS_gyro_lsb_per_dps > 0.0) o->gyro_nominal_scale = (M_PI / 180.0) / FLAGS_gyro_lsb_per_dps;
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
  if (FLAGS_robust_loss == "none") {
    o->loss = calib::ImuRobustLoss::kNone;
  } else if (FLAGS_robust_loss == "huber") {
    o->loss = calib::ImuRobustLoss::kHuber;
  } else if (FLAGS_robust_loss == "cauchy") {
    o->loss = calib::ImuRobustLoss::kCauchy;
  } else {
    return Status::InvalidInput("--robust-loss must be none, huber or cauchy (not '" +
                                FLAGS_robust_loss + "')");
  }
  if (FLAGS_fixture.empty()) {
    o->fixture = calib::ImuFixture::kNone;
  } else if (FLAGS_fixture == "six-position") {
    o->fixture = calib::ImuFixture::kSixPosition;
  } else {
    o->fixture = calib::ImuFixture::kPoseFile;
    TRIMLAB_RETURN_IF_ERROR(calib::ReadPoseFile(FLAGS_fixture, &o->fixture_directions)
                                .WithPrefix("--fixture"));
  }
  return Status::Ok();
}

void PrintParams(const char* sensor, const std::vector<calib::ImuParameter>& params) {
  for (const auto& p : params) {
    std::printf("  %-13s %-18s %16.9g  +- %-10.3g %s\n", sensor, p.name.c_str(), p.value,
                p.sigma, p.unit.c_str());
  }
}

void PrintResult(const calib::ImuCalibrationResult& r) {
  if (FLAGS_quiet) return;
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
  if (!s.ok()) return Report("imu", s);
  calib::ImuCalibrationResult result;
  const Status quality = calib::CalibrateImu(capture, options, &result);
  if (quality.code() == StatusCode::kInvalidInput) return Report("imu", quality);
  PrintResult(result);
  // Render the report before writing anything, so a failure cannot leave half the outputs.
  std::string html;
  if (!FLAGS_report.empty()) html = calib::BuildImuReport(capture, result, options).ToHtml();
  if (!quality.ok() && !FLAGS_force) {
    // The report shows why the checks failed; the trim is written only with --force.
    if (!FLAGS_report.empty()) {
      const Status w = WriteFileAtomically(FLAGS_report, html);
      if (!w.ok()) return Report("imu", w);
      Info("wrote " + FLAGS_report + "; no trim written (use --force to write it anyway)");
    } else {
      Info("nothing written (use --force to write the trim anyway)");
    }
    return Report("imu", quality);
  }
  info.provenance.capture = input;
  info.provenance.options = {
      {"rest_seconds", FLAGS_rest_seconds},   {"gravity", FLAGS_gravity},
      {"fixture", FLAGS_fixture},             {"gyro", FLAGS_gyro},
      {"raw_units", FLAGS_raw_units},         {"accel_lsb_per_g", FLAGS_accel_lsb_per_g},
      {"gyro_lsb_per_dps", FLAGS_gyro_lsb_per_dps},
      {"max_misalignment_deg", FLAGS_max_misalignment_deg},
      {"max_scale_error", FLAGS_max_scale_error},
      {"robust_loss", FLAGS_robust_loss},     {"window_seconds", FLAGS_window_seconds},
      {"min_temp_span", FLAGS_min_temp_span}};
  // The trim and the report in one all-or-nothing write.
  if (!FLAGS_report.empty()) info.companions.push_back({FLAGS_report, html});
  std::vector<std::string> notes;
  if (s.ok()) s = calib::WriteImuTrim(FLAGS_output, result, options, info, &notes);
  if (!s.ok()) return Report("imu", s);
  for (const auto& n : notes) Info("note: " + n);
  Info("wrote " + FLAGS_output + (FLAGS_report.empty() ? "" : " and " + FLAGS_report));
  if (!quality.ok()) {
    Info("written despite the failed quality checks (--force)");
    return Report("imu", quality);
  }
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    imu, "imu", "accelerometer and gyroscope calibration from static poses (no rig, or a fixture)",
    "Usage: trimlab imu --input CAP.csv --output TRIM.json [--device-id ID [--serial S]]\n"
    "                   [--rest-seconds 30] [--gravity 9.80665] [--fixture six-position|POSES.csv]\n"
    "                   [--report REPORT.html] [--force]\n"
    "The capture (t, ax ay az, gx gy gz; SI units or raw counts; optional temp) starts with a\n"
    "rest, then holds the sensor still in many orientations joined by rotations (Tedaldi et al.,\n"
    "ICRA 2014). Static intervals are found by a sweep over multiples of the rest variance; the\n"
    "accelerometer is fitted to |a| = g per interval (a = Ta*Ka*(raw - offset), Ta upper\n"
    "unit-triangular), the gyroscope (w = Tg*Kg*(raw - offset)) by integrating each rotation and\n"
    "matching the next gravity direction; both with 1-sigma values. With --fixture the expected\n"
    "gravity direction of every pose is known and the fixture rotation is estimated as well.\n"
    "Too few poses, no rest, no rotation about an axis or clipped samples exit 2 saying what to\n"
    "record; a fit failing the plausible ranges exits 1 and writes only the report (which shows\n"
    "why) unless --force writes the trim too.\n"
    "The accelerometer and gyroscope sections are merged into TRIM.json (other sections kept).\n"
    "Device identity as for 'trimlab mag': another device's TRIM.json is refused (exit 2, the\n"
    "file untouched) unless --force re-assigns it; without --device-id the file keeps its device,\n"
    "or is \"unidentified\" (a note says so).",
    "cmd_imu.cc", {"input", "output", "report", "force", "device_id", "serial"}, &RunImu);

}  // namespace trimlab::tools
