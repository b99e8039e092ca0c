// Tests for the HTML report module (calib/include/trimlab/calib/report.h).
#include "trimlab/calib/report.h"

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "trimlab/datasets/atomic_file.h"
#include "common/temp_dir.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using trimlab::kPi;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string TempDir() {
  std::string tmpl = trimlab::testing::TempPath("report_test.XXXXXX");
  const char* dir = mkdtemp(tmpl.data());
  EXPECT_NE(dir, nullptr);
  return dir ? std::string(dir) : std::string();
}

// The JSON block with the plot figures, parsed back.
nlohmann::json ReportData(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"trimlab-report-data\">";
  const auto begin = html.find(open);
  if (begin == std::string::npos) return nullptr;
  const auto start = begin + open.size();
  const auto end = html.find("</script>", start);
  if (end == std::string::npos) return nullptr;
  return nlohmann::json::parse(html.substr(start, end - start));
}

// A report with every plot kind, on simulated data; also written for the browser check.
Report MakeSampleReport() {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.3);
  Report report("Sample report <all plot kinds> & escaping");
  report.SetSubtitle("input: /tmp/captures/mag <run 3> & \"final\".csv");
  report.AddSummary("samples", "1200");
  report.AddSummary("field strength", 48.123456789, "uT");
  report.AddSummary("fit error", 0.61, "%", 3);
  report.AddNote("Units assumed: uT (field magnitude 48 uT).");
  report.AddWarning("coverage 62 %: no samples below -40 deg elevation <south cap>.");

  report.AddSection("Magnetometer projections");
  std::vector<double> mx, my, mz, ex, ey;
  for (int i = 0; i < 1200; ++i) {
    const double az = 2 * kPi * i / 1200.0 * 7.0;
    const double el = std::asin(2.0 * ((i * 0.618034) - std::floor(i * 0.618034)) - 1.0);
    mx.push_back(12 + 55 * std::cos(el) * std::cos(az) + noise(rng));
    my.push_back(-8 + 45 * std::cos(el) * std::sin(az) + noise(rng));
    mz.push_back(30 + 50 * std::sin(el) + noise(rng));
  }
  for (int i = 0; i <= 180; ++i) {
    ex.push_back(12 + 55 * std::cos(2 * kPi * i / 180));
    ey.push_back(-8 + 45 * std::sin(2 * kPi * i / 180));
  }
  const char* names[3][2] = {{"mx (uT)", "my (uT)"}, {"mx (uT)", "mz (uT)"}, {"my (uT)", "mz (uT)"}};
  const std::vector<double>* axes[3][2] = {{&mx, &my}, {&mx, &mz}, {&my, &mz}};
  for (int p = 0; p < 3; ++p) {
    XyPlot xy;
    xy.title = std::string(names[p][0]).substr(0, 2) + " vs " + std::string(names[p][1]).substr(0, 2);
    xy.x_label = names[p][0];
    xy.y_label = names[p][1];
    xy.equal_aspect = true;
    xy.width = PlotWidth::kThird;
    xy.height_px = 380;
    xy.series.push_back(Series::Markers("raw", *axes[p][0], *axes[p][1]));
    if (p == 0) {
      Series fit = Series::Line("fitted ellipse", ex, ey);
      fit.color = "#d62728";
      xy.series.push_back(fit);
    }
    report.AddPlot(xy);
  }

  report.AddSection("Residuals");
  HistogramPlot hist;
  hist.title = "Residual histogram";
  hist.x_label = "residual (uT)";
  hist.width = PlotWidth::kHalf;
  hist.density = true;
  HistogramSeries res{"residual", {}, ""};
  for (int i = 0; i < 5000; ++i) res.values.push_back(noise(rng));
  hist.series.push_back(res);
  Series pdf;
  pdf.name = "N(0, 0.3^2)";
  pdf.style = SeriesStyle::kLines;
  pdf.color = "black";
  for (int i = -40; i <= 40; ++i) {
    const double x = i * 0.03;
    pdf.x.push_back(x);
    pdf.y.push_back(std::exp(-0.5 * x * x / 0.09) / (0.3 * std::sqrt(2 * kPi)));
  }
  hist.overlays.push_back(pdf);
  report.AddPlot(hist);

  HeatmapPlot coverage;
  coverage.title = "Sphere coverage (samples per bin)";
  coverage.x_label = "azimuth (deg)";
  coverage.y_label = "elevation (deg)";
  coverage.z_label = "samples";
  coverage.width = PlotWidth::kHalf;
  for (int r = 0; r < 6; ++r) {
    coverage.y_values.push_back(-75 + 30 * r);
    std::vector<double> row;
    for (int c = 0; c < 12; ++c) row.push_back(r == 0 ? 0 : (r * 7 + c * 3) % 23);
    coverage.z.push_back(row);
  }
  for (int c = 0; c < 12; ++c) coverage.x_values.push_back(15 + 30 * c);
  coverage.colorscale = "Blues";
  coverage.reverse_colorscale = true;
  report.AddPlot(coverage);

  report.AddSection("Allan deviation and static intervals");
  XyPlot allan;
  allan.title = "Allan deviation";
  allan.x_label = "tau (s)";
  allan.y_label = "sigma (rad/s)";
  allan.log_x = allan.log_y = true;
  allan.width = PlotWidth::kHalf;
  Series adev;
  adev.name = "gx";
  adev.style = SeriesStyle::kLinesAndMarkers;
  Series slope = Series::Line("slope -1/2 (ARW)", {}, {});
  slope.dashed = true;
  for (int k = 0; k < 16; ++k) {
    const double tau = 0.01 * std::pow(2.0, k);
    const double sigma = std::sqrt(1e-6 / tau + 1e-10 * tau) + 2e-5;
    adev.x.push_back(tau);
    adev.y.push_back(sigma);
    adev.y_low.push_back(sigma * (1 - 0.5 / std::sqrt(16.0 - k)));
    adev.y_high.push_back(sigma * (1 + 0.5 / std::sqrt(16.0 - k)));
    slope.x.push_back(tau);
    slope.y.push_back(1e-3 / std::sqrt(tau));
  }
  allan.series.push_back(adev);
  allan.series.push_back(slope);
  report.AddPlot(allan);

  XyPlot gyro;
  gyro.title = "Gyro with detected static intervals";
  gyro.x_label = "t (s)";
  gyro.y_label = "rate (rad/s)";
  gyro.width = PlotWidth::kHalf;
  Series gx = Series::Line("gx", {}, {});
  Series gy = Series::Line("gy", {}, {});
  for (int i = 0; i < 50000; ++i) {
    const double t = i * 0.002;
    const bool moving = std::fmod(t, 20.0) > 12.0;
    gx.x.push_back(t);
    gx.y.push_back((moving ? 1.5 * std::sin(2 * kPi * 0.5 * t) : 0) + 0.01 * noise(rng));
    gy.x.push_back(t);
    gy.y.push_back((moving ? 0.8 * std::cos(2 * kPi * 0.3 * t) : 0) + 0.01 * noise(rng));
  }
  gyro.series.push_back(gx);
  gyro.series.push_back(gy);
  for (int k = 0; k < 5; ++k) gyro.shaded.push_back({20.0 * k + 0.5, 20.0 * k + 11.5, "static"});
  gyro.shaded.push_back({93.0, 96.0, "rejected <disturbed>"});
  report.AddPlot(gyro);

  report.AddSection("Classifier");
  HeatmapPlot confusion;
  confusion.title = "Confusion matrix";
  confusion.x_label = "predicted";
  confusion.y_label = "true";
  confusion.x_labels = confusion.y_labels = {"walk", "run", "stairs <up>", "still"};
  confusion.z = {{50, 3, 2, 0}, {4, 61, 1, 0}, {6, 2, 40, 0}, {0, 0, 1, 77}};
  confusion.show_values = true;
  confusion.reverse_y = true;
  confusion.colorscale = "Blues";
  confusion.reverse_colorscale = true;
  confusion.width = PlotWidth::kHalf;
  report.AddPlot(confusion);

  BarPlot bars;
  bars.title = "Per-class recall";
  bars.categories = {"walk", "run", "stairs <up>", "still"};
  bars.series.push_back({"recall", {0.91, 0.92, 0.83, 0.99}, ""});
  bars.y_label = "recall";
  bars.width = PlotWidth::kHalf;
  report.AddPlot(bars);

  Table table;
  table.title = "Parameters";
  table.headers = {"parameter", "value", "1-sigma"};
  table.rows = {{"offset x", "12.01 uT", "0.02 uT"}, {"offset y", "-7.98 uT", "0.02 uT"},
                {"W <1,1>", "1.0012", "0.0004"}};
  table.caption = "Covariance from ceres::Covariance & the Jacobian at the solution.";
  report.AddTable(table);
  report.AddParagraph("Paragraph text <b>not bold</b>\nsecond line.");
  return report;
}

// Built once: most tests only read it.
const Report& SampleReport() {
  static const Report* report = new Report(MakeSampleReport());
  return *report;
}

TEST(Report, EmbedsTheWholePlottingLibraryOnce) {
  const std::string html = SampleReport().ToHtml();
  const std::string js = ReadAll(std::string(TRIMLAB_SOURCE_DIR) +
                                 "/third_party/plotly/plotly-cartesian.min.js");
  ASSERT_GT(js.size(), 100000u);
  EXPECT_EQ(PlotlyScriptSize(), js.size());
  const auto at = html.find(js);
  ASSERT_NE(at, std::string::npos) << "the vendored plotly.js is not embedded byte for byte";
  EXPECT_EQ(html.find(js, at + 1), std::string::npos);
  EXPECT_EQ(std::string(PlotlyVersion()), "4.1.1");
  EXPECT_NE(js.find("v" + std::string(PlotlyVersion())), std::string::npos);
}

TEST(Report, IsSelfContained) {
  const std::string html = SampleReport().ToHtml();
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  // No external resources: no src= or href= attributes, no stylesheet links.
  EXPECT_EQ(html.find("<script src"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_EQ(html.find("src=\"http"), std::string::npos);
  // Exactly our three scripts plus the JSON block; every one closed.
  std::size_t opens = 0, pos = 0;
  while ((pos = html.find("<script", pos)) != std::string::npos) ++opens, ++pos;
  std::size_t closes = 0;
  pos = 0;
  while ((pos = html.find("</script>", pos)) != std::string::npos) ++closes, ++pos;
  EXPECT_EQ(opens, 4u);
  EXPECT_EQ(closes, 4u);
}

TEST(Report, CarriesThePlotData) {
  Report report("data");
  XyPlot plot;
  plot.title = "t";
  plot.series.push_back(Series::Markers("pts", {1.5, 2.25, -3.125}, {10, 20, 30}));
  report.AddPlot(plot);
  EXPECT_EQ(report.plot_count(), 1u);
  const nlohmann::json data = ReportData(report.ToHtml());
  ASSERT_TRUE(data.is_object());
  ASSERT_EQ(data["plots"].size(), 1u);
  const auto& fig = data["plots"][0];
  EXPECT_EQ(fig["id"], "plot-1");
  const auto& trace = fig["data"][0];
  EXPECT_EQ(trace["type"], "scatter");
  EXPECT_EQ(trace["mode"], "markers");
  EXPECT_EQ(trace["x"], nlohmann::json({1.5, 2.25, -3.125}));
  EXPECT_EQ(trace["y"], nlohmann::json({10.0, 20.0, 30.0}));
  // The div the renderer draws into exists.
  EXPECT_NE(report.ToHtml().find("id=\"plot-1\""), std::string::npos);
}

TEST(Report, NonFiniteValuesBecomeGaps) {
  Report report("gaps");
  XyPlot plot;
  plot.series.push_back(Series::Line("s", {0, 1, 2}, {1, std::nan(""), 3}));
  report.AddPlot(plot);
  const auto trace = ReportData(report.ToHtml())["plots"][0]["data"][0];
  EXPECT_TRUE(trace["y"][1].is_null());
  EXPECT_EQ(trace["y"][2], 3.0);
}

TEST(Report, RoundsNumbersToWhatTheRangeNeeds) {
  // Range 1, magnitude 1e3: 1e-5 of the range at magnitude 1e3 needs 9 significant digits.
  Report report("digits");
  XyPlot plot;
  plot.series.push_back(Series::Markers("s", {1000.123456789012, 1001.123456789012}, {0, 1}));
  report.AddPlot(plot);
  const auto x = ReportData(report.ToHtml())["plots"][0]["data"][0]["x"];
  EXPECT_DOUBLE_EQ(x[0].get<double>(), 1000.12346);
  EXPECT_DOUBLE_EQ(x[1].get<double>(), 1001.12346);
  // Resolution kept is better than 1e-5 of the range.
  EXPECT_NEAR(x[0].get<double>(), 1000.123456789012, 1e-5);
}

TEST(Report, EscapesUserTextEverywhere) {
  const std::string evil = "a<b>&c\"d'e</script><script>alert(1)</script>.csv";
  Report report(evil);
  report.SetSubtitle(evil);
  report.AddSummary(evil, evil);
  report.AddNote(evil);
  report.AddWarning(evil);
  report.AddSection(evil);
  report.AddParagraph(evil);
  Table table;
  table.title = evil;
  table.headers = {evil};
  table.rows = {{evil}};
  table.caption = evil;
  report.AddTable(table);
  XyPlot plot;
  plot.title = plot.x_label = plot.y_label = plot.caption = evil;
  plot.series.push_back(Series::Markers(evil, {1}, {2}));
  plot.shaded.push_back({0, 1, evil});
  report.AddPlot(plot);
  HeatmapPlot heat;
  heat.title = evil;
  heat.x_labels = {evil};
  heat.z = {{1}};
  report.AddPlot(heat);
  const std::string html = report.ToHtml();
  // The raw text never appears; its HTML-escaped form does.
  EXPECT_EQ(html.find(evil), std::string::npos);
  EXPECT_EQ(html.find("alert(1)</script>"), std::string::npos);
  EXPECT_EQ(html.find("<b>&c"), std::string::npos);
  const std::string escaped = HtmlEscape(evil);
  EXPECT_EQ(escaped,
            "a&lt;b&gt;&amp;c&quot;d&#39;e&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;.csv");
  EXPECT_NE(html.find("<title>" + escaped + "</title>"), std::string::npos);
  EXPECT_NE(html.find("<h1>" + escaped + "</h1>"), std::string::npos);
  EXPECT_NE(html.find("<td>" + escaped + "</td>"), std::string::npos);
  EXPECT_NE(html.find("<h2 id=\"section-1\">" + escaped + "</h2>"), std::string::npos);
  // In the plot JSON, labels use plotly's entity markup (shown literally) ...
  const nlohmann::json data = ReportData(html);
  ASSERT_TRUE(data.is_object());
  const std::string plotly_text = "a&lt;b&gt;&amp;c\"d'e&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;.csv";
  EXPECT_EQ(data["plots"][0]["data"][0]["name"], plotly_text);
  EXPECT_EQ(data["plots"][0]["layout"]["xaxis"]["title"]["text"], plotly_text);
  EXPECT_NE(html.find("<h3 class=\"plot-title\">" + escaped + "</h3>"), std::string::npos);
  EXPECT_EQ(data["plots"][1]["data"][0]["x"][0], plotly_text);
  // ... and the JSON block itself contains no '<' at all, so nothing can close the script early.
  const auto open = html.find("id=\"trimlab-report-data\">");
  const auto close = html.find("</script>", open);
  EXPECT_EQ(html.substr(open, close - open).find('<'), std::string::npos);
}

TEST(Report, ReplacesInvalidUtf8AndControlCharacters) {
  EXPECT_EQ(HtmlEscape("caf\xC3\xA9"), "caf\xC3\xA9");  // valid UTF-8 kept
  EXPECT_EQ(HtmlEscape("bad\xFF" "byte"), "bad\xEF\xBF\xBD" "byte");
  EXPECT_EQ(HtmlEscape("over\xC0\xAFlong"), "over\xEF\xBF\xBD\xEF\xBF\xBDlong");
  EXPECT_EQ(HtmlEscape("cut\xE2\x82"), "cut\xEF\xBF\xBD\xEF\xBF\xBD");
  EXPECT_EQ(HtmlEscape(std::string("nul\0bell\a", 9)), "nul bell ");
  EXPECT_EQ(HtmlEscape("line\r\nnext\ttab"), "line\nnext\ttab");
  // Invalid UTF-8 in a plot label does not throw from the JSON writer.
  Report report("utf8 \xFF");
  XyPlot plot;
  plot.series.push_back(Series::Markers("\xFE\xFF", {1}, {1}));
  report.AddPlot(plot);
  const nlohmann::json data = ReportData(report.ToHtml());
  EXPECT_EQ(data["plots"][0]["data"][0]["name"], "\xEF\xBF\xBD\xEF\xBF\xBD");
}

TEST(Report, FormatsNumbers) {
  EXPECT_EQ(FormatNumber(1200), "1200");
  EXPECT_EQ(FormatNumber(-0.0), "0");
  EXPECT_EQ(FormatNumber(48.123456789), "48.1235");
  EXPECT_EQ(FormatNumber(48.123456789, 3), "48.1");
  EXPECT_EQ(FormatNumber(1.5e-7, 2), "1.5e-07");
  EXPECT_EQ(FormatNumber(std::nan("")), "nan");
  EXPECT_EQ(FormatNumber(-INFINITY), "-inf");
  Report report("summary");
  report.AddSummary("field", 48.123456789, "uT");
  EXPECT_NE(report.ToHtml().find("<th>field</th><td>48.1235 uT</td>"), std::string::npos);
}

TEST(Downsample, ShortSeriesAreKeptWhole) {
  const std::vector<double> y(100, 1.0);
  const auto keep = DownsampleIndices(y, 100, SeriesStyle::kLines);
  ASSERT_EQ(keep.size(), 100u);
  for (std::size_t i = 0; i < keep.size(); ++i) EXPECT_EQ(keep[i], i);
}

TEST(Downsample, PointCloudsUseAUniformStride) {
  const std::vector<double> y(100000, 0.0);
  const auto keep = DownsampleIndices(y, 20000, SeriesStyle::kMarkers);
  ASSERT_EQ(keep.size(), 20000u);
  for (std::size_t i = 0; i < keep.size(); ++i) ASSERT_EQ(keep[i], i * 5);
  // Non-integer ratio: floor(i * n / m), strictly increasing, within range.
  const std::vector<double> y2(30001, 0.0);
  const auto keep2 = DownsampleIndices(y2, 20000, SeriesStyle::kMarkers);
  ASSERT_EQ(keep2.size(), 20000u);
  for (std::size_t i = 0; i < keep2.size(); ++i) {
    ASSERT_EQ(keep2[i], i * 30001 / 20000);
    if (i > 0) {
      ASSERT_GT(keep2[i], keep2[i - 1]);
    }
  }
  EXPECT_LT(keep2.back(), 30001u);
}

TEST(Downsample, SignalsKeepEndpointsSpikesAndEnvelope) {
  const std::size_t n = 1000000;
  std::vector<double> y(n);
  for (std::size_t i = 0; i < n; ++i) y[i] = std::sin(static_cast<double>(i) * 1e-4);
  y[123457] = 50.0;   // a disturbance spike
  y[654321] = -40.0;  // and a dip
  y[777777] = std::nan("");
  const std::size_t max_points = 20000;
  const auto keep = DownsampleIndices(y, max_points, SeriesStyle::kLines);
  EXPECT_LE(keep.size(), max_points);
  EXPECT_GE(keep.size(), max_points - 2);
  EXPECT_EQ(keep.front(), 0u);
  EXPECT_EQ(keep.back(), n - 1);
  for (std::size_t i = 1; i < keep.size(); ++i) ASSERT_GT(keep[i], keep[i - 1]);
  auto kept = [&keep](std::size_t i) { return std::binary_search(keep.begin(), keep.end(), i); };
  EXPECT_TRUE(kept(123457));
  EXPECT_TRUE(kept(654321));
  // Each run's min and max are kept: the kept values span the same range as the signal.
  double lo = 1e9, hi = -1e9;
  for (std::size_t i : keep) {
    if (std::isfinite(y[i])) {
      lo = std::min(lo, y[i]);
      hi = std::max(hi, y[i]);
    }
  }
  EXPECT_EQ(lo, -40.0);
  EXPECT_EQ(hi, 50.0);
  // A run of only NaN keeps its first index, so the gap survives.
  std::vector<double> gaps(10000, 1.0);
  for (std::size_t i = 4000; i < 6000; ++i) gaps[i] = std::nan("");
  const auto keep_gaps = DownsampleIndices(gaps, 100, SeriesStyle::kLines);
  bool has_nan = false;
  for (std::size_t i : keep_gaps) has_nan = has_nan || std::isnan(gaps[i]);
  EXPECT_TRUE(has_nan);
}

TEST(Downsample, ReportsApplyTheRuleAndSaySo) {
  ReportOptions options;
  options.max_points_per_series = 1000;
  Report report("big", options);
  XyPlot plot;
  std::vector<double> t(50000), y(50000);
  for (std::size_t i = 0; i < t.size(); ++i) {
    t[i] = 0.01 * static_cast<double>(i);
    y[i] = 0;
  }
  y[31415] = 9.0;
  plot.series.push_back(Series::Line("signal", t, y));
  plot.series.push_back(Series::Markers("cloud", t, y));
  report.AddPlot(plot);
  const std::string html = report.ToHtml();
  const auto traces = ReportData(html)["plots"][0]["data"];
  EXPECT_LE(traces[0]["x"].size(), 1000u);
  EXPECT_EQ(traces[1]["x"].size(), 1000u);
  double peak = 0;
  for (const auto& v : traces[0]["y"]) peak = std::max(peak, v.get<double>());
  EXPECT_EQ(peak, 9.0);  // the spike survives in the line
  EXPECT_NE(html.find("&#39;cloud&#39;: 1 000 of 50 000 points shown (uniform stride)."),
            std::string::npos);
  EXPECT_NE(html.find("of 50 000 points shown (min/max per run)."), std::string::npos);
  // The report holds the reduced data only: far smaller than 2 x 50 000 points of text.
  EXPECT_LT(html.size(), PlotlyScriptSize() + 80000);
}

TEST(Report, HistogramsAreBinnedHere) {
  Report report("hist");
  HistogramPlot hist;
  hist.bins = 4;
  hist.range_min = 0.0;
  hist.range_max = 4.0;
  hist.series.push_back({"v", {0.1, 0.5, 1.2, 2.5, 2.6, 2.7, 4.0, 7.0, std::nan("")}, ""});
  report.AddPlot(hist);
  const std::string html = report.ToHtml();
  const auto trace = ReportData(html)["plots"][0]["data"][0];
  EXPECT_EQ(trace["type"], "bar");
  EXPECT_EQ(trace["x"], nlohmann::json({0.5, 1.5, 2.5, 3.5}));
  EXPECT_EQ(trace["y"], nlohmann::json({2.0, 1.0, 3.0, 1.0}));  // 4.0 goes to the last bin
  EXPECT_NE(html.find("1 non-finite values skipped."), std::string::npos);
  EXPECT_NE(html.find("1 values outside [0, 4] not shown."), std::string::npos);

  // Density: the bars integrate to one.
  Report density_report("density");
  HistogramPlot dens;
  dens.density = true;
  std::mt19937 rng(3);
  std::normal_distribution<double> normal(2.0, 0.5);
  HistogramSeries s{"n", {}, ""};
  for (int i = 0; i < 4000; ++i) s.values.push_back(normal(rng));
  dens.series.push_back(s);
  density_report.AddPlot(dens);
  const auto dtrace = ReportData(density_report.ToHtml())["plots"][0]["data"][0];
  const double width = dtrace["width"].get<double>();
  double area = 0;
  for (const auto& v : dtrace["y"]) area += v.get<double>() * width;
  EXPECT_NEAR(area, 1.0, 1e-4);
  // Freedman–Diaconis for n = 4000, sigma = 0.5: IQR ~ 0.674, width ~ 0.085; range ~ 7 sigma.
  EXPECT_GT(dtrace["x"].size(), 20u);
  EXPECT_LT(dtrace["x"].size(), 80u);
}

TEST(Report, HeatmapsWithLabelsAndValues) {
  Report report("heat");
  HeatmapPlot heat;
  heat.x_labels = heat.y_labels = {"a", "2"};
  heat.z = {{5, 1}, {0, 12345}};
  heat.show_values = true;
  heat.reverse_y = true;
  report.AddPlot(heat);
  HeatmapPlot ragged;
  ragged.z = {{1, 2, 3}, {4}};
  ragged.x_labels = {"only one"};
  report.AddPlot(ragged);
  const std::string html = report.ToHtml();
  const auto data = ReportData(html);
  const auto& fig = data["plots"][0];
  EXPECT_EQ(fig["data"][0]["z"], nlohmann::json({{5.0, 1.0}, {0.0, 12345.0}}));
  EXPECT_EQ(fig["data"][0]["text"], nlohmann::json::array({nlohmann::json::array({"5", "1"}), nlohmann::json::array({"0", "12345"})}));
  EXPECT_EQ(fig["layout"]["xaxis"]["type"], "category");  // "2" must not become a number
  EXPECT_EQ(fig["layout"]["yaxis"]["autorange"], "reversed");
  const auto& rag = data["plots"][1]["data"][0]["z"];
  EXPECT_TRUE(rag[1][1].is_null());
  EXPECT_TRUE(rag[1][2].is_null());
  EXPECT_NE(html.find("rows of unequal length"), std::string::npos);
  EXPECT_NE(html.find("column labels do not match the 3 columns"), std::string::npos);
}

TEST(Report, MismatchedSeriesAreDrawnAsFarAsConsistentAndNamed) {
  Report report("bad input");
  XyPlot plot;
  Series s = Series::Markers("s", {1, 2, 3}, {1, 2});
  s.y_low = {0};
  s.color = "url(javascript:x)";
  plot.series.push_back(s);
  report.AddPlot(plot);
  const std::string html = report.ToHtml();
  const auto trace = ReportData(html)["plots"][0]["data"][0];
  EXPECT_EQ(trace["x"].size(), 2u);
  EXPECT_FALSE(trace.contains("error_y"));
  EXPECT_FALSE(trace["marker"].contains("color"));
  EXPECT_NE(html.find("x has 3 values and y 2; drew the first 2."), std::string::npos);
  EXPECT_NE(html.find("band not drawn"), std::string::npos);
  EXPECT_NE(html.find("not understood; palette used"), std::string::npos);
}

TEST(Report, OptionsReachPlotly) {
  Report report("opts");
  XyPlot loglog;
  loglog.log_x = loglog.log_y = true;
  Series a;
  a.name = "adev";
  a.style = SeriesStyle::kLinesAndMarkers;
  a.x = {1, 10};
  a.y = {1, 0.5};
  a.y_low = {0.8, 0.4};
  a.y_high = {1.3, 0.7};
  loglog.series.push_back(a);
  report.AddPlot(loglog);
  XyPlot proj;
  proj.equal_aspect = true;
  proj.shaded = {{0, 1, "static"}, {0.5, 2, "static"}, {3, 4, "static"}, {5, 6, "moving"}};
  report.AddPlot(proj);
  const auto data = ReportData(report.ToHtml());
  const auto& l0 = data["plots"][0];
  EXPECT_EQ(l0["layout"]["xaxis"]["type"], "log");
  EXPECT_EQ(l0["layout"]["yaxis"]["type"], "log");
  EXPECT_EQ(l0["data"][0]["mode"], "lines+markers");
  EXPECT_NEAR(l0["data"][0]["error_y"]["array"][0].get<double>(), 0.3, 1e-12);
  EXPECT_NEAR(l0["data"][0]["error_y"]["arrayminus"][1].get<double>(), 0.1, 1e-12);
  const auto& l1 = data["plots"][1]["layout"];
  EXPECT_EQ(l1["yaxis"]["scaleanchor"], "x");
  // Overlapping intervals of one label merge: 2 static bands + 1 moving.
  ASSERT_EQ(l1["shapes"].size(), 3u);
  EXPECT_EQ(l1["shapes"][0]["x0"], 0.0);
  EXPECT_EQ(l1["shapes"][0]["x1"], 2.0);
  EXPECT_EQ(l1["shapes"][0]["name"], "static (2)");
  EXPECT_TRUE(l1["shapes"][0]["showlegend"].get<bool>());
  EXPECT_FALSE(l1["shapes"][1]["showlegend"].get<bool>());
  EXPECT_EQ(l1["shapes"][2]["name"], "moving (1)");
}

TEST(Report, IsDeterministic) {
  EXPECT_EQ(MakeSampleReport().ToHtml(), MakeSampleReport().ToHtml());
}

TEST(ReportWrite, WritesTheHtml) {
  const std::string dir = TempDir();
  const std::string path = dir + "/report <1> & more.html";
  const Report& report = SampleReport();
  ASSERT_TRUE(report.Write(path).ok());
  EXPECT_EQ(ReadAll(path), report.ToHtml());
  std::remove(path.c_str());
  rmdir(dir.c_str());
}

TEST(ReportWrite, FailedWriteLeavesAnExistingFileUntouched) {
  const std::string dir = TempDir();
  const std::string path = dir + "/report.html";
  ASSERT_TRUE(WriteFileAtomically(path, "previous report").ok());
  const Report& report = SampleReport();

  // Disk full in the middle of the write: a file-size limit makes write() fail with EFBIG after
  // 64 kB of the ~2 MB report (works as root too).
  {
    struct rlimit old_limit;
    ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old_limit), 0);
    void (*old_handler)(int) = std::signal(SIGXFSZ, SIG_IGN);
    struct rlimit small = old_limit;
    small.rlim_cur = 64 * 1024;
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
    const Status status = report.Write(path);
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old_limit), 0);
    std::signal(SIGXFSZ, old_handler);
    EXPECT_FALSE(status.ok());
    EXPECT_EQ(status.code(), StatusCode::kInvalidInput);
    EXPECT_NE(status.message().find(path), std::string::npos) << status.message();
    EXPECT_EQ(ReadAll(path), "previous report");
  }

  // The temporary file cannot be created (its name would exceed NAME_MAX): the old file stays.
  {
    const std::string long_path = dir + "/" + std::string(250, 'r') + ".html";
    std::ofstream(long_path) << "previous long";
    EXPECT_FALSE(report.Write(long_path).ok());
    EXPECT_EQ(ReadAll(long_path), "previous long");
    std::remove(long_path.c_str());
  }

  // A read-only directory (only meaningful when not running as root).
  ASSERT_EQ(chmod(dir.c_str(), 0555), 0);
  if (access(dir.c_str(), W_OK) != 0) {
    EXPECT_FALSE(report.Write(path).ok());
    EXPECT_EQ(ReadAll(path), "previous report");
  }
  ASSERT_EQ(chmod(dir.c_str(), 0755), 0);

  // A path in a missing directory fails without creating anything.
  const Status missing = report.Write(dir + "/no/such/dir/report.html");
  EXPECT_FALSE(missing.ok());
  EXPECT_EQ(missing.code(), StatusCode::kInvalidInput);
  // A target that is a directory fails and the directory stays.
  const std::string subdir = dir + "/existing_dir.html";
  ASSERT_EQ(mkdir(subdir.c_str(), 0755), 0);
  EXPECT_FALSE(report.Write(subdir).ok());
  struct stat st;
  ASSERT_EQ(stat(subdir.c_str(), &st), 0);
  EXPECT_TRUE(S_ISDIR(st.st_mode));
  rmdir(subdir.c_str());

  // The existing file is still the old one, and no temporary files are left behind.
  EXPECT_EQ(ReadAll(path), "previous report");
  std::remove(path.c_str());
  EXPECT_EQ(rmdir(dir.c_str()), 0) << "temporary files left in " << dir;
}

// Writes the sample report for tests/tools/report_browser_check.sh (CI renders it headless).
TEST(ReportWrite, SampleReportForTheBrowserCheck) {
  const std::string path = std::string(TRIMLAB_BINARY_DIR) + "/tests/report_sample.html";
  const Report& report = SampleReport();
  ASSERT_TRUE(report.Write(path).ok());
  EXPECT_EQ(report.plot_count(), 9u);
  const std::string html = ReadAll(path);
  EXPECT_NE(html.find("id=\"plot-9\""), std::string::npos);
  // Size overhead: the library plus the reduced data (two 50 000-sample signals cut to 20 000
  // points each are most of it), well under a megabyte.
  EXPECT_LT(html.size(), PlotlyScriptSize() + 1024 * 1024);
  ::testing::Test::RecordProperty("report_bytes", static_cast<int>(html.size()));
}

}  // namespace
}  // namespace trimlab::calib
