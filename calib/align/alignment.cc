// Wahba on Ceres and the mounting-alignment job (docs/alignment.md).
#include "trimlab/calib/alignment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string_view>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>

#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/problems/wahba.h"

namespace trimlab::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = 180.0 / kPi;
constexpr double kRad = kPi / 180.0;

std::string Num(double v, int digits = 4) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
  return buf;
}

std::string Vec(const Eigen::Vector3d& v) {
  return "[" + Num(v.x()) + ", " + Num(v.y()) + ", " + Num(v.z()) + "]";
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

std::unique_ptr<ceres::LossFunction> MakeLoss(AlignLoss loss, double scale) {
  switch (loss) {
    case AlignLoss::kHuber:
      return std::make_unique<ceres::HuberLoss>(scale);
    case AlignLoss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(scale);
    case AlignLoss::kNone:
      break;
  }
  return nullptr;
}

// 1-based line numbers of the header and the data rows of CSV text, by the reader's own rules:
// lines are split at '\n'; a line that is empty after trimming blanks (and '\r') or starts with
// '#' is skipped; the first remaining line is the header.
struct CsvLines {
  int header = 0;
  std::vector<int> rows;
};

CsvLines ContentLines(const std::string& text) {
  CsvLines out;
  int line = 0;
  size_t start = 0;
  while (start < text.size()) {
    size_t nl = text.find('\n', start);
    if (nl == std::string::npos) nl = text.size();
    ++line;
    std::string_view s(text.data() + start, nl - start);
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
    if (!s.empty() && s.front() != '#') {
      if (out.header > 0) {
        out.rows.push_back(line);
      } else {
        out.header = line;
      }
    }
    start = nl + 1;
  }
  return out;
}

}  // namespace

// ---- (a) --------------------------------------------------------------------------------------

Status ParseAlignLoss(const std::string& name, AlignLoss* loss) {
  if (name == "none") {
    *loss = AlignLoss::kNone;
  } else if (name == "huber") {
    *loss = AlignLoss::kHuber;
  } else if (name == "cauchy") {
    *loss = AlignLoss::kCauchy;
  } else {
    return Status::InvalidInput("unknown loss '" + name + "' (none, huber, cauchy)");
  }
  return Status::Ok();
}

const char* AlignLossName(AlignLoss loss) {
  return loss == AlignLoss::kNone ? "none" : loss == AlignLoss::kHuber ? "huber" : "cauchy";
}

Status SolveWahbaCeres(const std::vector<DirectionPair>& pairs, const WahbaCeresOptions& options,
                       WahbaCeresResult* result) {
  if (pairs.empty()) return Status::InvalidInput("Wahba problem without direction pairs");
  if (options.loss != AlignLoss::kNone &&
      (!(options.loss_scale > 0) || !std::isfinite(options.loss_scale))) {
    return Status::InvalidInput("the robust loss scale must be a positive number");
  }
  WahbaAccumulator<double> acc;
  for (size_t i = 0; i < pairs.size(); ++i) {
    const DirectionPair& p = pairs[i];
    if (!(p.sigma_rad > 0) || !std::isfinite(p.sigma_rad)) {
      return Status::InvalidInput("direction pair " + std::to_string(i + 1) +
                                  ": sigma must be a positive number of radians");
    }
    if (!p.v_sensor.allFinite() || !p.v_reference.allFinite() || !acc.Add(p.v_sensor, p.v_reference,
                                                                          1.0 / (p.sigma_rad * p.sigma_rad))) {
      return Status::InvalidInput("direction pair " + std::to_string(i + 1) +
                                  ": zero or non-finite vector");
    }
  }
  WahbaCeresResult out;
  const WahbaSolution<double> closed = SolveWahba(acc, options.initial_method);
  out.q_initial = closed.q_earth_sensor;
  out.observable = closed.observable;
  out.covariance_analytic = closed.covariance;

  Eigen::Vector4d q = closed.q_earth_sensor;
  ceres::Problem problem;
  problem.AddParameterBlock(q.data(), 4, problems::WahbaPairResidual::QuaternionManifold());
  for (const DirectionPair& p : pairs) {
    problem.AddResidualBlock(
        problems::WahbaPairResidual::Create(p.v_sensor, p.v_reference, p.sigma_rad),
        MakeLoss(options.loss, options.loss_scale).release(), q.data());
  }
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_QR;
  solver.max_num_iterations = options.max_iterations;
  solver.function_tolerance = 1e-14;
  solver.gradient_tolerance = 1e-14;
  solver.parameter_tolerance = 1e-14;
  solver.logging_type = ceres::SILENT;
  solver.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return Status::QualityFailed("the Wahba solve failed: " + summary.BriefReport());
  }
  out.q_ref_sensor = QuatCanonical(QuatNormalized<double>(q));
  out.r_ref_sensor = QuatToRotationMatrix<double>(out.q_ref_sensor);
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  out.iterations = static_cast<int>(summary.iterations.size()) - 1;
  out.termination = summary.BriefReport();

  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options.loss, options.loss_scale);
  for (const DirectionPair& p : pairs) {
    const problems::WahbaPairResidual f(p.v_sensor, p.v_reference, p.sigma_rad);
    Eigen::Vector3d r;
    f(out.q_ref_sensor.data(), r.data());
    const double s = r.squaredNorm();
    out.chi2 += s;
    out.residual_rad.push_back(AngleBetween(f.s_unit(), out.r_ref_sensor.transpose() * f.e_unit()));
    double rho[3] = {s, 1.0, 0.0};
    if (loss) loss->Evaluate(s, rho);
    out.loss_weight.push_back(rho[1]);
  }

  if (options.compute_covariance) {
    // Covariance of the solution, with q at the (canonical) optimum.
    q = out.q_ref_sensor;
    ceres::Covariance::Options cov_options;
    cov_options.algorithm_type = ceres::DENSE_SVD;
    cov_options.num_threads = 1;
    ceres::Covariance covariance(cov_options);
    const std::vector<std::pair<const double*, const double*>> blocks = {{q.data(), q.data()}};
    if (covariance.Compute(blocks, &problem)) {
      Eigen::Matrix<double, 3, 3, Eigen::RowMajor> tangent;
      if (covariance.GetCovarianceBlockInTangentSpace(q.data(), q.data(), tangent.data())) {
        // Plus(q, d) = Exp_quat(d) (x) q rotates by 2 |d| about reference axes: P_ref = 4 C.
        out.covariance_ref = 4.0 * Eigen::Matrix3d(tangent);
        out.covariance_ref = 0.5 * (out.covariance_ref + out.covariance_ref.transpose()).eval();
        out.covariance_sensor = out.r_ref_sensor.transpose() * out.covariance_ref * out.r_ref_sensor;
        out.covariance_ok = out.covariance_ref.allFinite();
      }
    }
  }
  *result = std::move(out);
  return Status::Ok();
}

// ---- (b) --------------------------------------------------------------------------------------

Status ParsePosesCsv(const std::string& text, const std::string& name, std::vector<AlignPose>* poses) {
  CsvReadOptions options;
  options.required_columns = {"start", "end", "ux", "uy", "uz"};
  options.require_increasing_time = false;
  Capture table;
  TRIMLAB_RETURN_IF_ERROR(ParseCaptureCsv(text, name, options, &table));
  const CsvLines lines = ContentLines(text);
  const std::string header_where = name + ":" + std::to_string(lines.header);
  const char* kAllowed[] = {"start", "end", "ux", "uy", "uz", "mx", "my", "mz"};
  for (const std::string& column : table.names()) {
    if (std::find(std::begin(kAllowed), std::end(kAllowed), column) == std::end(kAllowed)) {
      return Status::InvalidInput(header_where + ": unknown column '" + column +
                                  "' (a poses file has start,end,ux,uy,uz and optionally mx,my,mz)");
    }
  }
  const int field_columns = table.Has("mx") + table.Has("my") + table.Has("mz");
  if (field_columns != 0 && field_columns != 3) {
    return Status::InvalidInput(header_where +
                                ": a field direction needs all three columns mx,my,mz");
  }
  if (lines.rows.size() != table.num_samples()) {
    // Cannot happen with the reader's rules; keep messages honest if it ever does.
    return Status::InvalidInput(name + ": could not match rows to lines");
  }
  std::vector<AlignPose> out;
  for (size_t i = 0; i < table.num_samples(); ++i) {
    AlignPose p;
    p.line = lines.rows[i];
    const std::string where = name + ":" + std::to_string(p.line);
    p.start_s = table.Column("start")[i];
    p.end_s = table.Column("end")[i];
    if (!(p.end_s > p.start_s)) {
      return Status::InvalidInput(where + ": the interval must have end > start (start = " +
                                  Num(p.start_s, 9) + " s, end = " + Num(p.end_s, 9) + " s)");
    }
    const Eigen::Vector3d up(table.Column("ux")[i], table.Column("uy")[i], table.Column("uz")[i]);
    if (!(up.norm() > 0)) return Status::InvalidInput(where + ": the up direction ux,uy,uz is zero");
    p.up_product = up.normalized();
    if (field_columns == 3) {
      const Eigen::Vector3d m(table.Column("mx")[i], table.Column("my")[i], table.Column("mz")[i]);
      p.has_field = m.norm() > 0;
      if (p.has_field) p.field_product = m.normalized();
      if (p.has_field && p.field_product.cross(p.up_product).norm() < std::sin(1.0 * kRad)) {
        return Status::InvalidInput(where +
                                    ": the field direction mx,my,mz is parallel to the up direction "
                                    "(within 1 deg): it adds nothing; give 0,0,0 for no field");
      }
    }
    out.push_back(p);
  }
  *poses = std::move(out);
  return Status::Ok();
}

Status ReadPosesCsv(const std::string& path, std::vector<AlignPose>* poses) {
  std::string text;
  TRIMLAB_RETURN_IF_ERROR(ReadFileToString(path, &text));
  return ParsePosesCsv(text, path, poses);
}

Status AlignMounting(const Capture& capture, const std::vector<AlignPose>& poses,
                     const std::string& poses_name, const AlignOptions& options,
                     AlignResult* result) {
  if (poses.empty()) return Status::InvalidInput(poses_name + ": no poses");
  if (!(options.max_static_std > 0) || !(options.up_sigma_deg >= 0) ||
      !(options.field_sigma_deg >= 0) || !(options.min_spread_deg > 0) ||
      !(options.min_spread_deg < 90) || options.min_samples < 2) {
    return Status::InvalidInput("alignment options out of range");
  }
  bool any_field = false;
  for (const AlignPose& p : poses) any_field = any_field || p.has_field;
  std::vector<std::string> columns = {"t", "ax", "ay", "az"};
  if (any_field) columns.insert(columns.end(), {"mx", "my", "mz"});
  TRIMLAB_RETURN_IF_ERROR(capture.Require(
      columns, any_field ? "trimlab align (" + poses_name + " gives field directions)" : "trimlab align"));
  const std::vector<double>& t = capture.Column("t");
  const size_t n = t.size();
  if (n < 2) return Status::InvalidInput(capture.source + ": fewer than two samples");
  const double rate = capture.SampleRateHz();
  const double tol = rate > 0 ? 0.5 / rate : 0.0;
  const Triad acc = capture.GetTriad('a');
  const Triad mag = any_field ? capture.GetTriad('m') : Triad();

  AlignResult out;
  out.options = options;
  std::vector<DirectionPair> pairs;
  std::vector<int> up_pair(poses.size(), -1), field_pair(poses.size(), -1);
  for (size_t k = 0; k < poses.size(); ++k) {
    const AlignPose& p = poses[k];
    const std::string where = poses_name + ":" + std::to_string(p.line) + ": pose " +
                              std::to_string(k + 1) + " (" + Num(p.start_s, 9) + " - " +
                              Num(p.end_s, 9) + " s)";
    if (p.start_s < t.front() - tol || p.end_s > t.back() + tol) {
      return Status::InvalidInput(where + " lies outside the capture " + capture.source + " (t = " +
                                  Num(t.front(), 9) + " .. " + Num(t.back(), 9) + " s)");
    }
    const size_t lo = std::lower_bound(t.begin(), t.end(), p.start_s) - t.begin();
    const size_t hi = std::upper_bound(t.begin(), t.end(), p.end_s) - t.begin();
    const int count = hi > lo ? static_cast<int>(hi - lo) : 0;
    if (count < options.min_samples) {
      return Status::InvalidInput(where + " holds " + std::to_string(count) + " samples, at least " +
                                  std::to_string(options.min_samples) + " are needed");
    }
    // Mean and scatter (two passes: the mean first, for accuracy).
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (size_t i = lo; i < hi; ++i) mean += acc[i];
    mean /= count;
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (size_t i = lo; i < hi; ++i) {
      const Eigen::Vector3d d = acc[i] - mean;
      scatter += d * d.transpose();
    }
    const Eigen::Matrix3d cov = scatter / (count - 1);
    const double g = mean.norm();
    if (!(g > 0)) return Status::InvalidInput(where + ": the mean accelerometer reading is zero");
    AlignPoseResult pr;
    pr.index = static_cast<int>(k);
    pr.line = p.line;
    pr.start_s = p.start_s;
    pr.end_s = p.end_s;
    pr.samples = count;
    pr.up_sensor = mean / g;
    pr.accel_relative_std = std::sqrt(std::max(0.0, cov.trace())) / g;
    if (!(pr.accel_relative_std <= options.max_static_std)) {
      return Status::InvalidInput(where + " is not static: the accelerometer's standard deviation is " +
                                  Num(100 * pr.accel_relative_std, 3) + " % of |a| (limit " +
                                  Num(100 * options.max_static_std, 3) +
                                  " %); shorten the interval to the rest or check the times");
    }
    // Angular noise of the mean direction, per axis perpendicular to it (rad): the scatter
    // perpendicular to u shared by two axes, over |a| sqrt(N).
    const double perp = std::max(0.0, cov.trace() - pr.up_sensor.dot(cov * pr.up_sensor)) / 2.0;
    const double sigma_meas = std::sqrt(perp) / g / std::sqrt(static_cast<double>(count));
    const double sigma_up = std::hypot(sigma_meas, options.up_sigma_deg * kRad);
    if (!(sigma_up > 0)) {
      return Status::InvalidInput(where + ": the accelerometer is noise-free and up_sigma_deg is 0: "
                                          "no weight can be given (set a positive up sigma)");
    }
    pr.up_sigma_deg = sigma_up * kDeg;
    up_pair[k] = static_cast<int>(pairs.size());
    pairs.push_back({pr.up_sensor, p.up_product, sigma_up});
    if (p.has_field) {
      Eigen::Vector3d mmean = Eigen::Vector3d::Zero();
      for (size_t i = lo; i < hi; ++i) mmean += mag[i];
      mmean /= count;
      Eigen::Matrix3d mscatter = Eigen::Matrix3d::Zero();
      for (size_t i = lo; i < hi; ++i) {
        const Eigen::Vector3d d = mag[i] - mmean;
        mscatter += d * d.transpose();
      }
      const double b = mmean.norm();
      if (!(b > 0)) return Status::InvalidInput(where + ": the mean magnetometer reading is zero");
      pr.has_field = true;
      pr.field_sensor = mmean / b;
      const Eigen::Matrix3d mcov = mscatter / (count - 1);
      const double mperp =
          std::max(0.0, mcov.trace() - pr.field_sensor.dot(mcov * pr.field_sensor)) / 2.0;
      const double sigma_field = std::hypot(std::sqrt(mperp) / b / std::sqrt(double(count)),
                                            options.field_sigma_deg * kRad);
      if (!(sigma_field > 0)) {
        return Status::InvalidInput(where + ": the magnetometer is noise-free and field_sigma_deg "
                                            "is 0: no weight can be given");
      }
      pr.field_sigma_deg = sigma_field * kDeg;
      field_pair[k] = static_cast<int>(pairs.size());
      pairs.push_back({pr.field_sensor, p.field_product, sigma_field});
      ++out.field_pairs;
    }
    out.poses.push_back(pr);
  }

  // Observability from the reference geometry: the widest angle between two reference lines.
  double spread = 0.0;
  for (size_t i = 0; i < pairs.size(); ++i) {
    for (size_t j = i + 1; j < pairs.size(); ++j) {
      const Eigen::Vector3d a = pairs[i].v_reference.normalized();
      const Eigen::Vector3d b = pairs[j].v_reference.normalized();
      spread = std::max(spread, std::atan2(a.cross(b).norm(), std::fabs(a.dot(b))));
    }
  }
  if (spread * kDeg < options.min_spread_deg) {
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (const DirectionPair& p : pairs) {
      const Eigen::Vector3d e = p.v_reference.normalized();
      scatter += e * e.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
    const Eigen::Vector3d axis = eig.eigenvectors().col(2);
    return Status::InvalidInput(
        poses_name + ": the poses do not constrain all three axes: " +
        (any_field ? "all up and field directions" : "all up directions") +
        " are parallel to the product axis " + Vec(axis) + " (within " + Num(spread * kDeg, 3) +
        " deg; at least " + Num(options.min_spread_deg, 3) +
        " deg between two of them needed), so the rotation about it is unobservable. Add a pose "
        "with a different up direction" +
        (any_field ? "" : ", or give the field direction mx,my,mz of the poses"));
  }

  WahbaCeresOptions wopt;
  wopt.loss = options.loss;
  wopt.loss_scale = options.loss_scale;
  TRIMLAB_RETURN_IF_ERROR(SolveWahbaCeres(pairs, wopt, &out.solve));
  out.r_product_sensor = out.solve.r_ref_sensor;
  out.q_product_sensor = out.solve.q_ref_sensor;
  out.rotation_angle_deg = QuatToRotationVector<double>(out.q_product_sensor).norm() * kDeg;

  double sum_up2 = 0.0;
  for (size_t k = 0; k < out.poses.size(); ++k) {
    AlignPoseResult& pr = out.poses[k];
    pr.up_residual_deg = out.solve.residual_rad[up_pair[k]] * kDeg;
    sum_up2 += pr.up_residual_deg * pr.up_residual_deg;
    out.max_up_residual_deg = std::max(out.max_up_residual_deg, pr.up_residual_deg);
    if (field_pair[k] >= 0) {
      pr.field_residual_deg = out.solve.residual_rad[field_pair[k]] * kDeg;
      out.max_field_residual_deg = std::max(out.max_field_residual_deg, pr.field_residual_deg);
    }
  }
  out.rms_up_residual_deg = std::sqrt(sum_up2 / out.poses.size());
  out.chi2 = out.solve.chi2;
  out.dof = 2 * static_cast<int>(pairs.size()) - 3;
  out.variance_factor = out.dof > 0 ? out.chi2 / out.dof : 1.0;
  out.covariance_scale =
      options.scale_by_residuals && out.variance_factor > 1.0 ? out.variance_factor : 1.0;
  if (out.dof <= 0) {
    out.notes.push_back("only " + std::to_string(pairs.size()) +
                        " direction pairs: no redundancy, the residuals cannot check the poses");
  }
  if (out.solve.covariance_ok) {
    out.covariance_product = out.covariance_scale * out.solve.covariance_ref;
    out.sigma_deg = out.covariance_product.diagonal().cwiseMax(0.0).cwiseSqrt() * kDeg;
  } else {
    out.covariance_product = Eigen::Matrix3d::Identity() * INFINITY;
    out.sigma_deg = Eigen::Vector3d::Constant(INFINITY);
    out.gate_failures.push_back("the covariance could not be computed (poses nearly degenerate)");
  }
  if (out.covariance_scale > 1.0) {
    out.notes.push_back("covariance scaled by chi2/dof = " + Num(out.variance_factor, 3) +
                        ": the residuals exceed what the sigmas predict");
  }

  // Gate.
  for (const AlignPoseResult& pr : out.poses) {
    const std::string which = "pose " + std::to_string(pr.index + 1) + " (" + poses_name + ":" +
                              std::to_string(pr.line) + ")";
    if (pr.up_residual_deg > options.max_up_residual_deg) {
      out.gate_failures.push_back(which + ": up residual " + Num(pr.up_residual_deg, 3) +
                                  " deg exceeds " + Num(options.max_up_residual_deg, 3) + " deg");
    }
    if (pr.has_field && pr.field_residual_deg > options.max_field_residual_deg) {
      out.gate_failures.push_back(which + ": field residual " + Num(pr.field_residual_deg, 3) +
                                  " deg exceeds " + Num(options.max_field_residual_deg, 3) + " deg");
    }
  }
  if (out.solve.covariance_ok && out.sigma_deg.maxCoeff() > options.max_sigma_deg) {
    out.gate_failures.push_back(
        "1-sigma angles " + Vec(out.sigma_deg) + " deg: the largest exceeds " +
        Num(options.max_sigma_deg, 3) + " deg" +
        (out.covariance_scale > 1.0
             ? " (scaled by chi2/dof = " + Num(out.variance_factor, 3) + ": large residuals)"
             : " (the poses' directions are too close together)"));
  }
  *result = std::move(out);
  return Status::Ok();
}

Status AlignQualityStatus(const AlignResult& result) {
  if (result.passed()) return Status::Ok();
  std::string msg;
  for (const auto& f : result.gate_failures) msg += (msg.empty() ? "" : "; ") + f;
  return Status::QualityFailed(msg);
}

nlohmann::json AlignResultToJson(const AlignResult& r, const nlohmann::json& inputs) {
  using nlohmann::json;
  auto vec = [](const Eigen::Vector3d& v) { return json::array({v(0), v(1), v(2)}); };
  auto mat = [](const Eigen::Matrix3d& m) {
    json a = json::array();
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) a.push_back(m(row, col));
    return a;
  };
  auto finite_or_null = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json j;
  j["format"] = "trimlab-align";
  j["version"] = 1;
  j["tool_version"] = TrimToolVersion();
  j["created"] = TrimTimestampNow();
  j["inputs"] = inputs;
  j["convention"] =
      "v_product = R * v_sensor; rotation_matrix row-major; quaternion Hamilton [w, x, y, z] of R; "
      "sigma_deg and covariance_rad2 about the product x, y, z axes "
      "(q_true = Exp(delta) * q)";
  j["rotation_matrix"] = mat(r.r_product_sensor);
  j["quaternion"] = {r.q_product_sensor[0], r.q_product_sensor[1], r.q_product_sensor[2],
                     r.q_product_sensor[3]};
  j["rotation_angle_deg"] = r.rotation_angle_deg;
  j["sigma_deg"] = {finite_or_null(r.sigma_deg[0]), finite_or_null(r.sigma_deg[1]),
                    finite_or_null(r.sigma_deg[2])};
  json cov = json::array();
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) cov.push_back(finite_or_null(r.covariance_product(row, col)));
  j["covariance_rad2"] = cov;
  json poses = json::array();
  for (const AlignPoseResult& p : r.poses) {
    json e = {{"pose", p.index + 1},
              {"line", p.line},
              {"start", p.start_s},
              {"end", p.end_s},
              {"samples", p.samples},
              {"up_sensor", vec(p.up_sensor)},
              {"accel_relative_std", p.accel_relative_std},
              {"up_sigma_deg", p.up_sigma_deg},
              {"up_residual_deg", p.up_residual_deg}};
    if (p.has_field) {
      e["field_sensor"] = vec(p.field_sensor);
      e["field_sigma_deg"] = p.field_sigma_deg;
      e["field_residual_deg"] = p.field_residual_deg;
    } else {
      e["field_residual_deg"] = nullptr;
    }
    poses.push_back(e);
  }
  j["poses"] = poses;
  j["residuals"] = {{"max_up_deg", r.max_up_residual_deg},
                    {"rms_up_deg", r.rms_up_residual_deg},
                    {"max_field_deg", r.max_field_residual_deg},
                    {"chi2", r.chi2},
                    {"dof", r.dof},
                    {"variance_factor", r.variance_factor},
                    {"covariance_scale", r.covariance_scale}};
  j["solver"] = {{"initial", "closed form (SVD, Markley 1988)"},
                 {"q_initial", {r.solve.q_initial[0], r.solve.q_initial[1], r.solve.q_initial[2],
                                r.solve.q_initial[3]}},
                 {"loss", AlignLossName(r.options.loss)},
                 {"loss_scale", r.options.loss_scale},
                 {"iterations", r.solve.iterations},
                 {"initial_cost", r.solve.initial_cost},
                 {"final_cost", r.solve.final_cost}};
  const AlignOptions& o = r.options;
  j["options"] = {{"max_static_std", o.max_static_std},
                  {"min_samples", o.min_samples},
                  {"up_sigma_deg", o.up_sigma_deg},
                  {"field_sigma_deg", o.field_sigma_deg},
                  {"min_spread_deg", o.min_spread_deg},
                  {"scale_by_residuals", o.scale_by_residuals}};
  j["quality"] = {{"passed", r.passed()},
                  {"failures", r.gate_failures},
                  {"max_up_residual_deg", o.max_up_residual_deg},
                  {"max_field_residual_deg", o.max_field_residual_deg},
                  {"max_sigma_deg", o.max_sigma_deg}};
  j["notes"] = r.notes;
  return j;
}

Report BuildAlignReport(const std::string& capture_name, const std::string& poses_name,
                        const AlignResult& r) {
  Report report("Mounting alignment");
  report.SetSubtitle(capture_name + " with poses " + poses_name);
  report.AddSummary("poses", std::to_string(r.poses.size()) +
                                 (r.field_pairs > 0 ? " (" + std::to_string(r.field_pairs) +
                                                          " with a field direction)"
                                                    : ""));
  report.AddSummary("rotation angle", r.rotation_angle_deg, "deg");
  report.AddSummary("1-sigma about product x", r.sigma_deg[0], "deg", 3);
  report.AddSummary("1-sigma about product y", r.sigma_deg[1], "deg", 3);
  report.AddSummary("1-sigma about product z", r.sigma_deg[2], "deg", 3);
  report.AddSummary("largest up residual", r.max_up_residual_deg, "deg", 3);
  report.AddSummary("RMS up residual", r.rms_up_residual_deg, "deg", 3);
  if (r.field_pairs > 0) report.AddSummary("largest field residual", r.max_field_residual_deg, "deg", 3);
  report.AddSummary("chi2 / dof", r.variance_factor, "", 3);
  report.AddSummary("quality", r.passed() ? "passed" : "FAILED");
  for (const auto& n : r.notes) report.AddNote(n);
  for (const auto& f : r.gate_failures) report.AddWarning(f);

  report.AddSection("Rotation sensor -> product");
  Table rot;
  rot.title = "R_product_sensor (v_product = R v_sensor)";
  rot.headers = {"row", "x", "y", "z"};
  for (int row = 0; row < 3; ++row) {
    rot.rows.push_back({std::string(1, "xyz"[row]), FormatNumber(r.r_product_sensor(row, 0), 8),
                        FormatNumber(r.r_product_sensor(row, 1), 8),
                        FormatNumber(r.r_product_sensor(row, 2), 8)});
  }
  rot.caption = "quaternion [w, x, y, z] = [" + FormatNumber(r.q_product_sensor[0], 8) + ", " +
                FormatNumber(r.q_product_sensor[1], 8) + ", " +
                FormatNumber(r.q_product_sensor[2], 8) + ", " +
                FormatNumber(r.q_product_sensor[3], 8) + "]";
  report.AddTable(std::move(rot));

  report.AddSection("Per-pose residuals");
  BarPlot bars;
  bars.title = "Residual per pose";
  bars.y_label = "residual (deg)";
  BarSeries up{"up residual", {}, "#1f77b4"}, field{"field residual", {}, "#2ca02c"},
      sigma{"up 1-sigma", {}, "rgba(127,127,127,0.6)"};
  for (const AlignPoseResult& p : r.poses) {
    bars.categories.push_back("pose " + std::to_string(p.index + 1));
    up.values.push_back(p.up_residual_deg);
    sigma.values.push_back(p.up_sigma_deg);
    field.values.push_back(p.has_field ? p.field_residual_deg : 0.0);
  }
  bars.series.push_back(std::move(up));
  bars.series.push_back(std::move(sigma));
  if (r.field_pairs > 0) bars.series.push_back(std::move(field));
  bars.caption = "Angle between the measured direction rotated into the product frame and the "
                 "given one. Gate: up " + FormatNumber(r.options.max_up_residual_deg, 3) +
                 " deg, field " + FormatNumber(r.options.max_field_residual_deg, 3) + " deg.";
  report.AddPlot(std::move(bars));

  Table table;
  table.title = "Poses";
  table.headers = {"pose", "line", "start (s)", "end (s)", "samples", "accel std (% of |a|)",
                   "up sigma (deg)", "up residual (deg)", "field residual (deg)", "up in sensor frame"};
  for (const AlignPoseResult& p : r.poses) {
    table.rows.push_back({std::to_string(p.index + 1), std::to_string(p.line),
                          FormatNumber(p.start_s, 8), FormatNumber(p.end_s, 8),
                          std::to_string(p.samples), FormatNumber(100 * p.accel_relative_std, 3),
                          FormatNumber(p.up_sigma_deg, 3), FormatNumber(p.up_residual_deg, 3),
                          p.has_field ? FormatNumber(p.field_residual_deg, 3) : "-",
                          Vec(p.up_sensor)});
  }
  report.AddTable(std::move(table));
  return report;
}

}  // namespace trimlab::calib
