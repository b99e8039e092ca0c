// The accelerometer / gyroscope calibration pipeline (calib/imu_calibration.h): detection sweep,
// starting values, accelerometer fit, gyroscope fit, joint refinement with covariance,
// observability checks and the quality gate.
#include "trimlab/calib/imu_calibration.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "imu_internal.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using namespace imu_internal;  // NOLINT: this file is the pipeline of those pieces

constexpr double kDeg = trimlab::kRadPerDeg;
// Chi-square, 3 degrees of freedom, upper 0.1 %: the likelihood-ratio threshold for adding the
// quadratic temperature terms of one sensor (3 coefficients).
constexpr double kChi2Dof3P001 = 16.266;

std::string Num(double v, int digits = 4) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
  return buf;
}

std::string Join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < parts.size(); ++i) out += (i ? sep : "") + parts[i];
  return out;
}

Status ValidateOptions(const ImuCalibrationOptions& o) {
  auto bad = [](const std::string& m) { return Status::InvalidInput(m); };
  if (!(o.rest_seconds > 0.0)) return bad("--rest-s must be positive");
  if (!(o.window_seconds > 0.0) || !std::isfinite(o.window_seconds)) {
    return bad("the detection window must be positive");
  }
  if (!(o.integration_margin_seconds >= 0.0) || !(o.grow_sigmas >= 0.0)) {
    return bad("the integration margin and the growing threshold must not be negative");
  }
  if (!(o.gravity > 0.0) || !std::isfinite(o.gravity)) return bad("--gravity must be positive");
  if (o.threshold_multipliers.empty()) return bad("no threshold multipliers to sweep");
  for (double k : o.threshold_multipliers) {
    if (!(k > 0.0)) return bad("threshold multipliers must be positive");
  }
  if (o.min_poses < 1 || o.warn_poses < o.min_poses) {
    return bad("pose limits must satisfy 1 <= refuse <= warn");
  }
  if (!(o.max_misalignment_deg > 0.0) || !(o.scale_tolerance > 0.0)) {
    return bad("the plausible ranges must be positive");
  }
  if (o.accel_nominal_scale < 0.0 || o.gyro_nominal_scale < 0.0) {
    return bad("nominal scales must not be negative");
  }
  TRIMLAB_RETURN_IF_ERROR(CheckLossScale(o.loss.scale));
  if (o.temp_max_order < 1 || o.temp_max_order > 2) {
    return bad("the temperature order must be 1 or 2");
  }
  if (o.fixture == ImuFixture::kPoseFile && o.fixture_directions.size() < 4) {
    return bad("a pose file needs at least 4 poses (the fixture fit has 12 parameters, 3 "
               "equations per pose)");
  }
  for (const auto& u : o.fixture_directions) {
    if (!(u.norm() > 0.0) || !u.allFinite()) return bad("pose file: zero or invalid direction");
  }
  if (!o.fixture_intervals.empty() && o.fixture_intervals.size() != o.fixture_directions.size()) {
    return bad("pose file: one interval per direction is needed");
  }
  if (!(o.max_sigma_fraction > 0.0) || !std::isfinite(o.accel_nominal_scale) ||
      !std::isfinite(o.gyro_nominal_scale)) {
    return bad("the plausible ranges must be positive numbers");
  }
  return Status::Ok();
}

// ---- fixture pose assignment

const char* AxisName(int axis, bool positive) {
  static const char* names[2][3] = {{"-x", "-y", "-z"}, {"+x", "+y", "+z"}};
  return names[positive ? 1 : 0][axis];
}

// With the pose file's intervals: each detected static interval overlaps its pose's.
Status CheckFixtureIntervals(const ImuCalibrationOptions& o, const std::vector<StaticInterval>& iv) {
  if (o.fixture_intervals.empty()) return Status::Ok();
  for (std::size_t k = 0; k < iv.size() && k < o.fixture_intervals.size(); ++k) {
    const auto& [start, end] = o.fixture_intervals[k];
    if (iv[k].t_end >= start && iv[k].t_begin <= end) continue;
    const std::string where =
        k < o.fixture_lines.size() ? o.fixture_name + ":" + std::to_string(o.fixture_lines[k])
                                   : o.fixture_name;
    return Status::InvalidInput(where + ": pose " + std::to_string(k + 1) + " (" + Num(start, 6) +
                                " - " + Num(end, 6) + " s) does not overlap static interval " +
                                std::to_string(k + 1) + " found at t = " + Num(iv[k].t_begin, 6) +
                                " .. " + Num(iv[k].t_end, 6) +
                                " s: check the pose times or the order of the rows");
  }
  return Status::Ok();
}

Status AssignFixture(const ImuCalibrationOptions& o, const std::vector<StaticInterval>& iv,
                     std::vector<Eigen::Vector3d>* up) {
  up->clear();
  if (o.fixture == ImuFixture::kPoseFile) {
    if (iv.size() != o.fixture_directions.size()) {
      return Status::InvalidInput("found " + std::to_string(iv.size()) +
                                  " static intervals (the initial rest included) but the pose "
                                  "file lists " +
                                  std::to_string(o.fixture_directions.size()) + " poses");
    }
    for (const auto& u : o.fixture_directions) up->push_back(u.normalized());
    return CheckFixtureIntervals(o, iv);
  }
  // Six positions: the mid-range of the means per axis is close to the offset; each pose reads
  // about +-g on one axis and about 0 on the others.
  Eigen::Vector3d lo = iv.front().accel_mean, hi = lo;
  for (const auto& i : iv) {
    lo = lo.cwiseMin(i.accel_mean);
    hi = hi.cwiseMax(i.accel_mean);
  }
  const Eigen::Vector3d center = 0.5 * (lo + hi);
  bool seen[2][3] = {{false, false, false}, {false, false, false}};
  for (const auto& i : iv) {
    const Eigen::Vector3d d = i.accel_mean - center;
    int j = 0;
    d.cwiseAbs().maxCoeff(&j);
    double others = 0.0;
    for (int k = 0; k < 3; ++k) {
      if (k != j) others = std::max(others, std::fabs(d[k]));
    }
    if (!(std::fabs(d[j]) > 3.0 * others)) {
      return Status::InvalidInput("the static interval at t = " + Num(i.t_begin, 5) + " .. " +
                                  Num(i.t_end, 5) +
                                  " s is not one of the six positions (gravity is not along one "
                                  "fixture axis)");
    }
    const bool pos = d[j] > 0.0;
    seen[pos ? 1 : 0][j] = true;
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    u[j] = pos ? 1.0 : -1.0;
    up->push_back(u);
  }
  std::vector<std::string> missing;
  for (int axis = 0; axis < 3; ++axis) {
    for (int pos = 1; pos >= 0; --pos) {
      if (!seen[pos][axis]) missing.push_back(AxisName(axis, pos == 1));
    }
  }
  if (!missing.empty()) {
    return Status::InvalidInput("six-position capture without the pose(s) " +
                                Join(missing, ", ") + " up (found " +
                                std::to_string(iv.size()) + " static intervals)");
  }
  return Status::Ok();
}

// ---- accelerometer stage at one multiplier

struct AccelStage {
  std::vector<StaticInterval> intervals;
  Normalization norm;
  FitData data;
  FitState state;
  FitSummary summary;
  bool ellipsoid = false;
};

Status PrepareAccel(const WindowStats& st, const ImuCalibrationOptions& o,
                    std::vector<StaticInterval> intervals, bool with_temp, double temp_ref,
                    int temp_order, AccelStage* stage) {
  *stage = AccelStage();
  stage->intervals = std::move(intervals);
  const auto& iv = stage->intervals;
  std::vector<Eigen::Vector3d> means, up;
  for (const auto& i : iv) means.push_back(i.accel_mean);
  const bool fixture = o.fixture != ImuFixture::kNone;
  if (fixture) TRIMLAB_RETURN_IF_ERROR(AssignFixture(o, iv, &up));

  Eigen::Matrix3d u = Eigen::Matrix3d::Identity(), q = Eigen::Matrix3d::Identity();
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  if (fixture) {
    std::vector<Eigen::Vector3d> g_up;
    for (const auto& d : up) g_up.push_back(o.gravity * d);
    Eigen::Matrix3d m;
    if (!FitFixtureLinear(means, g_up, &m, &offset)) {
      return Status::InvalidInput("the fixture poses do not determine the accelerometer (the "
                                  "expected directions must span all three axes)");
    }
    // m = Q R, R upper triangular with a positive diagonal (= Ta Ka), Q = R_fixture_body.
    Eigen::HouseholderQR<Eigen::Matrix3d> qr(m);
    Eigen::Matrix3d r = qr.matrixQR().triangularView<Eigen::Upper>();
    q = qr.householderQ();
    for (int k = 0; k < 3; ++k) {
      if (r(k, k) < 0.0) {
        r.row(k) *= -1.0;
        q.col(k) *= -1.0;
      }
    }
    if (q.determinant() < 0.0) {
      return Status::InvalidInput("the expected pose directions and the accelerometer axes differ "
                                  "in handedness (is one axis of the pose file inverted?)");
    }
    u = r;
  } else {
    stage->ellipsoid = FitEllipsoid(means, o.gravity, &u, &offset);
    if (!stage->ellipsoid) {
      double radius = 0.0;
      if (!FitSphere(means, &offset, &radius)) {
        return Status::InvalidInput("the static intervals' means do not determine a sphere");
      }
      u = Eigen::Matrix3d::Identity() * (o.gravity / radius);
    }
  }
  Normalization& n = stage->norm;
  n.center = offset;
  n.scale = u.diagonal().cwiseAbs();
  const Eigen::Matrix3d t0 = u * n.scale.cwiseInverse().asDiagonal();
  FitState& s = stage->state;
  s.accel[6] = t0(0, 1);
  s.accel[7] = t0(0, 2);
  s.accel[8] = t0(1, 2);
  s.accel_temp_order = with_temp ? temp_order : 0;
  if (fixture) {
    const Vec3<double> rv = RotationMatrixToRotationVector(Mat3<double>(q));
    for (int k = 0; k < 3; ++k) s.rotation[k] = rv[k];
  }
  FitData& d = stage->data;
  d.gravity = o.gravity;
  d.fixture = fixture;
  d.with_temperature = with_temp;
  d.loss = o.loss;
  d.accel_sigma = n.scale.cwiseProduct(st.accel_sigma);
  for (std::size_t k = 0; k < iv.size(); ++k) {
    FitInterval fi;
    fi.accel = n.Apply(iv[k].accel_mean);
    fi.n = static_cast<double>(iv[k].samples());
    fi.temp_delta = with_temp ? iv[k].temp - temp_ref : 0.0;
    if (fixture) fi.expected_up = up[k];
    d.intervals.push_back(fi);
  }
  stage->summary = FitAccel(d, &s);
  if (!stage->summary.converged) {
    return Status::InvalidInput("the accelerometer fit did not converge: " +
                                stage->summary.message);
  }
  return Status::Ok();
}

// ---- observability of the accelerometer

struct PoseSpread {
  int distinct = 0;
  double min_eigen = 0;
};

PoseSpread Spread(const std::vector<Eigen::Vector3d>& dirs, double distinct_deg) {
  std::vector<Eigen::Vector3d> reps;
  const double cos_lim = std::cos(distinct_deg * kDeg);
  for (const auto& u : dirs) {
    bool near = false;
    for (const auto& r : reps) near = near || u.dot(r) > cos_lim;
    if (!near) reps.push_back(u);
  }
  PoseSpread out;
  out.distinct = static_cast<int>(reps.size());
  if (reps.empty()) return out;
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (const auto& r : reps) s += r * r.transpose();
  s /= static_cast<double>(reps.size());
  out.min_eigen = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(s).eigenvalues().minCoeff();
  return out;
}

std::string RecordAdvice(const ImuCalibrationOptions& o) {
  return "record: the sensor still for " + Num(o.rest_seconds) +
         " s, then at least " + std::to_string(o.warn_poses) +
         " (36 recommended) different orientations spread over the whole sphere, each held "
         "still for 2-4 s, turning the sensor about all three of its axes in between";
}

// ---- gyroscope segments

void BuildSegments(const Signals& s, const std::vector<StaticInterval>& iv,
                   const Normalization& gn, bool with_temp, double temp_ref,
                   std::size_t margin, FitData* d) {
  d->segments.clear();
  for (std::size_t k = 0; k + 1 < iv.size(); ++k) {
    FitSegment seg;
    seg.from = k;
    seg.first = iv[k].end - 1 - std::min(margin, (iv[k].end - iv[k].begin) / 2);
    seg.last = iv[k + 1].begin + std::min(margin, (iv[k + 1].end - iv[k + 1].begin) / 2);
    // One extra sample on each side (when there is one) for the cubic midpoint interpolation.
    const std::size_t lo = seg.first > 0 ? seg.first - 1 : seg.first;
    const std::size_t hi = std::min(seg.last + 1, s.n - 1);
    const std::size_t m = hi - lo + 1;
    std::vector<double> t(m), raw(3 * m), mid(3 * (m - 1));
    for (std::size_t i = 0; i < m; ++i) {
      t[i] = s.t[lo + i];
      const Eigen::Vector3d g = gn.Apply(s.gyro[lo + i]);
      for (int a = 0; a < 3; ++a) raw[3 * i + a] = g[a];
    }
    RawMidpoints(t.data(), raw.data(), m, mid.data());
    const std::size_t off = seg.first - lo, count = seg.last - seg.first + 1;
    seg.raw.assign(raw.begin() + 3 * off, raw.begin() + 3 * (off + count));
    seg.raw_mid.assign(mid.begin() + 3 * off, mid.begin() + 3 * (off + count - 1));
    double temp_sum = 0.0;
    for (std::size_t i = 0; i + 1 < count; ++i) {
      const double dt = s.t[seg.first + i + 1] - s.t[seg.first + i];
      seg.dt.push_back(dt);
      seg.sum_dt2 += dt * dt;
      const Eigen::Vector3d w0 = gn.Apply(s.gyro[seg.first + i]);
      const Eigen::Vector3d w1 = gn.Apply(s.gyro[seg.first + i + 1]);
      seg.raw_rotation += 0.5 * (w0 + w1) * dt;
    }
    if (with_temp) {
      for (std::size_t i = seg.first; i <= seg.last; ++i) temp_sum += s.temp[i];
      seg.temp_delta = temp_sum / static_cast<double>(count) - temp_ref;
    }
    d->segments.push_back(std::move(seg));
  }
}

// Weighted polynomial fit of one gyro axis' static means against temperature: chi-square of
// order 1 and 2, and the coefficients.
struct TempPoly {
  double chi2[3] = {0, 0, 0};
  Eigen::Vector3d coef[3] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
};

TempPoly GyroTempPoly(const FitData& d, int axis) {
  TempPoly out;
  for (int order = 1; order <= 2; ++order) {
    const int np = order + 1;
    Eigen::MatrixXd a(d.intervals.size(), np);
    Eigen::VectorXd y(d.intervals.size());
    for (std::size_t i = 0; i < d.intervals.size(); ++i) {
      const double w = std::sqrt(d.intervals[i].n) / d.gyro_sigma[axis];
      const double x = d.intervals[i].temp_delta;
      for (int k = 0; k < np; ++k) a(i, k) = w * std::pow(x, k);
      y[i] = w * d.intervals[i].gyro[axis];
    }
    const Eigen::VectorXd c = a.colPivHouseholderQr().solve(y);
    out.chi2[order] = (a * c - y).squaredNorm();
    out.coef[order] = Eigen::Vector3d::Zero();
    out.coef[order].head(np) = c;
  }
  return out;
}

// Effective rotation per body axis: sqrt(sum over motions of (theta_axis^2 (1 - u_axis^2))), the
// rotation about an axis that changes the gravity direction (what the residuals can see). theta
// is the summed starting-scale rate of each motion (a rotation vector for turns about a fixed
// axis, close enough for a coverage check).
Eigen::Vector3d RotationCoverage(const FitData& d, const FitState& s) {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (const auto& seg : d.segments) {
    const Eigen::Vector3d& theta = seg.raw_rotation;
    Eigen::Vector3d u = BodyDirection(d, s, seg.from) + BodyDirection(d, s, seg.from + 1);
    if (u.norm() > 0.0) u.normalize();
    for (int k = 0; k < 3; ++k) acc[k] += theta[k] * theta[k] * (1.0 - u[k] * u[k]);
  }
  return acc.cwiseSqrt() / kDeg;
}

// ---- results in physical units

const char* kAxes = "xyz";

void AddParam(std::vector<ImuParameter>* out, std::string name, std::string unit, double value,
              double sigma) {
  out->push_back(ImuParameter{std::move(name), std::move(unit), value, sigma});
}

double Sig(double var, double factor) { return std::sqrt(std::max(var, 0.0) * factor); }

struct SensorUnits {
  std::string raw, calibrated;
};

// Physical parameters of one sensor from its normalized state and covariance.
void PhysicalParams(const Normalization& n, const double* p, int np, const Eigen::MatrixXd& cov,
                    const double* temp, const Eigen::MatrixXd& temp_cov, int temp_order,
                    double factor, const SensorUnits& u, std::vector<ImuParameter>* out) {
  for (int k = 0; k < 3; ++k) {
    AddParam(out, std::string("offset_") + kAxes[k], u.raw, n.center[k] + p[k] / n.scale[k],
             Sig(cov(k, k), factor) / n.scale[k]);
  }
  const std::string scale_unit = u.raw == u.calibrated ? "1" : u.calibrated + " per " + u.raw;
  for (int k = 0; k < 3; ++k) {
    AddParam(out, std::string("scale_") + kAxes[k], scale_unit, (1.0 + p[3 + k]) * n.scale[k],
             Sig(cov(3 + k, 3 + k), factor) * n.scale[k]);
  }
  // Misalignment terms: T(r, c), named by row and column axis.
  const int rows_accel[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  const int rows_gyro[6][2] = {{0, 1}, {0, 2}, {1, 0}, {1, 2}, {2, 0}, {2, 1}};
  const int nm = np == kAccelParams ? 3 : 6;
  for (int k = 0; k < nm; ++k) {
    const int* rc = np == kAccelParams ? rows_accel[k] : rows_gyro[k];
    AddParam(out, std::string("misalignment_") + kAxes[rc[0]] + kAxes[rc[1]], "rad", p[6 + k],
             Sig(cov(6 + k, 6 + k), factor));
  }
  for (int order = 1; order <= temp_order; ++order) {
    const std::string unit = u.raw + (order == 1 ? "/degC" : "/degC^2");
    for (int k = 0; k < 3; ++k) {
      const int idx = 3 * (order - 1) + k;
      AddParam(out, std::string("offset_") + kAxes[k] + "_c" + std::to_string(order), unit,
               temp[idx] / n.scale[k], Sig(temp_cov(idx, idx), factor) / n.scale[k]);
    }
  }
}

SensorTrim<double> PhysicalTrim(const Normalization& n, const Eigen::Matrix3d& model_matrix,
                                const double* p, const double* temp, int temp_order,
                                double temp_ref, const Eigen::Matrix3d& r_front) {
  SensorTrim<double> t;
  t.present = true;
  t.matrix = r_front * model_matrix * n.scale.asDiagonal();
  t.offset = n.center + Eigen::Vector3d(p[0], p[1], p[2]).cwiseQuotient(n.scale);
  t.temp_order = temp != nullptr ? temp_order : 0;
  t.temp_ref = temp_ref;
  if (temp != nullptr) {
    for (int k = 0; k < 3; ++k) {
      if (temp_order >= 1) t.temp_coeffs(k, 0) = temp[k] / n.scale[k];
      if (temp_order >= 2) t.temp_coeffs(k, 1) = temp[3 + k] / n.scale[k];
    }
  }
  return t;
}

double Rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

// ---- the pipeline's stages

// What the stages share: the inputs, the signals and detection, the chosen accelerometer stage
// and the gyroscope's normalisation, with a clock for the per-stage times.
struct ImuRun {
  ImuRun(const Capture& c, const ImuCalibrationOptions& options, ImuCalibrationResult* r)
      : capture(c), o(options), out(r) {}
  const Capture& capture;
  const ImuCalibrationOptions& o;
  ImuCalibrationResult* out;
  Signals s;
  WindowStats st;
  double rate = 0;
  bool fit_gyro = false, fixture = false, with_temp = false;
  double temp_ref = 0;
  AccelStage a;                        // the sweep's best accelerometer fit, then the final state
  std::vector<Eigen::Vector3d> dirs;   // body gravity direction per interval (starting fit)
  double sphere_radius = 0;
  Eigen::Vector3d sphere_center = Eigen::Vector3d::Zero();
  Normalization gn;                    // the gyroscope's change of variables
  FitState before_gyro_state;          // the "before" of the gyroscope residuals
  Covariances cov;
  double accel_factor = 1, gyro_factor = 1;
  std::chrono::steady_clock::time_point start, mark;

  void Stage(const char* name) {
    const auto now = std::chrono::steady_clock::now();
    out->stage_ms.emplace_back(name, std::chrono::duration<double, std::milli>(now - mark).count());
    mark = now;
  }
  const std::string& source() const { return capture.source; }
};

// Options, signals, window statistics and the temperature decision (made on the whole capture;
// the sweep uses order 1 when it is on).
Status PrepareRun(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  ImuCalibrationResult* out = run->out;
  out->fixture = o.fixture;
  TRIMLAB_RETURN_IF_ERROR(ValidateOptions(o));
  TRIMLAB_RETURN_IF_ERROR(ExtractSignals(run->capture, o.fit_gyro, &run->s));
  const Signals& s = run->s;
  run->fit_gyro = o.fit_gyro && s.has_gyro;
  run->fixture = o.fixture != ImuFixture::kNone;
  run->rate = run->capture.SampleRateHz();
  out->sample_rate_hz = run->rate;
  TRIMLAB_RETURN_IF_ERROR(
      ComputeWindowStats(s, run->rate, o, &run->st).WithPrefix(run->source()));
  out->accel_noise = run->st.accel_sigma;
  out->gyro_noise = run->st.gyro_sigma;
  double temp_min = 0, temp_max = 0;
  if (!s.temp.empty()) {
    temp_min = *std::min_element(s.temp.begin(), s.temp.end());
    temp_max = *std::max_element(s.temp.begin(), s.temp.end());
  }
  run->with_temp = !s.temp.empty() && temp_max - temp_min > o.temp_min_span_c;
  run->temp_ref = run->with_temp ? std::round(5.0 * (temp_min + temp_max)) / 10.0 : 0.0;
  out->temp_span_c = temp_max - temp_min;
  run->Stage("window statistics");
  return Status::Ok();
}

// The message when no multiplier of the sweep gave a usable accelerometer fit.
Status SweepFailure(const ImuRun& run, int needed, const std::string& last_error) {
  std::vector<std::string> found;
  int most = 0;
  for (const auto& t : run.out->sweep) {
    found.push_back(std::to_string(t.intervals) + " at " + Num(t.multiplier) + "x");
    most = std::max(most, t.intervals);
  }
  std::string msg = run.source() + ": too few usable static intervals: the detector found " +
                    Join(found, ", ") + " the rest variance (the initial rest included)";
  if (most >= needed && !last_error.empty()) {
    msg += "; " + last_error;
  } else if (run.fixture) {
    msg += "; the fixture fit needs at least 4 poses";
  } else {
    msg += "; the accelerometer has 9 parameters and one equation per pose, so at least " +
           std::to_string(run.o.min_poses) + " distinct poses are needed. " + RecordAdvice(run.o);
  }
  return Status::InvalidInput(msg);
}

// The detection sweep: the static intervals at every multiplier, an accelerometer fit on each,
// keeping the lowest cost per degree of freedom (more intervals on a tie).
Status SweepThresholds(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  const int needed = run->fixture ? 4 : o.min_poses;
  bool have_best = false;
  std::string last_error;
  for (double k : o.threshold_multipliers) {
    ThresholdTrial trial;
    trial.multiplier = k;
    trial.threshold = k * run->st.rest_accel_var;
    std::vector<StaticInterval> iv = DetectIntervals(run->s, run->st, run->rate, o, k);
    trial.intervals = static_cast<int>(iv.size());
    if (trial.intervals >= needed) {
      AccelStage stage;
      const Status fit =
          PrepareAccel(run->st, o, std::move(iv), run->with_temp, run->temp_ref, 1, &stage);
      if (fit.ok()) {
        trial.fitted = true;
        trial.cost_per_dof = stage.summary.per_dof();
        const double best = run->a.summary.per_dof();
        if (!have_best || trial.cost_per_dof < best ||
            (trial.cost_per_dof == best && stage.intervals.size() > run->a.intervals.size())) {
          run->a = std::move(stage);
          have_best = true;
          run->out->chosen_multiplier = k;
        }
      } else {
        last_error = fit.message();
      }
    }
    run->out->sweep.push_back(trial);
  }
  if (!have_best) return SweepFailure(*run, needed, last_error);
  run->out->intervals = run->a.intervals;
  run->Stage("detection sweep with accelerometer fits");
  return Status::Ok();
}

// Clipped samples, with each pose's norm residual after the fit (tells a clipped pose of a
// sub-count-quiet sensor from one that merely sits on one count).
Status CheckClipping(const ImuRun& run) {
  const FitData& d = run.a.data;
  const FitState& state = run.a.state;
  std::vector<double> outliers;
  const Eigen::Vector3d var = d.accel_sigma.cwiseAbs2();
  for (const FitInterval& fi : d.intervals) {
    const Eigen::Vector3d acc = ApplyAccelModel<double>(
        state.accel, run.with_temp ? state.accel_temp : nullptr, fi.temp_delta, fi.accel);
    const Eigen::Vector3d u = acc.normalized();
    outliers.push_back(std::fabs(acc.norm() - run.o.gravity) /
                       std::sqrt(u.cwiseAbs2().dot(var) / fi.n));
  }
  return CheckSaturation(run.s, run.a.intervals, run.st.accel_sigma_unfloored, outliers)
      .WithPrefix(run.source());
}

// Enough distinct, well spread poses (multi-position mode); warnings when they are weak.
Status CheckPoseObservability(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  ImuCalibrationResult* out = run->out;
  const FitData& d = run->a.data;
  run->dirs.clear();
  for (std::size_t i = 0; i < d.intervals.size(); ++i) {
    run->dirs.push_back(BodyDirection(d, run->a.state, i));
  }
  const PoseSpread spread = Spread(run->dirs, o.distinct_pose_deg);
  out->distinct_poses = spread.distinct;
  out->pose_spread = spread.min_eigen;
  if (run->fixture) return Status::Ok();
  if (spread.distinct < o.min_poses) {
    return Status::InvalidInput(
        run->source() + ": only " + std::to_string(spread.distinct) +
        " distinct poses (directions closer than " + Num(o.distinct_pose_deg) +
        " deg count once) among " + std::to_string(d.intervals.size()) +
        " static intervals; the accelerometer's 9 parameters need at least " +
        std::to_string(o.min_poses) + ". " + RecordAdvice(o));
  }
  if (spread.min_eigen < 0.02) {
    return Status::InvalidInput(run->source() + ": the poses lie nearly in one plane (spread " +
                                Num(spread.min_eigen, 2) +
                                ", a full sphere gives 0.33): the scale along the missing "
                                "direction cannot be found. " + RecordAdvice(o));
  }
  if (spread.distinct < o.warn_poses) {
    out->warnings.push_back("only " + std::to_string(spread.distinct) +
                            " distinct poses: the fit works from 9 but is weak below " +
                            std::to_string(o.warn_poses) + " (36 recommended)");
  }
  if (spread.min_eigen < 0.1) {
    out->warnings.push_back("the poses cover the sphere unevenly (spread " +
                            Num(spread.min_eigen, 2) +
                            ", a full sphere gives 0.33): expect larger sigmas");
  }
  if (!run->a.ellipsoid) {
    out->notes.push_back("the ellipsoid starting value failed; started from a sphere fit");
  }
  return Status::Ok();
}

// The accelerometer's temperature order (1, or 2 when the likelihood-ratio test asks for it), and
// whether its raw values are counts.
void AccelTemperatureAndUnits(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  ImuCalibrationResult* out = run->out;
  FitState& state = run->a.state;
  if (run->with_temp) {
    out->temperature_used = true;
    out->temp_ref_c = run->temp_ref;
    state.accel_temp_order = 1;
    if (o.temp_max_order >= 2) {
      FitState two = state;
      two.accel_temp_order = 2;
      const FitSummary s2 = FitAccel(run->a.data, &two);
      if (s2.converged && run->a.summary.chi2 - s2.chi2 > kChi2Dof3P001) {
        state = two;
        run->a.summary = s2;
      }
    }
    out->accel_temp_order = state.accel_temp_order;
  }
  std::vector<Eigen::Vector3d> means;
  for (const auto& iv : run->a.intervals) means.push_back(iv.accel_mean);
  if (!FitSphere(means, &run->sphere_center, &run->sphere_radius)) run->sphere_radius = 0.0;
  if (o.accel_units == RawUnits::kAuto) {
    const std::string unit = run->capture.UnitOf("ax");
    out->accel_counts = unit.find("count") != std::string::npos ||
                        !(std::fabs(run->sphere_radius / o.gravity - 1.0) < 0.25 &&
                          run->sphere_center.norm() < 0.25 * o.gravity);
  } else {
    out->accel_counts = o.accel_units == RawUnits::kCounts;
  }
}

// Refuses motions that hardly rotate the sensor about one of its axes.
Status CheckRotationCoverage(const ImuRun& run) {
  const Eigen::Vector3d& cov_deg = run.out->rotation_coverage_deg;
  const double need = run.o.min_axis_rotation_deg;
  if (cov_deg.minCoeff() >= need) return Status::Ok();
  std::vector<std::string> weak;
  for (int k = 0; k < 3; ++k) {
    if (cov_deg[k] < need) weak.push_back(std::string(1, kAxes[k]));
  }
  return Status::InvalidInput(
      run.source() + ": the motions between the poses hardly rotate the sensor about its " +
      Join(weak, " and ") + " axis (effective rotation x " + Num(cov_deg.x(), 3) + ", y " +
      Num(cov_deg.y(), 3) + ", z " + Num(cov_deg.z(), 3) + " deg; at least " + Num(need, 3) +
      " deg about each axis, away from gravity, is needed for the gyroscope's scale and "
      "misalignment): turn the sensor about every one of its axes between the poses, or pass "
      "--nogyro to calibrate the accelerometer alone");
}

// Gyroscope starting values: bias from the rest, one common scale from the gravity turns; the
// motions as fit segments; whether its raw values are counts; the rotation coverage.
Status GyroStart(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  ImuCalibrationResult* out = run->out;
  FitData& d = run->a.data;
  Normalization& gn = run->gn;
  gn.center = run->st.rest_gyro_bias;
  gn.scale = Eigen::Vector3d::Ones();
  const auto margin = static_cast<std::size_t>(std::lround(o.integration_margin_seconds * run->rate));
  BuildSegments(run->s, run->a.intervals, gn, run->with_temp, run->temp_ref, margin, &d);
  std::vector<Eigen::Vector3d> rot, from, to;
  for (const auto& seg : d.segments) {
    rot.push_back(seg.raw_rotation);
    from.push_back(run->dirs[seg.from]);
    to.push_back(run->dirs[seg.from + 1]);
  }
  const double lambda = GyroScaleGuess(rot, from, to);
  if (!(lambda > 0.0)) {
    return Status::InvalidInput(run->source() +
                                ": no motion between the static intervals turns gravity by "
                                "more than 20 deg, so the gyroscope scale cannot be found. " +
                                RecordAdvice(o) + " (or pass --nogyro)");
  }
  gn.scale = Eigen::Vector3d::Constant(lambda);
  BuildSegments(run->s, run->a.intervals, gn, run->with_temp, run->temp_ref, margin, &d);
  d.gyro_sigma = gn.scale.cwiseProduct(run->st.gyro_sigma);
  for (std::size_t i = 0; i < d.intervals.size(); ++i) {
    d.intervals[i].gyro = gn.Apply(run->a.intervals[i].gyro_mean);
  }
  if (o.gyro_units == RawUnits::kAuto) {
    const std::string unit = run->capture.UnitOf("gx");
    out->gyro_counts = unit.find("count") != std::string::npos ||
                       !(std::fabs(lambda - 1.0) < 0.25 && run->st.rest_gyro_bias.norm() < 0.5);
  } else {
    out->gyro_counts = o.gyro_units == RawUnits::kCounts;
  }
  // "Before": the uncalibrated gyroscope (SI) or the common starting scale (counts).
  run->before_gyro_state = run->a.state;
  if (!out->gyro_counts) {
    for (int k = 0; k < 3; ++k) run->before_gyro_state.gyro[3 + k] = 1.0 / lambda - 1.0;
  }
  out->rotation_coverage_deg = RotationCoverage(d, run->a.state);
  return CheckRotationCoverage(*run);
}

// Temperature terms of the gyroscope from the static means, then its own fit (skipped with the
// joint refinement, which starts from the same values and converges as fast).
Status GyroTemperatureAndFit(ImuRun* run) {
  FitData& d = run->a.data;
  FitState& state = run->a.state;
  if (run->with_temp) {
    TempPoly polys[3];
    double gain = 0.0;
    for (int k = 0; k < 3; ++k) {
      polys[k] = GyroTempPoly(d, k);
      gain += polys[k].chi2[1] - polys[k].chi2[2];
    }
    state.gyro_temp_order = run->o.temp_max_order >= 2 && gain > kChi2Dof3P001 ? 2 : 1;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& c = polys[k].coef[state.gyro_temp_order];
      state.gyro[k] = c[0];
      state.gyro_temp[k] = c[1];
      state.gyro_temp[3 + k] = c[2];
    }
    run->out->gyro_temp_order = state.gyro_temp_order;
  }
  const FitSummary g =
      run->o.joint_refinement ? FitSummary{true, 0, 0, ""} : FitGyro(d, &state);
  if (!g.converged) {
    return Status::InvalidInput(run->source() + ": the gyroscope fit did not converge: " +
                                g.message);
  }
  return Status::Ok();
}

// The joint refinement (or the sequential fit when it does not converge), the covariance and
// the variance factors.
void JointRefinement(ImuRun* run) {
  ImuCalibrationResult* out = run->out;
  FitState& state = run->a.state;
  const FitState sequential = state;
  JointSummary joint = FitJoint(run->a.data, run->fit_gyro, run->o.joint_refinement, &state, &run->cov);
  if (!joint.total.converged) {
    state = sequential;
    joint = FitJoint(run->a.data, run->fit_gyro, /*solve=*/false, &state, &run->cov);
    out->warnings.push_back("the joint refinement did not converge; kept the sequential fit");
  }
  out->linearizations = joint.linearizations;
  if (!run->cov.ok) {
    out->warnings.push_back("the covariance could not be computed (rank-deficient problem): "
                            "sigmas are zero");
  }
  out->accel_cost_per_dof = joint.accel_dof > 0 ? joint.accel_chi2 / joint.accel_dof : 0.0;
  out->gyro_cost_per_dof = joint.gyro_dof > 0 ? joint.gyro_chi2 / joint.gyro_dof : 0.0;
  run->accel_factor = std::max(1.0, out->accel_cost_per_dof);
  run->gyro_factor = std::max(1.0, out->gyro_cost_per_dof);
  out->variance_factor = std::max(run->accel_factor, run->fit_gyro ? run->gyro_factor : 1.0);
  if (out->accel_cost_per_dof > 4.0) {
    out->notes.push_back("accelerometer residuals are " + Num(std::sqrt(out->accel_cost_per_dof), 3) +
                         " times the noise the rest period predicts (unmodelled effects or not "
                         "quite still poses); its sigmas are scaled up accordingly");
  }
  if (run->fit_gyro && out->gyro_cost_per_dof > 4.0) {
    out->notes.push_back("gyroscope residuals are " + Num(std::sqrt(out->gyro_cost_per_dof), 3) +
                         " times the noise the rest period predicts; its sigmas are scaled up "
                         "accordingly");
  }
  run->Stage("joint refinement and covariance");
}

// Scale and misalignment of one sensor's model matrix (columns divided by 1 + scale term).
void SplitModel(const Eigen::Matrix3d& model, const double* p, const Normalization& n,
                Eigen::Matrix3d* misalignment, Eigen::Vector3d* scale) {
  Eigen::Matrix3d t = model;
  for (int k = 0; k < 3; ++k) {
    (*scale)[k] = (1.0 + p[3 + k]) * n.scale[k];
    t.col(k) /= (1.0 + p[3 + k]);
  }
  *misalignment = t;
}

// The trims and named parameters in physical units.
void PhysicalResults(ImuRun* run) {
  ImuCalibrationResult* out = run->out;
  const FitState& state = run->a.state;
  const Normalization& an = run->a.norm;
  const SensorUnits au{out->accel_counts ? "counts" : "m/s^2", "m/s^2"};
  const SensorUnits gu{out->gyro_counts ? "counts" : "rad/s", "rad/s"};
  const Eigen::Matrix3d r_fb =
      run->fixture ? Eigen::Matrix3d(RotationVectorToMatrix(
                         Vec3<double>(state.rotation[0], state.rotation[1], state.rotation[2])))
                   : Eigen::Matrix3d::Identity();
  out->r_fixture_body = r_fb;
  const double* accel_temp = run->with_temp ? state.accel_temp : nullptr;
  out->accel = PhysicalTrim(an, AccelMatrix(state.accel), state.accel, accel_temp,
                            state.accel_temp_order, run->temp_ref, r_fb);
  SplitModel(AccelMatrix(state.accel), state.accel, an, &out->accel_misalignment, &out->accel_scale);
  PhysicalParams(an, state.accel, kAccelParams, run->cov.accel, state.accel_temp,
                 run->cov.accel_temp, run->with_temp ? state.accel_temp_order : 0,
                 run->accel_factor, au, &out->accel_params);
  if (run->fixture) {
    for (int k = 0; k < 3; ++k) {
      AddParam(&out->fixture_params, std::string("rotation_") + kAxes[k], "rad",
               state.rotation[k], Sig(run->cov.rotation(k, k), run->accel_factor));
    }
  }
  if (!run->fit_gyro) return;
  out->gyro_fitted = true;
  const double* gyro_temp = run->with_temp ? state.gyro_temp : nullptr;
  out->gyro = PhysicalTrim(run->gn, GyroMatrix(state.gyro), state.gyro, gyro_temp,
                           state.gyro_temp_order, run->temp_ref, r_fb);
  SplitModel(GyroMatrix(state.gyro), state.gyro, run->gn, &out->gyro_misalignment, &out->gyro_scale);
  PhysicalParams(run->gn, state.gyro, kGyroParams, run->cov.gyro, state.gyro_temp,
                 run->cov.gyro_temp, run->with_temp ? state.gyro_temp_order : 0,
                 run->gyro_factor, gu, &out->gyro_params);
}

// Per-pose norm residuals before and after (and the fixture direction errors).
void AccelResiduals(ImuRun* run) {
  ImuCalibrationResult* out = run->out;
  const ImuCalibrationOptions& o = run->o;
  std::vector<double> before, after;
  for (std::size_t i = 0; i < run->a.intervals.size(); ++i) {
    const StaticInterval& iv = run->a.intervals[i];
    PoseResidual p;
    p.t_begin = iv.t_begin;
    p.t_end = iv.t_end;
    p.direction = BodyDirection(run->a.data, run->a.state, i);
    const Eigen::Vector3d cal = out->accel.Apply(iv.accel_mean, iv.temp);
    p.after = cal.norm() - o.gravity;
    if (out->accel_counts) {
      p.before = run->sphere_radius > 0.0 ? (iv.accel_mean - run->sphere_center).norm() *
                                                    o.gravity / run->sphere_radius -
                                                o.gravity
                                          : 0.0;
    } else {
      p.before = iv.accel_mean.norm() - o.gravity;
    }
    if (run->fixture) {
      const Eigen::Vector3d e = run->a.data.intervals[i].expected_up;
      p.fixture_error_deg = std::atan2(cal.cross(e).norm(), cal.dot(e)) / kDeg;
    }
    before.push_back(p.before);
    after.push_back(p.after);
    out->poses.push_back(p);
  }
  out->accel_rms_before = Rms(before);
  out->accel_rms_after = Rms(after);
}

// Per-motion gravity direction residuals before and after.
void GyroResiduals(ImuRun* run) {
  ImuCalibrationResult* out = run->out;
  const FitData& d = run->a.data;
  const std::vector<double> b = SegmentAngles(d, run->before_gyro_state, nullptr);
  std::vector<double> turn;
  const std::vector<double> aft = SegmentAngles(d, run->a.state, &turn);
  std::vector<double> bd, ad;
  for (std::size_t k = 0; k < d.segments.size(); ++k) {
    const FitSegment& seg = d.segments[k];
    SegmentResidual r;
    r.t_begin = run->s.t0 + run->s.t[seg.first];
    r.t_end = run->s.t0 + run->s.t[seg.last];
    r.rotation_deg = turn[k] / kDeg;
    r.before_deg = b[k] / kDeg;
    r.after_deg = aft[k] / kDeg;
    bd.push_back(r.before_deg);
    ad.push_back(r.after_deg);
    out->segments.push_back(r);
  }
  out->gyro_rms_before_deg = Rms(bd);
  out->gyro_rms_after_deg = Rms(ad);
}

// The plausible-range checks of one sensor's scales and misalignments, each with its 1-sigma
// against a share of the range ("not determined").
void GateSensor(const ImuCalibrationOptions& o, const std::string& sensor,
                const std::vector<ImuParameter>& params, bool counts, double nominal,
                Checks* checks) {
  const double mis_lim = std::tan(o.max_misalignment_deg * kDeg);
  const double share = o.max_sigma_fraction;
  for (const auto& p : params) {
    const std::string id = sensor + "_" + p.name;
    const std::string what = sensor + " " + p.name;
    if (p.name.rfind("misalignment_", 0) == 0) {
      checks->AtMost(id + "_deg", std::fabs(p.value) / kDeg, mis_lim / kDeg, "deg",
                     what + " = " + Num(p.value / kDeg, 3) + " deg is outside +-" +
                         Num(o.max_misalignment_deg, 3) + " deg");
      checks->AtMost(id + "_sigma_deg", p.sigma / kDeg, share * mis_lim / kDeg, "deg",
                     what + " is not determined (1-sigma " + Num(p.sigma / kDeg, 3) + " deg)");
    } else if (p.name.rfind("scale_", 0) == 0 && p.name.size() == 7) {
      const double ref = counts ? nominal : 1.0;
      if (ref > 0.0) {
        const double error = 100.0 * (p.value / ref - 1.0);
        checks->AtMost(id + "_error_percent", std::fabs(error), 100.0 * o.scale_tolerance, "%",
                       what + " = " + Num(p.value, 6) + " is " + Num(error, 3) +
                           " % from the nominal " + Num(ref, 6) + " (allowed +-" +
                           Num(100.0 * o.scale_tolerance, 3) + " %)");
      }
      checks->AtMost(id + "_sigma_percent", 100.0 * p.sigma / std::fabs(p.value),
                     100.0 * share * o.scale_tolerance, "%",
                     what + " is not determined (1-sigma " +
                         Num(100.0 * p.sigma / std::fabs(p.value), 3) + " %)");
    }
  }
}

// The quality gate as checks, and the notes and warnings that go with it.
void JudgeImu(ImuRun* run) {
  const ImuCalibrationOptions& o = run->o;
  ImuCalibrationResult* out = run->out;
  GateSensor(o, "accelerometer", out->accel_params, out->accel_counts, o.accel_nominal_scale,
             &out->checks);
  if (run->fit_gyro) {
    GateSensor(o, "gyroscope", out->gyro_params, out->gyro_counts, o.gyro_nominal_scale,
               &out->checks);
  }
  if (run->fixture) {
    double worst = 0.0;
    for (const auto& p : out->poses) worst = std::max(worst, p.fixture_error_deg);
    if (worst > 2.0) {
      out->warnings.push_back("a pose is " + Num(worst, 3) +
                              " deg from its expected fixture direction");
    }
  }
  if (out->accel_counts && o.accel_nominal_scale <= 0.0) {
    out->notes.push_back("accelerometer values are counts: scales are checked against a nominal "
                         "only when one is given");
  }
  if (run->fit_gyro && out->gyro_counts && o.gyro_nominal_scale <= 0.0) {
    out->notes.push_back("gyroscope values are counts: scales are checked against a nominal only "
                         "when one is given");
  }
}

}  // namespace

Status CalibrateImu(const Capture& capture, const ImuCalibrationOptions& o,
                    ImuCalibrationResult* out) {
  *out = ImuCalibrationResult();
  ImuRun run(capture, o, out);
  run.start = run.mark = std::chrono::steady_clock::now();
  TRIMLAB_RETURN_IF_ERROR(PrepareRun(&run));
  TRIMLAB_RETURN_IF_ERROR(SweepThresholds(&run));
  TRIMLAB_RETURN_IF_ERROR(CheckClipping(run));
  TRIMLAB_RETURN_IF_ERROR(CheckPoseObservability(&run));
  AccelTemperatureAndUnits(&run);
  if (run.fit_gyro) {
    TRIMLAB_RETURN_IF_ERROR(GyroStart(&run));
    TRIMLAB_RETURN_IF_ERROR(GyroTemperatureAndFit(&run));
  }
  run.Stage("checks, temperature order, gyroscope fit");
  JointRefinement(&run);
  PhysicalResults(&run);
  AccelResiduals(&run);
  if (run.fit_gyro) GyroResiduals(&run);
  run.Stage("results and residuals");
  JudgeImu(&run);
  out->elapsed_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() -
                                                              run.start)
                        .count();
  return Status::Ok();
}

// ---- trim sections

namespace {

nlohmann::json ParamsJson(const std::vector<ImuParameter>& params) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& p : params) {
    j[p.name] = {{"value", p.value}, {"sigma", p.sigma}, {"unit", p.unit}};
  }
  return j;
}

}  // namespace

const char* ImuMethodName(ImuFixture f) {
  switch (f) {
    case ImuFixture::kSixPosition:
      return "six-position";
    case ImuFixture::kPoseFile:
      return "pose-file";
    case ImuFixture::kNone:
      break;
  }
  return "multi-position";
}

nlohmann::json AccelerometerSection(const ImuCalibrationResult& r,
                                    const ImuCalibrationOptions& o) {
  nlohmann::json j = SensorTrimToJson(r.accel);
  j["model"] = r.fixture == ImuFixture::kNone
                   ? "a = Ta*Ka*(raw - offset(temp)); matrix = Ta*Ka, Ta upper unit-triangular"
                   : "a = R_fixture_body*Ta*Ka*(raw - offset(temp)); matrix = R_fixture_body*Ta*Ka";
  j[kRawUnitKey] = r.accel_counts ? "counts" : "m/s^2";
  j[kCalibratedUnitKey] = "m/s^2";
  j["parameters"] = ParamsJson(r.accel_params);
  if (!r.fixture_params.empty()) j["fixture_rotation"] = ParamsJson(r.fixture_params);
  j["fit"] = {{"method", ImuMethodName(r.fixture)},
              {"gravity", o.gravity},
              {"static_intervals", r.intervals.size()},
              {"distinct_poses", r.distinct_poses},
              {"threshold_multiplier", r.chosen_multiplier},
              {"norm_rms_before", r.accel_rms_before},
              {"norm_rms_after", r.accel_rms_after},
              {"chi2_per_dof", r.accel_cost_per_dof}};
  return j;
}

nlohmann::json GyroscopeSection(const ImuCalibrationResult& r, const ImuCalibrationOptions& o) {
  (void)o;
  nlohmann::json j = SensorTrimToJson(r.gyro);
  j["model"] = r.fixture == ImuFixture::kNone
                   ? "w = Tg*Kg*(raw - offset(temp)); matrix = Tg*Kg, in the accelerometer frame"
                   : "w = R_fixture_body*Tg*Kg*(raw - offset(temp)); matrix = R_fixture_body*Tg*Kg";
  j[kRawUnitKey] = r.gyro_counts ? "counts" : "rad/s";
  j[kCalibratedUnitKey] = "rad/s";
  j["parameters"] = ParamsJson(r.gyro_params);
  j["fit"] = {{"method", ImuMethodName(r.fixture)},
              {"motions", r.segments.size()},
              {"rotation_coverage_deg", {r.rotation_coverage_deg.x(), r.rotation_coverage_deg.y(),
                                         r.rotation_coverage_deg.z()}},
              {"direction_rms_before_deg", r.gyro_rms_before_deg},
              {"direction_rms_after_deg", r.gyro_rms_after_deg},
              {"chi2_per_dof", r.gyro_cost_per_dof}};
  return j;
}

nlohmann::json ImuTrimSections(const ImuCalibrationResult& r, const ImuCalibrationOptions& o) {
  nlohmann::json sections = {{"accelerometer", AccelerometerSection(r, o)}};
  if (r.gyro_fitted) sections["gyroscope"] = GyroscopeSection(r, o);
  return sections;
}

}  // namespace trimlab::calib
