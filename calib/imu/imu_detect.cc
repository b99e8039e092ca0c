// Static-interval detection for the accelerometer / gyroscope calibration (docs/models.md,
// "Static intervals"): window statistics, the rest-period checks, thresholding, interval growing
// and the clipping check.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "imu_internal.h"

namespace trimlab::calib::imu_internal {
namespace {

std::string Fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

bool AllIntegral(const std::vector<Eigen::Vector3d>& v) {
  for (const auto& x : v) {
    for (int a = 0; a < 3; ++a) {
      if (x[a] != std::floor(x[a])) return false;
    }
  }
  return true;
}

// Per-axis mean and variance of v[begin, end).
void MeanVar(const std::vector<Eigen::Vector3d>& v, std::size_t begin, std::size_t end,
             Eigen::Vector3d* mean, Eigen::Vector3d* var) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (std::size_t i = begin; i < end; ++i) m += v[i];
  m /= static_cast<double>(end - begin);
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  for (std::size_t i = begin; i < end; ++i) s += (v[i] - m).cwiseAbs2();
  *mean = m;
  *var = s / static_cast<double>(std::max<std::size_t>(end - begin, 2) - 1);
}

double Quantile(std::vector<float> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Checks that the rest period is still for one sensor: no window inside it much noisier than its
// median, and its median not much noisier than the quietest windows of the whole capture.
// `min_var`: the smallest variance norm that counts (quantisation noise of integer data), so a
// sensor quieter than one count, whose windows mostly have zero variance, is not "moving".
Status CheckRestStill(const char* sensor, const Signals& s, const WindowStatistics& w,
                      const std::vector<float>& var, std::size_t rest_end, double rest_seconds,
                      double min_var) {
  const std::size_t half = w.half_window;
  constexpr double kMaxInsideRatio = 5.0;
  constexpr double kMaxQuietRatio = 3.0;
  std::vector<float> rest(var.begin() + static_cast<std::ptrdiff_t>(half),
                          var.begin() + static_cast<std::ptrdiff_t>(rest_end - half));
  const double median = std::max(Quantile(rest, 0.5), std::max(min_var, 1e-300));
  std::size_t worst = half;
  for (std::size_t i = half; i + half < rest_end; ++i) {
    if (var[i] > var[worst]) worst = i;
  }
  const std::string what = std::string("the first ") + Fmt("%.4g", rest_seconds) +
                           " s (--rest-s) must be a rest period, but the " + sensor;
  const std::string advice =
      ": start the capture with the sensor lying still for that long, or set --rest-s to "
      "the length of the rest the capture starts with";
  if (var[worst] > kMaxInsideRatio * median) {
    return Status::InvalidInput(what + " moves at t = " + Fmt("%.2f", s.t0 + s.t[worst]) +
                                " s (window variance " + Fmt("%.3g", var[worst] / median) +
                                " times the rest median)" + advice);
  }
  const double quiet = QuietLevel(w, var, 0.05, std::max(min_var, 1e-300));
  if (median > kMaxQuietRatio * quiet) {
    return Status::InvalidInput(what + " is " + Fmt("%.3g", median / quiet) +
                                " times noisier there than in the quietest parts of the capture"
                                " (it is probably moving)" + advice);
  }
  return Status::Ok();
}

}  // namespace

Status ExtractSignals(const Capture& capture, bool need_gyro, Signals* s) {
  std::vector<std::string> columns = {"t", "ax", "ay", "az"};
  if (need_gyro) columns.insert(columns.end(), {"gx", "gy", "gz"});
  TRIMLAB_RETURN_IF_ERROR(capture.Require(columns, "trimlab imu"));
  *s = Signals();
  s->n = capture.num_samples();
  // Times from the first sample: nothing downstream depends on the capture's time origin.
  s->t = capture.Column("t");
  s->t0 = s->n > 0 ? s->t.front() : 0.0;
  for (double& t : s->t) t -= s->t0;
  const Triad a = capture.GetTriad('a');
  s->accel.resize(s->n);
  for (std::size_t i = 0; i < s->n; ++i) s->accel[i] = a[i];
  s->has_gyro = capture.HasTriad('g');
  if (s->has_gyro) {
    const Triad g = capture.GetTriad('g');
    s->gyro.resize(s->n);
    for (std::size_t i = 0; i < s->n; ++i) s->gyro[i] = g[i];
  } else {
    s->gyro.assign(s->n, Eigen::Vector3d::Zero());
  }
  if (capture.Has("temp")) s->temp = capture.Column("temp");
  return Status::Ok();
}

Status ComputeWindowStats(const Signals& s, double rate_hz, const ImuCalibrationOptions& o,
                          WindowStats* stats) {
  *stats = WindowStats();
  if (s.n < 2 || !(rate_hz > 0.0)) {
    return Status::InvalidInput("the capture needs a time column with increasing samples");
  }
  const double duration = s.t.back() - s.t.front();
  stats->half = std::max<std::size_t>(
      2, static_cast<std::size_t>(std::lround(0.5 * o.window_seconds * rate_hz)));
  const std::size_t half = stats->half;
  if (!(o.window_seconds * rate_hz >= 5.0)) {
    return Status::InvalidInput("the detection window (" + Fmt("%.3g", o.window_seconds) +
                                " s, --window-s) holds fewer than 5 samples at " +
                                Fmt("%.4g", rate_hz) + " Hz: use a window of at least " +
                                Fmt("%.3g", 5.0 / rate_hz) + " s");
  }
  if (duration <= o.rest_seconds) {
    return Status::InvalidInput("the capture is " + Fmt("%.4g", duration) +
                                " s long, not longer than the rest period it must start with (" +
                                Fmt("%.4g", o.rest_seconds) +
                                " s, --rest-s): record the rest, then the poses");
  }
  std::size_t rest_end = 0;
  // Time from the first sample, with a tolerance far below a sample period, so that the rest
  // holds the same samples whatever the capture's time origin (rounding of t).
  const double rest_limit = o.rest_seconds - 1e-6 / rate_hz;
  while (rest_end < s.n && s.t[rest_end] < rest_limit) ++rest_end;
  if (rest_end < 4 * half + 2) {
    return Status::InvalidInput("the rest period (" + Fmt("%.4g", o.rest_seconds) +
                                " s) holds too few samples for the " +
                                Fmt("%.3g", o.window_seconds) +
                                " s detection window: record a longer rest");
  }
  stats->rest_end = rest_end;

  // Quantised data (integer counts) carry at least the rounding noise lsb^2 / 12 per axis, so a
  // device quieter than one count does not give a zero threshold.
  const double accel_floor = AllIntegral(s.accel) ? 1.0 / 12.0 : 0.0;
  const double gyro_floor = s.has_gyro && AllIntegral(s.gyro) ? 1.0 / 12.0 : 0.0;
  Eigen::Vector3d mean, var;
  MeanVar(s.accel, 0, rest_end, &mean, &var);
  stats->accel_sigma_unfloored = var.cwiseSqrt();
  var = var.cwiseMax(accel_floor);
  stats->rest_accel_mean = mean;
  stats->accel_sigma = var.cwiseSqrt();
  stats->rest_accel_var = var.norm();
  if (s.has_gyro) {
    MeanVar(s.gyro, 0, rest_end, &mean, &var);
    var = var.cwiseMax(gyro_floor);
    stats->rest_gyro_bias = mean;
    stats->gyro_sigma = var.cwiseSqrt();
    stats->rest_gyro_var = var.norm();
  }
  const StaticDetectorOptions detector = DetectorOptions(*stats, rate_hz, o, 1.0);
  stats->windows = ComputeWindowStatistics(s.accel, s.has_gyro ? &s.gyro : nullptr, detector);
  if (s.n < 2 * half + 1 + rest_end) {
    return Status::InvalidInput("the capture ends right after the rest period: record the poses");
  }
  const double sqrt3 = std::sqrt(3.0);
  const WindowStatistics& w = stats->windows;
  TRIMLAB_RETURN_IF_ERROR(CheckRestStill("accelerometer", s, w, w.accel, rest_end, o.rest_seconds,
                                         sqrt3 * accel_floor));
  if (s.has_gyro) {
    TRIMLAB_RETURN_IF_ERROR(CheckRestStill("gyroscope", s, w, w.gyro_variance, rest_end,
                                           o.rest_seconds, sqrt3 * gyro_floor));
  }
  return Status::Ok();
}

StaticDetectorOptions DetectorOptions(const WindowStats& st, double rate_hz,
                                      const ImuCalibrationOptions& o, double multiplier) {
  StaticDetectorOptions d;
  d.half_window = st.half;
  d.statistic = StillnessStatistic::kVarianceNorm;
  d.accel_limit = multiplier * st.rest_accel_var;
  d.gyro_variance_limit = multiplier * st.rest_gyro_var;
  d.gyro_mean_sigmas = o.gyro_mean_sigmas;
  d.gyro_bias = st.rest_gyro_bias;
  d.gyro_sigma = st.gyro_sigma.cwiseMax(1e-300);
  d.grow_sigmas = o.grow_sigmas;
  d.accel_sigma = st.accel_sigma;
  d.max_grow = 2 * st.half;
  d.min_samples =
      static_cast<std::size_t>(std::max(3.0, std::ceil(o.min_interval_seconds * rate_hz)));
  return d;
}

std::vector<StaticInterval> DetectIntervals(const Signals& s, const WindowStats& st,
                                            double rate_hz, const ImuCalibrationOptions& o,
                                            double multiplier) {
  const StaticDetectorOptions detector = DetectorOptions(st, rate_hz, o, multiplier);
  const std::vector<StillInterval> still =
      FindStillIntervals(st.windows, s.accel, s.has_gyro ? &s.gyro : nullptr, detector);
  std::vector<StaticInterval> out;
  for (const StillInterval& r : still) {
    StaticInterval iv;
    iv.begin = r.begin;
    iv.end = r.end;
    iv.t_begin = s.t0 + s.t[r.begin];
    iv.t_end = s.t0 + s.t[r.end - 1];
    Eigen::Vector3d unused;
    MeanVar(s.accel, r.begin, r.end, &iv.accel_mean, &unused);
    MeanVar(s.gyro, r.begin, r.end, &iv.gyro_mean, &unused);
    if (!s.temp.empty()) {
      double sum = 0.0;
      for (std::size_t i = r.begin; i < r.end; ++i) sum += s.temp[i];
      iv.temp = sum / static_cast<double>(r.samples());
    }
    out.push_back(iv);
  }
  return out;
}

namespace {

// One axis: the samples in [begin, end) at the axis' extreme values over that range; a pile-up
// there (more samples at the extreme than just inside it, or any exact repeat of it for
// non-integer data) is clipping.
struct Clip {
  bool clipped = false;
  double value = 0;
  std::size_t count = 0;
  std::size_t first = 0;
};

using Ranges = std::vector<std::pair<std::size_t, std::size_t>>;

Clip FindClip(const std::vector<Eigen::Vector3d>& v, int axis, const Ranges& ranges) {
  Clip best;
  if (ranges.empty()) return best;
  double lo = v[ranges.front().first][axis], hi = lo;
  bool integral = true;
  for (const auto& [begin, end] : ranges) {
    for (std::size_t i = begin; i < end; ++i) {
      lo = std::min(lo, v[i][axis]);
      hi = std::max(hi, v[i][axis]);
      integral = integral && v[i][axis] == std::floor(v[i][axis]);
    }
  }
  if (!(hi > lo)) return best;
  for (const double ext : {hi, lo}) {
    const double sign = ext == hi ? -1.0 : 1.0;  // direction towards the inside
    const double band = integral ? 3.0 : 0.0;
    std::size_t at = 0, inside = 0, first = 0;
    for (const auto& [begin, end] : ranges) {
      for (std::size_t i = begin; i < end; ++i) {
        const double x = v[i][axis];
        if (x == ext) {
          if (at == 0) first = i;
          ++at;
        } else if (band > 0.0 && sign * (x - ext) <= band) {
          ++inside;
        }
      }
    }
    const bool clipped = at >= 3 && (integral ? at > 2 * inside + 2 : true);
    if (clipped && at > best.count) best = {true, ext, at, first};
  }
  return best;
}

}  // namespace

Status CheckSaturation(const Signals& s, const std::vector<StaticInterval>& intervals,
                       const Eigen::Vector3d& accel_rest_sigma,
                       const std::vector<double>& pose_outlier_sigmas) {
  if (intervals.empty()) return Status::Ok();
  const char* names[2][3] = {{"ax", "ay", "az"}, {"gx", "gy", "gz"}};
  // Accelerometer: inside the intervals only (clipping while moving is harmless). A pose sitting
  // on the extreme value of an axis is clipped when the values pile up there: any exact repeat
  // for non-integer data; for counts, more samples at the extreme than within 3 counts inside it,
  // provided the axis is noisy enough not to sit on one count by itself (rest sigma >= 0.5) or
  // the fit disagrees with that pose (norm residual above 6 sigma).
  for (int axis = 0; axis < 3; ++axis) {
    double lo = intervals.front().accel_mean[axis], hi = lo;
    bool integral = true;
    for (const auto& iv : intervals) {
      for (std::size_t i = iv.begin; i < iv.end; ++i) {
        const double x = s.accel[i][axis];
        lo = std::min(lo, x);
        hi = std::max(hi, x);
        integral = integral && x == std::floor(x);
      }
    }
    if (!(hi > lo)) continue;
    for (std::size_t k = 0; k < intervals.size(); ++k) {
      const StaticInterval& iv = intervals[k];
      for (const double ext : {hi, lo}) {
        const double inward = ext == hi ? -1.0 : 1.0;
        std::size_t at = 0, inside = 0;
        for (std::size_t i = iv.begin; i < iv.end; ++i) {
          const double x = s.accel[i][axis];
          if (x == ext) {
            ++at;
          } else if (integral && inward * (x - ext) <= 3.0) {
            ++inside;
          }
        }
        bool clipped = at >= 3;
        if (integral) {
          const bool outlier = k < pose_outlier_sigmas.size() && pose_outlier_sigmas[k] > 6.0;
          clipped = clipped && at > 2 * inside + 2 && (accel_rest_sigma[axis] >= 0.5 || outlier);
        }
        if (!clipped) continue;
        return Status::InvalidInput(
            std::string("accelerometer axis ") + names[0][axis] + " is clipped: " +
            std::to_string(at) + " samples of the pose at t = " + Fmt("%.2f", iv.t_begin) + " .. " +
            Fmt("%.2f", iv.t_end) + " s sit at its extreme value " + Fmt("%.10g", ext) +
            ". A clipped pose gives a wrong mean: record with a measurement range above 1 g (or "
            "avoid the poses that clip).");
      }
    }
  }
  // Gyroscope: from the first interval to the last (it is integrated through the motions).
  if (s.has_gyro) {
    const Ranges gyro_range = {{intervals.front().begin, intervals.back().end}};
    for (int axis = 0; axis < 3; ++axis) {
      const Clip c = FindClip(s.gyro, axis, gyro_range);
      if (!c.clipped) continue;
      return Status::InvalidInput(
          std::string("gyroscope axis ") + names[1][axis] + " is clipped: " +
          std::to_string(c.count) + " samples sit at its extreme value " + Fmt("%.10g", c.value) +
          " (first at t = " + Fmt("%.2f", s.t0 + s.t[c.first]) +
          " s). The rotation cannot be integrated through clipped rates: turn more slowly "
          "between the poses, or select a larger gyroscope range.");
    }
  }
  return Status::Ok();
}

}  // namespace trimlab::calib::imu_internal
