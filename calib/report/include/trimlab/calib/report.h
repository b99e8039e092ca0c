// HTML reports: the one report module every pipeline uses (docs/reports.md).
//
// A Report is built up in order — title, run summary, notes and warnings, then sections, text,
// tables and plots — and rendered to ONE self-contained HTML file: the vendored plotly.js
// (third_party/plotly, MIT) is inlined, the plot data travel as JSON inside the page, and the page
// loads nothing from the network. All text given here is user text: it is escaped for HTML and for
// plotly's label markup, so file names like "a<b>&c.csv" show literally.
//
//   Report report("Magnetometer calibration");
//   report.SetSubtitle(input_path);
//   report.AddSummary("samples", std::to_string(n));
//   report.AddSummary("fit error", fit_error_percent, "%");
//   report.AddWarning("coverage 41 %: the fit extrapolates below the horizon");
//   XyPlot xy;
//   xy.title = "XY projection";  xy.x_label = "mx (uT)";  xy.y_label = "my (uT)";
//   xy.equal_aspect = true;  xy.width = PlotWidth::kThird;
//   xy.series.push_back(Series::Markers("raw", mx, my));
//   xy.series.push_back(Series::Line("fitted ellipse", ex, ey));
//   report.AddPlot(std::move(xy));
//   TRIMLAB_RETURN_IF_ERROR(report.Write(report_path));
//
// Plots keep only what they draw: each series longer than ReportOptions::max_points_per_series is
// reduced when it is added (rule below), and histograms are binned here, so a report stays small
// whatever the capture size. Rendering never fails: inconsistent plot input (x and y of different
// lengths, ragged heatmap rows, wrong label counts) is drawn as far as it is consistent and named
// in a visible warning under the plot.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "trimlab/datasets/status.h"

namespace trimlab::calib {

// ---- plot inputs ------------------------------------------------------------------------------

// How a series is drawn. The style also picks the downsampling rule (see DownsampleIndices).
enum class SeriesStyle {
  kMarkers,          // a point cloud (order does not matter)
  kLines,            // an ordered curve or signal (x increasing, e.g. time)
  kLinesAndMarkers,  // an ordered curve with its points marked (few points, e.g. Allan deviation)
};

// One named set of (x, y) points.
struct Series {
  std::string name;
  std::vector<double> x;
  std::vector<double> y;
  SeriesStyle style = SeriesStyle::kMarkers;
  // CSS colour ("#1f77b4", "rgb(31,119,180)", "rgba(0,0,0,0.3)", "gray"); empty = the palette.
  std::string color;
  bool dashed = false;     // dashed line (reference slopes, fitted curves)
  double marker_size = 0;  // marker diameter in px; 0 = 4 px
  // Optional confidence band per point as absolute bounds (y_low <= y <= y_high), drawn as error
  // bars; either empty or as long as y.
  std::vector<double> y_low;
  std::vector<double> y_high;

  static Series Markers(std::string name, std::vector<double> x, std::vector<double> y);
  static Series Line(std::string name, std::vector<double> x, std::vector<double> y);
};

// An x interval drawn as a translucent band over the full plot height (e.g. detected static
// intervals over a gyro signal). Intervals with the same label share a colour and legend entry.
struct ShadedInterval {
  double begin = 0;
  double end = 0;
  std::string label = "interval";
};

enum class PlotWidth { kFull, kHalf, kThird };  // share of the page width (full on narrow screens)

// Fields every plot has.
struct PlotFrame {
  std::string title;    // a heading above the plot
  std::string x_label;  // axis titles carry the unit: "t (s)", "mx (uT)"
  std::string y_label;
  std::string caption;  // text under the plot
  PlotWidth width = PlotWidth::kFull;
  int height_px = 420;
};

// Scatter plots, line plots, log-log plots and time series: any set of (x, y) series.
//  - scatter:      series of SeriesStyle::kMarkers; equal_aspect = true for magnetometer projections
//  - log-log:      log_x = log_y = true (Allan deviation); non-positive values are not drawn
//  - time series:  kLines series over t, with `shaded` intervals behind them
struct XyPlot : PlotFrame {
  std::vector<Series> series;
  bool equal_aspect = false;  // one unit on x is as long as one unit on y
  bool log_x = false;
  bool log_y = false;
  std::vector<ShadedInterval> shaded;
};

// One distribution in a histogram.
struct HistogramSeries {
  std::string name;
  std::vector<double> values;
  std::string color;  // empty = the palette
};

// Histograms are binned in C++ (all series share the bins) and drawn as bars, so the report holds
// bin counts, never the raw values. Non-finite values are skipped; values outside `range` are left
// out; both are counted in the caption.
struct HistogramPlot : PlotFrame {
  std::vector<HistogramSeries> series;
  int bins = 0;  // 0 = Freedman–Diaconis width over the range, clamped to 5..200 bins
  std::optional<double> range_min;  // default: the smallest finite value of all series
  std::optional<double> range_max;  // default: the largest
  bool density = false;  // y = probability density (count / (n * bin width)) instead of count
  bool log_y = false;
  // Curves drawn over the bars (e.g. the Gaussian a residual should follow); in density units when
  // density is true.
  std::vector<Series> overlays;
};

// A matrix of values as coloured cells: sphere-coverage maps, confusion matrices.
// z[row][col]; rows run along y, columns along x. NaN cells stay blank.
struct HeatmapPlot : PlotFrame {
  std::vector<std::vector<double>> z;
  // Axes are either categories (labels, e.g. class names) or numeric cell centres (values, e.g.
  // azimuth in degrees); give at most one of the two per axis, or neither (0, 1, 2, ...).
  std::vector<std::string> x_labels;
  std::vector<std::string> y_labels;
  std::vector<double> x_values;
  std::vector<double> y_values;
  bool show_values = false;  // write each cell's value in it (confusion matrices)
  int value_digits = 4;      // significant digits of those values; integers are written exactly
  bool reverse_y = false;    // first row at the top (confusion matrices read top-down)
  // A plotly colour-scale name: Viridis, Cividis, Blues, Greys, Reds, YlGnBu, RdBu, Hot, ...
  // Plotly's Blues, Greys, Reds and YlGnBu run dark -> light; reverse them for light = low.
  std::string colorscale = "Viridis";
  bool reverse_colorscale = false;
  std::string z_label;                 // colour-bar title
  std::optional<double> z_min;
  std::optional<double> z_max;
};

// Grouped bars over categories (per-class accuracy, per-axis errors).
struct BarSeries {
  std::string name;
  std::vector<double> values;  // one per category
  std::string color;
};
struct BarPlot : PlotFrame {
  std::vector<std::string> categories;
  std::vector<BarSeries> series;
  bool log_y = false;
};

// A table of text cells. Rows shorter than the header are padded with empty cells.
struct Table {
  std::string title;
  std::vector<std::string> headers;
  std::vector<std::vector<std::string>> rows;
  std::string caption;
};

// ---- the report -------------------------------------------------------------------------------

struct ReportOptions {
  // Series longer than this are downsampled when added (see DownsampleIndices). At least 16.
  std::size_t max_points_per_series = 20000;
};

class Report {
 public:
  explicit Report(std::string title, ReportOptions options = {});

  // A line under the title, typically the input file and job.
  void SetSubtitle(std::string text);

  // Run summary: a key/value table at the top, in insertion order.
  void AddSummary(std::string key, std::string value);
  // A number with `significant_digits` digits and an optional unit: "23.4567 uT".
  void AddSummary(std::string key, double value, const std::string& unit = "",
                  int significant_digits = 6);

  // Notes and warnings sit in a box under the summary; warnings are highlighted.
  void AddNote(std::string text);
  void AddWarning(std::string text);

  // The body, in insertion order: headings, paragraphs, tables and plots.
  void AddSection(std::string heading);  // anchored: report.html#section-1, #section-2, ...
  void AddParagraph(std::string text);  // line breaks are kept
  void AddTable(Table table);
  void AddPlot(XyPlot plot);
  void AddPlot(HistogramPlot plot);
  void AddPlot(HeatmapPlot plot);
  void AddPlot(BarPlot plot);

  std::size_t plot_count() const { return plots_.size(); }

  // The whole page. Deterministic: the same calls give the same bytes (no time stamps).
  std::string ToHtml() const;
  // Writes ToHtml() through WriteFileAtomically: on failure an existing file is left untouched.
  Status Write(const std::string& path) const;

 private:
  struct Block {
    enum class Kind { kSection, kParagraph, kTable, kPlot } kind;
    std::string html;  // rendered and escaped when added
  };
  void AddPlotBlock(std::string plot_json, const PlotFrame& frame, std::vector<std::string> notes);

  std::string title_;
  std::string subtitle_;
  ReportOptions options_;
  std::vector<std::pair<std::string, std::string>> summary_;
  std::vector<std::pair<bool, std::string>> notes_;  // (is_warning, text)
  std::vector<Block> blocks_;
  int section_count_ = 0;  // sections get ids section-1, section-2, ... (link with #section-2)
  std::vector<std::string> plots_;  // serialised {"id", "data", "layout"} objects
};

// ---- helpers (public for pipelines and tests) -------------------------------------------------

// The indices a series of y.size() points keeps when reduced to at most max_points (>= 16):
//  - n <= max_points: every index.
//  - kMarkers (point clouds): a uniform stride, index floor(i * n / max_points) for
//    i = 0 .. max_points-1. It depends on n only, so clouds of equal length (the three projections
//    of one capture) keep the same samples.
//  - kLines, kLinesAndMarkers (ordered signals): the first and last index, and for each of
//    (max_points - 2) / 2 equal runs of consecutive indices the indices of its smallest and largest
//    finite y, in order, so spikes and the signal envelope survive. A run without a finite y keeps
//    its first index (a gap stays a gap).
std::vector<std::size_t> DownsampleIndices(const std::vector<double>& y, std::size_t max_points,
                                           SeriesStyle style);

// Escapes text for HTML element content and attribute values (& < > " '), after replacing invalid
// UTF-8 with U+FFFD and control characters other than tab and newline with spaces.
std::string HtmlEscape(const std::string& text);

// Formats a number with `significant_digits` digits ("%.*g"); integers below 1e15 exactly;
// "nan", "inf", "-inf" for non-finite values.
std::string FormatNumber(double value, int significant_digits = 6);

// Version of the embedded plotly.js, e.g. "4.1.1", and its size in bytes (the fixed overhead of
// every report).
const char* PlotlyVersion();
std::size_t PlotlyScriptSize();

}  // namespace trimlab::calib
