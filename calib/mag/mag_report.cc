// The magnetometer report (trimlab/calib/mag_report.h), built with the one report module.
#include "trimlab/calib/mag_report.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "trimlab/calib/report_checks.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;
constexpr double kDeg = 180.0 / kPi;
const char* const kAxis[3] = {"x", "y", "z"};

std::string Units(const std::string& u) { return u.empty() ? "raw" : u; }

// The outline of the projection of {V + B W^-1 u : |u| = 1} onto the (i, j) coordinate plane:
// the projected shape matrix P (B^2 W^-2) P^T = L L^T gives the ellipse (V_i, V_j) + L (cos, sin).
void EllipseOutline(const MagParams& p, int i, int j, std::vector<double>* x, std::vector<double>* y) {
  const Eigen::Matrix3d w_inv = p.matrix.inverse();
  const Eigen::Matrix3d shape = p.field * p.field * w_inv * w_inv.transpose();
  Eigen::Matrix2d s;
  s << shape(i, i), shape(i, j), shape(j, i), shape(j, j);
  const Eigen::Matrix2d l = Eigen::LLT<Eigen::Matrix2d>(s).matrixL();
  for (int k = 0; k <= 180; ++k) {
    const double t = 2 * kPi * k / 180.0;
    const Eigen::Vector2d e = l * Eigen::Vector2d(std::cos(t), std::sin(t));
    x->push_back(p.offset(i) + e(0));
    y->push_back(p.offset(j) + e(1));
  }
}

void Circle(double radius, std::vector<double>* x, std::vector<double>* y) {
  for (int k = 0; k <= 180; ++k) {
    const double t = 2 * kPi * k / 180.0;
    x->push_back(radius * std::cos(t));
    y->push_back(radius * std::sin(t));
  }
}

std::string MatrixRow(const Eigen::Matrix3d& m, const Eigen::Matrix3d& s, int r) {
  std::string out;
  for (int c = 0; c < 3; ++c) {
    if (c) out += "   ";
    out += FormatNumber(m(r, c), 6) + " ± " + FormatNumber(s(r, c), 2);
  }
  return out;
}

// Raw readings split into inliers and rejected, and the calibrated readings, one vector per axis.
struct Readings {
  std::vector<double> raw[3], cal[3], rej_raw[3];
};

Readings SplitReadings(const Capture& capture, const MagResult& r) {
  // Samples.
  const Triad m = capture.GetTriad('m');
  const size_t n = m.size();
  Readings s;
  auto& raw = s.raw;
  auto& cal = s.cal;
  auto& rej_raw = s.rej_raw;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d v = m[i];
    const Eigen::Vector3d c = r.trim.Apply(v);
    const bool rejected = i < r.fit.rejected_mask.size() && r.fit.rejected_mask[i];
    for (int k = 0; k < 3; ++k) {
      if (rejected) {
        rej_raw[k].push_back(v(k));
      } else {
        raw[k].push_back(v(k));
      }
      cal[k].push_back(c(k));
    }
  }
  return s;
}

const int kPairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};

void AddRawPlots(const Readings& s, const MagResult& r, const std::string& in_u, Report* report_out) {
  Report& report = *report_out;
  const MagParams& p = r.fit.params;
  const auto& raw = s.raw;
  const auto& rej_raw = s.rej_raw;
  report.AddSection("Raw readings and the fitted ellipsoid");
  for (const auto& pr : kPairs) {
    const int i = pr[0], j = pr[1];
    XyPlot plot;
    plot.title = std::string("raw m") + kAxis[i] + " / m" + kAxis[j];
    plot.x_label = std::string("m") + kAxis[i] + " (" + in_u + ")";
    plot.y_label = std::string("m") + kAxis[j] + " (" + in_u + ")";
    plot.equal_aspect = true;
    plot.width = PlotWidth::kThird;
    plot.series.push_back(Series::Markers("raw", raw[i], raw[j]));
    if (!rej_raw[i].empty()) {
      Series s = Series::Markers("rejected", rej_raw[i], rej_raw[j]);
      s.color = "#d62728";
      plot.series.push_back(std::move(s));
    }
    std::vector<double> ex, ey;
    EllipseOutline(p, i, j, &ex, &ey);
    Series e = Series::Line("fitted ellipsoid outline", ex, ey);
    e.color = "#000000";
    plot.series.push_back(std::move(e));
    plot.caption = "outline of the fitted ellipsoid projected on this plane";
    report.AddPlot(std::move(plot));
  }
}

void AddCalibratedPlots(const Readings& s, const MagResult& r, const std::string& out_u, Report* report_out) {
  Report& report = *report_out;
  const auto& cal = s.cal;
  report.AddSection("Calibrated readings");
  for (const auto& pr : kPairs) {
    const int i = pr[0], j = pr[1];
    XyPlot plot;
    plot.title = std::string("calibrated ") + kAxis[i] + " / " + kAxis[j];
    plot.x_label = std::string(kAxis[i]) + " (" + out_u + ")";
    plot.y_label = std::string(kAxis[j]) + " (" + out_u + ")";
    plot.equal_aspect = true;
    plot.width = PlotWidth::kThird;
    plot.series.push_back(Series::Markers("calibrated", cal[i], cal[j]));
    std::vector<double> cx, cy;
    Circle(r.field_strength, &cx, &cy);
    Series c = Series::Line("sphere of the field strength", cx, cy);
    c.color = "#000000";
    plot.series.push_back(std::move(c));
    report.AddPlot(std::move(plot));
  }

}

void AddResidualPlots(const Capture& capture, const MagResult& r, const std::string& in_u, Report* report_out) {
  Report& report = *report_out;
  const size_t n = r.fit.residuals.size();
  // Residuals.
  report.AddSection("Residuals (orthogonal distance to the fitted ellipsoid)");
  const double sigma = std::max(r.fit.noise_sigma, 1e-300);
  HistogramPlot hist;
  hist.title = "residual histogram";
  hist.x_label = "residual (" + in_u + ")";
  hist.y_label = "density";
  hist.width = PlotWidth::kHalf;
  hist.density = true;
  hist.range_min = -6 * sigma;
  hist.range_max = 6 * sigma;
  hist.series.push_back({"residual", r.fit.residuals, ""});
  std::vector<double> gx, gy;
  for (int k = 0; k <= 120; ++k) {
    const double x = -6 * sigma + 12 * sigma * k / 120.0;
    gx.push_back(x);
    gy.push_back(std::exp(-0.5 * x * x / (sigma * sigma)) / (std::sqrt(2 * kPi) * sigma));
  }
  Series gauss = Series::Line("Gaussian of the noise estimate", gx, gy);
  gauss.dashed = true;
  hist.overlays.push_back(std::move(gauss));
  hist.caption = "rejected samples lie beyond " + FormatNumber(r.fit.noise_sigma, 3) + " * " +
                 "the rejection factor; values beyond 6 sigma are counted here, not drawn";
  report.AddPlot(std::move(hist));

  XyPlot over_time;
  over_time.title = "residual over the capture";
  const bool has_t = capture.Has("t");
  over_time.x_label = has_t ? "t (s)" : "sample";
  over_time.y_label = "residual (" + in_u + ")";
  over_time.width = PlotWidth::kHalf;
  std::vector<double> tx(n);
  for (size_t i = 0; i < n; ++i) tx[i] = has_t ? capture.Column("t")[i] : static_cast<double>(i);
  over_time.series.push_back(Series::Line("residual", tx, r.fit.residuals));
  report.AddPlot(std::move(over_time));

}

void AddCoverageMap(const Capture& capture, const MagResult& r, Report* report_out) {
  Report& report = *report_out;
  const Triad m = capture.GetTriad('m');
  const size_t n = m.size();
  const MagParams& p = r.fit.params;
  // Coverage map: calibrated directions in an equal-area (cylindrical) projection.
  report.AddSection("Sphere coverage of the calibrated field directions");
  const int cols = 36, rows = 18;
  std::vector<std::vector<double>> z(rows, std::vector<double>(cols, 0.0));
  for (size_t i = 0; i < n; ++i) {
    if (i < r.fit.rejected_mask.size() && r.fit.rejected_mask[i]) continue;
    const Eigen::Vector3d c = p.matrix * (Eigen::Vector3d(m[i]) - p.offset);
    if (!(c.squaredNorm() > 0)) continue;
    const Eigen::Vector3d u = c.normalized();
    double az = std::atan2(u.y(), u.x()) * kDeg;
    if (az < 0) az += 360;
    const int col = std::min(cols - 1, static_cast<int>(az / 360.0 * cols));
    const int row = std::min(rows - 1, static_cast<int>((u.z() + 1) / 2 * rows));
    z[row][col] += 1;
  }
  HeatmapPlot map;
  map.title = "coverage map";
  map.x_label = "azimuth in the sensor frame (deg)";
  map.y_label = "elevation (deg)";
  for (int c = 0; c < cols; ++c) map.x_values.push_back((c + 0.5) * 360.0 / cols);
  for (int row = 0; row < rows; ++row) {
    map.y_values.push_back(std::asin(-1 + (row + 0.5) * 2.0 / rows) * kDeg);
  }
  for (auto& row : z)
    for (double& v : row)
      if (v == 0) v = std::numeric_limits<double>::quiet_NaN();
  map.z = std::move(z);
  map.z_label = "samples";
  map.caption = "equal-area cells (rows equally spaced in sin(elevation)); blank cells were never "
                "visited. Largest empty cap " +
                FormatNumber(r.coverage.largest_empty_cap_deg, 3) + " deg around [" +
                FormatNumber(r.coverage.empty_cap_center(0), 2) + ", " +
                FormatNumber(r.coverage.empty_cap_center(1), 2) + ", " +
                FormatNumber(r.coverage.empty_cap_center(2), 2) + "]";
  report.AddPlot(std::move(map));
}

void AddSummaryLines(const MagResult& r, const std::string& in_u, const std::string& out_u, Report* report_out) {
  Report& report = *report_out;
  report.AddSummary("model", MagModelName(r.model));
  report.AddSummary("samples", std::to_string(r.samples));
  report.AddSummary("rejected (disturbances)", std::to_string(r.rejected));
  report.AddSummary("units", in_u + (out_u != in_u ? " in, " + out_u + " out" : ""));
  report.AddSummary("field strength", r.field_strength, out_u, 6);
  report.AddSummary("fit error", r.fit_error_percent, "%", 4);
  report.AddSummary("soft-iron axis ratio", r.axis_ratio, "", 4);
  report.AddSummary("residual RMS", r.residual_rms, in_u, 4);
  report.AddSummary("noise estimate", r.fit.noise_sigma, in_u, 4);
  report.AddSummary("coverage", 100.0 * r.coverage.bin_share, "% of " +
                                    std::to_string(r.coverage.bins) + " equal-area bins", 3);
  report.AddSummary("largest empty cap", r.coverage.largest_empty_cap_deg, "deg", 3);
  report.AddSummary("predicted direction error (1 sigma, RMS)", r.direction_error.rms_deg, "deg", 3);
  report.AddSummary("predicted heading error (1 sigma, dip " + FormatNumber(r.heading_dip_deg, 3) +
                        " deg)",
                    r.heading_error_deg, "deg", 3);
  if (r.alignment.estimated) {
    report.AddSummary("dip angle", r.alignment.dip_deg, "deg", 4);
    report.AddSummary("mag-accel rotation (1 sigma)", r.alignment.sigma_rotation_deg, "deg", 3);
  }
  report.AddSummary("solver iterations", std::to_string(r.fit.iterations));
}

void AddTrimAndNotes(const MagResult& r, const std::string& in_u, const std::string& out_u, Report* report_out) {
  Report& report = *report_out;
  for (const auto& w : r.warnings) report.AddWarning(w);
  for (const auto& n : r.notes) report.AddNote(n);

  // Trim and uncertainties.
  report.AddSection("Trim: calibrated = matrix * (raw - offset)");
  Table trim;
  trim.title = "trim with 1-sigma values";
  trim.headers = {"", "value ± 1 sigma"};
  for (int row = 0; row < 3; ++row) {
    trim.rows.push_back({"matrix row " + std::to_string(row + 1),
                         MatrixRow(r.trim.matrix, r.sigma_matrix, row)});
  }
  std::string off;
  for (int k = 0; k < 3; ++k) {
    if (k) off += "   ";
    off += FormatNumber(r.trim.offset(k), 6) + " ± " + FormatNumber(r.sigma_offset(k), 2);
  }
  trim.rows.push_back({"offset (" + in_u + ")", off});
  trim.rows.push_back({"field strength (" + out_u + ")",
                       FormatNumber(r.field_strength, 6) +
                           (r.sigma_field > 0 ? " ± " + FormatNumber(r.sigma_field, 2) : " (given)")});
  trim.caption = "matrix = scale * R * W: W the symmetric soft-iron correction with det 1, R the "
                 "magnetometer-to-accelerometer rotation (identity without joint alignment)";
  report.AddTable(std::move(trim));

  Table cands;
  cands.title = "models tried";
  cands.headers = {"model", "supported", "predicted direction error (deg)", "fit error (%)", "why not"};
  for (const auto& c : r.candidates) {
    cands.rows.push_back({MagModelName(c.model), c.supported ? "yes" : "no",
                          FormatNumber(c.direction_error_deg, 3), FormatNumber(c.fit_error_percent, 3),
                          c.reason});
  }
  report.AddTable(std::move(cands));

}

}  // namespace

Report BuildMagReport(const Capture& capture, const MagResult& r) {
  Report report("Magnetometer calibration");
  report.SetSubtitle(capture.source);
  const std::string in_u = Units(r.input_units);
  const std::string out_u = Units(r.output_units);

  AddVerdictAndChecks(r, &report);
  AddSummaryLines(r, in_u, out_u, &report);
  AddTrimAndNotes(r, in_u, out_u, &report);
  const Readings readings = SplitReadings(capture, r);
  AddRawPlots(readings, r, in_u, &report);
  AddCalibratedPlots(readings, r, out_u, &report);
  AddResidualPlots(capture, r, in_u, &report);
  AddCoverageMap(capture, r, &report);
  return report;
}

}  // namespace trimlab::calib
