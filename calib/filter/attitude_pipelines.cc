#include "trimlab/calib/attitude_pipelines.h"

#include <cmath>
#include <cstdio>
#include <vector>

#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/ecompass.h"
#include "trimlab/estimators/virtual_gyro.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

constexpr double kDeg = trimlab::kDegPerRad;

// The Euler order of the eCompass angles, from the runtime header: "zxy".
std::string OrderTag() {
  std::string s = EulerOrderName(kEcompassEulerOrder);
  for (char& c : s) c = static_cast<char>(c - 'A' + 'a');
  return s;
}

}  // namespace

Status RunEcompass(const Capture& capture, EcompassResult* result) {
  TRIMLAB_RETURN_IF_ERROR(
      capture.Require({"ax", "ay", "az", "mx", "my", "mz"}, "trimlab ecompass"));
  const size_t n = capture.num_samples();
  const Triad acc = capture.GetTriad('a');
  const Triad mag = capture.GetTriad('m');
  std::vector<double> heading(n), pitch(n), roll(n), dip(n), valid(n);
  EcompassResult r;
  for (size_t i = 0; i < n; ++i) {
    const EcompassAngles<double> e = Ecompass<double>(acc[i], mag[i]);
    heading[i] = e.heading * kDeg;
    pitch[i] = e.pitch * kDeg;
    roll[i] = e.roll * kDeg;
    dip[i] = e.dip * kDeg;
    valid[i] = e.valid ? 1.0 : 0.0;
    r.invalid_samples += e.valid ? 0 : 1;
  }
  const std::string tag = OrderTag();
  r.angles.source = capture.source;
  if (capture.Has("t")) r.angles.SetColumn("t", capture.Column("t"));
  r.angles.SetColumn("heading_" + tag + "_deg", std::move(heading));
  r.angles.SetColumn("pitch_" + tag + "_deg", std::move(pitch));
  r.angles.SetColumn("roll_" + tag + "_deg", std::move(roll));
  r.angles.SetColumn("dip_deg", std::move(dip));
  r.angles.SetColumn("valid", std::move(valid));
  *result = std::move(r);
  return Status::Ok();
}

std::string EcompassCsvText(const EcompassResult& result, const std::string& source) {
  return "# trimlab ecompass of " + source + "\n"
         "# R_earth_sensor = Rz(-heading) * Rx(pitch) * Ry(roll): intrinsic Euler order " +
         EulerOrderName(kEcompassEulerOrder) +
         " with angles (-heading, pitch, roll); earth ENU, sensor x right, y forward, z up\n"
         "# heading: clockwise from magnetic north [0, 360); pitch: nose up > 0; roll: right side "
         "down > 0; dip: field below the horizontal > 0 (degrees)\n"
         "# valid = 0: accelerometer and magnetometer (nearly) parallel or zero, heading undefined "
         "(0)\n" +
         FormatCaptureCsv(result.angles);
}

Status CheckVirtualGyroOptions(const VirtualGyroOptions& options) {
  if (!(options.rate_cutoff_hz >= 0) || !std::isfinite(options.rate_cutoff_hz)) {
    return Status::InvalidInput("--rate-cutoff-hz must be a non-negative frequency in Hz");
  }
  return Status::Ok();
}

Status RunVirtualGyro(const Capture& capture, const VirtualGyroOptions& options,
                      VirtualGyroResult* result) {
  TRIMLAB_RETURN_IF_ERROR(CheckVirtualGyroOptions(options));
  TRIMLAB_RETURN_IF_ERROR(
      capture.Require({"t", "ax", "ay", "az", "mx", "my", "mz"}, "trimlab virtual-gyro"));
  if (capture.num_samples() < 2) {
    return Status::InvalidInput(capture.source + ": a rate needs at least two samples");
  }
  VirtualGyroResult r;
  if (options.rate_cutoff_hz > 0 && options.rate_cutoff_hz >= 0.5 * capture.SampleRateHz()) {
    r.notes.push_back(
        "note: the cutoff is at or above the Nyquist frequency: the filter barely smooths");
  }
  VirtualGyroParams<double> params;
  params.cutoff_hz = options.rate_cutoff_hz;
  params.large_angle = !options.small_angle;
  VirtualGyro<double> gyro(params, 1.0 / capture.SampleRateHz());
  const std::vector<double>& t = capture.Column("t");
  const Triad acc = capture.GetTriad('a');
  const Triad mag = capture.GetTriad('m');
  std::vector<double> out_t, wx, wy, wz;
  double t_prev = 0.0;
  bool have_prev = false;
  for (size_t i = 0; i < t.size(); ++i) {
    Quat<double> q;
    if (!AccelMagQuat<double>(acc[i], mag[i], &q, params.min_sin_angle)) {
      ++r.skipped_samples;
      continue;
    }
    // Differences against the last valid attitude over the real time since it.
    const bool rate = have_prev ? gyro.UpdateWithDt(q, t[i] - t_prev) : gyro.Update(q);
    t_prev = t[i];
    have_prev = true;
    if (!rate) continue;
    out_t.push_back(t[i]);
    wx.push_back(gyro.rate().x());
    wy.push_back(gyro.rate().y());
    wz.push_back(gyro.rate().z());
  }
  if (out_t.empty()) {
    return Status::InvalidInput(capture.source +
                                ": fewer than two samples give an attitude (accelerometer and "
                                "magnetometer zero or parallel)");
  }
  r.rates.source = capture.source;
  r.rates.SetColumn("t", std::move(out_t));
  r.rates.SetColumn("wx", std::move(wx));
  r.rates.SetColumn("wy", std::move(wy));
  r.rates.SetColumn("wz", std::move(wz));
  *result = std::move(r);
  return Status::Ok();
}

std::string VirtualGyroCsvText(const VirtualGyroResult& result, const VirtualGyroOptions& options,
                               const std::string& source) {
  char filter[96];
  if (options.rate_cutoff_hz > 0) {
    std::snprintf(filter, sizeof(filter), "first-order low-pass at %g Hz", options.rate_cutoff_hz);
  } else {
    std::snprintf(filter, sizeof(filter), "no low-pass");
  }
  return "# trimlab virtual-gyro of " + source + "\n"
         "# wx wy wz: body angular rate in rad/s, sensor frame (what a gyroscope reads), from the\n"
         "# accelerometer+magnetometer attitudes of successive samples (" +
         std::string(options.small_angle ? "small-angle form" : "exact log map") + ", " + filter +
         "); row t is the sample that ends the difference\n" + FormatCaptureCsv(result.rates);
}

}  // namespace trimlab::calib
