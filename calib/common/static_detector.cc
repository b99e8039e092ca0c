// The one static detector (calib/include/trimlab/calib/static_detector.h).
#include "trimlab/calib/static_detector.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace trimlab::calib {
namespace {

// Running per-axis sums of (v - centre) over a window that slides forward.
struct WindowSums {
  Eigen::Vector3d s1 = Eigen::Vector3d::Zero(), s2 = Eigen::Vector3d::Zero();
  std::size_t count = 0;
  void Add(const Eigen::Vector3d& d) {
    s1 += d;
    s2 += d.cwiseAbs2();
    ++count;
  }
  void Drop(const Eigen::Vector3d& d) {
    s1 -= d;
    s2 -= d.cwiseAbs2();
    --count;
  }
  Eigen::Vector3d Mean() const { return s1 / static_cast<double>(count); }
  // Sample variance per axis (divided by count - 1), never negative.
  Eigen::Vector3d Variance() const {
    if (count < 2) return Eigen::Vector3d::Zero();
    const double n = static_cast<double>(count);
    return ((s2 - s1.cwiseAbs2() / n) / (n - 1.0)).cwiseMax(0.0);
  }
};

// Calls f(i, sums) for every sample i with the sums over its window [i - half, i + half]
// (truncated at the ends), of v centred on `centre`.
template <typename F>
void SlideWindow(const std::vector<Eigen::Vector3d>& v, const Eigen::Vector3d& centre,
                 std::size_t half, F f) {
  const std::size_t n = v.size();
  WindowSums w;
  std::size_t lo = 0, hi = 0;  // the window holds [lo, hi)
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t want_hi = std::min(n, i + half + 1);
    const std::size_t want_lo = i >= half ? i - half : 0;
    while (hi < want_hi) w.Add(v[hi++] - centre);
    while (lo < want_lo) w.Drop(v[lo++] - centre);
    f(i, w);
  }
}

double Quantile(std::vector<float> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Per-axis mean of v[begin, end).
Eigen::Vector3d Mean(const std::vector<Eigen::Vector3d>& v, std::size_t begin, std::size_t end) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (std::size_t i = begin; i < end; ++i) m += v[i];
  return m / static_cast<double>(end - begin);
}

// Mean and sample covariance of v[begin, end) (two passes, the mean first, for accuracy).
void MeanCovariance(const std::vector<Eigen::Vector3d>& v, std::size_t begin, std::size_t end,
                    Eigen::Vector3d* mean, Eigen::Matrix3d* cov) {
  *mean = Mean(v, begin, end);
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (std::size_t i = begin; i < end; ++i) {
    const Eigen::Vector3d d = v[i] - *mean;
    s += d * d.transpose();
  }
  *cov = s / static_cast<double>(std::max<std::size_t>(end - begin, 2) - 1);
}

bool StillAt(const WindowStatistics& w, const std::vector<Eigen::Vector3d>& accel, bool has_gyro,
             const StaticDetectorOptions& o, std::size_t i) {
  if (!o.truncated_edges && !w.full(i)) return false;
  if (!(w.accel[i] < o.accel_limit)) return false;
  if (o.accel_norm_tolerance > 0.0 &&
      !(std::fabs(accel[i].norm() - o.accel_reference) <
        o.accel_norm_tolerance * o.accel_reference)) {
    return false;
  }
  if (!has_gyro) return true;
  return w.gyro_variance[i] < o.gyro_variance_limit && w.gyro_deviation[i] < o.gyro_mean_sigmas;
}

// Runs [begin, end) of consecutive still samples.
std::vector<StillInterval> StillRuns(const WindowStatistics& w,
                                     const std::vector<Eigen::Vector3d>& accel, bool has_gyro,
                                     const StaticDetectorOptions& o) {
  std::vector<StillInterval> runs;
  const std::size_t n = accel.size();
  for (std::size_t i = 0; i < n;) {
    if (!StillAt(w, accel, has_gyro, o, i)) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < n && StillAt(w, accel, has_gyro, o, j)) ++j;
    runs.push_back({i, j});
    i = j;
  }
  return runs;
}

// Grows each run to the samples that still look like the same rest (see the options).
void GrowRuns(const std::vector<Eigen::Vector3d>& accel, const std::vector<Eigen::Vector3d>* gyro,
              const StaticDetectorOptions& o, std::vector<StillInterval>* runs) {
  const Eigen::Vector3d lim_a = o.grow_sigmas * o.accel_sigma;
  const Eigen::Vector3d lim_g = o.grow_sigmas * o.gyro_sigma;
  auto fits = [&](std::size_t j, const Eigen::Vector3d& ma, const Eigen::Vector3d& mg) {
    if (((accel[j] - ma).cwiseAbs() - lim_a).maxCoeff() > 0.0) return false;
    return gyro == nullptr || ((((*gyro)[j] - mg).cwiseAbs() - lim_g).maxCoeff() <= 0.0);
  };
  const std::size_t n = accel.size();
  for (std::size_t r = 0; r < runs->size(); ++r) {
    std::size_t b = (*runs)[r].begin, e = (*runs)[r].end;
    const Eigen::Vector3d ma = Mean(accel, b, e);
    const Eigen::Vector3d mg = gyro != nullptr ? Mean(*gyro, b, e) : Eigen::Vector3d::Zero();
    const std::size_t lo = r > 0 ? (*runs)[r - 1].end : 0;
    const std::size_t hi = r + 1 < runs->size() ? (*runs)[r + 1].begin : n;
    for (std::size_t grown = 0; b > lo && grown < o.max_grow && fits(b - 1, ma, mg); ++grown) --b;
    for (std::size_t grown = 0; e < hi && grown < o.max_grow && fits(e, ma, mg); ++grown) ++e;
    (*runs)[r] = {b, e};
  }
}

}  // namespace

const char* StillnessStatisticName(StillnessStatistic statistic) {
  return statistic == StillnessStatistic::kVarianceNorm ? "variance_norm" : "relative_std";
}

bool WindowStatistics::full(std::size_t i) const {
  return i >= half_window && i + half_window < accel.size();
}

WindowStatistics ComputeWindowStatistics(const std::vector<Eigen::Vector3d>& accel,
                                         const std::vector<Eigen::Vector3d>* gyro,
                                         const StaticDetectorOptions& o) {
  WindowStatistics w;
  w.statistic = o.statistic;
  w.half_window = o.half_window;
  const std::size_t n = accel.size();
  w.accel.assign(n, 0.0f);
  // Centred on the first sample: the sums stay small for precision.
  const Eigen::Vector3d a0 = n > 0 ? accel.front() : Eigen::Vector3d::Zero();
  SlideWindow(accel, a0, o.half_window, [&](std::size_t i, const WindowSums& s) {
    if (!o.truncated_edges && !w.full(i)) return;
    const Eigen::Vector3d var = s.Variance();
    w.accel[i] = static_cast<float>(o.statistic == StillnessStatistic::kVarianceNorm
                                        ? var.norm()
                                        : std::sqrt(var.sum()) / o.accel_reference);
  });
  if (gyro == nullptr) return w;
  w.gyro_variance.assign(n, 0.0f);
  w.gyro_deviation.assign(n, 0.0f);
  const Eigen::Vector3d inv_sigma = o.gyro_sigma.cwiseInverse();
  SlideWindow(*gyro, o.gyro_bias, o.half_window, [&](std::size_t i, const WindowSums& s) {
    if (!o.truncated_edges && !w.full(i)) return;
    w.gyro_variance[i] = static_cast<float>(s.Variance().norm());
    w.gyro_deviation[i] = static_cast<float>(s.Mean().cwiseAbs().cwiseProduct(inv_sigma).maxCoeff());
  });
  return w;
}

std::vector<StillInterval> FindStillIntervals(const WindowStatistics& w,
                                              const std::vector<Eigen::Vector3d>& accel,
                                              const std::vector<Eigen::Vector3d>* gyro,
                                              const StaticDetectorOptions& o) {
  const bool has_gyro = gyro != nullptr && !w.gyro_variance.empty();
  std::vector<StillInterval> runs = StillRuns(w, accel, has_gyro, o);
  if (o.grow_sigmas > 0.0) GrowRuns(accel, has_gyro ? gyro : nullptr, o, &runs);
  std::vector<StillInterval> out;
  for (const StillInterval& r : runs) {
    if (r.samples() >= o.min_samples) out.push_back(r);
  }
  return out;
}

std::vector<StillInterval> DetectStill(const std::vector<Eigen::Vector3d>& accel,
                                       const std::vector<Eigen::Vector3d>* gyro,
                                       const StaticDetectorOptions& options) {
  return FindStillIntervals(ComputeWindowStatistics(accel, gyro, options), accel, gyro, options);
}

IntervalStillness MeasureInterval(const std::vector<Eigen::Vector3d>& accel,
                                  const std::vector<Eigen::Vector3d>* gyro, std::size_t begin,
                                  std::size_t end) {
  IntervalStillness out;
  if (end <= begin || end > accel.size()) return out;
  out.samples = static_cast<int>(end - begin);
  MeanCovariance(accel, begin, end, &out.accel_mean, &out.accel_covariance);
  const double g = out.accel_mean.norm();
  out.accel_relative_std =
      g > 0.0 ? std::sqrt(std::max(0.0, out.accel_covariance.trace())) / g
              : std::numeric_limits<double>::infinity();
  if (gyro != nullptr && end <= gyro->size()) {
    out.has_gyro = true;
    MeanCovariance(*gyro, begin, end, &out.gyro_mean, &out.gyro_covariance);
    out.gyro_variance_norm = out.gyro_covariance.diagonal().norm();
  }
  return out;
}

double QuietLevel(const WindowStatistics& stats, const std::vector<float>& values, double q,
                  double floor) {
  std::vector<float> full;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (stats.full(i)) full.push_back(values[i]);
  }
  return std::max(Quantile(std::move(full), q), floor);
}

double QuantisationVarianceFloor(const std::vector<Eigen::Vector3d>& v) {
  for (const auto& x : v) {
    for (int a = 0; a < 3; ++a) {
      if (x[a] != std::floor(x[a])) return 0.0;
    }
  }
  return v.empty() ? 0.0 : std::sqrt(3.0) / 12.0;
}

}  // namespace trimlab::calib
