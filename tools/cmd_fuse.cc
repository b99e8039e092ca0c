// trimlab fuse: orientation per sample from gyroscope + accelerometer (+ magnetometer), the
// runtime filter of estimators/orientation_filter.h run over a capture (docs/filters.md); with
// --offline the forward-backward smoother of calib/orientation_smoother.h over the whole log.
#include <cmath>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/calib/capture_trim.h"
#include "trimlab/calib/filter_params.h"
#include "trimlab/calib/orientation_smoother.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/altimeter.h"
#include "trimlab/estimators/euler.h"
#include "trimlab/estimators/orientation_filter.h"

DEFINE_string(filter, "marg", "imu (gyroscope + accelerometer) or marg (+ magnetometer)");
DEFINE_string(euler, "ZYX", "Euler order of the angle columns (any of the 12, e.g. ZYX, ZXY, XYZ), or 'none'");
DEFINE_bool(offline, false,
            "forward-backward smoothing over the whole log (post-processing, tuning reference)");

namespace trimlab::tools {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

int RunFuse(const std::vector<std::string>& positional) {
  std::string input;
  if (const Status a = InputFromArgs(FLAGS_input, positional, &input); !a.ok()) {
    return Report("fuse", a);
  }
  if (FLAGS_filter != "imu" && FLAGS_filter != "marg") {
    return Report("fuse", Status::InvalidInput("--filter must be imu or marg, not '" + FLAGS_filter + "'"));
  }
  const bool marg = FLAGS_filter == "marg";
  const bool with_euler = FLAGS_euler != "none";
  EulerOrder order = EulerOrder::kZYX;
  if (with_euler && !ParseEulerOrder(FLAGS_euler.c_str(), &order)) {
    return Report("fuse", Status::InvalidInput("--euler: '" + FLAGS_euler +
                                               "' is not an Euler order (e.g. ZYX, ZXY, XYX) or 'none'"));
  }
  Status s = RequireFlag(FLAGS_output, "output");
  if (s.ok()) s = CheckWritable(FLAGS_output);
  OrientationFilterParams<double> params;
  if (s.ok() && !FLAGS_filter_params.empty()) s = calib::LoadFilterParams(FLAGS_filter_params, &params);
  if (!s.ok()) return Report("fuse", s);

  std::vector<std::string> required = {"t", "ax", "ay", "az", "gx", "gy", "gz"};
  if (marg) required.insert(required.end(), {"mx", "my", "mz"});
  Capture capture;
  s = LoadCapture(input, required, "trimlab fuse --filter " + FLAGS_filter, &capture);
  if (s.ok() && !FLAGS_trim.empty()) {
    TrimBundle<double> bundle;
    s = calib::LoadTrimBundle(FLAGS_trim, &bundle);
    std::vector<std::string> notes;
    if (s.ok()) s = calib::ApplyTrimToCapture(bundle, FLAGS_trim, &capture, &notes);
    for (const auto& n : notes) Info(n);
    // The device's filter parameters travel in the trim's orientation_filter section; an explicit
    // --filter-params overrides them.
    nlohmann::json trim;
    bool present = false;
    OrientationFilterParams<double> from_trim;
    if (s.ok()) s = calib::LoadTrimFile(FLAGS_trim, &trim);
    if (s.ok()) s = calib::FilterParamsFromTrim(trim, FLAGS_trim, &present, &from_trim);
    if (s.ok() && present && FLAGS_filter_params.empty()) {
      params = from_trim;
      Info("note: filter parameters from the orientation_filter section of " + FLAGS_trim);
    } else if (s.ok() && present) {
      Info("note: --filter-params " + FLAGS_filter_params + " overrides the orientation_filter section of " +
           FLAGS_trim);
    }
  }
  if (!s.ok()) return Report("fuse", s);
  if (FLAGS_trim.empty()) Info("note: no --trim given: sensors used as recorded");
  const size_t n = capture.num_samples();
  if (n < 2) return Report("fuse", Status::InvalidInput(input + ": needs at least 2 samples"));

  const std::vector<double>& t = capture.Column("t");
  const Triad acc = capture.GetTriad('a'), gyr = capture.GetTriad('g');
  const Triad mag = marg ? capture.GetTriad('m') : Triad();
  const bool with_pressure = capture.Has("p");
  const std::vector<double>* pressure = with_pressure ? &capture.Column("p") : nullptr;

  const double dt0 = t[1] - t[0];
  std::vector<double> qw(n), qx(n), qy(n), qz(n), bx(n), by(n), bz(n), flags(n);
  std::vector<double> e1, e2, e3;
  if (with_euler) e1.resize(n), e2.resize(n), e3.resize(n);
  size_t invalid = 0, rejected = 0;
  auto emit = [&](size_t i, const Eigen::Vector4d& q, const Eigen::Vector3d& b, uint32_t f) {
    qw[i] = q[0], qx[i] = q[1], qy[i] = q[2], qz[i] = q[3];
    bx[i] = b.x(), by[i] = b.y(), bz[i] = b.z();
    flags[i] = static_cast<double>(f);
    invalid += (f & kOrientationInvalidInput) ? 1 : 0;
    rejected += (f & kOrientationMagRejected) ? 1 : 0;
    if (with_euler) {
      const Eigen::Vector3d e = QuatToEuler<double>(q, order);
      e1[i] = e[0] * kDeg, e2[i] = e[1] * kDeg, e3[i] = e[2] * kDeg;
    }
  };
  if (FLAGS_offline) {
    calib::SmootherInput in;
    in.t = &t;
    in.gyro = gyr;
    in.accel = acc;
    in.mag = mag;
    calib::SmootherOptions options;
    options.marg = marg;
    s = calib::SmoothOrientation<double>(in, params, options,
                                         [&](const calib::SmoothedSample<double>& x) {
                                           emit(x.index, x.smoothed.q_earth_sensor,
                                                x.smoothed.gyro_bias, x.smoothed.flags);
                                         });
    if (!s.ok()) return Report("fuse", s.WithPrefix(input));
  } else {
    OrientationFilter<double> filter(params, dt0);
    for (size_t i = 0; i < n; ++i) {
      const double dt = i == 0 ? dt0 : t[i] - t[i - 1];
      if (marg) {
        filter.UpdateMarg(gyr[i], acc[i], mag[i], dt);
      } else {
        filter.UpdateImu(gyr[i], acc[i], dt);
      }
      emit(i, filter.quaternion(), filter.gyro_bias(), filter.flags());
    }
  }
  // Altitude from the attitude just written: the altimeter forward, or with --offline forward
  // and over the mirrored log, fused.
  std::vector<double> alt;
  if (with_pressure) {
    std::vector<double> accel_up(n);
    for (size_t i = 0; i < n; ++i) {
      accel_up[i] = VerticalAcceleration<double>(Eigen::Vector4d(qw[i], qx[i], qy[i], qz[i]),
                                                 acc[i], params.gravity);
    }
    if (FLAGS_offline) {
      alt = calib::SmoothAltitude(accel_up, *pressure, dt0);
    } else {
      VerticalKalmanFilter<double> altimeter(VerticalKfParams<double>(), dt0);
      alt.resize(n);
      for (size_t i = 0; i < n; ++i) {
        if (i > 0) altimeter.Predict(accel_up[i]);
        (void)altimeter.UpdatePressure((*pressure)[i]);
        alt[i] = altimeter.altitude();
      }
    }
  }
  Capture out;
  out.SetColumn("t", t);
  out.SetColumn("qw", std::move(qw));
  out.SetColumn("qx", std::move(qx));
  out.SetColumn("qy", std::move(qy));
  out.SetColumn("qz", std::move(qz));
  out.SetColumn("gyro_bias_x", std::move(bx), "rad/s");
  out.SetColumn("gyro_bias_y", std::move(by), "rad/s");
  out.SetColumn("gyro_bias_z", std::move(bz), "rad/s");
  out.SetColumn("flags", std::move(flags));
  std::string tag;
  if (with_euler) {
    tag = EulerOrderName(order);
    for (char& c : tag) c = static_cast<char>(c - 'A' + 'a');
    out.SetColumn("euler1_" + tag + "_deg", std::move(e1));
    out.SetColumn("euler2_" + tag + "_deg", std::move(e2));
    out.SetColumn("euler3_" + tag + "_deg", std::move(e3));
  }
  if (with_pressure) out.SetColumn("altitude_m", std::move(alt), "m");
  std::string text = "# trimlab fuse --filter " + FLAGS_filter + (FLAGS_offline ? " --offline" : "") +
                     " of " + input + "\n" +
                     (FLAGS_offline ? "# offline: forward filter and filter over the mirrored log, "
                                      "fused by covariance at each sample (docs/filters.md)\n"
                                    : "") +
                     "# q = [qw, qx, qy, qz] rotates sensor-frame vectors into the ENU earth frame "
                     "(Hamilton); " +
                     (marg ? "heading from magnetic north" : "heading arbitrary (6-axis)") + "\n" +
                     "# flags: bit 0 initialised, 1 rest, 2 accel gated, 3 mag used, 4 mag disturbed, "
                     "5 mag rejected, 6 field reference learned, 7 invalid input" +
                     (FLAGS_offline ? " (offline: 0, 1, 3, 6 from either direction; 2, 4, 5 when "
                                      "both agree; 7 of the sample)"
                                    : "") +
                     "\n";
  if (with_euler) {
    text += std::string("# Euler order ") + EulerOrderName(order) +
            ": R_earth_sensor = R1(euler1) R2(euler2) R3(euler3), intrinsic, degrees\n";
  }
  if (with_pressure) {
    text += std::string("# altitude_m: U.S. Standard Atmosphere 1976 altitude fused with earth-frame "
                        "vertical acceleration (estimators/altimeter.h)") +
            (FLAGS_offline ? ", forward and backward, fused" : "") + "\n";
  }
  s = WriteFileAtomically(FLAGS_output, text + FormatCaptureCsv(out));
  if (!s.ok()) return Report("fuse", s);
  Info("wrote " + FLAGS_output + " (" + std::to_string(n) + " samples" +
       (FLAGS_offline ? ", smoothed" : "") +
       (invalid > 0 ? ", " + std::to_string(invalid) + " with invalid input" : "") +
       (rejected > 0 ? ", magnetometer rejected in " + std::to_string(rejected) : "") + ")");
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    fuse, "fuse", "orientation per sample from gyroscope, accelerometer and magnetometer",
    "Usage: trimlab fuse --input CAP.csv|CAP.hdf5 --filter imu|marg [--trim TRIM.json]\n"
    "                    [--filter-params FILTER.json] [--euler ZYX|none] [--offline]\n"
    "                    --output ORIENT.csv\n"
    "Runs the device's orientation filter (estimators/orientation_filter.h, docs/filters.md) over\n"
    "the capture, one update per sample with dt from the t column, with the parameters of\n"
    "--filter-params, else of the trim's orientation_filter section, else the defaults. Writes\n"
    "t, qw, qx, qy, qz (sensor\n"
    "to ENU earth), the gyroscope bias estimate (rad/s), the filter flags, the Euler angles in the\n"
    "named order (degrees) and, when the capture has p, the barometric altitude (m).\n"
    "--offline smooths over the whole log instead (post-processing, a reference for tuning): the\n"
    "same filter runs forward and over the time-reversed log, and the two estimates are fused at\n"
    "each sample by their covariances, so every sample uses the data before and after it (no\n"
    "start-up transient; a magnetic disturbance is bridged from both sides). Same columns, one\n"
    "row per sample; flags 0, 1, 3, 6 when either direction has them, 2, 4, 5 when both agree.\n"
    "6-axis: the heading frame is the forward filter's.",
    "cmd_fuse.cc", {"input", "output", "trim", "filter_params"}, &RunFuse);

}  // namespace trimlab::tools
