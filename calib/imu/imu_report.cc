// The HTML report of the accelerometer / gyroscope calibration (calib/report.h does the page).
#include <cmath>
#include <string>
#include <vector>

#include "trimlab/calib/imu_calibration.h"
#include "trimlab/calib/report.h"

namespace trimlab::calib {
namespace {

std::string F(double v, int digits = 6) { return FormatNumber(v, digits); }

void ParamRows(const char* sensor, const std::vector<ImuParameter>& params, Table* t) {
  for (const auto& p : params) {
    t->rows.push_back({sensor, p.name, F(p.value, 9), F(p.sigma, 3), p.unit});
  }
}

void MatrixRows(const char* sensor, const SensorTrim<double>& trim, Table* t) {
  for (int r = 0; r < 3; ++r) {
    t->rows.push_back({r == 0 ? sensor : "", F(trim.matrix(r, 0), 9), F(trim.matrix(r, 1), 9),
                       F(trim.matrix(r, 2), 9), F(trim.offset(r), 9)});
  }
}

void AddSummaries(const Capture& capture, const ImuCalibrationResult& r, Report* report) {
  report->AddSummary("samples", std::to_string(capture.num_samples()));
  report->AddSummary("sample rate", r.sample_rate_hz, "Hz", 5);
  report->AddSummary("static intervals", std::to_string(r.intervals.size()) + " at " +
                                            F(r.chosen_multiplier, 3) + " x the rest variance");
  report->AddSummary("distinct poses", std::to_string(r.distinct_poses) + " (spread " +
                                          F(r.pose_spread, 3) + ", full sphere 0.333)");
  report->AddSummary("accelerometer |a| - g RMS", F(r.accel_rms_before, 4) + " before, " +
                                                     F(r.accel_rms_after, 4) + " after (m/s^2)");
  if (r.gyro_fitted) {
    report->AddSummary("gyroscope direction RMS", F(r.gyro_rms_before_deg, 4) + " before, " +
                                                     F(r.gyro_rms_after_deg, 4) + " after (deg)");
    report->AddSummary("rotation about x, y, z", F(r.rotation_coverage_deg.x(), 4) + ", " +
                                                    F(r.rotation_coverage_deg.y(), 4) + ", " +
                                                    F(r.rotation_coverage_deg.z(), 4) +
                                                    " deg (effective)");
  }
  report->AddSummary("chi-square / dof", "accelerometer " + F(r.accel_cost_per_dof, 4) +
                                            (r.gyro_fitted ? ", gyroscope " +
                                                                 F(r.gyro_cost_per_dof, 4)
                                                           : std::string()));
  if (r.temperature_used) {
    report->AddSummary("temperature", "span " + F(r.temp_span_c, 4) + " degC, offsets of order " +
                                         std::to_string(r.accel_temp_order) + " (accel) and " +
                                         std::to_string(r.gyro_temp_order) + " (gyro) about " +
                                         F(r.temp_ref_c, 4) + " degC");
  }
  report->AddSummary("time", r.elapsed_ms, "ms", 4);
  for (const auto& w : r.warnings) report->AddWarning(w);
  for (const auto& n : r.notes) report->AddNote(n);
}

void AddDetection(const Capture& capture, const ImuCalibrationResult& r,
                  const ImuCalibrationOptions& o, Report* report) {
  // Static detection over the calibrated accelerometer norm.
  report->AddSection("Static intervals");
  {
    const Triad a = capture.GetTriad('a');
    const bool has_temp = capture.Has("temp");
    const std::vector<double>* temp = has_temp ? &capture.Column("temp") : nullptr;
    const std::vector<double>& t = capture.Column("t");
    std::vector<double> norm(capture.num_samples());
    for (std::size_t i = 0; i < norm.size(); ++i) {
      norm[i] = r.accel.Apply(a[i], temp != nullptr ? (*temp)[i] : 0.0).norm();
    }
    XyPlot plot;
    plot.title = "Calibrated accelerometer norm and the detected static intervals";
    plot.x_label = "t (s)";
    plot.y_label = "|a| (m/s^2)";
    plot.series.push_back(Series::Line("|a| calibrated", t, norm));
    Series g = Series::Line("g", {t.front(), t.back()}, {o.gravity, o.gravity});
    g.dashed = true;
    plot.series.push_back(std::move(g));
    for (const auto& iv : r.intervals) plot.shaded.push_back({iv.t_begin, iv.t_end, "static"});
    plot.caption = "Shaded: the static intervals at the chosen threshold (" +
                   std::to_string(r.intervals.size()) + "); the first is the initial rest.";
    report->AddPlot(std::move(plot));
  }
  {
    Table sweep;
    sweep.title = "Detection sweep";
    sweep.headers = {"multiplier", "threshold", "intervals", "accel chi2/dof", "chosen"};
    for (const auto& tr : r.sweep) {
      sweep.rows.push_back({F(tr.multiplier, 3), F(tr.threshold, 4), std::to_string(tr.intervals),
                            tr.fitted ? F(tr.cost_per_dof, 4) : "not fitted",
                            tr.multiplier == r.chosen_multiplier ? "yes" : ""});
    }
    sweep.caption = "Each multiplier of the rest period's variance gives a set of intervals and an "
                    "accelerometer fit; the lowest chi-square per degree of freedom wins.";
    report->AddTable(std::move(sweep));
  }
}

void AddAccelResiduals(const ImuCalibrationResult& r, Report* report) {
  report->AddSection("Accelerometer: norm residual per pose");
  {
    // Before and after differ by orders of magnitude: one plot each, side by side.
    BarPlot before, after;
    before.title = r.accel_counts ? "|a| - g before (sphere fit: offset and one scale)"
                                  : "|a| - g before (raw values)";
    after.title = "|a| - g after calibration";
    before.y_label = "|a| - g (m/s^2)";
    after.y_label = "|a| - g (mm/s^2)";
    before.x_label = after.x_label = "pose (start time, s)";
    before.width = after.width = PlotWidth::kHalf;
    BarSeries b{"before", {}, ""}, a{"after", {}, ""};
    for (const auto& p : r.poses) {
      before.categories.push_back(F(p.t_begin, 4));
      b.values.push_back(p.before);
      a.values.push_back(1e3 * p.after);
    }
    after.categories = before.categories;
    before.series = {b};
    after.series = {a};
    after.caption = "RMS " + F(1e3 * r.accel_rms_after, 3) + " mm/s^2; the noise of one pose mean is "
                    "about the per-sample noise over sqrt(samples).";
    report->AddPlot(std::move(before));
    report->AddPlot(std::move(after));
  }
}

void AddGyroResiduals(const ImuCalibrationResult& r, Report* report) {
  if (!r.gyro_fitted) return;
  report->AddSection("Gyroscope: gravity direction after each motion");
  BarPlot bars;
  bars.title = "Angle between integrated and measured gravity direction per motion";
  bars.x_label = "motion (start time, s)";
  bars.y_label = "direction error (deg)";
  BarSeries before{r.gyro_counts ? "before (common scale, rest bias)" : "before (rest bias)",
                   {}, ""};
  BarSeries after{"after", {}, ""};
  for (const auto& s : r.segments) {
    bars.categories.push_back(F(s.t_begin, 4));
    before.values.push_back(s.before_deg);
    after.values.push_back(s.after_deg);
  }
  bars.series = {before, after};
  bars.log_y = true;
  report->AddPlot(std::move(bars));
}

void AddParameters(const ImuCalibrationResult& r, Report* report) {
  report->AddSection("Parameters");
  {
    Table params;
    params.title = "Estimated parameters (1-sigma from ceres::Covariance)";
    params.headers = {"sensor", "parameter", "value", "1-sigma", "unit"};
    ParamRows("accelerometer", r.accel_params, &params);
    if (r.gyro_fitted) ParamRows("gyroscope", r.gyro_params, &params);
    ParamRows("fixture", r.fixture_params, &params);
    params.caption = "misalignment_ij is the entry (i, j) of T (a small angle in rad); scale_i is "
                     "the diagonal of K in calibrated units per raw unit. Sigmas are scaled by "
                     "max(1, chi2/dof) of their sensor.";
    report->AddTable(std::move(params));
    Table trims;
    trims.title = "Trim: calibrated = matrix * (raw - offset)";
    trims.headers = {"sensor", "matrix col 1", "matrix col 2", "matrix col 3", "offset"};
    MatrixRows("accelerometer", r.accel, &trims);
    if (r.gyro_fitted) MatrixRows("gyroscope", r.gyro, &trims);
    report->AddTable(std::move(trims));
  }
}

}  // namespace

Report BuildImuReport(const Capture& capture, const ImuCalibrationResult& r,
                      const ImuCalibrationOptions& o) {
  Report report("Accelerometer and gyroscope calibration");
  report.SetSubtitle(capture.source);
  AddVerdictAndChecks(r, &report);
  AddSummaries(capture, r, &report);
  AddDetection(capture, r, o, &report);
  AddAccelResiduals(r, &report);
  AddGyroResiduals(r, &report);
  AddParameters(r, &report);
  return report;
}

}  // namespace trimlab::calib
