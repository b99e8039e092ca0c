// Sphere coverage of calibrated field directions: equal-area bins and the largest empty cap.
#include <algorithm>
#include <cmath>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;

// Points spread evenly over the sphere (golden-angle spiral).
Eigen::Vector3d Fibonacci(int k, int count) {
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  const double z = 1.0 - (2.0 * k + 1.0) / count;
  const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
  return {r * std::cos(golden * k), r * std::sin(golden * k), z};
}

// Largest dot product between `c` and any direction: cos of the angle to the nearest direction.
double NearestCos(const Eigen::Vector3d& c, const std::vector<Eigen::Vector3d>& d) {
  double best = -1.0;
  for (const auto& u : d) best = std::max(best, c.dot(u));
  return best;
}

}  // namespace

EqualAreaSphereBins::EqualAreaSphereBins(int count) : count_(std::max(2, count)) {
  // Two polar caps of one cell each, then rings between them. Ring heights start from the ideal
  // cell side and the cell counts are rounded with carry; the ring boundaries are then placed
  // exactly so that each ring holds (cells * 4 pi / count) of area (area of a zone = 2 pi dz).
  const int n = count_;
  zones_.push_back({1.0 - 2.0 / n, 1, 0});
  const int inner = n - 2;
  if (inner > 0) {
    const double cap = std::acos(1.0 - 2.0 / n);
    const double side = std::sqrt(4.0 * kPi / n);
    const int rings = std::max(1, static_cast<int>(std::lround((kPi - 2.0 * cap) / side)));
    const double step = (kPi - 2.0 * cap) / rings;
    std::vector<int> cells(rings);
    double carry = 0;
    int assigned = 0;
    for (int j = 0; j < rings; ++j) {
      const double t0 = cap + j * step, t1 = cap + (j + 1) * step;
      const double ideal = 2.0 * kPi * (std::cos(t0) - std::cos(t1)) / (4.0 * kPi / n) + carry;
      cells[j] = std::max(1, static_cast<int>(std::lround(ideal)));
      carry = ideal - cells[j];
      assigned += cells[j];
    }
    cells.back() += inner - assigned;
    if (cells.back() < 1) {  // only for tiny counts: collapse into one ring
      cells.assign(1, inner);
    }
    double z = 1.0 - 2.0 / n;
    int first = 1;
    for (int c : cells) {
      z -= 2.0 * c / n;
      zones_.push_back({z, c, first});
      first += c;
    }
  }
  zones_.push_back({-1.0 - 1e-12, 1, n - 1});
}

int EqualAreaSphereBins::Index(const Eigen::Vector3d& unit) const {
  const double z = unit.z();
  for (const Zone& zone : zones_) {
    if (z >= zone.z_low || &zone == &zones_.back()) {
      if (zone.cells == 1) return zone.first;
      double phi = std::atan2(unit.y(), unit.x());
      if (phi < 0) phi += 2.0 * kPi;
      const int k = std::min(zone.cells - 1, static_cast<int>(phi / (2.0 * kPi) * zone.cells));
      return zone.first + k;
    }
  }
  return count_ - 1;
}

MagCoverage ComputeMagCoverage(const std::vector<Eigen::Vector3d>& directions, int bins) {
  MagCoverage out;
  const int n = static_cast<int>(directions.size());
  out.bins = bins > 0 ? bins : std::clamp(n / 5, 12, 100);
  if (n == 0) return out;
  const EqualAreaSphereBins partition(out.bins);
  out.bins = partition.count();
  std::vector<uint8_t> seen(out.bins, 0);
  for (const auto& u : directions) seen[partition.Index(u)] = 1;
  out.bins_visited = static_cast<int>(std::count(seen.begin(), seen.end(), 1));
  out.bin_share = static_cast<double>(out.bins_visited) / out.bins;

  // Largest empty cap: the point farthest from every direction. A coarse search over 1000 evenly
  // spread candidates, then a local refinement of the best few by shrinking pattern steps.
  const int kCandidates = 1000;
  std::vector<std::pair<double, int>> scored;
  scored.reserve(kCandidates);
  for (int k = 0; k < kCandidates; ++k) scored.push_back({NearestCos(Fibonacci(k, kCandidates), directions), k});
  const int keep = 5;
  std::partial_sort(scored.begin(), scored.begin() + keep, scored.end());
  double best_cos = 2.0;
  Eigen::Vector3d best_center = Eigen::Vector3d::UnitZ();
  for (int s = 0; s < keep; ++s) {
    Eigen::Vector3d c = Fibonacci(scored[s].second, kCandidates);
    double c_cos = scored[s].first;
    double step = 0.06;  // radians, about the candidate spacing
    while (step > 1e-4) {
      bool moved = false;
      const Eigen::Vector3d e1 = c.unitOrthogonal();
      const Eigen::Vector3d e2 = c.cross(e1);
      for (int k = 0; k < 8; ++k) {
        const double ang = k * kPi / 4.0;
        const Eigen::Vector3d trial =
            (c + step * (std::cos(ang) * e1 + std::sin(ang) * e2)).normalized();
        const double t = NearestCos(trial, directions);
        if (t < c_cos) {
          c = trial;
          c_cos = t;
          moved = true;
        }
      }
      if (!moved) step *= 0.5;
    }
    if (c_cos < best_cos) {
      best_cos = c_cos;
      best_center = c;
    }
  }
  out.largest_empty_cap_deg = std::acos(std::clamp(best_cos, -1.0, 1.0)) * 180.0 / kPi;
  out.empty_cap_center = best_center;
  return out;
}

}  // namespace trimlab::calib
