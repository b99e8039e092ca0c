// The Allan variance report: verdict and checks, the fitted terms, and one log-log plot per axis
// with the deviation, its confidence band, each supported term's line and their sum.
#include <cmath>
#include <string>

#include "trimlab/calib/allan.h"

namespace trimlab::calib {
namespace {

const char* const kTermColor[kAllanTerms] = {"#9467bd", "#2ca02c", "#ff7f0e", "#d62728",
                                             "#8c564b"};
const char* const kTermLabel[kAllanTerms] = {"quantisation Q", "white noise N",
                                             "bias instability B", "rate random walk K",
                                             "rate ramp R"};

void AddTermsTable(const AllanSensor& s, const std::string& name, Report* report) {
  Table t;
  t.title = name + ": fitted terms (1 sigma)";
  t.headers = {"term", "unit", s.axes[0].column, s.axes[1].column, s.axes[2].column};
  for (int j = 0; j < kAllanTerms; ++j) {
    std::vector<std::string> row = {AllanTermKey(AllanTerm(j)),
                                    AllanTermUnit(AllanTerm(j), s.rate_unit)};
    for (const AllanAxis& a : s.axes) {
      const AllanTermFit& f = a.terms[j];
      row.push_back(f.supported ? FormatNumber(f.value, 4) + " ± " + FormatNumber(f.sigma, 2) +
                                      " (tau " + FormatNumber(f.tau_min_s, 3) + " to " +
                                      FormatNumber(f.tau_max_s, 3) + " s)"
                                : "not supported by this log");
    }
    t.rows.push_back(std::move(row));
  }
  t.caption = "A term is supported where it carries at least a quarter of the fitted variance "
              "over two or more taus and its value exceeds 3 standard deviations.";
  report->AddTable(std::move(t));
}

XyPlot AxisPlot(const AllanAxis& a, const std::string& unit, double confidence) {
  XyPlot plot;
  plot.title = a.column + " Allan deviation";
  plot.x_label = "tau (s)";
  plot.y_label = "Allan deviation (" + unit + ")";
  plot.log_x = plot.log_y = true;
  plot.width = PlotWidth::kHalf;
  const AllanCurve& c = a.curve;
  Series data = Series::Line("measured (" + FormatNumber(100 * confidence, 3) + " % band)",
                             c.tau_s, c.adev);
  data.style = SeriesStyle::kLinesAndMarkers;
  data.color = "#1f77b4";
  data.y_low = c.adev_low;
  data.y_high = c.adev_high;
  plot.series.push_back(std::move(data));
  std::vector<double> sum(c.tau_s.size(), 0.0);
  for (int j = 0; j < kAllanTerms; ++j) {
    const AllanTermFit& f = a.terms[j];
    if (!f.supported) continue;
    std::vector<double> y;
    for (size_t i = 0; i < c.tau_s.size(); ++i) {
      const double v = AllanTermVariance(AllanTerm(j), f.value, c.tau_s[i]);
      sum[i] += v;
      y.push_back(std::sqrt(v));
    }
    Series line = Series::Line(kTermLabel[j], c.tau_s, y);
    line.dashed = true;
    line.color = kTermColor[j];
    plot.series.push_back(std::move(line));
  }
  for (double& v : sum) v = std::sqrt(v);
  Series total = Series::Line("sum of the fitted terms", c.tau_s, sum);
  total.color = "black";
  plot.series.push_back(std::move(total));
  plot.caption = "fit residual RMS " + FormatNumber(a.fit_rms_sigma, 3) + " sigma";
  return plot;
}

void AddSensor(const AllanSensor& s, const std::string& name, double confidence, Report* report) {
  if (!s.present) return;
  report->AddSection(name);
  AddTermsTable(s, name, report);
  for (const AllanAxis& a : s.axes) report->AddPlot(AxisPlot(a, s.rate_unit, confidence));
}

}  // namespace

Report BuildAllanReport(const Capture& capture, const AllanResult& r) {
  Report report("Allan variance noise identification");
  report.SetSubtitle(capture.source);
  AddVerdictAndChecks(r, &report);
  report.AddSummary("samples", std::to_string(r.samples));
  report.AddSummary("sample rate", r.sample_rate_hz, "Hz", 6);
  report.AddSummary("duration", r.duration_s, "s", 6);
  report.AddSummary("taus per octave", std::to_string(r.taus_per_octave));
  for (const std::string& n : r.notes) report.AddNote(n);
  AddSensor(r.gyroscope, "Gyroscope", r.confidence, &report);
  AddSensor(r.accelerometer, "Accelerometer", r.confidence, &report);
  return report;
}

}  // namespace trimlab::calib
