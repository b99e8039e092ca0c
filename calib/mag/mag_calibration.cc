// The magnetometer pipeline as named stages: readings (gross outliers set aside), geometry
// checks, model fits and selection, coverage, units, joint alignment, trim and its uncertainty,
// quality checks, trim sections (docs/mag-calibration.md).
#include "trimlab/calib/mag_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "mag_internal.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;

std::string Num(double v, int digits = 3) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
  return buf;
}

std::string VecText(const Eigen::Vector3d& v) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "[%.2f, %.2f, %.2f]", v(0), v(1), v(2));
  return buf;
}

// "+z", "-x", ... the sensor axis nearest to a direction.
std::string NearestAxis(const Eigen::Vector3d& d) {
  Eigen::Index i;
  d.cwiseAbs().maxCoeff(&i);
  const char* names = "xyz";
  return std::string(d(i) < 0 ? "-" : "+") + names[i];
}

// What motion a capture lacks, judged from its readings and a fit (for refusal messages).
std::string MissingMotion(const std::vector<Eigen::Vector3d>& raw, const MagParams& p) {
  std::vector<Eigen::Vector3d> dirs;
  dirs.reserve(raw.size());
  for (const auto& m : raw) {
    const Eigen::Vector3d c = p.matrix * (m - p.offset);
    if (c.squaredNorm() > 0) dirs.push_back(c.normalized());
  }
  const MagCoverage cov = ComputeMagCoverage(dirs);
  std::string s = "the field directions cover " + Num(100.0 * cov.bin_share, 2) +
                  " % of the sphere and none lies within " + Num(cov.largest_empty_cap_deg, 3) +
                  " deg of the sensor direction " + VecText(cov.empty_cap_center) + " (near " +
                  NearestAxis(cov.empty_cap_center) +
                  "): rotate the device so that the field also points along that direction, i.e. "
                  "through all orientations (roll, pitch and yaw), not only part of them";
  return s;
}

int MinSamples(const MagOptions& o, MagModel m) {
  switch (m) {
    case MagModel::kHardIron:
      return o.min_samples_hard_iron;
    case MagModel::kDiagonal:
      return o.min_samples_diagonal;
    case MagModel::kEllipsoid:
    case MagModel::kAuto:
      break;
  }
  return o.min_samples_ellipsoid;
}

std::string Lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Units of the readings: declared in the header (mx[gauss]) or judged from the field magnitude.
// Sets *is_ut when the data are in microtesla, for the geomagnetic range check.
std::string DetectUnits(const Capture& capture, double field, bool* is_ut, std::string* note) {
  *is_ut = false;
  const std::string declared = capture.UnitOf("mx");
  const std::string d = Lower(declared);
  const bool default_unit = declared.empty() || d == "ut";
  if (!default_unit) {
    if (d == "gauss" || d == "g" || d == "gs") {
      *note = "units: gauss (declared in the header)";
      return "gauss";
    }
    if (d == "nt") {
      *note = "units: nT (declared in the header)";
      return "nT";
    }
    *note = "units: " + declared + " (declared in the header); calibrated as given";
    return declared;
  }
  // Integer readings are raw counts whatever their size.
  const Triad m = capture.GetTriad('m');
  bool integral = m.size() > 0;
  double largest = 0;
  for (size_t i = 0; i < m.size() && integral; ++i) {
    const Eigen::Vector3d v = m[i];
    for (int k = 0; k < 3; ++k) {
      if (std::fabs(v(k) - std::round(v(k))) > 1e-9) integral = false;
      largest = std::max(largest, std::fabs(v(k)));
    }
  }
  if (integral && largest > 100) {
    *note = "units: raw counts (integer readings; field radius " + Num(field, 4) +
            " counts); calibrated as given, the geomagnetic range check is skipped";
    return "counts";
  }
  if (field >= 15 && field <= 150) {
    *is_ut = true;
    return "uT";
  }
  if (field >= 0.15 && field <= 1.5) {
    *note = "units: gauss assumed (field radius " + Num(field, 4) +
            "; the earth's field is 0.25-0.65 G); calibrated as given, the geomagnetic range "
            "check is skipped";
    return "gauss";
  }
  if (field >= 15000 && field <= 150000) {
    *note = "units: nT assumed (field radius " + Num(field, 4) +
            "); calibrated as given, the geomagnetic range check is skipped";
    return "nT";
  }
  *note = "units: raw counts assumed (field radius " + Num(field, 4) +
          " fits neither uT nor gauss); calibrated as given, the geomagnetic range check is "
          "skipped";
  return "counts";
}

}  // namespace

// ---- names -------------------------------------------------------------------------------------

const char* MagModelName(MagModel model) {
  switch (model) {
    case MagModel::kAuto:
      return "auto";
    case MagModel::kHardIron:
      return "hard_iron";
    case MagModel::kDiagonal:
      return "diagonal";
    case MagModel::kEllipsoid:
      return "ellipsoid";
  }
  return "ellipsoid";
}

Status ParseMagModel(const std::string& name, MagModel* model) {
  for (MagModel m : {MagModel::kAuto, MagModel::kHardIron, MagModel::kDiagonal, MagModel::kEllipsoid}) {
    if (name == MagModelName(m)) {
      *model = m;
      return Status::Ok();
    }
  }
  return Status::InvalidInput("unknown magnetometer model '" + name +
                              "' (choose auto, hard_iron, diagonal or ellipsoid)");
}

// ---- geometry ----------------------------------------------------------------------------------

Status CheckMagGeometry(const std::vector<Eigen::Vector3d>& raw, const MagGeometryLimits& limits,
                        const std::string& source) {
  const std::string where = source.empty() ? "capture" : source;
  const size_t n = raw.size();
  if (static_cast<int>(n) < limits.min_samples) {
    return Status::InvalidInput(
        where + ": only " + std::to_string(n) + " magnetometer samples; at least " +
        std::to_string(limits.min_samples) +
        " are needed: record longer while rotating the device through all orientations");
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& x : raw) mean += x;
  mean /= static_cast<double>(n);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& x : raw) scatter += (x - mean) * (x - mean).transpose();
  scatter /= static_cast<double>(n);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  const Eigen::Vector3d ev = eig.eigenvalues().cwiseMax(0.0);  // ascending
  const double extent = std::sqrt(ev(2));
  if (!(extent > 1e-12 * std::max(1.0, mean.norm()))) {
    return Status::InvalidInput(
        where + ": all " + std::to_string(n) + " magnetometer readings are identical " +
        VecText(mean) +
        ": the device was not rotated (or the sensor is stuck); rotate it through all "
        "orientations while recording");
  }
  if (std::sqrt(ev(1)) < limits.line_thickness * extent) {
    return Status::InvalidInput(
        where + ": the magnetometer readings lie along a line (direction " +
        VecText(eig.eigenvectors().col(2)) +
        "): only the field magnitude changed, not its direction, which a rotation cannot do (a "
        "moving magnet or a varying current nearby?); rotate the device through all orientations "
        "away from disturbances");
  }
  if (std::sqrt(ev(0)) < limits.plane_thickness * extent) {
    const Eigen::Vector3d normal = eig.eigenvectors().col(0);
    return Status::InvalidInput(
        where + ": the magnetometer readings lie in a plane (thickness " +
        Num(100.0 * std::sqrt(ev(0)) / extent, 2) + " % of their extent, normal " +
        VecText(normal) + ", near the sensor " + NearestAxis(normal) +
        " axis): the device was turned about one axis only (planar motion), which cannot "
        "separate hard from soft iron along that axis; also tilt it: roll and pitch it through "
        "all orientations, not only turn it about the vertical");
  }
  return Status::Ok();
}

// ---- the pipeline stages -------------------------------------------------------------------------

namespace {

// The magnetometer readings of a capture; a non-finite one is refused naming its row.
Status ReadMagnetometer(const Capture& capture, const std::string& source,
                        std::vector<Eigen::Vector3d>* raw) {
  const Triad mag = capture.GetTriad('m');
  raw->resize(mag.size());
  for (size_t i = 0; i < mag.size(); ++i) {
    (*raw)[i] = mag[i];
    if (!(*raw)[i].allFinite()) {
      return Status::InvalidInput(source + ": magnetometer sample " + std::to_string(i + 1) +
                                  " is not finite");
    }
  }
  return Status::Ok();
}

// Removes from *raw the readings beyond `factor` times the median distance from the
// coordinate-wise median reading (both from an evenly strided subset of at most 4096 readings);
// *gross (size of the capture) marks them. Returns how many were removed.
int SetAsideGrossOutliers(double factor, std::vector<Eigen::Vector3d>* raw,
                          std::vector<uint8_t>* gross) {
  gross->clear();
  const size_t n = raw->size();
  if (!(factor > 0) || n < 3) return 0;
  const size_t count = std::min<size_t>(n, 4096);
  std::vector<double> a(count);
  Eigen::Vector3d median;
  for (int k = 0; k < 3; ++k) {
    for (size_t i = 0; i < count; ++i) a[i] = (*raw)[i * n / count](k);
    std::nth_element(a.begin(), a.begin() + count / 2, a.end());
    median(k) = a[count / 2];
  }
  for (size_t i = 0; i < count; ++i) a[i] = ((*raw)[i * n / count] - median).norm();
  std::nth_element(a.begin(), a.begin() + count / 2, a.end());
  const double limit = factor * a[count / 2];
  if (!(limit > 0)) return 0;  // mostly identical readings: the geometry check speaks
  size_t kept = 0;
  int removed = 0;
  for (size_t i = 0; i < n; ++i) {
    const bool far = ((*raw)[i] - median).norm() > limit;
    if (far && gross->empty()) gross->assign(n, 0);
    if (far) {
      (*gross)[i] = 1;
      ++removed;
    } else {
      (*raw)[kept++] = (*raw)[i];
    }
  }
  raw->resize(kept);
  raw->shrink_to_fit();
  return removed;
}

MagGeometryLimits GeometryLimits(const MagOptions& options) {
  MagGeometryLimits limits = options.geometry;
  const MagModel requested = options.model;
  limits.min_samples = requested == MagModel::kAuto
                           ? std::min({options.min_samples_hard_iron, options.min_samples_diagonal,
                                       options.min_samples_ellipsoid})
                           : MinSamples(options, requested);
  limits.min_samples = std::max(limits.min_samples, MagModelParameters(requested) + 1);
  return limits;
}

// One model tried: fitted, with its covariance and predicted direction error, and supported when
// that error is within the option's limit. *fitted tells whether a fit came out at all.
MagCandidate TryModel(const std::vector<Eigen::Vector3d>& raw, MagModel m, const MagOptions& options,
                      MagFit* fit, MagDirectionError* de, bool* fitted) {
  MagCandidate cand;
  cand.model = m;
  *fitted = false;
  if (static_cast<int>(raw.size()) < MinSamples(options, m)) {
    cand.reason = "needs at least " + std::to_string(MinSamples(options, m)) + " samples";
    return cand;
  }
  MagRefineOptions refine = options.refine;
  refine.compute_covariance = true;
  const Status s = FitMagModel(raw, m, refine, fit);
  if (!s.ok()) {
    cand.reason = s.message();
    return cand;
  }
  *fitted = true;
  cand.fit_error_percent = 100.0 * fit->residual_rms / fit->params.field;
  if (!fit->has_covariance) {
    cand.reason = fit->covariance_note;
    return cand;
  }
  *de = PredictMagDirectionError(fit->params, fit->covariance);
  cand.direction_error_deg = de->rms_deg;
  if (!(de->rms_deg <= options.max_support_direction_error_deg)) {
    cand.reason = "predicted direction error " + Num(de->rms_deg, 3) + " deg (1 sigma) exceeds " +
                  Num(options.max_support_direction_error_deg, 3) + " deg";
    return cand;
  }
  cand.supported = true;
  return cand;
}

// The refusal when no model is supported: what each model said and the motion that is missing.
Status NoModelSupported(const std::vector<Eigen::Vector3d>& raw, const MagOptions& options,
                        const std::vector<MagCandidate>& candidates, const MagParams* any_fit,
                        const std::string& source) {
  std::string why;
  for (const auto& c : candidates) {
    if (!why.empty()) why += "; ";
    why += std::string(MagModelName(c.model)) + ": " + c.reason;
  }
  const std::string hint = any_fit != nullptr
                               ? MissingMotion(raw, *any_fit)
                               : "rotate the device through all orientations (roll, pitch and yaw)";
  const std::string what = options.model == MagModel::kAuto
                               ? "supports no magnetometer model"
                               : std::string("cannot support the ") + MagModelName(options.model) +
                                     " model";
  return Status::InvalidInput(source + ": the capture " + what + " (" + why + "); " + hint);
}

// The richest supported model (auto tries ellipsoid, diagonal, hard iron), into out->model,
// out->fit, out->direction_error and out->candidates.
Status SelectModel(const std::vector<Eigen::Vector3d>& raw, const MagOptions& options,
                   const std::string& source, MagResult* out) {
  std::vector<MagModel> order = {options.model};
  if (options.model == MagModel::kAuto) {
    order = {MagModel::kEllipsoid, MagModel::kDiagonal, MagModel::kHardIron};
  }
  MagParams any_fit;
  bool have_any = false;
  for (MagModel m : order) {
    MagFit fit;
    MagDirectionError de;
    bool fitted = false;
    out->candidates.push_back(TryModel(raw, m, options, &fit, &de, &fitted));
    if (fitted && !have_any) {
      any_fit = fit.params;
      have_any = true;
    }
    if (!out->candidates.back().supported) continue;
    out->model = m;
    out->fit = std::move(fit);
    out->direction_error = de;
    if (options.model == MagModel::kAuto) {
      std::string trace = "model auto: chose " + std::string(MagModelName(m));
      for (const auto& c : out->candidates) {
        if (!c.supported) trace += "; " + std::string(MagModelName(c.model)) + " not supported: " + c.reason;
      }
      out->notes.push_back(trace);
    }
    return Status::Ok();
  }
  return NoModelSupported(raw, options, out->candidates, have_any ? &any_fit : nullptr, source);
}

// Puts the readings set aside as gross outliers back into the fit's per-sample vectors (as
// rejected, with their distance at the fit), so they index the capture's rows.
void RestoreGrossOutliers(const Capture& capture, const std::vector<uint8_t>& gross, MagFit* fit) {
  if (gross.empty()) return;
  const Triad mag = capture.GetTriad('m');
  const MagParams& p = fit->params;
  std::vector<double> residuals(gross.size());
  std::vector<uint8_t> mask(gross.size());
  size_t j = 0;
  for (size_t i = 0; i < gross.size(); ++i) {
    if (gross[i]) {
      residuals[i] = MagEllipsoidDistance<double>(mag[i], p.offset, p.matrix, p.field);
      mask[i] = 1;
      ++fit->rejected;
    } else {
      residuals[i] = fit->residuals[j];
      mask[i] = fit->rejected_mask[j++];
    }
  }
  fit->residuals = std::move(residuals);
  fit->rejected_mask = std::move(mask);
}

// Coverage of the calibrated directions of the inliers.
MagCoverage InlierCoverage(const std::vector<Eigen::Vector3d>& raw, const MagFit& fit,
                           const std::vector<uint8_t>& gross) {
  std::vector<Eigen::Vector3d> dirs;
  dirs.reserve(raw.size());
  const MagParams& p = fit.params;
  size_t row = 0;  // the capture row of raw[i]
  for (size_t i = 0; i < raw.size(); ++i, ++row) {
    while (!gross.empty() && gross[row]) ++row;
    if (fit.rejected_mask[row]) continue;
    const Eigen::Vector3d c = p.matrix * (raw[i] - p.offset);
    if (c.squaredNorm() > 0) dirs.push_back(c.normalized());
  }
  return ComputeMagCoverage(dirs);
}

// Input and output units and the absolute scale.
void UnitsAndScale(const Capture& capture, const MagOptions& options, bool* is_ut, MagResult* out) {
  const MagParams& p = out->fit.params;
  std::string units_note;
  out->input_units = DetectUnits(capture, p.field, is_ut, &units_note);
  if (!units_note.empty()) out->notes.push_back(units_note);
  out->scale = 1.0;
  out->output_units = out->input_units;
  if (options.field_strength_ut > 0) {
    out->scale = options.field_strength_ut / p.field;
    out->output_units = "uT";
    out->notes.push_back("absolute scale: calibrated readings have the given field strength " +
                         Num(options.field_strength_ut, 5) + " uT (fitted radius " +
                         Num(p.field, 5) + " " + out->input_units + ")");
  }
  out->field_strength = options.field_strength_ut > 0 ? options.field_strength_ut : p.field;
}

// The trim (matrix = s R W, offset = V) and its 1-sigma values: offset directly; matrix
// M = s R W with s = F / B when a field strength F is given (dM = s R dW - (s / B) R W dB), else
// s = 1.
void TrimAndSigmas(const MagOptions& options, const Eigen::Matrix3d& r_accel_mag, MagResult* out) {
  const MagParams& p = out->fit.params;
  out->trim.present = true;
  out->trim.matrix = out->scale * r_accel_mag * p.matrix;
  out->trim.offset = p.offset;
  const MagCovariance& cov = out->fit.covariance;
  for (int k = 0; k < 3; ++k) out->sigma_offset(k) = std::sqrt(std::max(0.0, cov(k, k)));
  Eigen::Matrix<double, 9, 7> j = Eigen::Matrix<double, 9, 7>::Zero();  // vec(M) by (w6, B)
  const int rows[6] = {0, 0, 0, 1, 1, 2};
  const int cols[6] = {0, 1, 2, 1, 2, 2};
  auto put = [&j](int column, const Eigen::Matrix3d& dm) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) j(3 * r + c, column) = dm(r, c);
  };
  for (int e = 0; e < 6; ++e) {
    Eigen::Matrix3d basis = Eigen::Matrix3d::Zero();
    basis(rows[e], cols[e]) = 1;
    basis(cols[e], rows[e]) = 1;
    put(e, out->scale * r_accel_mag * basis);
  }
  if (options.field_strength_ut > 0) put(6, -(out->scale / p.field) * r_accel_mag * p.matrix);
  const Eigen::Matrix<double, 9, 9> cm = j * cov.block<7, 7>(3, 3) * j.transpose();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out->sigma_matrix(r, c) = std::sqrt(std::max(0.0, cm(3 * r + c, 3 * r + c)));
  out->sigma_field = options.field_strength_ut > 0 ? 0.0 : std::sqrt(std::max(0.0, cov(9, 9)));
}

// Predicted heading error of a level compass: the direction error's horizontal component across
// the field, over the horizontal field strength B cos(dip); averaged over orientations that is
// rms_direction / (sqrt(2) cos(dip)).
void HeadingError(const MagOptions& options, MagResult* out) {
  out->heading_dip_deg = out->alignment.estimated ? out->alignment.dip_deg : options.assumed_dip_deg;
  const double cos_dip = std::max(0.05, std::cos(out->heading_dip_deg / kDeg));
  out->heading_error_deg = out->direction_error.rms_deg / (std::sqrt(2.0) * cos_dip);
  if (!out->alignment.estimated) {
    out->notes.push_back("predicted heading error assumes a dip angle of " +
                         Num(out->heading_dip_deg, 3) + " deg (no accelerometer alignment)");
  }
}

double AxisRatio(const Eigen::Matrix3d& w) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(w, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
  return ev(0) > 0 ? ev(2) / ev(0) : std::numeric_limits<double>::infinity();
}

// The quality checks (pipeline.h), in the order they are reported.
void QualityChecks(const MagOptions& options, bool is_ut, MagResult* out) {
  const MagQualityThresholds& g = options.gate;
  const MagParams& p = out->fit.params;
  Checks& checks = out->checks;
  checks.AtLeast("converged", out->fit.converged ? 1 : 0, 1, "",
                 "the refinement did not converge (a capture the model cannot describe)");
  checks.AtMost("fit_error_percent", out->fit_error_percent, g.max_fit_error_percent, "%",
                "fit error (RMS residual / field) too large: noisy or disturbed capture, or a "
                "model too simple for it");
  checks.AtLeast("coverage_percent", 100.0 * out->coverage.bin_share, 100.0 * g.min_bin_share, "%",
                 "coverage of the sphere too small: rotate the device through more orientations");
  checks.AtMost("empty_cap_deg", out->coverage.largest_empty_cap_deg, g.max_empty_cap_deg, "deg",
                "no field direction near " + VecText(out->coverage.empty_cap_center) +
                    ": rotate the device so that the field also points along that direction");
  checks.AtMost("direction_error_deg", out->direction_error.rms_deg, g.max_direction_error_deg,
                "deg", "predicted direction error (1 sigma) too large: record more orientations");
  out->axis_ratio = AxisRatio(p.matrix);
  checks.AtMost("axis_ratio", out->axis_ratio, g.max_axis_ratio, "",
                "soft-iron axis ratio: no shield stretches the field that much; the capture does "
                "not determine the ellipsoid (rotate through more orientations, away from "
                "magnetic disturbances)");
  const double rejected_share = static_cast<double>(out->rejected) / std::max(1, out->samples);
  checks.AtMost("rejected_percent", 100.0 * rejected_share, 100.0 * g.max_rejected_share, "%",
                "too many samples are disturbed (magnetic disturbances near the device)");
  if (is_ut && options.field_strength_ut <= 0) {
    const std::string hint =
        "field strength outside the plausible geomagnetic range " + Num(g.min_field_ut, 3) + "-" +
        Num(g.max_field_ut, 3) +
        " uT (a magnetic disturbance near the device, or data not in uT: declare the unit in the "
        "header, e.g. mx[counts])";
    checks.AtLeast("field_strength_low_ut", p.field, g.min_field_ut, "uT", hint);
    checks.AtMost("field_strength_high_ut", p.field, g.max_field_ut, "uT", hint);
  }
  if (out->coverage.largest_empty_cap_deg > 60 && checks.passed()) {
    out->warnings.push_back("no field direction within " + Num(out->coverage.largest_empty_cap_deg, 3) +
                            " deg of " + VecText(out->coverage.empty_cap_center) +
                            ": the trim extrapolates there");
  }
}

// Readings, gross outliers set aside, the geometry checks.
Status PrepareReadings(const Capture& capture, const MagOptions& options, const std::string& source,
                       std::vector<Eigen::Vector3d>* raw, std::vector<uint8_t>* gross,
                       MagResult* out) {
  TRIMLAB_RETURN_IF_ERROR(ReadMagnetometer(capture, source, raw));
  out->samples = static_cast<int>(raw->size());
  out->gross_outliers = SetAsideGrossOutliers(options.gross_outlier_factor, raw, gross);
  if (out->gross_outliers > 0) {
    out->notes.push_back(std::to_string(out->gross_outliers) + " of " +
                         std::to_string(out->samples) +
                         " readings set aside as gross outliers (farther than " +
                         Num(options.gross_outlier_factor, 3) +
                         " times the median distance from the median reading; counted as "
                         "rejected)");
  }
  return CheckMagGeometry(*raw, GeometryLimits(options), source);
}

}  // namespace

// ---- the pipeline ------------------------------------------------------------------------------

Status CalibrateMagnetometer(const Capture& capture, const MagOptions& options, MagResult* result) {
  TRIMLAB_RETURN_IF_ERROR(capture.Require({"mx", "my", "mz"}, "magnetometer calibration"));
  const std::string source = capture.source.empty() ? "capture" : capture.source;
  MagResult out;
  std::vector<Eigen::Vector3d> raw;
  std::vector<uint8_t> gross;  // capture rows set aside (empty: none)
  TRIMLAB_RETURN_IF_ERROR(PrepareReadings(capture, options, source, &raw, &gross, &out));
  TRIMLAB_RETURN_IF_ERROR(SelectModel(raw, options, source, &out));
  RestoreGrossOutliers(capture, gross, &out.fit);

  const MagParams& p = out.fit.params;
  out.rejected = out.fit.rejected;
  out.residual_rms = out.fit.residual_rms;
  out.fit_error_percent = 100.0 * out.fit.residual_rms / p.field;
  if (out.fit.rejected > out.gross_outliers) {
    out.notes.push_back(std::to_string(out.fit.rejected - out.gross_outliers) + " of " +
                        std::to_string(out.samples) + " samples rejected by the " +
                        RobustLossName(options.refine.loss.kind) +
                        " loss as disturbances (residual beyond " +
                        Num(options.refine.reject_sigmas, 2) + " noise sigmas)");
  }
  out.coverage = InlierCoverage(raw, out.fit, gross);
  raw = std::vector<Eigen::Vector3d>();  // the rest reads the capture
  bool is_ut = false;
  UnitsAndScale(capture, options, &is_ut, &out);
  Eigen::Matrix3d r_accel_mag = Eigen::Matrix3d::Identity();
  if (options.joint_alignment && capture.HasTriad('a')) {
    internal::EstimateMagAccelAlignment(capture, p, out.fit.rejected_mask, options, &out.alignment);
    out.notes.push_back(out.alignment.note);
    if (out.alignment.estimated) r_accel_mag = out.alignment.q_accel_mag.toRotationMatrix();
  }
  TrimAndSigmas(options, r_accel_mag, &out);
  HeadingError(options, &out);
  QualityChecks(options, is_ut, &out);
  *result = std::move(out);
  return Status::Ok();
}

Status MagQualityStatus(const MagResult& result) {
  return GateStatus(result, "the magnetometer calibration");
}

nlohmann::json MagTrimSection(const MagResult& r) {
  nlohmann::json j = nlohmann::json::object();
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v(0), v(1), v(2)}); };
  auto mat = [](const Eigen::Matrix3d& m) {
    nlohmann::json a = nlohmann::json::array();
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) a.push_back(m(row, col));
    return a;
  };
  j["model"] = MagModelName(r.model);
  j["matrix"] = mat(r.trim.matrix);
  j["offset"] = vec(r.trim.offset);
  j["field_strength"] = r.field_strength;
  j["raw_unit"] = r.input_units;
  j["calibrated_unit"] = r.output_units;
  j["fit_error_percent"] = r.fit_error_percent;
  j["residual_rms"] = r.residual_rms;
  j["coverage"] = {{"bin_share", r.coverage.bin_share},
                   {"bins", r.coverage.bins},
                   {"largest_empty_cap_deg", r.coverage.largest_empty_cap_deg}};
  j["sigma"] = {{"offset", vec(r.sigma_offset)},
                {"matrix", mat(r.sigma_matrix)},
                {"field_strength", r.sigma_field},
                {"direction_error_deg", r.direction_error.rms_deg},
                {"heading_error_deg", r.heading_error_deg}};
  j["samples"] = r.samples;
  j["rejected"] = r.rejected;
  if (r.alignment.estimated) {
    j["dip_angle"] = r.alignment.dip_deg;
    const Eigen::Quaterniond& q = r.alignment.q_accel_mag;
    j["alignment"] = {{"q_accel_mag", {q.w(), q.x(), q.y(), q.z()}},
                      {"rest_poses", r.alignment.rest_poses},
                      {"sigma_rotation_deg", r.alignment.sigma_rotation_deg},
                      {"sigma_dip_deg", r.alignment.sigma_dip_deg}};
  }
  j["passed"] = r.passed();
  return j;
}

nlohmann::json MagTrimSections(const MagResult& result) {
  return nlohmann::json{{"magnetometer", MagTrimSection(result)}};
}

}  // namespace trimlab::calib
