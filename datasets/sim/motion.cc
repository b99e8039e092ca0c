#include "trimlab/datasets/sim/motion.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>

#include "trimlab/datasets/sim/simulator.h"

namespace trimlab::sim {
namespace {

constexpr double kDeg = kPi / 180.0;
// Spline knot spacing (s) for kTumble and kFreeMotion: one random waypoint per knot.
constexpr double kKnotS = 0.5;
// kPoses: candidate rotations tried per pose (the one whose gravity direction lies farthest from
// the directions already visited wins); kTumble: candidate steps per waypoint.
constexpr int kPoseCandidates = 24;
constexpr int kTumbleCandidates = 8;
// kTumble with a coverage cap: waypoints stay this far inside the cap, so the spline between them
// (which cuts corners) stays inside it too.
constexpr double kCapMarginDeg = 5.0;

// Minimum-jerk profile s in [0, 1] -> [0, 1] and its derivative.
double MinJerk(double s) { return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s); }
double MinJerkRate(double s) { return 30.0 * s * s * (1.0 - s) * (1.0 - s); }

// Cumulative cubic B-spline basis b1..b3 and derivatives in u.
void CumulativeBasis(double u, double b[3], double db[3]) {
  const double u2 = u * u, u3 = u2 * u;
  b[0] = (5.0 + 3.0 * u - 3.0 * u2 + u3) / 6.0;
  b[1] = (1.0 + 3.0 * u + 3.0 * u2 - 2.0 * u3) / 6.0;
  b[2] = u3 / 6.0;
  db[0] = 0.5 * (1.0 - u) * (1.0 - u);
  db[1] = 0.5 * (1.0 + 2.0 * u - 2.0 * u2);
  db[2] = 0.5 * u2;
}

// Uniform cubic B-spline basis B0..B3 and second derivatives in u.
void StandardBasis(double u, double b[4], double ddb[4]) {
  const double u2 = u * u, u3 = u2 * u, v = 1.0 - u;
  b[0] = v * v * v / 6.0;
  b[1] = (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0;
  b[2] = (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0;
  b[3] = u3 / 6.0;
  ddb[0] = v;
  ddb[1] = 3.0 * u - 2.0;
  ddb[2] = 1.0 - 3.0 * u;
  ddb[3] = u;
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Unit vectors in a uniform grid of cells over the cube [-1, 1]^3, answering "smallest angle from
// `h` to any stored vector" exactly as a scan of all of them would, in time that does not grow
// with their number (the tumble's waypoints are scored against every direction visited so far).
class DirectionIndex {
 public:
  DirectionIndex() : cells_(kCells * kCells * kCells) {}

  void Add(const Eigen::Vector3d& v) {
    points_.push_back(v);
    const auto c = CellOf(v);
    cells_[Flat(c[0], c[1], c[2])].push_back(points_.size() - 1);
  }

  // min over stored v of AngleBetween(h, v), at most pi.
  double MinAngle(const Eigen::Vector3d& h) const {
    double best = kPi, best_chord = std::numeric_limits<double>::infinity();
    auto consider = [&](const Eigen::Vector3d& v) {
      best = std::min(best, AngleBetween(h, v));
      best_chord = std::min(best_chord, (h - v).norm());
    };
    if (points_.size() < kScanBelow) {
      for (const auto& v : points_) consider(v);
      return best;
    }
    const auto c = CellOf(h);
    for (int r = 0; r < kCells; ++r) {
      VisitRing(c, r, [&](size_t cell) {
        for (size_t i : cells_[cell]) consider(points_[i]);
      });
      // Every vector not yet seen lies at least r cells away: farther than the nearest (the
      // margin covers rounding; the angle grows with the chord between unit vectors).
      if (r * kCellSize > best_chord + 1e-7) break;
    }
    return best;
  }

 private:
  static constexpr int kCells = 16;
  static constexpr double kCellSize = 2.0 / kCells;
  static constexpr size_t kScanBelow = 256;

  static std::array<int, 3> CellOf(const Eigen::Vector3d& v) {
    std::array<int, 3> c;
    for (int i = 0; i < 3; ++i) {
      c[i] = std::clamp(static_cast<int>(std::floor((v[i] + 1.0) / kCellSize)), 0, kCells - 1);
    }
    return c;
  }
  static size_t Flat(int x, int y, int z) { return (size_t(x) * kCells + y) * kCells + z; }

  // Calls visit(cell) for each cell at Chebyshev distance exactly r from c.
  template <typename Visit>
  static void VisitRing(const std::array<int, 3>& c, int r, Visit visit) {
    for (int x = std::max(0, c[0] - r); x <= std::min(kCells - 1, c[0] + r); ++x) {
      for (int y = std::max(0, c[1] - r); y <= std::min(kCells - 1, c[1] + r); ++y) {
        for (int z = std::max(0, c[2] - r); z <= std::min(kCells - 1, c[2] + r); ++z) {
          const int d = std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])});
          if (d == r) visit(Flat(x, y, z));
        }
      }
    }
  }

  std::vector<Eigen::Vector3d> points_;
  std::vector<std::vector<size_t>> cells_;
};

// Level orientation with a random heading and a small random tilt (up to 5 degrees): a device
// put down on a table.
Eigen::Quaterniond LevelOrientation(RandomStream* rng) {
  const double yaw = rng->Uniform(0.0, 2.0 * kPi);
  const double tilt = rng->Uniform(0.0, 5.0 * kDeg);
  const double tilt_dir = rng->Uniform(0.0, 2.0 * kPi);
  const Eigen::Vector3d tilt_axis(std::cos(tilt_dir), std::sin(tilt_dir), 0.0);
  return (ExpQuat(Eigen::Vector3d::UnitZ() * yaw) * ExpQuat(tilt_axis * tilt)).normalized();
}

Status Bad(const std::string& what) { return Status::InvalidInput("motion: " + what); }

bool Finite(double v) { return std::isfinite(v); }

Status Validate(const MotionConfig& c) {
  const double values[] = {c.rate_hz,          c.duration_s,        c.initial_rest_s,
                           c.pose_dwell_s,     c.min_rotation_deg,  c.max_rotation_deg,
                           c.min_rotation_s,   c.max_rotation_s,    c.tumble_rate_rad_s,
                           c.coverage_cap_deg, c.linear_accel_m_s2, c.gravity,
                           c.pause_every_s,    c.pause_s};
  for (double v : values) {
    if (!Finite(v)) return Bad("every number must be finite");
  }
  if (!(c.rate_hz > 0.0)) return Bad("rate_hz must be positive");
  if (c.initial_rest_s < 0.0) return Bad("initial_rest_s must not be negative");
  if (c.kind == MotionKind::kPoses) {
    if (c.num_poses < 0 || c.num_poses > 100000) return Bad("num_poses must be in [0, 100000]");
    if (c.pose_dwell_s < 0.0) return Bad("pose_dwell_s must not be negative");
    if (!(c.min_rotation_deg > 0.0 && c.min_rotation_deg <= c.max_rotation_deg &&
          c.max_rotation_deg <= 180.0)) {
      return Bad("pose rotations need 0 < min_rotation_deg <= max_rotation_deg <= 180");
    }
    if (!(c.min_rotation_s > 0.0 && c.min_rotation_s <= c.max_rotation_s)) {
      return Bad("pose rotations need 0 < min_rotation_s <= max_rotation_s");
    }
    if (c.initial_rest_s + c.num_poses * (c.max_rotation_s + c.pose_dwell_s) <= 0.0) {
      return Bad("the pose sequence is empty (no rest, no poses)");
    }
    return Status::Ok();
  }
  if (!(c.duration_s > 0.0)) return Bad("duration_s must be positive");
  if (c.kind == MotionKind::kStatic) return Status::Ok();
  if (!(c.tumble_rate_rad_s > 0.0 && c.tumble_rate_rad_s <= 20.0)) {
    return Bad("tumble_rate_rad_s must be in (0, 20]");
  }
  if (c.pause_every_s < 0.0 || c.pause_s < 0.0) return Bad("pause times must not be negative");
  if (!(c.coverage_cap_deg > kCapMarginDeg && c.coverage_cap_deg <= 180.0)) {
    return Bad("coverage_cap_deg must be in (5, 180]");
  }
  if (c.linear_accel_m_s2 < 0.0 || c.linear_accel_m_s2 > 200.0) {
    return Bad("linear_accel_m_s2 must be in [0, 200]");
  }
  return Status::Ok();
}

}  // namespace

Eigen::Quaterniond ExpQuat(const Eigen::Vector3d& v) {
  const double theta = v.norm();
  if (theta < 1e-8) {
    return Eigen::Quaterniond(1.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  }
  const double s = std::sin(0.5 * theta) / theta;
  return Eigen::Quaterniond(std::cos(0.5 * theta), s * v.x(), s * v.y(), s * v.z());
}

Eigen::Vector3d LogQuat(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  if (n < 1e-12) return 2.0 * v / q.w();
  return (2.0 * std::atan2(n, q.w()) / n) * v;
}

void MotionProfile::AddRest(double length, const Eigen::Quaterniond& q, const Eigen::Vector3d& p) {
  if (length <= 0.0) return;
  Piece rest;
  rest.kind = Kind::kRest;
  rest.t0 = duration_s_;
  rest.t1 = duration_s_ + length;
  rest.q0 = q;
  rest.p0 = p;
  pieces_.push_back(rest);
  if (!rests_.empty() && rests_.back().second == rest.t0) {
    rests_.back().second = rest.t1;
  } else {
    rests_.emplace_back(rest.t0, rest.t1);
  }
  duration_s_ = rest.t1;
}

Status MotionProfile::Build(const MotionConfig& config, const Eigen::Vector3d& field_dir_earth,
                            RandomStream* rng, MotionProfile* profile) {
  TRIMLAB_RETURN_IF_ERROR(Validate(config));
  MotionProfile out;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();

  if (config.kind == MotionKind::kStatic) {
    out.AddRest(config.duration_s, LevelOrientation(rng), Eigen::Vector3d::Zero());
    *profile = std::move(out);
    return Status::Ok();
  }

  if (config.kind == MotionKind::kPoses) {
    Eigen::Quaterniond q = LevelOrientation(rng);
    out.AddRest(config.initial_rest_s, q, Eigen::Vector3d::Zero());
    std::vector<Eigen::Vector3d> visited = {q.conjugate() * up};
    for (int pose = 0; pose < config.num_poses; ++pose) {
      Piece best;
      double best_score = -1.0;
      Eigen::Quaterniond best_q = q;
      for (int c = 0; c < kPoseCandidates; ++c) {
        Piece cand;
        cand.kind = Kind::kAxisRotation;
        cand.axis = rng->UnitVector();
        cand.angle = rng->Uniform(config.min_rotation_deg, config.max_rotation_deg) * kDeg;
        const double length = rng->Uniform(config.min_rotation_s, config.max_rotation_s);
        cand.t0 = out.duration_s_;
        cand.t1 = out.duration_s_ + length;
        cand.q0 = q;
        const Eigen::Quaterniond qn = (q * ExpQuat(cand.axis * cand.angle)).normalized();
        const Eigen::Vector3d g = qn.conjugate() * up;
        double score = kPi;
        for (const auto& v : visited) score = std::min(score, AngleBetween(g, v));
        if (score > best_score) {
          best_score = score;
          best = cand;
          best_q = qn;
        }
      }
      out.pieces_.push_back(best);
      out.duration_s_ = best.t1;
      q = best_q;
      visited.push_back(q.conjugate() * up);
      out.AddRest(config.pose_dwell_s, q, Eigen::Vector3d::Zero());
    }
    *profile = std::move(out);
    return Status::Ok();
  }

  // kTumble and kFreeMotion: spline pieces through random waypoints, separated by rests.
  const bool tumble = config.kind == MotionKind::kTumble;
  const bool planar = tumble && config.planar;
  const double total = config.duration_s;
  Eigen::Quaterniond q = tumble ? rng->RandomRotation() : LevelOrientation(rng);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Vector3d field_dir = field_dir_earth.norm() > 0 ? field_dir_earth.normalized()
                                                         : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d cap_center = q.conjugate() * field_dir;
  const double cap = config.coverage_cap_deg * kDeg;
  const double cap_limit = cap - kCapMarginDeg * kDeg;
  DirectionIndex visited;
  visited.Add(cap_center);
  Eigen::Vector3d axis_prev = rng->UnitVector();
  double planar_sign = 1.0;

  // The next waypoint after `from`: a step of about tumble_rate * knot spacing about an axis
  // that turns gradually (a hand keeps rotating the same way for a while).
  auto next_waypoint = [&](const Eigen::Quaterniond& from) {
    const double angle = config.tumble_rate_rad_s * kKnotS * rng->Uniform(0.7, 1.3);
    if (planar) {
      if (rng->Uniform() < 0.15) planar_sign = -planar_sign;
      return (ExpQuat(up * (planar_sign * angle)) * from).normalized();
    }
    const int candidates = tumble ? kTumbleCandidates : 1;
    Eigen::Quaterniond best = from, closest = from;
    Eigen::Vector3d best_axis = axis_prev, closest_axis = axis_prev;
    double best_score = -1.0, closest_angle = 4.0 * kPi;
    for (int c = 0; c < candidates; ++c) {
      Eigen::Vector3d axis = axis_prev + rng->UnitVector();
      axis = axis.norm() > 1e-6 ? axis.normalized() : axis_prev;
      const Eigen::Quaterniond qc = (from * ExpQuat(axis * angle)).normalized();
      if (!tumble) {
        best = qc;
        best_axis = axis;
        break;
      }
      const Eigen::Vector3d h = qc.conjugate() * field_dir;
      const double from_center = AngleBetween(h, cap_center);
      if (from_center < closest_angle) {
        closest_angle = from_center;
        closest = qc;
        closest_axis = axis;
      }
      if (config.coverage_cap_deg < 180.0 && from_center > cap_limit) continue;
      const double score = visited.MinAngle(h);
      if (score > best_score) {
        best_score = score;
        best = qc;
        best_axis = axis;
      }
    }
    if (tumble && best_score < 0.0) {
      // Every candidate left the cap: turn the field direction straight back towards the centre
      // (a body rotation about c x h moves h = q^-1 f towards c).
      const Eigen::Vector3d h = from.conjugate() * field_dir;
      const Eigen::Vector3d axis = cap_center.cross(h);
      if (axis.norm() > 1e-9) {
        best_axis = axis.normalized();
        best = (from * ExpQuat(best_axis * std::min(angle, AngleBetween(h, cap_center)))).normalized();
      } else {
        best = closest;
        best_axis = closest_axis;
      }
    }
    axis_prev = best_axis;
    if (tumble) visited.Add(best.conjugate() * field_dir);
    return best;
  };

  out.AddRest(std::min(config.initial_rest_s, total), q, p);
  while (out.duration_s_ < total - 1e-9) {
    const double remaining = total - out.duration_s_;
    const double length = config.pause_every_s > 0.0 ? std::min(config.pause_every_s, remaining)
                                                     : remaining;
    const int segments = static_cast<int>(std::lround(length / kKnotS));
    if (segments < 3) {  // too short to move smoothly: the tail is a rest
      out.AddRest(remaining, q, p);
      break;
    }
    Piece spline;
    spline.kind = Kind::kSpline;
    spline.dt = kKnotS;
    spline.t0 = out.duration_s_;
    spline.t1 = out.duration_s_ + segments * kKnotS;
    const int waypoints = segments - 2;
    spline.q.assign(3, q);
    for (int w = 0; w < waypoints; ++w) {
      Eigen::Quaterniond next = next_waypoint(spline.q.back());
      if (next.dot(spline.q.back()) < 0.0) next.coeffs() = -next.coeffs();
      spline.q.push_back(next);
    }
    spline.q.push_back(spline.q.back());
    spline.q.push_back(spline.q.back());
    const int n = static_cast<int>(spline.q.size());
    spline.d.assign(n, Eigen::Vector3d::Zero());
    for (int j = 1; j < n; ++j) spline.d[j] = LogQuat(spline.q[j - 1].conjugate() * spline.q[j]);

    // Position: the altitude moves to a new level (stairs, a lift) during some motion pieces;
    // small random excursions on top give the linear acceleration (scaled below).
    Eigen::Vector3d p_end = p;
    if (!tumble) {
      const double change = rng->Uniform();
      const double step = rng->Uniform(2.0, 4.0);
      const double sign = rng->Uniform() < 0.5 ? -1.0 : 1.0;
      if (change < 0.6) p_end.z() = std::clamp(p.z() + sign * step, -10.0, 10.0);
    }
    spline.p_base.resize(n);
    spline.p_jitter.assign(n, Eigen::Vector3d::Zero());
    for (int j = 0; j < n; ++j) {
      const double f = std::clamp((j - 2.0) / (n - 5.0), 0.0, 1.0);
      spline.p_base[j] = p + f * (p_end - p);
      if (!tumble && j >= 3 && j <= n - 4) spline.p_jitter[j] = rng->Normal3();
    }
    out.pieces_.push_back(spline);
    out.duration_s_ = spline.t1;
    q = spline.q.back();
    p = p_end;
    if (config.pause_every_s > 0.0 && out.duration_s_ < total - 1e-9) {
      out.AddRest(std::min(config.pause_s, total - out.duration_s_), q, p);
    }
  }

  // Scale the excursions so the RMS linear acceleration over the moving samples matches the
  // request: a = a_base + s * a_jitter, so the mean square is a quadratic in s.
  if (!tumble && config.linear_accel_m_s2 > 0.0) {
    double sbb = 0.0, sbj = 0.0, sjj = 0.0;
    long moving = 0;
    const long samples = std::lround(out.duration_s_ * config.rate_hz);
    for (long k = 0; k < samples; ++k) {
      const double t = k / config.rate_hz;
      if (out.PieceAt(t).kind != Kind::kSpline) continue;
      out.jitter_scale_ = 0.0;
      const MotionState base = out.Evaluate(t);
      out.jitter_scale_ = 1.0;
      const MotionState unit = out.Evaluate(t);
      const Eigen::Vector3d aj = unit.accel_earth - base.accel_earth;
      sbb += base.accel_earth.squaredNorm();
      sbj += base.accel_earth.dot(aj);
      sjj += aj.squaredNorm();
      ++moving;
    }
    out.jitter_scale_ = 0.0;
    const double target = config.linear_accel_m_s2 * config.linear_accel_m_s2 * moving;
    const double disc = sbj * sbj - sjj * (sbb - target);
    if (sjj > 0.0 && disc > 0.0) out.jitter_scale_ = std::max(0.0, (-sbj + std::sqrt(disc)) / sjj);
  }
  *profile = std::move(out);
  return Status::Ok();
}

const MotionProfile::Piece& MotionProfile::PieceAt(double t) const {
  auto it = std::upper_bound(pieces_.begin(), pieces_.end(), t,
                             [](double v, const Piece& p) { return v < p.t0; });
  return it == pieces_.begin() ? pieces_.front() : *(it - 1);
}

MotionState MotionProfile::Evaluate(double t) const {
  if (pieces_.empty()) return MotionState();
  t = std::clamp(t, 0.0, duration_s_);
  return EvaluatePiece(PieceAt(t), t);
}

MotionState MotionProfile::EvaluatePiece(const Piece& piece, double t) const {
  MotionState s;
  switch (piece.kind) {
    case Kind::kRest:
      s.q_earth_sensor = piece.q0;
      s.position_earth = piece.p0;
      return s;
    case Kind::kAxisRotation: {
      const double length = piece.t1 - piece.t0;
      const double u = std::clamp((t - piece.t0) / length, 0.0, 1.0);
      s.q_earth_sensor = piece.q0 * ExpQuat(piece.axis * (piece.angle * MinJerk(u)));
      s.omega_sensor = piece.axis * (piece.angle * MinJerkRate(u) / length);
      s.position_earth = piece.p0;
      return s;
    }
    case Kind::kSpline: {
      const int segments = static_cast<int>(piece.q.size()) - 3;
      const double tau = (t - piece.t0) / piece.dt;
      const int i = std::clamp(static_cast<int>(std::floor(tau)), 0, segments - 1);
      const double u = std::clamp(tau - i, 0.0, 1.0);
      double b[3], db[3];
      CumulativeBasis(u, b, db);
      const Eigen::Quaterniond a1 = ExpQuat(b[0] * piece.d[i + 1]);
      const Eigen::Quaterniond a2 = ExpQuat(b[1] * piece.d[i + 2]);
      const Eigen::Quaterniond a3 = ExpQuat(b[2] * piece.d[i + 3]);
      s.q_earth_sensor = piece.q[i] * a1 * a2 * a3;
      Eigen::Vector3d w = (db[0] / piece.dt) * piece.d[i + 1];
      w = a2.conjugate() * w + (db[1] / piece.dt) * piece.d[i + 2];
      w = a3.conjugate() * w + (db[2] / piece.dt) * piece.d[i + 3];
      s.omega_sensor = w;
      double pb[4], ddpb[4];
      StandardBasis(u, pb, ddpb);
      for (int j = 0; j < 4; ++j) {
        const Eigen::Vector3d cp = piece.p_base[i + j] + jitter_scale_ * piece.p_jitter[i + j];
        s.position_earth += pb[j] * cp;
        s.accel_earth += (ddpb[j] / (piece.dt * piece.dt)) * cp;
      }
      return s;
    }
  }
  return s;
}

}  // namespace trimlab::sim
