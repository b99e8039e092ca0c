// HTML report builder (see report.h and docs/reports.md). Plots are plotly.js figures: this file
// only turns plot inputs into plotly trace/layout JSON; drawing is the library's job.
#include "trimlab/calib/report.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <numeric>
#include <string_view>
#include <utility>

#include <nlohmann/json.hpp>

#include "report_assets.h"
#include "trimlab/datasets/atomic_file.h"

#ifndef TRIMLAB_VERSION
#define TRIMLAB_VERSION "unknown"
#endif

namespace trimlab::calib {
namespace {

using nlohmann::json;

constexpr std::size_t kMinPointsPerSeries = 16;
// Past this many shaded intervals per plot, the shortest ones are left out (and said so).
constexpr std::size_t kMaxShadedIntervals = 2000;
constexpr int kMaxHistogramBins = 200;
constexpr int kMinHistogramBins = 5;

// Translucent fills for shaded intervals, one per label in first-seen order.
constexpr const char* kIntervalFills[] = {
    "rgba(44,160,44,0.18)", "rgba(255,127,14,0.20)", "rgba(148,103,189,0.20)",
    "rgba(214,39,40,0.16)", "rgba(23,190,207,0.20)", "rgba(140,86,75,0.20)",
};

// ---- text -------------------------------------------------------------------------------------

// Valid UTF-8 in, valid UTF-8 out: bad bytes become U+FFFD, control characters other than tab and
// newline become spaces (a CR is dropped so CR LF stays one line break).
std::string SanitizeText(const std::string& in) {
  std::string out;
  out.reserve(in.size());
  const std::size_t n = in.size();
  std::size_t i = 0;
  while (i < n) {
    const auto c = static_cast<unsigned char>(in[i]);
    if (c < 0x80) {
      if (c == '\r') {
      } else if ((c < 0x20 && c != '\t' && c != '\n') || c == 0x7f) {
        out += ' ';
      } else {
        out += static_cast<char>(c);
      }
      ++i;
      continue;
    }
    std::size_t len = 0;
    std::uint32_t cp = 0;
    if ((c & 0xE0) == 0xC0) {
      len = 2;
      cp = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3;
      cp = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4;
      cp = c & 0x07;
    }
    bool valid = len != 0 && i + len <= n;
    for (std::size_t k = 1; valid && k < len; ++k) {
      const auto cc = static_cast<unsigned char>(in[i + k]);
      if ((cc & 0xC0) != 0x80) valid = false;
      cp = (cp << 6) | (cc & 0x3F);
    }
    if (valid) {
      const std::uint32_t min_cp = len == 2 ? 0x80 : (len == 3 ? 0x800 : 0x10000);
      valid = cp >= min_cp && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF) &&
              !(cp >= 0x80 && cp < 0xA0);  // C1 controls
    }
    if (valid) {
      out.append(in, i, len);
      i += len;
    } else {
      out += "\xEF\xBF\xBD";
      ++i;
    }
  }
  return out;
}

// Text for plotly labels (titles, axis titles, legend names, categories). Plotly reads a small HTML
// subset in these strings, so < > & are written as entities it decodes back; newlines become <br>.
std::string PlotText(const std::string& text) {
  const std::string clean = SanitizeText(text);
  std::string out;
  out.reserve(clean.size());
  for (char c : clean) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '\n': out += "<br>"; break;
      default: out += c;
    }
  }
  return out;
}

// A CSS colour is passed to plotly only if it looks like one; anything else uses the palette.
bool PlausibleColor(const std::string& color) {
  if (color.empty() || color.size() > 48) return false;
  return std::all_of(color.begin(), color.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '#' || c == '(' || c == ')' ||
           c == ',' || c == '.' || c == '%' || c == ' ';
  });
}

bool PlausibleColorscale(const std::string& name) {
  return !name.empty() && name.size() <= 32 &&
         std::all_of(name.begin(), name.end(),
                     [](char c) { return std::isalpha(static_cast<unsigned char>(c)) != 0; });
}

// ---- numbers ----------------------------------------------------------------------------------

// Significant digits for one array: enough to resolve 1e-5 of its range at its largest magnitude,
// at least 6 and at most 17; a constant array keeps 15 (it prints short anyway).
int DigitsFor(const std::vector<double>& values) {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  double max_abs = 0;
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    max_abs = std::max(max_abs, std::abs(v));
  }
  if (!(hi >= lo)) return 6;
  const double span = hi - lo;
  if (!(span > 0)) return 15;
  const double digits = std::ceil(std::log10(max_abs / span)) + 5;
  return static_cast<int>(std::clamp(digits, 6.0, 17.0));
}

// A number rounded to `digits` significant digits (so the JSON prints it short); null if not
// finite (plotly leaves a gap).
json RoundedNumber(double v, int digits) {
  if (!std::isfinite(v)) return nullptr;
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return std::strtod(buf, nullptr);
}

json NumberArray(const std::vector<double>& values) {
  const int digits = DigitsFor(values);
  json out = json::array();
  for (double v : values) out.push_back(RoundedNumber(v, digits));
  return out;
}

// floor(i * n / m) without overflow for any realistic n and m.
std::size_t ScaledIndex(std::size_t i, std::size_t n, std::size_t m) {
  return i * (n / m) + i * (n % m) / m;
}

template <typename T>
std::vector<T> Pick(const std::vector<T>& v, const std::vector<std::size_t>& indices) {
  std::vector<T> out;
  out.reserve(indices.size());
  for (std::size_t i : indices) out.push_back(v[i]);
  return out;
}

std::string CountText(std::size_t n) {
  // 1234567 -> "1 234 567" (thin groups read well in any locale).
  std::string digits = std::to_string(n);
  std::string out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ' ';
    out += digits[i];
  }
  return out;
}

// ---- plot JSON --------------------------------------------------------------------------------

json AxisJson(const std::string& label, bool log) {
  json axis = {{"title", {{"text", PlotText(label)}}},
               {"automargin", true},
               {"zeroline", false},
               {"showline", true},
               {"linecolor", "#888"},
               {"mirror", true},
               {"gridcolor", "#e5e5e5"}};
  if (log) {
    axis["type"] = "log";
    axis["exponentformat"] = "power";
  }
  return axis;
}

json BaseLayout(const PlotFrame& frame, bool log_x, bool log_y) {
  // The title is an HTML heading above the plot (report.cc AddPlotBlock), so the legend can sit
  // above the plot area without meeting it; plotly widens the top margin to fit the legend.
  return {{"margin", {{"l", 60}, {"r", 16}, {"t", 12}, {"b", 40}}},
          {"xaxis", AxisJson(frame.x_label, log_x)},
          {"yaxis", AxisJson(frame.y_label, log_y)},
          {"legend", {{"orientation", "h"}, {"x", 0}, {"xanchor", "left"}, {"y", 1.0},
                      {"yanchor", "bottom"}}},
          {"hovermode", "closest"},
          {"paper_bgcolor", "#ffffff"},
          {"plot_bgcolor", "#ffffff"},
          {"font", {{"family", "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif"},
                    {"size", 12}}}};
}

const char* ModeOf(SeriesStyle style) {
  switch (style) {
    case SeriesStyle::kMarkers: return "markers";
    case SeriesStyle::kLines: return "lines";
    case SeriesStyle::kLinesAndMarkers: return "lines+markers";
  }
  return "markers";
}

// One scatter trace from a series, downsampled; problems go to `notes`.
json SeriesTrace(const Series& s, std::size_t max_points, std::vector<std::string>* notes) {
  const std::string label = s.name.empty() ? std::string("series") : s.name;
  std::size_t n = std::min(s.x.size(), s.y.size());
  if (s.x.size() != s.y.size()) {
    notes->push_back("'" + label + "': x has " + CountText(s.x.size()) + " values and y " +
                     CountText(s.y.size()) + "; drew the first " + CountText(n) + ".");
  }
  std::vector<double> y(s.y.begin(), s.y.begin() + static_cast<std::ptrdiff_t>(n));
  const std::vector<std::size_t> keep = DownsampleIndices(y, max_points, s.style);
  if (keep.size() < n) {
    notes->push_back("'" + label + "': " + CountText(keep.size()) + " of " + CountText(n) +
                     " points shown (" +
                     (s.style == SeriesStyle::kMarkers ? "uniform stride" : "min/max per run") +
                     ").");
  }
  json trace = {{"type", "scatter"},
                {"mode", ModeOf(s.style)},
                {"name", PlotText(label)},
                {"x", NumberArray(Pick(s.x, keep))},
                {"y", NumberArray(Pick(y, keep))}};
  const bool has_color = PlausibleColor(s.color);
  if (!s.color.empty() && !has_color) {
    notes->push_back("'" + label + "': colour '" + s.color + "' not understood; palette used.");
  }
  if (s.style != SeriesStyle::kLines) {
    json marker = {{"size", s.marker_size > 0 ? s.marker_size : 4.0}};
    if (has_color) marker["color"] = s.color;
    trace["marker"] = marker;
  }
  if (s.style != SeriesStyle::kMarkers) {
    json line = {{"width", n > 2000 ? 1.0 : 1.6}};
    if (has_color) line["color"] = s.color;
    if (s.dashed) line["dash"] = "dash";
    trace["line"] = line;
  }
  const bool has_band = !s.y_low.empty() || !s.y_high.empty();
  if (has_band) {
    if (s.y_low.size() != s.y.size() || s.y_high.size() != s.y.size()) {
      notes->push_back("'" + label + "': y_low/y_high must both be as long as y; band not drawn.");
    } else {
      std::vector<double> plus, minus;
      for (std::size_t i : keep) {
        plus.push_back(s.y_high[i] - s.y[i]);
        minus.push_back(s.y[i] - s.y_low[i]);
      }
      json err = {{"type", "data"},   {"symmetric", false},       {"array", NumberArray(plus)},
                  {"arrayminus", NumberArray(minus)}, {"visible", true}, {"thickness", 1},
                  {"width", 3}};
      if (has_color) err["color"] = s.color;
      trace["error_y"] = err;
    }
  }
  return trace;
}

// Intervals as layout shapes below the traces; a legend entry per label.
json ShadedShapes(const std::vector<ShadedInterval>& intervals, std::vector<std::string>* notes) {
  std::vector<std::string> labels;  // first-seen order
  std::map<std::string, std::vector<std::pair<double, double>>> by_label;
  std::size_t bad = 0;
  for (const ShadedInterval& iv : intervals) {
    if (!std::isfinite(iv.begin) || !std::isfinite(iv.end)) {
      ++bad;
      continue;
    }
    if (by_label.find(iv.label) == by_label.end()) labels.push_back(iv.label);
    by_label[iv.label].emplace_back(std::min(iv.begin, iv.end), std::max(iv.begin, iv.end));
  }
  if (bad > 0) notes->push_back(CountText(bad) + " shaded intervals with non-finite ends skipped.");
  // Merge overlapping intervals of one label.
  struct Band {
    double begin, end;
    std::size_t label;
  };
  std::vector<Band> bands;
  for (std::size_t li = 0; li < labels.size(); ++li) {
    auto& list = by_label[labels[li]];
    std::sort(list.begin(), list.end());
    for (const auto& [b, e] : list) {
      if (!bands.empty() && bands.back().label == li && b <= bands.back().end) {
        bands.back().end = std::max(bands.back().end, e);
      } else {
        bands.push_back({b, e, li});
      }
    }
  }
  if (bands.size() > kMaxShadedIntervals) {
    std::stable_sort(bands.begin(), bands.end(), [](const Band& a, const Band& b) {
      return (a.end - a.begin) > (b.end - b.begin);
    });
    notes->push_back("only the " + CountText(kMaxShadedIntervals) + " longest of " +
                     CountText(bands.size()) + " shaded intervals drawn.");
    bands.resize(kMaxShadedIntervals);
  }
  std::vector<std::size_t> per_label(labels.size(), 0);
  for (const Band& band : bands) ++per_label[band.label];
  std::vector<bool> shown(labels.size(), false);
  json shapes = json::array();
  constexpr std::size_t kFills = sizeof(kIntervalFills) / sizeof(kIntervalFills[0]);
  for (const Band& band : bands) {
    json shape = {{"type", "rect"},
                  {"xref", "x"},
                  {"yref", "paper"},
                  {"x0", RoundedNumber(band.begin, 12)},
                  {"x1", RoundedNumber(band.end, 12)},
                  {"y0", 0},
                  {"y1", 1},
                  {"fillcolor", kIntervalFills[band.label % kFills]},
                  {"line", {{"width", 0}}},
                  {"layer", "below"},
                  {"legendgroup", "shade" + std::to_string(band.label)},
                  {"name", PlotText(labels[band.label] + " (" + CountText(per_label[band.label]) +
                                    ")")},
                  {"showlegend", !shown[band.label]}};
    shown[band.label] = true;
    shapes.push_back(shape);
  }
  return shapes;
}

// Freedman–Diaconis bin count over [lo, hi] for the pooled in-range values.
int AutoBins(std::vector<double> pooled, double lo, double hi) {
  const std::size_t n = pooled.size();
  if (n < 2 || !(hi > lo)) return kMinHistogramBins;
  auto quantile = [&pooled](double q) {
    const auto k = static_cast<std::size_t>(q * static_cast<double>(pooled.size() - 1));
    std::nth_element(pooled.begin(), pooled.begin() + static_cast<std::ptrdiff_t>(k), pooled.end());
    return pooled[k];
  };
  const double iqr = quantile(0.75) - quantile(0.25);
  double bins;
  if (iqr > 0) {
    const double width = 2.0 * iqr / std::cbrt(static_cast<double>(n));
    bins = std::ceil((hi - lo) / width);
  } else {
    bins = std::ceil(std::sqrt(static_cast<double>(n)));
  }
  return static_cast<int>(std::clamp(bins, double{kMinHistogramBins}, double{kMaxHistogramBins}));
}

}  // namespace

// ---- public helpers ---------------------------------------------------------------------------

std::vector<std::size_t> DownsampleIndices(const std::vector<double>& y, std::size_t max_points,
                                           SeriesStyle style) {
  const std::size_t n = y.size();
  max_points = std::max(max_points, kMinPointsPerSeries);
  std::vector<std::size_t> keep;
  if (n <= max_points) {
    keep.resize(n);
    std::iota(keep.begin(), keep.end(), std::size_t{0});
    return keep;
  }
  keep.reserve(max_points);
  if (style == SeriesStyle::kMarkers) {
    for (std::size_t i = 0; i < max_points; ++i) {
      keep.push_back(ScaledIndex(i, n, max_points));
    }
    return keep;
  }
  // Ordered signal: endpoints plus the min and max of each run of the interior indices 1..n-2.
  const std::size_t runs = (max_points - 2) / 2;
  const std::size_t interior = n - 2;
  keep.push_back(0);
  for (std::size_t r = 0; r < runs; ++r) {
    const std::size_t begin = 1 + ScaledIndex(r, interior, runs);
    const std::size_t end = 1 + ScaledIndex(r + 1, interior, runs);
    std::size_t i_min = end, i_max = end;
    for (std::size_t i = begin; i < end; ++i) {
      if (!std::isfinite(y[i])) continue;
      if (i_min == end || y[i] < y[i_min]) i_min = i;
      if (i_max == end || y[i] > y[i_max]) i_max = i;
    }
    if (i_min == end) {
      if (begin < end) keep.push_back(begin);
      continue;
    }
    keep.push_back(std::min(i_min, i_max));
    if (i_max != i_min) keep.push_back(std::max(i_min, i_max));
  }
  keep.push_back(n - 1);
  return keep;
}

std::string HtmlEscape(const std::string& text) {
  const std::string clean = SanitizeText(text);
  std::string out;
  out.reserve(clean.size() + clean.size() / 8);
  for (char c : clean) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string FormatNumber(double value, int significant_digits) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  if (value == 0) return "0";
  char buf[64];
  if (value == std::trunc(value) && std::abs(value) < 1e15) {
    std::snprintf(buf, sizeof buf, "%.0f", value);
  } else {
    std::snprintf(buf, sizeof buf, "%.*g", std::clamp(significant_digits, 1, 17), value);
  }
  return buf;
}

const char* PlotlyVersion() { return report_assets::kPlotlyJsVersion; }
std::size_t PlotlyScriptSize() { return report_assets::kPlotlyJsSize; }

Series Series::Markers(std::string name, std::vector<double> x, std::vector<double> y) {
  Series s;
  s.name = std::move(name);
  s.x = std::move(x);
  s.y = std::move(y);
  s.style = SeriesStyle::kMarkers;
  return s;
}

Series Series::Line(std::string name, std::vector<double> x, std::vector<double> y) {
  Series s = Markers(std::move(name), std::move(x), std::move(y));
  s.style = SeriesStyle::kLines;
  return s;
}

// ---- Report -----------------------------------------------------------------------------------

Report::Report(std::string title, ReportOptions options)
    : title_(std::move(title)), options_(options) {
  options_.max_points_per_series = std::max(options_.max_points_per_series, kMinPointsPerSeries);
}

void Report::SetSubtitle(std::string text) { subtitle_ = std::move(text); }

void Report::AddSummary(std::string key, std::string value) {
  summary_.emplace_back(std::move(key), std::move(value));
}

void Report::AddSummary(std::string key, double value, const std::string& unit,
                        int significant_digits) {
  std::string text = FormatNumber(value, significant_digits);
  if (!unit.empty()) text += " " + unit;
  summary_.emplace_back(std::move(key), std::move(text));
}

void Report::AddNote(std::string text) { notes_.emplace_back(false, std::move(text)); }
void Report::AddWarning(std::string text) { notes_.emplace_back(true, std::move(text)); }

void Report::AddSection(std::string heading) {
  const std::string id = "section-" + std::to_string(++section_count_);
  blocks_.push_back(
      {Block::Kind::kSection, "<h2 id=\"" + id + "\">" + HtmlEscape(heading) + "</h2>\n"});
}

void Report::AddParagraph(std::string text) {
  blocks_.push_back({Block::Kind::kParagraph, "<p class=\"text\">" + HtmlEscape(text) + "</p>\n"});
}

void Report::AddTable(Table table) {
  std::size_t columns = table.headers.size();
  for (const auto& row : table.rows) columns = std::max(columns, row.size());
  std::string html = "<div class=\"table-block\">\n";
  if (!table.title.empty()) html += "<h3>" + HtmlEscape(table.title) + "</h3>\n";
  html += "<table class=\"data\">\n";
  if (!table.headers.empty()) {
    html += "<thead><tr>";
    for (std::size_t c = 0; c < columns; ++c) {
      html += "<th>" + (c < table.headers.size() ? HtmlEscape(table.headers[c]) : "") + "</th>";
    }
    html += "</tr></thead>\n";
  }
  html += "<tbody>\n";
  for (const auto& row : table.rows) {
    html += "<tr>";
    for (std::size_t c = 0; c < columns; ++c) {
      html += "<td>" + (c < row.size() ? HtmlEscape(row[c]) : "") + "</td>";
    }
    html += "</tr>\n";
  }
  html += "</tbody></table>\n";
  if (!table.caption.empty()) html += "<p class=\"caption\">" + HtmlEscape(table.caption) + "</p>\n";
  html += "</div>\n";
  blocks_.push_back({Block::Kind::kTable, std::move(html)});
}

void Report::AddPlotBlock(std::string plot_json, const PlotFrame& frame,
                          std::vector<std::string> notes) {
  const std::string id = "plot-" + std::to_string(plots_.size() + 1);
  const char* width_class = frame.width == PlotWidth::kFull   ? "w-full"
                            : frame.width == PlotWidth::kHalf ? "w-half"
                                                              : "w-third";
  const int height = std::clamp(frame.height_px, 120, 2000);
  std::string html = "<figure class=\"plot " + std::string(width_class) + "\">\n";
  if (!frame.title.empty()) html += "<h3 class=\"plot-title\">" + HtmlEscape(frame.title) + "</h3>\n";
  html += "<div class=\"plotly-target\" id=\"" + id + "\" style=\"height:" + std::to_string(height) +
          "px\"></div>\n";
  if (!frame.caption.empty() || !notes.empty()) {
    html += "<figcaption>";
    if (!frame.caption.empty()) html += HtmlEscape(frame.caption);
    for (const std::string& note : notes) {
      html += "<span class=\"plot-note\">" + HtmlEscape(note) + "</span>";
    }
    html += "</figcaption>\n";
  }
  html += "</figure>\n";
  blocks_.push_back({Block::Kind::kPlot, std::move(html)});
  // The id goes in front so the renderer finds its div; the rest is plotly's figure.
  plots_.push_back("{\"id\":\"" + id + "\"," + plot_json.substr(1));
}

void Report::AddPlot(XyPlot plot) {
  std::vector<std::string> notes;
  json data = json::array();
  for (const Series& s : plot.series) {
    data.push_back(SeriesTrace(s, options_.max_points_per_series, &notes));
  }
  json layout = BaseLayout(plot, plot.log_x, plot.log_y);
  if (plot.equal_aspect) {
    if (plot.log_x || plot.log_y) {
      notes.push_back("equal aspect ignored on log axes.");
    } else {
      layout["yaxis"]["scaleanchor"] = "x";
      layout["yaxis"]["scaleratio"] = 1;
    }
  }
  if (!plot.shaded.empty()) layout["shapes"] = ShadedShapes(plot.shaded, &notes);
  json figure = {{"data", std::move(data)}, {"layout", std::move(layout)}};
  AddPlotBlock(figure.dump(-1, ' ', false, json::error_handler_t::replace), plot, std::move(notes));
}

void Report::AddPlot(HistogramPlot plot) {
  std::vector<std::string> notes;
  std::size_t non_finite = 0;
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  for (const HistogramSeries& s : plot.series) {
    for (double v : s.values) {
      if (!std::isfinite(v)) {
        ++non_finite;
        continue;
      }
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  if (plot.range_min && std::isfinite(*plot.range_min)) lo = *plot.range_min;
  if (plot.range_max && std::isfinite(*plot.range_max)) hi = *plot.range_max;
  if (!(hi >= lo)) {  // no finite value at all, or an inverted range
    if (plot.range_min && plot.range_max) notes.push_back("histogram range is inverted.");
    lo = 0;
    hi = 1;
  }
  if (hi == lo) {
    lo -= 0.5;
    hi += 0.5;
  }
  std::vector<double> pooled;
  std::size_t outside = 0;
  for (const HistogramSeries& s : plot.series) {
    for (double v : s.values) {
      if (!std::isfinite(v)) continue;
      if (v < lo || v > hi) {
        ++outside;
      } else {
        pooled.push_back(v);
      }
    }
  }
  const int bins = plot.bins > 0 ? std::min(plot.bins, 10000) : AutoBins(pooled, lo, hi);
  const double width = (hi - lo) / bins;
  std::vector<double> centers(static_cast<std::size_t>(bins));
  for (int b = 0; b < bins; ++b) centers[static_cast<std::size_t>(b)] = lo + (b + 0.5) * width;

  json data = json::array();
  for (const HistogramSeries& s : plot.series) {
    std::vector<double> counts(static_cast<std::size_t>(bins), 0.0);
    double n_in = 0;
    for (double v : s.values) {
      if (!std::isfinite(v) || v < lo || v > hi) continue;
      const auto b = std::min(bins - 1, static_cast<int>((v - lo) / width));
      counts[static_cast<std::size_t>(std::max(b, 0))] += 1;
      n_in += 1;
    }
    if (plot.density && n_in > 0) {
      for (double& c : counts) c /= n_in * width;
    }
    json trace = {{"type", "bar"},
                  {"name", PlotText(s.name.empty() ? std::string("values") : s.name)},
                  {"x", NumberArray(centers)},
                  {"y", NumberArray(counts)},
                  {"width", RoundedNumber(width, 12)},
                  {"opacity", plot.series.size() > 1 ? 0.6 : 0.85}};
    json marker = {{"line", {{"width", 0}}}};
    if (PlausibleColor(s.color)) marker["color"] = s.color;
    trace["marker"] = marker;
    data.push_back(trace);
  }
  for (const Series& s : plot.overlays) {
    data.push_back(SeriesTrace(s, options_.max_points_per_series, &notes));
  }
  if (non_finite > 0) notes.push_back(CountText(non_finite) + " non-finite values skipped.");
  if (outside > 0) {
    notes.push_back(CountText(outside) + " values outside [" + FormatNumber(lo) + ", " +
                    FormatNumber(hi) + "] not shown.");
  }
  notes.push_back(std::to_string(bins) + " bins of width " + FormatNumber(width, 4) + ".");
  PlotFrame frame = plot;
  if (frame.y_label.empty()) frame.y_label = plot.density ? "density" : "count";
  json layout = BaseLayout(frame, false, plot.log_y);
  layout["barmode"] = "overlay";
  layout["bargap"] = 0;
  json figure = {{"data", std::move(data)}, {"layout", std::move(layout)}};
  AddPlotBlock(figure.dump(-1, ' ', false, json::error_handler_t::replace), frame, std::move(notes));
}

void Report::AddPlot(HeatmapPlot plot) {
  std::vector<std::string> notes;
  std::size_t cols = 0;
  for (const auto& row : plot.z) cols = std::max(cols, row.size());
  bool ragged = false;
  std::vector<double> all;
  for (const auto& row : plot.z) {
    if (row.size() != cols) ragged = true;
    all.insert(all.end(), row.begin(), row.end());
  }
  if (ragged) notes.push_back("rows of unequal length; missing cells left blank.");
  const int digits = DigitsFor(all);
  json z = json::array();
  json text = json::array();
  for (const auto& row : plot.z) {
    json zr = json::array();
    json tr = json::array();
    for (std::size_t c = 0; c < cols; ++c) {
      const double v = c < row.size() ? row[c] : std::numeric_limits<double>::quiet_NaN();
      zr.push_back(RoundedNumber(v, digits));
      tr.push_back(std::isfinite(v) ? FormatNumber(v, plot.value_digits) : std::string());
    }
    z.push_back(std::move(zr));
    text.push_back(std::move(tr));
  }
  json trace = {{"type", "heatmap"}, {"z", std::move(z)}, {"hoverongaps", false}};
  const std::string scale = PlausibleColorscale(plot.colorscale) ? plot.colorscale : "Viridis";
  trace["colorscale"] = scale;
  if (plot.reverse_colorscale) trace["reversescale"] = true;
  if (!plot.z_label.empty()) trace["colorbar"] = {{"title", {{"text", PlotText(plot.z_label)}}}};
  if (plot.z_min) trace["zmin"] = RoundedNumber(*plot.z_min, 15);
  if (plot.z_max) trace["zmax"] = RoundedNumber(*plot.z_max, 15);
  if (plot.show_values) {
    trace["text"] = std::move(text);
    trace["texttemplate"] = "%{text}";
  }
  json layout = BaseLayout(plot, false, false);
  // One axis: category labels, numeric centres, or neither; counts must match the matrix.
  auto set_axis = [&](const char* key, const char* axis_key, const std::vector<std::string>& labels,
                      const std::vector<double>& values, std::size_t count, const char* what) {
    if (!labels.empty() && labels.size() == count) {
      json l = json::array();
      for (const auto& s : labels) l.push_back(PlotText(s));
      trace[key] = std::move(l);
      layout[axis_key]["type"] = "category";
    } else if (!values.empty() && values.size() == count) {
      trace[key] = NumberArray(values);
    } else if (!labels.empty() || !values.empty()) {
      notes.push_back(std::string(what) + " labels do not match the " + std::to_string(count) +
                      " " + what + "s; indices used.");
    }
  };
  set_axis("x", "xaxis", plot.x_labels, plot.x_values, cols, "column");
  set_axis("y", "yaxis", plot.y_labels, plot.y_values, plot.z.size(), "row");
  if (plot.reverse_y) layout["yaxis"]["autorange"] = "reversed";
  layout["xaxis"]["showgrid"] = false;
  layout["yaxis"]["showgrid"] = false;
  layout["margin"]["r"] = 8;
  json figure = {{"data", json::array({std::move(trace)})}, {"layout", std::move(layout)}};
  AddPlotBlock(figure.dump(-1, ' ', false, json::error_handler_t::replace), plot, std::move(notes));
}

void Report::AddPlot(BarPlot plot) {
  std::vector<std::string> notes;
  json categories = json::array();
  for (const auto& c : plot.categories) categories.push_back(PlotText(c));
  json data = json::array();
  for (const BarSeries& s : plot.series) {
    std::vector<double> values = s.values;
    if (values.size() != plot.categories.size()) {
      notes.push_back("'" + s.name + "': " + std::to_string(values.size()) + " values for " +
                      std::to_string(plot.categories.size()) + " categories.");
      values.resize(plot.categories.size(), std::numeric_limits<double>::quiet_NaN());
    }
    json trace = {{"type", "bar"},
                  {"name", PlotText(s.name)},
                  {"x", categories},
                  {"y", NumberArray(values)}};
    if (PlausibleColor(s.color)) trace["marker"] = {{"color", s.color}};
    data.push_back(std::move(trace));
  }
  json layout = BaseLayout(plot, false, plot.log_y);
  layout["barmode"] = "group";
  layout["xaxis"]["type"] = "category";
  json figure = {{"data", std::move(data)}, {"layout", std::move(layout)}};
  AddPlotBlock(figure.dump(-1, ' ', false, json::error_handler_t::replace), plot, std::move(notes));
}

namespace {

constexpr const char kStyle[] = R"css(
:root { color-scheme: light; }
* { box-sizing: border-box; }
body { margin: 0; padding: 24px 32px 40px; font: 14px/1.45 system-ui, -apple-system, "Segoe UI",
       Roboto, sans-serif; color: #1d1d1f; background: #f6f7f9; }
header h1 { margin: 0 0 4px; font-size: 24px; }
header .subtitle { margin: 0; color: #555; white-space: pre-wrap; word-break: break-all; }
h2 { margin: 28px 0 8px; font-size: 18px; border-bottom: 1px solid #d9dce1; padding-bottom: 4px; }
h3 { margin: 8px 0 6px; font-size: 15px; }
table { border-collapse: collapse; background: #fff; }
th, td { border: 1px solid #d9dce1; padding: 4px 10px; text-align: left; vertical-align: top;
         white-space: pre-wrap; }
th { background: #eef0f3; }
table.summary th { font-weight: 600; min-width: 12em; }
section.top { display: flex; flex-wrap: wrap; gap: 16px 32px; margin: 16px 0; align-items: flex-start; }
ul.notes { margin: 0; padding: 0; list-style: none; max-width: 60em; }
ul.notes li { margin: 0 0 6px; padding: 6px 10px; border-left: 4px solid #7a9cc6; background: #fff;
              white-space: pre-wrap; }
ul.notes li.warning { border-left-color: #d9822b; background: #fff6e8; }
main { display: grid; grid-template-columns: repeat(6, minmax(0, 1fr)); gap: 14px; }
main > * { grid-column: span 6; }
main > .w-half { grid-column: span 3; }
main > .w-third { grid-column: span 2; }
@media (max-width: 900px) { main > .w-half, main > .w-third { grid-column: span 6; } }
h3.plot-title { margin: 4px 8px 0; font-size: 14px; font-weight: 600; }
figure.plot { margin: 0; background: #fff; border: 1px solid #e1e4e8; border-radius: 4px; padding: 4px; }
figcaption { padding: 4px 8px 6px; color: #444; white-space: pre-wrap; }
.plot-note { display: block; color: #777; font-size: 12px; }
.plot-error { padding: 16px; color: #a4000f; }
p.text, p.caption { margin: 4px 0; white-space: pre-wrap; max-width: 70em; }
.table-block { overflow-x: auto; }
footer { margin-top: 32px; color: #777; font-size: 12px; }
)css";

// Catches script errors from the start so the page (and report_browser_check.sh) can tell.
constexpr const char kErrorHook[] = R"js(
window.trimlabErrors = [];
window.addEventListener('error', function (e) {
  window.trimlabErrors.push(String(e.message || e));
  document.documentElement.setAttribute('data-trimlab-errors', window.trimlabErrors.join(' | '));
});
)js";

// Hands each figure to plotly and records the outcome on <body> (data-trimlab-status = ok|error).
constexpr const char kRenderer[] = R"js(
(function () {
  'use strict';
  var body = document.body;
  var figures;
  try {
    figures = JSON.parse(document.getElementById('trimlab-report-data').textContent).plots;
  } catch (err) {
    body.setAttribute('data-trimlab-status', 'error');
    throw err;
  }
  function fail(div, err) {
    window.trimlabErrors.push(String(err));
    div.innerHTML = '';
    var p = document.createElement('p');
    p.className = 'plot-error';
    p.textContent = 'This plot could not be drawn: ' + err;
    div.appendChild(p);
  }
  if (typeof Plotly === 'undefined') {
    figures.forEach(function (f) { fail(document.getElementById(f.id), 'plotly.js did not load'); });
    body.setAttribute('data-trimlab-status', 'error');
    return;
  }
  // No button may send the chart anywhere: plotly's "Share chart" uploads to its cloud.
  var config = {
    displaylogo: false, responsive: true, showSendToCloud: false, showEditInChartStudio: false,
    showLink: false, plotlyServerURL: '',
    modeBarButtonsToRemove: ['sendChartToCloud', 'select2d', 'lasso2d', 'zoomIn2d', 'zoomOut2d',
                             'autoScale2d', 'toggleSpikelines', 'hoverClosestCartesian',
                             'hoverCompareCartesian'],
    toImageButtonOptions: { scale: 2 }
  };
  var pending = figures.map(function (f) {
    var div = document.getElementById(f.id);
    try {
      return Plotly.newPlot(div, f.data, f.layout, config).then(
        function () { return true; }, function (err) { fail(div, err); return false; });
    } catch (err) {
      fail(div, err);
      return Promise.resolve(false);
    }
  });
  Promise.all(pending).then(function (drawn) {
    var n = drawn.filter(Boolean).length;
    body.setAttribute('data-trimlab-plots', n + '/' + drawn.length);
    body.setAttribute('data-trimlab-status',
                      n === drawn.length && window.trimlabErrors.length === 0 ? 'ok' : 'error');
  });
})();
)js";

// JSON inside <script>: '<', '>' and '&' only occur inside strings there, where \u escapes mean
// the same, so no "</script>" or "<!--" can end the element early.
std::string ScriptSafeJson(const std::string& json_text) {
  std::string out;
  out.reserve(json_text.size() + 64);
  for (char c : json_text) {
    switch (c) {
      case '<': out += "\\u003c"; break;
      case '>': out += "\\u003e"; break;
      case '&': out += "\\u0026"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace

std::string Report::ToHtml() const {
  std::string data = "{\"plots\":[";
  for (std::size_t i = 0; i < plots_.size(); ++i) {
    if (i > 0) data += ',';
    data += plots_[i];
  }
  data += "]}";

  std::string html;
  html.reserve(report_assets::kPlotlyJsSize + data.size() + 64 * 1024);
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  html += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  html += "<meta name=\"generator\" content=\"trimlab " TRIMLAB_VERSION "\">\n";
  html += "<title>" + HtmlEscape(title_) + "</title>\n<style>" + kStyle + "</style>\n";
  html += std::string("<script>") + kErrorHook + "</script>\n</head>\n";
  html += "<body data-trimlab-status=\"pending\">\n<header>\n<h1>" + HtmlEscape(title_) + "</h1>\n";
  if (!subtitle_.empty()) html += "<p class=\"subtitle\">" + HtmlEscape(subtitle_) + "</p>\n";
  html += "</header>\n";

  if (!summary_.empty() || !notes_.empty()) {
    html += "<section class=\"top\">\n";
    if (!summary_.empty()) {
      html += "<table class=\"summary\"><tbody>\n";
      for (const auto& [key, value] : summary_) {
        html += "<tr><th>" + HtmlEscape(key) + "</th><td>" + HtmlEscape(value) + "</td></tr>\n";
      }
      html += "</tbody></table>\n";
    }
    if (!notes_.empty()) {
      html += "<ul class=\"notes\">\n";
      for (const auto& [is_warning, text] : notes_) {
        html += is_warning ? "<li class=\"warning\"><strong>Warning:</strong> " : "<li>";
        html += HtmlEscape(text) + "</li>\n";
      }
      html += "</ul>\n";
    }
    html += "</section>\n";
  }

  html += "<main>\n";
  for (const Block& block : blocks_) html += block.html;
  html += "</main>\n";
  if (!plots_.empty()) {
    html += "<noscript><p>The plots in this report need JavaScript.</p></noscript>\n";
  }
  html += "<footer>Generated by trimlab " TRIMLAB_VERSION ". Plots drawn by plotly.js ";
  html += report_assets::kPlotlyJsVersion;
  html += " (MIT licence, copyright Plotly, Inc.), embedded in this file: it needs no network.</footer>\n";

  html += "<script type=\"application/json\" id=\"trimlab-report-data\">" + ScriptSafeJson(data) +
          "</script>\n";
  html += "<script>\n";
  for (std::size_t i = 0; i < report_assets::kPlotlyJsChunkCount; ++i) {
    html += report_assets::kPlotlyJsChunks[i];
  }
  html += "\n</script>\n";
  html += std::string("<script>") + kRenderer + "</script>\n</body>\n</html>\n";
  return html;
}

Status Report::Write(const std::string& path) const {
  return WriteFileAtomically(path, ToHtml());
}

}  // namespace trimlab::calib
