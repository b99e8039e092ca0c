// Magnetometer calibration on a real capture given by path (e.g. the sunsided HMC5883L tumbles in
// ../shared/datasets/sunsided_hmc5883l/*_compass.csv, t,mx,my,mz in gauss): the field magnitude
// spread before and after calibration, coverage, predicted heading error, and the same for the
// closed-form fit and for a hard-iron-only fit beside it.
//
// Usage: bench_mag_real CAPTURE.csv [REPORT.html]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "trimlab/calib/mag_calibration.h"
#include "trimlab/calib/mag_report.h"
#include "trimlab/datasets/csv.h"

namespace {

struct Spread {
  double min = 0, max = 0, mean = 0, sd = 0;
};

Spread MagnitudeSpread(const std::vector<double>& m) {
  Spread s;
  if (m.empty()) return s;
  s.min = *std::min_element(m.begin(), m.end());
  s.max = *std::max_element(m.begin(), m.end());
  for (double x : m) s.mean += x;
  s.mean /= m.size();
  for (double x : m) s.sd += (x - s.mean) * (x - s.mean);
  s.sd = std::sqrt(s.sd / m.size());
  return s;
}

void PrintSpread(const char* what, const Spread& s, const std::string& unit) {
  std::printf("  %-34s %9.4g .. %-9.4g %s   (mean %.4g, sd %.3g = %.2f %%)\n", what, s.min, s.max,
              unit.c_str(), s.mean, s.sd, 100.0 * s.sd / s.mean);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s CAPTURE.csv [REPORT.html]\n", argv[0]);
    return 2;
  }
  trimlab::CsvReadOptions read;
  read.required_columns = {"mx", "my", "mz"};
  trimlab::Capture capture;
  trimlab::Status s = trimlab::ReadCaptureCsv(argv[1], read, &capture);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return 2;
  }
  trimlab::calib::MagOptions options;
  trimlab::calib::MagResult r;
  s = trimlab::calib::CalibrateMagnetometer(capture, options, &r);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return 2;
  }
  const trimlab::Triad m = capture.GetTriad('m');
  std::vector<Eigen::Vector3d> raw;
  std::vector<double> before, after, after_alg, after_hard;
  for (size_t i = 0; i < m.size(); ++i) raw.push_back(m[i]);
  trimlab::calib::MagParams alg;
  (void)trimlab::calib::FitEllipsoidAlgebraic(raw, &alg);
  trimlab::calib::MagFit hard;
  trimlab::calib::MagRefineOptions ro;
  ro.compute_covariance = false;
  (void)trimlab::calib::FitMagModel(raw, trimlab::calib::MagModel::kHardIron, ro, &hard);
  for (size_t i = 0; i < raw.size(); ++i) {
    before.push_back(raw[i].norm());
    after.push_back(r.trim.Apply(raw[i]).norm());
    after_alg.push_back((alg.matrix * (raw[i] - alg.offset)).norm());
    after_hard.push_back((raw[i] - hard.params.offset).norm());
  }
  const std::string u = r.input_units;
  std::printf("%s\n", argv[1]);
  std::printf("  samples %d, %.1f s; units %s; model %s (%d rejected as disturbances)\n", r.samples,
              capture.DurationSeconds(), u.c_str(), trimlab::calib::MagModelName(r.model),
              r.rejected);
  std::printf("field magnitude |m|:\n");
  PrintSpread("raw", MagnitudeSpread(before), u);
  PrintSpread("hard iron only (ML)", MagnitudeSpread(after_hard), u);
  PrintSpread("closed-form ellipsoid (Li-Griffiths)", MagnitudeSpread(after_alg), u);
  PrintSpread("trimlab (ML, robust)", MagnitudeSpread(after), r.output_units);
  std::printf("fit error %.3f %% (residual RMS %.4g %s, noise estimate %.4g)\n", r.fit_error_percent,
              r.residual_rms, u.c_str(), r.fit.noise_sigma);
  std::printf("coverage %.0f %% of %d equal-area bins, largest empty cap %.1f deg\n",
              100.0 * r.coverage.bin_share, r.coverage.bins, r.coverage.largest_empty_cap_deg);
  std::printf("predicted error (1 sigma): direction %.4f deg RMS (max %.4f), heading %.4f deg (dip %.0f deg)\n",
              r.direction_error.rms_deg, r.direction_error.max_deg, r.heading_error_deg,
              r.heading_dip_deg);
  std::printf("offset [%.5g, %.5g, %.5g] %s, field strength %.5g %s\n", r.trim.offset(0),
              r.trim.offset(1), r.trim.offset(2), u.c_str(), r.field_strength, r.output_units.c_str());
  std::printf("quality gate: %s\n", r.passed() ? "passed" : "FAILED");
  for (const auto& f : r.checks.Failures()) std::printf("  failed: %s\n", f.c_str());
  for (const auto& n : r.notes) std::printf("  note: %s\n", n.c_str());
  for (const auto& w : r.warnings) std::printf("  warning: %s\n", w.c_str());
  if (argc > 2) {
    s = trimlab::calib::BuildMagReport(capture, r).Write(argv[2]);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.message().c_str());
      return 2;
    }
    std::printf("report: %s\n", argv[2]);
  }
  return 0;
}
