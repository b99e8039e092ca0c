// Wahba pair residual on the (w, x, y, z) quaternion manifold: autodiff Jacobians against numeric
// differentiation and against the analytic tangent Jacobian at the identity, near and at 180 deg
// and at random attitudes; manifold invariants; the cost against the closed-form loss.
#include "trimlab/problems/wahba.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/wahba.h"
#include "trimlab/estimators/types.h"

namespace trimlab::problems {
namespace {

using trimlab::kPi;

Eigen::Vector3d RandomUnit(std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  return Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
}

// Attitudes the checks visit: identity, 180 deg exactly (w = 0), 1e-4 rad short of 180 deg, and
// random ones.
std::vector<Quat<double>> TestAttitudes() {
  std::mt19937_64 rng(11);
  std::vector<Quat<double>> qs;
  qs.push_back(QuatIdentity<double>());
  qs.push_back(AngleAxisToQuat<double>(Eigen::Vector3d(1, 2, 3).normalized(), kPi));
  qs.push_back(AngleAxisToQuat<double>(Eigen::Vector3d(-2, 0.5, 1).normalized(), kPi - 1e-4));
  std::uniform_real_distribution<double> angle(0.0, kPi);
  for (int i = 0; i < 6; ++i) qs.push_back(AngleAxisToQuat<double>(RandomUnit(&rng), angle(rng)));
  return qs;
}

// Residual Jacobian (3x4) of the cost function at q.
Eigen::Matrix<double, 3, 4, Eigen::RowMajor> AmbientJacobian(const ceres::CostFunction& cost,
                                                             const Quat<double>& q,
                                                             Eigen::Vector3d* residual) {
  Eigen::Matrix<double, 3, 4, Eigen::RowMajor> j;
  const double* params[] = {q.data()};
  double* jacobians[] = {j.data()};
  EXPECT_TRUE(cost.Evaluate(params, residual->data(), jacobians));
  return j;
}

TEST(WahbaPairResidual, IsTheRuntimeResidual) {
  std::mt19937_64 rng(1);
  for (const Quat<double>& q : TestAttitudes()) {
    const Eigen::Vector3d s = 2.5 * RandomUnit(&rng), e = 0.3 * RandomUnit(&rng);
    const double sigma = 0.01;
    std::unique_ptr<ceres::CostFunction> cost(WahbaPairResidual::Create(s, e, sigma));
    Eigen::Vector3d r;
    const double* params[] = {q.data()};
    ASSERT_TRUE(cost->Evaluate(params, r.data(), nullptr));
    // (R^T e - s) / sigma with unit s, e, from the rotation matrix rather than the quaternion.
    const Eigen::Vector3d expected =
        (QuatToRotationMatrix(q).transpose() * e.normalized() - s.normalized()) / sigma;
    EXPECT_LT((r - expected).norm(), 1e-12 * (1.0 + expected.norm()));
  }
}

TEST(WahbaPairResidual, AutodiffMatchesNumericDifferentiationOnTheManifold) {
  std::mt19937_64 rng(2);
  ceres::QuaternionManifold manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&manifold};
  ceres::NumericDiffOptions nd;
  nd.relative_step_size = 1e-7;
  for (const Quat<double>& q : TestAttitudes()) {
    for (int pair = 0; pair < 3; ++pair) {
      const Eigen::Vector3d s = RandomUnit(&rng), e = RandomUnit(&rng);
      std::unique_ptr<ceres::CostFunction> cost(WahbaPairResidual::Create(s, e, 0.02));
      ceres::GradientChecker checker(cost.get(), &manifolds, nd);
      ceres::GradientChecker::ProbeResults results;
      const double* params[] = {q.data()};
      EXPECT_TRUE(checker.Probe(params, 1e-6, &results)) << results.error_log;
      // Ambient Jacobian too (the checker also compares it, but keep an explicit bound).
      const Eigen::MatrixXd ambient_diff = results.jacobians[0] - results.numeric_jacobians[0];
      EXPECT_LT(ambient_diff.norm(), 1e-5 * (1.0 + results.jacobians[0].norm()));
    }
  }
}

TEST(WahbaPairResidual, TangentJacobianIsTheAnalyticLeftPerturbation) {
  // Plus(q, d) = Exp_quat(d) (x) q turns R into Exp(2 d) R, so
  // d(R^T e)/dd = R^T d(Exp(-2d) e)/dd = 2 R^T [e]x, times 1 / sigma.
  std::mt19937_64 rng(3);
  ceres::QuaternionManifold manifold;
  for (const Quat<double>& q : TestAttitudes()) {
    const Eigen::Vector3d s = RandomUnit(&rng), e = RandomUnit(&rng);
    const double sigma = 0.05;
    std::unique_ptr<ceres::CostFunction> cost(WahbaPairResidual::Create(s, e, sigma));
    Eigen::Vector3d r;
    const auto j_res_q = AmbientJacobian(*cost, q, &r);
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> j_q_tangent;
    ASSERT_TRUE(manifold.PlusJacobian(q.data(), j_q_tangent.data()));
    const Eigen::Matrix3d j_res_tangent = j_res_q * j_q_tangent;
    const Eigen::Matrix3d expected = 2.0 / sigma * QuatToRotationMatrix(q).transpose() * Skew(e);
    EXPECT_LT((j_res_tangent - expected).norm(), 1e-10 * expected.norm());
    // Information about the tangent (reference axes): J^T J = 4 / sigma^2 (I - e e^T).
    const Eigen::Matrix3d info = j_res_tangent.transpose() * j_res_tangent;
    const Eigen::Matrix3d expected_info_ref =
        4.0 / (sigma * sigma) * (Eigen::Matrix3d::Identity() - e * e.transpose());
    EXPECT_LT((info - expected_info_ref).norm(), 1e-9 * expected_info_ref.norm());
  }
}

TEST(WahbaPairResidual, RightPerturbationInformationIsOneMinusBBt) {
  // With R -> R Exp(d) the Jacobian is [b]x / sigma and J^T J = (I - b b^T) / sigma^2: checked by
  // central differences of the residual itself (independent of Ceres' manifold).
  std::mt19937_64 rng(4);
  for (const Quat<double>& q : TestAttitudes()) {
    const Eigen::Vector3d s = RandomUnit(&rng), e = RandomUnit(&rng);
    const double sigma = 0.1;
    const WahbaPairResidual functor(s, e, sigma);
    Eigen::Matrix3d j;
    const double h = 1e-6;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d[k] = h;
      const Quat<double> qp = QuatMultiply(q, RotationVectorToQuat<double>(d));
      const Quat<double> qm = QuatMultiply(q, RotationVectorToQuat<double>(Eigen::Vector3d(-d)));
      Eigen::Vector3d rp, rm;
      functor(qp.data(), rp.data());
      functor(qm.data(), rm.data());
      j.col(k) = (rp - rm) / (2 * h);
    }
    const Eigen::Vector3d b = QuatToRotationMatrix(q).transpose() * e;
    EXPECT_LT((j - Skew(b) / sigma).norm(), 1e-7 * j.norm());
    const Eigen::Matrix3d info = j.transpose() * j;
    const Eigen::Matrix3d expected = (Eigen::Matrix3d::Identity() - b * b.transpose()) / (sigma * sigma);
    EXPECT_LT((info - expected).norm(), 1e-6 * expected.norm());
  }
}

TEST(WahbaPairResidual, QuaternionManifoldInvariants) {
  // The invariants of ceres/manifold_test_utils.h, written out (that header needs gmock):
  // Plus(x, 0) = x, Minus(x, x) = 0, Minus(Plus(x, d), x) = d, Plus(x, Minus(y, x)) = y, the Plus
  // and Minus Jacobians against central differences, and MinusJacobian * PlusJacobian = I.
  std::mt19937_64 rng(5);
  std::unique_ptr<ceres::Manifold> manifold(WahbaPairResidual::QuaternionManifold());
  ASSERT_EQ(manifold->AmbientSize(), 4);
  ASSERT_EQ(manifold->TangentSize(), 3);
  const auto qs = TestAttitudes();
  const double h = 1e-6;
  for (size_t i = 0; i < qs.size(); ++i) {
    const Quat<double> x = qs[i];
    const Quat<double> y = qs[(i + 1) % qs.size()];
    const Eigen::Vector3d delta = 0.3 * RandomUnit(&rng);
    Quat<double> x0, xd, y2;
    Eigen::Vector3d zero = Eigen::Vector3d::Zero(), back, self;
    ASSERT_TRUE(manifold->Plus(x.data(), zero.data(), x0.data()));
    EXPECT_LT((x0 - x).norm(), 1e-15);
    ASSERT_TRUE(manifold->Minus(x.data(), x.data(), self.data()));
    EXPECT_LT(self.norm(), 1e-15);
    ASSERT_TRUE(manifold->Plus(x.data(), delta.data(), xd.data()));
    ASSERT_TRUE(manifold->Minus(xd.data(), x.data(), back.data()));
    EXPECT_LT((back - delta).norm(), 1e-12);
    // Plus is the left perturbation Exp_quat(delta) (x) x, angle 2 |delta|.
    const Quat<double> left = QuatMultiply(RotationVectorToQuat<double>(Eigen::Vector3d(2 * delta)), x);
    EXPECT_LT((xd - left).norm(), 1e-12);
    Eigen::Vector3d y_minus_x;
    ASSERT_TRUE(manifold->Minus(y.data(), x.data(), y_minus_x.data()));
    ASSERT_TRUE(manifold->Plus(x.data(), y_minus_x.data(), y2.data()));
    EXPECT_LT(QuatAngularDistance(y2, y), 1e-12);
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> plus_j;
    Eigen::Matrix<double, 3, 4, Eigen::RowMajor> minus_j;
    ASSERT_TRUE(manifold->PlusJacobian(x.data(), plus_j.data()));
    ASSERT_TRUE(manifold->MinusJacobian(x.data(), minus_j.data()));
    EXPECT_LT((minus_j * plus_j - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d dp = Eigen::Vector3d::Zero(), dm = Eigen::Vector3d::Zero();
      dp[k] = h;
      dm[k] = -h;
      Quat<double> xp, xm;
      manifold->Plus(x.data(), dp.data(), xp.data());
      manifold->Plus(x.data(), dm.data(), xm.data());
      EXPECT_LT(((xp - xm) / (2 * h) - plus_j.col(k)).norm(), 1e-8);
    }
    for (int k = 0; k < 4; ++k) {
      // Minus(., x) along the manifold through x: perturb in the ambient space and renormalise
      // (the Minus Jacobian is defined for the ambient direction tangent to the sphere).
      Quat<double> tangent = Quat<double>::Zero();
      tangent[k] = 1.0;
      tangent -= x * x.dot(tangent);
      const Quat<double> xp = (x + h * tangent).normalized(), xm = (x - h * tangent).normalized();
      Eigen::Vector3d mp, mm;
      manifold->Minus(xp.data(), x.data(), mp.data());
      manifold->Minus(xm.data(), x.data(), mm.data());
      EXPECT_LT(((mp - mm) / (2 * h) - minus_j * tangent).norm(), 1e-8);
    }
  }
}

TEST(WahbaPairResidual, CostIsTheClosedFormLossAndItsMinimumIsTheClosedFormSolution) {
  std::mt19937_64 rng(6);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Quat<double> q_true = AngleAxisToQuat<double>(RandomUnit(&rng), 2.0);
  const Mat3<double> r_true = QuatToRotationMatrix(q_true);
  WahbaAccumulator<double> acc;
  ceres::Problem problem;
  Quat<double> q = QuatIdentity<double>();
  problem.AddParameterBlock(q.data(), 4, WahbaPairResidual::QuaternionManifold());
  double cost_sum = 0.0;
  for (int i = 0; i < 12; ++i) {
    const double sigma = 0.002 * (1 + i % 4);
    const Eigen::Vector3d e = RandomUnit(&rng);
    const Eigen::Vector3d s =
        (r_true.transpose() * e + sigma * Eigen::Vector3d(n01(rng), n01(rng), n01(rng))).normalized();
    acc.Add(s, e, 1.0 / (sigma * sigma));
    problem.AddResidualBlock(WahbaPairResidual::Create(s, e, sigma), nullptr, q.data());
    const WahbaPairResidual f(s, e, sigma);
    Eigen::Vector3d r;
    f(q_true.data(), r.data());
    cost_sum += 0.5 * r.squaredNorm();
  }
  // Ceres cost = 1/2 sum |r|^2 = L(q).
  EXPECT_NEAR(cost_sum, WahbaLoss(acc, q_true), 1e-9 * cost_sum);
  ceres::Solver::Options options;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  const WahbaSolution<double> svd = SolveWahbaSvd(acc);
  EXPECT_LT(QuatAngularDistance(QuatCanonical(q), svd.q_earth_sensor), 1e-9);
  EXPECT_NEAR(summary.final_cost, svd.loss, 1e-9 * (1.0 + svd.loss));
}

}  // namespace
}  // namespace trimlab::problems
