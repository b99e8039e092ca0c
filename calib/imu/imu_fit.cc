// The Ceres problems of the accelerometer / gyroscope calibration. This is the only translation
// unit of the library that instantiates the cost functions of problems/imu_calibration.h.
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include <ceres/ceres.h>

#include "ceres_loss.h"
#include "imu_internal.h"
#include "trimlab/problems/imu_calibration.h"

namespace trimlab::calib::imu_internal {
namespace {

using problems::AccelFixtureResidual;
using problems::AccelNormResidual;
using problems::GyroBiasResidual;
using problems::GyroRotationResidual;
using problems::GyroFixedAccel;
using problems::GyroMotion;

// Relinearisations of the preintegrated motions: stop when no motion's rotation moves by more
// than kRelinearizeRad between the linearisation point and the solution (the neglected second
// order is then ~1e-14 rad).
constexpr int kMaxRelinearizations = 8;
constexpr double kRelinearizeRad = 1e-7;

ceres::LossFunction* MakeLoss(const FitData& d) {
  return NewCeresLoss(d.loss, kImuDefaultLossScale);
}

// Holds the temperature terms of order > `order` constant (order 0: the whole block).
void SetTempOrder(ceres::Problem* problem, double* block, int order) {
  if (order <= 0) {
    problem->SetParameterBlockConstant(block);
  } else if (order == 1) {
    problem->SetManifold(block, new ceres::SubsetManifold(kTempCoeffs, {3, 4, 5}));
  }
}

void ZeroUnusedTemp(double* block, int order) {
  for (int i = 3 * std::max(order, 0); i < kTempCoeffs; ++i) block[i] = 0.0;
}

ceres::Solver::Options SolverOptions() {
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.max_num_iterations = 60;
  o.function_tolerance = 1e-12;
  o.parameter_tolerance = 1e-12;
  o.gradient_tolerance = 1e-14;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  return o;
}

const double* AccelTemp(const FitData& d, const FitState& s) {
  return d.with_temperature ? s.accel_temp : nullptr;
}

// Standard deviation of |a| for interval i: sqrt(u^T S u / n).
double NormSigma(const FitData& d, const FitState& s, std::size_t i) {
  const Eigen::Vector3d u = BodyDirection(d, s, i);
  const Eigen::Vector3d var = d.accel_sigma.cwiseAbs2();
  double v = u.cwiseAbs2().dot(var);
  if (!(v > 0.0)) v = var.mean();
  return std::sqrt(v / d.intervals[i].n);
}

// Per-component standard deviation of the direction residual of a segment.
double SegmentSigma(const FitData& d, const FitSegment& seg) {
  const double g2 = d.gravity * d.gravity;
  const double accel_var = d.accel_sigma.cwiseAbs2().mean();
  const double dir_var = accel_var / g2 *
                         (1.0 / d.intervals[seg.from].n + 1.0 / d.intervals[seg.from + 1].n);
  const double gyro_var = d.gyro_sigma.cwiseAbs2().mean() * seg.sum_dt2;
  return std::sqrt(gyro_var + dir_var);
}

GyroMotion MakeMotion(const FitData& d, const FitSegment& seg, const FitState& s) {
  GyroMotion m;
  m.gyro_temp_delta = seg.temp_delta;
  const FitInterval& a = d.intervals[seg.from];
  const FitInterval& b = d.intervals[seg.from + 1];
  m.accel_start = a.accel;
  m.accel_end = b.accel;
  m.accel_temp_start = a.temp_delta;
  m.accel_temp_end = b.temp_delta;
  problems::PreintegrateMotion(s.gyro, d.with_temperature ? s.gyro_temp : nullptr, seg.raw.data(),
                               seg.raw_mid.data(), seg.dt.data(), seg.dt.size() + 1, &m);
  return m;
}

GyroFixedAccel Fixed(const FitData& d, const FitState& s) {
  GyroFixedAccel f;
  for (int i = 0; i < kAccelParams; ++i) f.params[i] = s.accel[i];
  for (int i = 0; i < kTempCoeffs; ++i) f.temp[i] = s.accel_temp[i];
  f.with_temperature = d.with_temperature;
  return f;
}

struct Blocks {
  std::vector<ceres::ResidualBlockId> accel, gyro;
  int accel_params = 0, gyro_params = 0;
  int accel_residuals = 0, gyro_residuals = 0;  // independent equations
  std::vector<GyroMotion> motions;               // linearisation of each motion
};

// Largest rotation change |J (p - p0)| over the motions between their linearisation and `s`.
double RotationChange(const FitData& d, const Blocks& b, const FitState& s) {
  double worst = 0.0;
  for (const GyroMotion& m : b.motions) {
    const Eigen::Vector3d bias =
        ModelOffset<double>(s.gyro, d.with_temperature ? s.gyro_temp : nullptr, m.gyro_temp_delta);
    Eigen::Matrix<double, kGyroParams, 1> dp;
    for (int i = 0; i < 3; ++i) dp[i] = bias[i] - m.p0[i];
    for (int i = 3; i < kGyroParams; ++i) dp[i] = s.gyro[i] - m.p0[i];
    worst = std::max(worst, (m.jacobian * dp).norm());
  }
  return worst;
}

void AddAccel(const FitData& d, FitState* s, ceres::Problem* p, Blocks* b) {
  p->AddParameterBlock(s->accel, kAccelParams);
  b->accel_params += kAccelParams;
  if (d.fixture) {
    p->AddParameterBlock(s->rotation, 3);
    b->accel_params += 3;
  }
  if (d.with_temperature) {
    ZeroUnusedTemp(s->accel_temp, s->accel_temp_order);
    p->AddParameterBlock(s->accel_temp, kTempCoeffs);
    SetTempOrder(p, s->accel_temp, s->accel_temp_order);
    b->accel_params += 3 * s->accel_temp_order;
  }
  for (std::size_t i = 0; i < d.intervals.size(); ++i) {
    const FitInterval& iv = d.intervals[i];
    ceres::ResidualBlockId id;
    if (d.fixture) {
      const Eigen::Matrix3d w =
          (std::sqrt(iv.n) * d.accel_sigma.cwiseInverse()).asDiagonal();
      auto* cost = AccelFixtureResidual::Create(iv.accel, iv.temp_delta,
                                                d.gravity * iv.expected_up, w, d.with_temperature);
      id = d.with_temperature
               ? p->AddResidualBlock(cost, MakeLoss(d), s->accel, s->rotation, s->accel_temp)
               : p->AddResidualBlock(cost, MakeLoss(d), s->accel, s->rotation);
      b->accel_residuals += 3;
    } else {
      auto* cost = AccelNormResidual::Create(iv.accel, iv.temp_delta, d.gravity,
                                             NormSigma(d, *s, i), d.with_temperature);
      id = d.with_temperature ? p->AddResidualBlock(cost, MakeLoss(d), s->accel, s->accel_temp)
                              : p->AddResidualBlock(cost, MakeLoss(d), s->accel);
      b->accel_residuals += 1;
    }
    b->accel.push_back(id);
  }
}

void AddGyro(const FitData& d, FitState* s, bool with_accel, ceres::Problem* p, Blocks* b) {
  p->AddParameterBlock(s->gyro, kGyroParams);
  b->gyro_params += kGyroParams;
  if (d.with_temperature) {
    ZeroUnusedTemp(s->gyro_temp, s->gyro_temp_order);
    p->AddParameterBlock(s->gyro_temp, kTempCoeffs);
    SetTempOrder(p, s->gyro_temp, s->gyro_temp_order);
    b->gyro_params += 3 * s->gyro_temp_order;
  }
  const GyroFixedAccel fixed = Fixed(d, *s);
  for (const FitSegment& seg : d.segments) {
    b->motions.push_back(MakeMotion(d, seg, *s));
    auto* cost = GyroRotationResidual::Create(b->motions.back(), SegmentSigma(d, seg),
                                              d.with_temperature, with_accel, fixed);
    std::vector<double*> blocks = {s->gyro};
    if (d.with_temperature) blocks.push_back(s->gyro_temp);
    if (with_accel) {
      blocks.push_back(s->accel);
      if (d.with_temperature) blocks.push_back(s->accel_temp);
    }
    b->gyro.push_back(p->AddResidualBlock(cost, MakeLoss(d), blocks));
    b->gyro_residuals += 2;  // the difference lies in the plane orthogonal to gravity
  }
  for (const FitInterval& iv : d.intervals) {
    const Eigen::Vector3d inv_sigma = std::sqrt(iv.n) * d.gyro_sigma.cwiseInverse();
    auto* cost = GyroBiasResidual::Create(iv.gyro, iv.temp_delta, inv_sigma, d.with_temperature);
    b->gyro.push_back(d.with_temperature
                          ? p->AddResidualBlock(cost, nullptr, s->gyro, s->gyro_temp)
                          : p->AddResidualBlock(cost, nullptr, s->gyro));
    b->gyro_residuals += 3;
  }
}

double Chi2(ceres::Problem* p, const std::vector<ceres::ResidualBlockId>& ids) {
  if (ids.empty()) return 0.0;
  ceres::Problem::EvaluateOptions eo;
  eo.residual_blocks = ids;
  eo.apply_loss_function = false;
  double cost = 0.0;
  p->Evaluate(eo, &cost, nullptr, nullptr, nullptr);
  return 2.0 * cost;
}

FitSummary Solve(ceres::Problem* p, const std::vector<ceres::ResidualBlockId>& ids, int dof) {
  ceres::Solver::Summary summary;
  ceres::Solve(SolverOptions(), p, &summary);
  FitSummary out;
  out.converged = summary.IsSolutionUsable() && summary.termination_type != ceres::NO_CONVERGENCE;
  out.message = summary.message;
  out.chi2 = Chi2(p, ids);
  out.dof = dof;
  return out;
}

template <int N>
void Block(const ceres::Covariance& c, const double* block, Eigen::Matrix<double, N, N>* out) {
  Eigen::Matrix<double, N, N, Eigen::RowMajor> m;
  if (c.GetCovarianceBlock(block, block, m.data())) {
    *out = m;
  } else {
    out->setZero();
  }
}

}  // namespace

Eigen::Vector3d BodyDirection(const FitData& d, const FitState& s, std::size_t i) {
  const FitInterval& iv = d.intervals[i];
  const Eigen::Vector3d a =
      ApplyAccelModel<double>(s.accel, AccelTemp(d, s), iv.temp_delta, iv.accel);
  const double n = a.norm();
  return n > 0.0 ? Eigen::Vector3d(a / n) : Eigen::Vector3d::Zero();
}

std::vector<double> SegmentAngles(const FitData& d, const FitState& s,
                                  std::vector<double>* rotation) {
  std::vector<double> out;
  if (rotation != nullptr) rotation->clear();
  const Eigen::Matrix3d m = GyroMatrix(s.gyro);
  for (const FitSegment& seg : d.segments) {
    const Eigen::Vector3d b =
        ModelOffset<double>(s.gyro, d.with_temperature ? s.gyro_temp : nullptr, seg.temp_delta);
    const Quat<double> q = IntegrateGyroSegment<double>(m, b, seg.raw.data(), seg.raw_mid.data(),
                                                        seg.dt.data(), seg.dt.size() + 1);
    const Eigen::Vector3d pred = QuatRotate(QuatConjugate(q), Vec3<double>(BodyDirection(d, s, seg.from)));
    const Eigen::Vector3d meas = BodyDirection(d, s, seg.from + 1);
    out.push_back(std::atan2(pred.cross(meas).norm(), pred.dot(meas)));
    if (rotation != nullptr) rotation->push_back(QuatToRotationVector(q).norm());
  }
  return out;
}

FitSummary FitAccel(const FitData& d, FitState* s) {
  ceres::Problem problem;
  Blocks b;
  AddAccel(d, s, &problem, &b);
  return Solve(&problem, b.accel, b.accel_residuals - b.accel_params);
}

FitSummary FitGyro(const FitData& d, FitState* s) {
  FitSummary out;
  for (int outer = 0; outer < kMaxRelinearizations; ++outer) {
    ceres::Problem problem;
    Blocks b;
    AddGyro(d, s, /*with_accel=*/false, &problem, &b);
    out = Solve(&problem, b.gyro, b.gyro_residuals - b.gyro_params);
    if (!out.converged || RotationChange(d, b, *s) < kRelinearizeRad) break;
  }
  return out;
}

JointSummary FitJoint(const FitData& d, bool with_gyro, bool solve, FitState* s,
                      Covariances* cov) {
  JointSummary out;
  out.total.converged = true;
  if (solve) {
    for (int outer = 0; outer < kMaxRelinearizations; ++outer) {
      ceres::Problem problem;
      Blocks b;
      AddAccel(d, s, &problem, &b);
      if (with_gyro) AddGyro(d, s, /*with_accel=*/true, &problem, &b);
      std::vector<ceres::ResidualBlockId> all = b.accel;
      all.insert(all.end(), b.gyro.begin(), b.gyro.end());
      out.total = Solve(&problem, all, 0);
      ++out.linearizations;
      out.last_change_rad = with_gyro ? RotationChange(d, b, *s) : 0.0;
      if (!out.total.converged || out.last_change_rad < kRelinearizeRad) break;
    }
  }
  // The final problem is linearised at the solution, so its residuals and Jacobians are exact.
  ceres::Problem problem;
  Blocks b;
  AddAccel(d, s, &problem, &b);
  if (with_gyro) AddGyro(d, s, /*with_accel=*/true, &problem, &b);
  std::vector<ceres::ResidualBlockId> all = b.accel;
  all.insert(all.end(), b.gyro.begin(), b.gyro.end());
  out.total.chi2 = Chi2(&problem, all);
  out.total.dof = b.accel_residuals + b.gyro_residuals - b.accel_params - b.gyro_params;
  out.accel_chi2 = Chi2(&problem, b.accel);
  out.gyro_chi2 = Chi2(&problem, b.gyro);
  out.accel_dof = b.accel_residuals - b.accel_params;
  out.gyro_dof = b.gyro_residuals - b.gyro_params;

  if (cov != nullptr) {
    *cov = Covariances();
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.null_space_rank = -1;
    co.min_reciprocal_condition_number = 1e-14;
    co.num_threads = 1;
    ceres::Covariance c(co);
    std::vector<std::pair<const double*, const double*>> pairs = {{s->accel, s->accel}};
    if (d.fixture) pairs.emplace_back(s->rotation, s->rotation);
    if (d.with_temperature) pairs.emplace_back(s->accel_temp, s->accel_temp);
    if (with_gyro) {
      pairs.emplace_back(s->gyro, s->gyro);
      if (d.with_temperature) pairs.emplace_back(s->gyro_temp, s->gyro_temp);
    }
    cov->ok = c.Compute(pairs, &problem);
    if (cov->ok) {
      Block<kAccelParams>(c, s->accel, &cov->accel);
      if (d.fixture) Block<3>(c, s->rotation, &cov->rotation);
      if (d.with_temperature) Block<kTempCoeffs>(c, s->accel_temp, &cov->accel_temp);
      if (with_gyro) {
        Block<kGyroParams>(c, s->gyro, &cov->gyro);
        if (d.with_temperature) Block<kTempCoeffs>(c, s->gyro_temp, &cov->gyro_temp);
      }
    }
  }
  return out;
}

}  // namespace trimlab::calib::imu_internal
