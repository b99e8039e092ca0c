#include "trimlab/calib/fuse.h"

#include <cstdint>
#include <vector>

#include "trimlab/calib/orientation_smoother.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/altimeter.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

constexpr double kDeg = trimlab::kDegPerRad;

// The per-sample estimates, column by column.
class Columns {
 public:
  Columns(size_t n, const FuseOptions& options)
      : options_(options), qw_(n), qx_(n), qy_(n), qz_(n), bx_(n), by_(n), bz_(n), flags_(n) {
    if (options.euler) e1_.resize(n), e2_.resize(n), e3_.resize(n);
  }

  void Emit(size_t i, const Eigen::Vector4d& q, const Eigen::Vector3d& b, uint32_t f) {
    qw_[i] = q[0], qx_[i] = q[1], qy_[i] = q[2], qz_[i] = q[3];
    bx_[i] = b.x(), by_[i] = b.y(), bz_[i] = b.z();
    flags_[i] = static_cast<double>(f);
    invalid += (f & kOrientationInvalidInput) ? 1 : 0;
    rejected += (f & kOrientationMagRejected) ? 1 : 0;
    if (options_.euler) {
      const Eigen::Vector3d e = QuatToEuler<double>(q, options_.euler_order);
      e1_[i] = e[0] * kDeg, e2_[i] = e[1] * kDeg, e3_[i] = e[2] * kDeg;
    }
  }

  Eigen::Vector4d Quaternion(size_t i) const {
    return Eigen::Vector4d(qw_[i], qx_[i], qy_[i], qz_[i]);
  }

  // Moves the columns into `out` (after t).
  void MoveInto(Capture* out) {
    out->SetColumn("qw", std::move(qw_));
    out->SetColumn("qx", std::move(qx_));
    out->SetColumn("qy", std::move(qy_));
    out->SetColumn("qz", std::move(qz_));
    out->SetColumn("gyro_bias_x", std::move(bx_), "rad/s");
    out->SetColumn("gyro_bias_y", std::move(by_), "rad/s");
    out->SetColumn("gyro_bias_z", std::move(bz_), "rad/s");
    out->SetColumn("flags", std::move(flags_));
    if (!options_.euler) return;
    std::string tag = EulerOrderName(options_.euler_order);
    for (char& c : tag) c = static_cast<char>(c - 'A' + 'a');
    out->SetColumn("euler1_" + tag + "_deg", std::move(e1_));
    out->SetColumn("euler2_" + tag + "_deg", std::move(e2_));
    out->SetColumn("euler3_" + tag + "_deg", std::move(e3_));
  }

  size_t invalid = 0, rejected = 0;

 private:
  const FuseOptions& options_;
  std::vector<double> qw_, qx_, qy_, qz_, bx_, by_, bz_, flags_, e1_, e2_, e3_;
};

void RunForward(const Capture& capture, const FuseOptions& options, Columns* out) {
  const std::vector<double>& t = capture.Column("t");
  const Triad acc = capture.GetTriad('a'), gyr = capture.GetTriad('g');
  const Triad mag = options.marg ? capture.GetTriad('m') : Triad();
  const double dt0 = t[1] - t[0];
  OrientationFilter<double> filter(options.params, dt0);
  for (size_t i = 0; i < t.size(); ++i) {
    const double dt = i == 0 ? dt0 : t[i] - t[i - 1];
    if (options.marg) {
      filter.UpdateMarg(gyr[i], acc[i], mag[i], dt);
    } else {
      filter.UpdateImu(gyr[i], acc[i], dt);
    }
    out->Emit(i, filter.quaternion(), filter.gyro_bias(), filter.flags());
  }
}

Status RunSmoother(const Capture& capture, const FuseOptions& options, Columns* out) {
  SmootherInput in;
  in.t = &capture.Column("t");
  in.gyro = capture.GetTriad('g');
  in.accel = capture.GetTriad('a');
  if (options.marg) in.mag = capture.GetTriad('m');
  SmootherOptions smoother;
  smoother.marg = options.marg;
  return SmoothOrientation<double>(in, options.params, smoother,
                                   [&](const SmoothedSample<double>& x) {
                                     out->Emit(x.index, x.smoothed.q_earth_sensor,
                                               x.smoothed.gyro_bias, x.smoothed.flags);
                                   });
}

// Altitude from the attitude just estimated: the altimeter forward, or offline forward and over
// the mirrored log, fused.
std::vector<double> Altitude(const Capture& capture, const FuseOptions& options,
                             const Columns& columns) {
  const std::vector<double>& t = capture.Column("t");
  const std::vector<double>& pressure = capture.Column("p");
  const Triad acc = capture.GetTriad('a');
  const size_t n = t.size();
  const double dt0 = t[1] - t[0];
  std::vector<double> accel_up(n);
  for (size_t i = 0; i < n; ++i) {
    accel_up[i] = VerticalAcceleration<double>(columns.Quaternion(i), acc[i], options.params.gravity);
  }
  if (options.offline) return SmoothAltitude(accel_up, pressure, dt0);
  VerticalKalmanFilter<double> altimeter(VerticalKfParams<double>(), dt0);
  std::vector<double> alt(n);
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) altimeter.Predict(accel_up[i]);
    (void)altimeter.UpdatePressure(pressure[i]);
    alt[i] = altimeter.altitude();
  }
  return alt;
}

}  // namespace

Status RunFuse(const Capture& capture, const FuseOptions& options, FuseResult* result) {
  std::vector<std::string> required = {"t", "ax", "ay", "az", "gx", "gy", "gz"};
  if (options.marg) required.insert(required.end(), {"mx", "my", "mz"});
  TRIMLAB_RETURN_IF_ERROR(capture.Require(required, options.marg ? "trimlab fuse --filter marg"
                                                                 : "trimlab fuse --filter imu"));
  const size_t n = capture.num_samples();
  if (n < 2) return Status::InvalidInput(capture.source + ": needs at least 2 samples");
  Columns columns(n, options);
  if (options.offline) {
    TRIMLAB_RETURN_IF_ERROR(RunSmoother(capture, options, &columns).WithPrefix(capture.source));
  } else {
    RunForward(capture, options, &columns);
  }
  // The altitude needs the attitude columns, so it comes before they move into the result.
  std::vector<double> alt;
  if (capture.Has("p")) alt = Altitude(capture, options, columns);
  FuseResult r;
  r.orientation.source = capture.source;
  r.orientation.SetColumn("t", capture.Column("t"));
  columns.MoveInto(&r.orientation);
  if (capture.Has("p")) r.orientation.SetColumn("altitude_m", std::move(alt), "m");
  r.invalid_samples = columns.invalid;
  r.mag_rejected_samples = columns.rejected;
  *result = std::move(r);
  return Status::Ok();
}

std::string FuseCsvText(const FuseResult& result, const FuseOptions& options,
                        const std::string& source) {
  const bool off = options.offline;
  std::string text = std::string("# trimlab fuse --filter ") + (options.marg ? "marg" : "imu") +
                     (off ? " --offline" : "") + " of " + source + "\n" +
                     (off ? "# offline: forward filter and filter over the mirrored log, "
                            "fused by covariance at each sample (docs/filters.md)\n"
                          : "") +
                     "# q = [qw, qx, qy, qz] rotates sensor-frame vectors into the ENU earth frame "
                     "(Hamilton); " +
                     (options.marg ? "heading from magnetic north" : "heading arbitrary (6-axis)") +
                     "\n" +
                     "# flags: bit 0 initialised, 1 rest, 2 accel gated, 3 mag used, 4 mag disturbed, "
                     "5 mag rejected, 6 field reference learned, 7 invalid input" +
                     (off ? " (offline: 0, 1, 3, 6 from either direction; 2, 4, 5 when "
                            "both agree; 7 of the sample)"
                          : "") +
                     "\n";
  if (options.euler) {
    text += std::string("# Euler order ") + EulerOrderName(options.euler_order) +
            ": R_earth_sensor = R1(euler1) R2(euler2) R3(euler3), intrinsic, degrees\n";
  }
  if (result.orientation.Has("altitude_m")) {
    text += std::string("# altitude_m: U.S. Standard Atmosphere 1976 altitude fused with earth-frame "
                        "vertical acceleration (estimators/altimeter.h)") +
            (off ? ", forward and backward, fused" : "") + "\n";
  }
  return text + FormatCaptureCsv(result.orientation);
}

}  // namespace trimlab::calib
