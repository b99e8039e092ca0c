// Magnetometer ellipsoid residuals and the symmetric unit-determinant manifold: Jacobians against
// numeric differentiation, manifold invariants, and the magnetometer solver's normal equations
// (calib/mag) against the sum of the per-sample residuals' Jacobians.
#include "trimlab/problems/mag_ellipsoid.h"

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <ceres/manifold_test_utils.h>
#include <gtest/gtest.h>

#include "trimlab/calib/mag_solver.h"
#include "trimlab/estimators/mag_model.h"
#include "trimlab/problems/mag_accel_dip.h"

namespace trimlab::problems {
namespace {

// A symmetric positive-definite matrix with det 1 and the given eigenvalues (normalised).
Eigen::Matrix3d SpdUnitDet(const Eigen::Vector3d& eigenvalues, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Quaterniond q(n01(*rng), n01(*rng), n01(*rng), n01(*rng));
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  const Eigen::Vector3d e = eigenvalues / std::cbrt(eigenvalues.prod());
  return r * e.asDiagonal() * r.transpose();
}

Eigen::Matrix<double, 6, 1> Upper(const Eigen::Matrix3d& m) {
  Eigen::Matrix<double, 6, 1> u;
  UpperFromSymmetric<double>(m, u.data());
  return u;
}

// A det-1 soft-iron matrix whose entries are all clearly away from zero: Ceres' numeric
// differentiation steps relative to each parameter value, which is inaccurate for entries near 0.
Eigen::Matrix3d WellConditionedW() {
  Eigen::Matrix3d w;
  w << 1.08, 0.12, -0.09,  //
      0.12, 0.91, 0.11,    //
      -0.09, 0.11, 1.02;
  return w / std::cbrt(w.determinant());
}

// Central differences of every residual of `cost` in each ambient parameter, with absolute steps.
std::vector<Eigen::MatrixXd> CentralDifferences(const ceres::CostFunction& cost,
                                                std::vector<std::vector<double>> params) {
  std::vector<Eigen::MatrixXd> out;
  const int nr = cost.num_residuals();
  for (size_t b = 0; b < params.size(); ++b) {
    Eigen::MatrixXd j(nr, params[b].size());
    for (size_t k = 0; k < params[b].size(); ++k) {
      const double h = 1e-6 * std::max(1.0, std::fabs(params[b][k]));
      std::vector<double> rp(nr), rm(nr);
      auto eval = [&](double delta, std::vector<double>* r) {
        auto p = params;
        p[b][k] += delta;
        std::vector<const double*> ptr;
        for (auto& block : p) ptr.push_back(block.data());
        cost.Evaluate(ptr.data(), r->data(), nullptr);
      };
      eval(h, &rp);
      eval(-h, &rm);
      for (int i = 0; i < nr; ++i) j(i, k) = (rp[i] - rm[i]) / (2 * h);
    }
    out.push_back(j);
  }
  return out;
}

// The cost's own Jacobians (ambient, row-major blocks).
std::vector<Eigen::MatrixXd> UserJacobians(const ceres::CostFunction& cost,
                                           std::vector<std::vector<double>> params) {
  const int nr = cost.num_residuals();
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> jac;
  std::vector<double*> jp;
  std::vector<const double*> ptr;
  for (auto& block : params) {
    jac.emplace_back(nr, block.size());
    ptr.push_back(block.data());
  }
  for (auto& j : jac) jp.push_back(j.data());
  std::vector<double> r(nr);
  EXPECT_TRUE(cost.Evaluate(ptr.data(), r.data(), jp.data()));
  return std::vector<Eigen::MatrixXd>(jac.begin(), jac.end());
}

void ExpectJacobiansMatch(const ceres::CostFunction& cost, const std::vector<std::vector<double>>& params,
                          double tolerance) {
  const auto user = UserJacobians(cost, params);
  const auto numeric = CentralDifferences(cost, params);
  for (size_t b = 0; b < user.size(); ++b) {
    for (Eigen::Index i = 0; i < user[b].rows(); ++i) {
      for (Eigen::Index k = 0; k < user[b].cols(); ++k) {
        EXPECT_NEAR(user[b](i, k), numeric[b](i, k),
                    tolerance * (1.0 + std::fabs(numeric[b](i, k))))
            << "block " << b << " residual " << i << " parameter " << k;
      }
    }
  }
}

std::vector<std::vector<double>> Blocks(const Eigen::Vector3d& v, const Eigen::Matrix3d& w, double b) {
  std::vector<double> w6(6);
  UpperFromSymmetric<double>(w, w6.data());
  return {{v(0), v(1), v(2)}, w6, {b}};
}

// Points V + B W^-1 u (+ noise) for random unit u.
std::vector<Eigen::Vector3d> EllipsoidPoints(const Eigen::Vector3d& v, const Eigen::Matrix3d& w,
                                             double b, int n, double noise, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Matrix3d w_inv = w.inverse();
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)).normalized();
    out.push_back(v + b * (w_inv * u) +
                  noise * Eigen::Vector3d(n01(*rng), n01(*rng), n01(*rng)));
  }
  return out;
}

TEST(SymmetricExp, MatchesEigenDecompositionAndHasUnitDeterminant) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    double delta[5];
    for (double& d : delta) d = 0.8 * n01(rng);
    const Eigen::Matrix3d s = SymmetricTracelessFromTangent(delta, 5);
    EXPECT_NEAR(s.trace(), 0.0, 1e-14);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(s);
    const Eigen::Matrix3d expected = eig.eigenvectors() *
                                     eig.eigenvalues().array().exp().matrix().asDiagonal() *
                                     eig.eigenvectors().transpose();
    const Eigen::Matrix3d actual = SymmetricExp(s);
    EXPECT_LT((actual - expected).norm(), 1e-12 * expected.norm());
    EXPECT_NEAR(actual.determinant(), 1.0, 1e-12);
    double back[5];
    Eigen::Matrix3d log_m;
    ASSERT_TRUE(SymmetricLog(actual, &log_m));
    TangentFromSymmetric(log_m, 5, back);
    for (int k = 0; k < 5; ++k) EXPECT_NEAR(back[k], delta[k], 1e-11);
  }
}

TEST(SymmetricExp, TangentBasisIsOrthonormal) {
  for (int a = 0; a < 5; ++a) {
    for (int b = 0; b < 5; ++b) {
      double da[5] = {0, 0, 0, 0, 0}, db[5] = {0, 0, 0, 0, 0};
      da[a] = 1;
      db[b] = 1;
      const double inner = (SymmetricTracelessFromTangent(da, 5).array() *
                            SymmetricTracelessFromTangent(db, 5).array())
                               .sum();
      EXPECT_NEAR(inner, a == b ? 1.0 : 0.0, 1e-15);
    }
  }
}

TEST(SymmetricUnitDetManifold, InvariantsHoldFull) {
  using namespace ceres;  // NOLINT: EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD names ceres symbols unqualified
  const SymmetricUnitDetManifold manifold(false);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  const std::vector<Eigen::Vector3d> spectra = {
      {1, 1, 1},           // identity
      {0.8, 1.0, 1.25},    // the soft-iron range
      {0.2, 1.0, 5.0},     // strongly anisotropic, near the boundary of numerical comfort
      {1.0, 1.0, 1.0001},  // nearly repeated eigenvalues (log through an eigen-decomposition)
  };
  for (const auto& spectrum : spectra) {
    for (int trial = 0; trial < 3; ++trial) {
      const Eigen::Matrix<double, 6, 1> x6 = Upper(SpdUnitDet(spectrum, &rng));
      const Eigen::Matrix<double, 6, 1> y6 = Upper(SpdUnitDet({0.7, 1.1, 1.4}, &rng));
      ceres::Vector x = x6, y = y6;
      ceres::Vector delta(5);
      for (int k = 0; k < 5; ++k) delta(k) = 0.3 * n01(rng);
      EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-8);
    }
  }
}

TEST(SymmetricUnitDetManifold, InvariantsHoldDiagonal) {
  using namespace ceres;  // NOLINT: as above
  const SymmetricUnitDetManifold manifold(true);
  std::mt19937_64 rng(6);
  std::uniform_real_distribution<double> u(0.5, 2.0);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::Vector3d d(u(rng), u(rng), u(rng)), e(u(rng), u(rng), u(rng));
    d /= std::cbrt(d.prod());
    e /= std::cbrt(e.prod());
    ceres::Vector x = Upper(Eigen::Matrix3d(d.asDiagonal()));
    ceres::Vector y = Upper(Eigen::Matrix3d(e.asDiagonal()));
    ceres::Vector delta(2);
    delta << 0.2, -0.4;
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-8);
    // A diagonal point stays diagonal.
    ceres::Vector moved(6);
    ASSERT_TRUE(manifold.Plus(x.data(), delta.data(), moved.data()));
    EXPECT_EQ(moved(1), 0.0);
    EXPECT_EQ(moved(2), 0.0);
    EXPECT_EQ(moved(4), 0.0);
  }
}

TEST(SymmetricUnitDetManifold, PlusStaysOnTheManifoldForLargeSteps) {
  const SymmetricUnitDetManifold manifold(false);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  Eigen::Matrix<double, 6, 1> x = Upper(Eigen::Matrix3d::Identity());
  for (int step = 0; step < 50; ++step) {
    double delta[5];
    for (double& d : delta) d = 0.2 * n01(rng);
    Eigen::Matrix<double, 6, 1> next;
    ASSERT_TRUE(manifold.Plus(x.data(), delta, next.data()));
    x = next;
    const Eigen::Matrix3d w = SymmetricFromUpper(x.data());
    EXPECT_NEAR(w.determinant(), 1.0, 1e-12);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(w).eigenvalues().minCoeff(), 0.0);
  }
}

TEST(SymmetricUnitDetManifold, RefusesMatricesThatAreNotPositiveDefinite) {
  const SymmetricUnitDetManifold manifold(false);
  const Eigen::Matrix<double, 6, 1> x = Upper(Eigen::Vector3d(1, -1, -1).asDiagonal());
  double delta[5] = {0, 0, 0, 0, 0}, out[6];
  EXPECT_FALSE(manifold.Plus(x.data(), delta, out));
}

TEST(MagEllipsoidDistance, ZeroOnTheSurfaceAndFirstOrderDistanceOffIt) {
  std::mt19937_64 rng(11);
  const Eigen::Matrix3d w = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
  const Eigen::Vector3d v(12, -30, 7);
  const double b = 48;
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d u = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    const Eigen::Vector3d on = v + b * (w.inverse() * u);
    EXPECT_NEAR(MagEllipsoidDistance<double>(on, v, w, b), 0.0, 1e-12 * b);
    // Step a distance h along the surface normal (grad of |W(x - V)| is W u): the residual is h
    // to first order, with an error of order h^2 / (radius of curvature).
    const Eigen::Vector3d normal = (w * u).normalized();
    for (double h : {-0.5, 0.3, 1.0}) {
      const double r = MagEllipsoidDistance<double>(on + h * normal, v, w, b);
      EXPECT_NEAR(r, h, 2.0 * h * h / b);
    }
  }
}

TEST(MagEllipsoidResidual, AutodiffMatchesNumericDifferentiation) {
  std::mt19937_64 rng(13);
  const Eigen::Vector3d v(-20, 35, 4);
  // Through the manifold with Ceres' gradient checker at a well-conditioned point...
  const Eigen::Matrix3d w = WellConditionedW();
  const auto points = EllipsoidPoints(v, w, 50, 10, 2.0, &rng);
  const SymmetricUnitDetManifold manifold(false);
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &manifold, nullptr};
  Eigen::Matrix<double, 6, 1> w6 = Upper(w);
  double b = 50.5;
  for (const auto& p : points) {
    std::unique_ptr<ceres::CostFunction> cost(MagEllipsoidResidual::Create(p, 0.3));
    ceres::NumericDiffOptions nd;
    ceres::GradientChecker checker(cost.get(), &manifolds, nd);
    ceres::GradientChecker::ProbeResults results;
    const double* params[3] = {v.data(), w6.data(), &b};
    // Ceres' central differences (relative steps) agree to about 1e-5 here; the tight check is
    // the absolute-step one below plus the manifold's own invariants.
    EXPECT_TRUE(checker.Probe(params, 1e-4, &results)) << results.error_log;
  }
  // ...and in the ambient parameters with absolute-step central differences at random points.
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Matrix3d wr = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
    const auto pts = EllipsoidPoints(v, wr, 45, 3, 2.0, &rng);
    for (const auto& p : pts) {
      std::unique_ptr<ceres::CostFunction> cost(MagEllipsoidResidual::Create(p, 0.3));
      ExpectJacobiansMatch(*cost, Blocks(v + Eigen::Vector3d(0.3, 0, -0.2), wr, 45.2), 1e-6);
    }
  }
}

// The analytic residual's Jacobian against numeric differentiation of the same Evaluate: at the
// identity (V = 0, W = I, B = 1), near the singular point (readings close to the centre, where
// the direction is undefined), at random points off the optimum, and through the manifold.
TEST(MagEllipsoidAnalyticResidual, JacobianMatchesNumericDifferentiation) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n01(0.0, 1.0);
  // Identity.
  for (const auto& p : EllipsoidPoints(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), 1.0,
                                       20, 0.05, &rng)) {
    const MagEllipsoidAnalyticResidual cost(p, 0.3);
    ExpectJacobiansMatch(cost, Blocks(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), 1.0),
                         1e-6);
  }
  // Near the centre: |raw - V| from 1e-1 down to 1e-3 of B (the derivatives grow like 1 / |a|;
  // V = 0 keeps the absolute steps at 1e-6, well inside; the autodiff comparison below goes
  // closer still).
  const Eigen::Matrix3d w = WellConditionedW();
  for (double share : {1e-1, 1e-2, 1e-3}) {
    for (int k = 0; k < 5; ++k) {
      const Eigen::Vector3d dir = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
      const MagEllipsoidAnalyticResidual cost(share * 45.0 * dir, 0.3);
      ExpectJacobiansMatch(cost, Blocks(Eigen::Vector3d::Zero(), w, 45.0), 1e-5);
    }
  }
  const Eigen::Vector3d v(-20, 35, 4);
  // Random soft iron, off the optimum, with an outlier.
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Matrix3d wr = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
    auto pts = EllipsoidPoints(v, wr, 45, 3, 2.0, &rng);
    pts.push_back(v + Eigen::Vector3d(40, 20, 0));
    for (const auto& p : pts) {
      const MagEllipsoidAnalyticResidual cost(p, 0.3);
      ExpectJacobiansMatch(cost, Blocks(v + Eigen::Vector3d(0.3, 0, -0.2), wr, 45.2), 1e-6);
    }
  }
  // Through the manifold with Ceres' gradient checker.
  const SymmetricUnitDetManifold manifold(false);
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &manifold, nullptr};
  Eigen::Matrix<double, 6, 1> w6 = Upper(w);
  Eigen::Vector3d vv = v;
  double b = 50.5;
  for (const auto& p : EllipsoidPoints(v, w, 50, 10, 2.0, &rng)) {
    const MagEllipsoidAnalyticResidual cost(p, 0.3);
    ceres::NumericDiffOptions nd;
    // Ridders' extrapolation from the default 1e-2 relative step misjudges the curvature of the
    // chart for some of these points (the autodiff reference fails the same way); start smaller.
    nd.ridders_relative_initial_step_size = 1e-4;
    ceres::GradientChecker checker(&cost, &manifolds, nd);
    ceres::GradientChecker::ProbeResults results;
    const double* params[3] = {vv.data(), w6.data(), &b};
    EXPECT_TRUE(checker.Probe(params, 1e-4, &results)) << results.error_log;
    std::unique_ptr<ceres::CostFunction> reference(MagEllipsoidResidual::Create(p, 0.3));
    ceres::GradientChecker ref_checker(reference.get(), &manifolds, nd);
    EXPECT_TRUE(ref_checker.Probe(params, 1e-4, &results)) << "autodiff " << results.error_log;
  }
}

// The analytic residual equals the autodiff reference in value and Jacobian, and at the centre
// itself (no direction) it is -B / sigma with only dB.
TEST(MagEllipsoidAnalyticResidual, AgreesWithTheAutodiffReference) {
  std::mt19937_64 rng(19);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(5, 6, -7);
  const auto blocks = Blocks(v, w, 30.2);
  auto points = EllipsoidPoints(v, w, 30, 25, 1.5, &rng);
  for (double share : {1e-2, 1e-4, 1e-6}) {  // near the centre
    points.push_back(v + share * 30.0 * Eigen::Vector3d(0.6, -0.48, 0.64));
  }
  for (const auto& p : points) {
    const MagEllipsoidAnalyticResidual analytic(p, 0.3);
    std::unique_ptr<ceres::CostFunction> reference(MagEllipsoidResidual::Create(p, 0.3));
    const auto ja = UserJacobians(analytic, blocks);
    const auto jr = UserJacobians(*reference, blocks);
    for (size_t k = 0; k < 3; ++k) {
      EXPECT_LT((ja[k] - jr[k]).norm(), 1e-12 * (1 + jr[k].norm())) << "block " << k;
    }
    double ea, er;
    std::vector<const double*> ptr;
    for (auto& b : blocks) ptr.push_back(b.data());
    ASSERT_TRUE(analytic.Evaluate(ptr.data(), &ea, nullptr));
    ASSERT_TRUE(reference->Evaluate(ptr.data(), &er, nullptr));
    EXPECT_NEAR(ea, er, 1e-12 * (1 + std::fabs(er)));
  }
  const MagEllipsoidAnalyticResidual centre(v, 0.5);
  const auto jc = UserJacobians(centre, blocks);
  EXPECT_EQ(jc[0].norm() + jc[1].norm(), 0.0);
  EXPECT_DOUBLE_EQ(jc[2](0, 0), -2.0);
}

// What the solver sums: the cost sum rho(x_i^2), g = sum rho' x_i j_i and
// H = sum omega_i j_i j_i' (omega = rho' + 2 s rho'' where positive beyond rounding, else rho'),
// built here from
// MagEllipsoidAnalyticResidual and Ceres' own losses sample by sample, for every loss, for
// sample counts that are not whole blocks, with one outlier, with and without a skip mask.
TEST(MagSolver, NormalEquationsAreTheSumOfTheResidualJacobians) {
  using calib::RobustLoss;
  std::mt19937_64 rng(37);
  for (RobustLoss loss : {RobustLoss::None(), RobustLoss::Huber(3.0), RobustLoss::Cauchy(3.0)}) {
    for (int n : {1, 7, 40, 100}) {
      const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
      const Eigen::Vector3d v_true(10, -25, 38);
      auto points = EllipsoidPoints(v_true, w_true, 45, n, 0.3, &rng);
      points.back() += Eigen::Vector3d(30, -20, 10);  // one outlier
      calib::MagParams at;
      at.offset = v_true + Eigen::Vector3d(0.5, -0.3, 0.2);
      at.matrix = SpdUnitDet({0.9, 1.0, 1.1}, &rng);
      at.field = 45.4;
      const auto blocks = Blocks(at.offset, at.matrix, at.field);
      std::vector<uint8_t> skip(points.size(), 0);
      for (size_t i = 0; i < points.size(); i += 3) skip[i] = 1;
      for (const std::vector<uint8_t>* mask : {static_cast<const std::vector<uint8_t>*>(nullptr),
                                               static_cast<const std::vector<uint8_t>*>(&skip)}) {
        std::unique_ptr<ceres::LossFunction> rho_fn;
        if (loss.kind == RobustLoss::Kind::kHuber) rho_fn = std::make_unique<ceres::HuberLoss>(3.0);
        if (loss.kind == RobustLoss::Kind::kCauchy) rho_fn = std::make_unique<ceres::CauchyLoss>(3.0);
        double cost = 0;
        Eigen::Matrix<double, 10, 10> h = Eigen::Matrix<double, 10, 10>::Zero();
        Eigen::Matrix<double, 10, 1> g = Eigen::Matrix<double, 10, 1>::Zero();
        for (size_t i = 0; i < points.size(); ++i) {
          if (mask != nullptr && (*mask)[i]) continue;
          const MagEllipsoidAnalyticResidual one(points[i], 0.3);
          const auto j = UserJacobians(one, blocks);
          Eigen::Matrix<double, 10, 1> row;
          row << j[0].transpose(), j[1].transpose(), j[2](0, 0);
          std::vector<const double*> ptr;
          for (auto& b : blocks) ptr.push_back(b.data());
          double x;
          ASSERT_TRUE(one.Evaluate(ptr.data(), &x, nullptr));
          double rho[3] = {x * x, 1.0, 0.0};
          if (rho_fn) rho_fn->Evaluate(x * x, rho);
          const double curved = rho[1] + 2 * x * x * rho[2];
          const double omega = curved > 1e-9 * rho[1] ? curved : rho[1];
          // The weight in closed form (Huber: 1 inside, c / |x| outside; Cauchy with q = x^2/c^2:
          // (1 - q) / (1 + q)^2 below q = 1, else 1 / (1 + q)).
          const double ax = std::fabs(x), q = x * x / 9.0;
          const double omega_closed = loss.kind == RobustLoss::Kind::kNone    ? 1.0
                                      : loss.kind == RobustLoss::Kind::kHuber ? (ax <= 3.0 ? 1.0 : 3.0 / ax)
                                      : q < 1 ? (1 - q) / ((1 + q) * (1 + q))
                                              : 1.0 / (1.0 + q);
          EXPECT_NEAR(omega, omega_closed, 1e-12);
          cost += rho[0];
          g += rho[1] * x * row;
          h += omega * row * row.transpose();
        }
        calib::MagNormalEquations ne;
        std::vector<double> distances;
        calib::AccumulateMagNormalEquations(points, at, 0.3, loss, true, mask, &ne, &distances);
        ASSERT_TRUE(ne.finite);
        EXPECT_NEAR(ne.cost, cost, 1e-10 * cost);
        EXPECT_LT((ne.g - g).norm(), 1e-9 * (1 + g.norm())) << "n " << n;
        EXPECT_LT((ne.h - h).norm(), 1e-9 * (1 + h.norm())) << "n " << n;
        // Without a Jacobian: the same cost.
        calib::MagNormalEquations cost_only;
        calib::AccumulateMagNormalEquations(points, at, 0.3, loss, false, mask, &cost_only, nullptr);
        EXPECT_NEAR(cost_only.cost, cost, 1e-10 * cost);
        // Every sample's plain distance, skipped ones too.
        ASSERT_EQ(distances.size(), points.size());
        for (size_t i = 0; i < points.size(); ++i) {
          EXPECT_NEAR(distances[i],
                      MagEllipsoidDistance<double>(points[i], at.offset, at.matrix, at.field),
                      1e-12 * 45);
        }
      }
    }
  }
}

// The solver's written-out loss (MagLoss) gives rho, rho' and rho'' of Ceres' HuberLoss and
// CauchyLoss (and the plain square without a loss) to 1e-12 relative, on both sides of the
// corner, far out and at zero.
TEST(MagSolver, WrittenOutLossEqualsCeresLoss) {
  using calib::RobustLoss;
  for (double scale : {1.0, 3.0, 7.5}) {
    const calib::MagLoss none(RobustLoss::None(), 3.0), huber(RobustLoss::Huber(scale), 3.0),
        cauchy(RobustLoss::Cauchy(scale), 3.0);
    const ceres::HuberLoss ceres_huber(scale);
    const ceres::CauchyLoss ceres_cauchy(scale);
    for (double e : {0.0, 1e-9, -0.3, 0.999 * scale, -1.001 * scale, 2.5 * scale, -40.0, 1e6}) {
      double mine[3], ref[3];
      auto expect_equal = [&](const char* what) {
        for (int k = 0; k < 3; ++k) {
          EXPECT_NEAR(mine[k], ref[k], 1e-12 * std::fabs(ref[k]) + 1e-300)
              << what << " scale " << scale << " e " << e << " rho[" << k << "]";
        }
      };
      none.Evaluate(e, mine);
      ref[0] = e * e;
      ref[1] = 1.0;
      ref[2] = 0.0;
      expect_equal("none");
      huber.Evaluate(e, mine);
      ceres_huber.Evaluate(e * e, ref);
      expect_equal("huber");
      cauchy.Evaluate(e, mine);
      ceres_cauchy.Evaluate(e * e, ref);
      expect_equal("cauchy");
    }
  }
  EXPECT_DOUBLE_EQ(calib::MagLoss(RobustLoss::Cauchy(), 3.0).a, 3.0);  // scale 0: the default
}

// The reference: Ceres' CauchyLoss (scale 3) summed over the whitened distances (sigma 0.3 uT,
// field 40 uT) of `points` from the ellipsoid (v, w).
double CeresCauchyCost(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& v,
                       const Eigen::Matrix3d& w) {
  const ceres::CauchyLoss cauchy(3.0);
  double sum = 0;
  for (const auto& p : points) {
    const double x = MagEllipsoidDistance<double>(p, v, w, 40.0) / 0.3;
    double rho[3];
    cauchy.Evaluate(x * x, rho);
    sum += rho[0];
  }
  return sum;
}

// The Cauchy cost, summed without a logarithm per sample, equals the per-sample sum of Ceres'
// CauchyLoss over residuals from 1e-9 to 1e7 sigmas (blocks of every fill, products that would
// overflow without the exponent kept apart, terms below the rounding of 1 + s/c^2).
TEST(MagSolver, CauchyCostOverEveryScaleIsTheSumOfCeresLosses) {
  std::mt19937_64 rng(47);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(3, 4, 5);
  for (int n : {1, 127, 128, 129, 1000}) {
    auto points = EllipsoidPoints(v, w, 40, n, 0.0, &rng);
    std::uniform_real_distribution<double> exponent(-9, 7);
    for (auto& p : points) {
      // Moved along the radius by 0.3 * 10^u (u uniform): distances of 10^u sigmas.
      const Eigen::Vector3d radial = (p - v).normalized();
      p += 0.3 * std::pow(10.0, exponent(rng)) * radial;
    }
    calib::MagParams at;
    at.offset = v;
    at.matrix = w;
    at.field = 40.0;
    const double sum = CeresCauchyCost(points, v, w);
    calib::MagNormalEquations ne;
    calib::AccumulateMagNormalEquations(points, at, 0.3, calib::RobustLoss::Cauchy(3.0), false,
                                        nullptr, &ne, nullptr);
    EXPECT_NEAR(ne.cost, sum, 1e-12 * sum + 1e-15) << "n " << n;
    EXPECT_TRUE(ne.finite);
  }
}

// g is half the derivative of the cost the solver minimises (central differences of the cost in
// each ambient parameter), for every loss.
TEST(MagSolver, GradientIsTheDerivativeOfTheCost) {
  using calib::RobustLoss;
  std::mt19937_64 rng(39);
  const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
  const Eigen::Vector3d v_true(10, -25, 38);
  auto points = EllipsoidPoints(v_true, w_true, 45, 60, 0.3, &rng);
  points[5] += Eigen::Vector3d(30, -20, 10);
  for (RobustLoss loss : {RobustLoss::None(), RobustLoss::Huber(3.0), RobustLoss::Cauchy(3.0)}) {
    calib::MagParams at;
    at.offset = v_true + Eigen::Vector3d(0.5, -0.3, 0.2);
    at.matrix = WellConditionedW();
    at.field = 45.4;
    calib::MagNormalEquations ne;
    calib::AccumulateMagNormalEquations(points, at, 0.3, loss, true, nullptr, &ne, nullptr);
    for (int k = 0; k < 10; ++k) {
      auto cost_at = [&](double delta) {
        auto blocks = Blocks(at.offset, at.matrix, at.field);
        if (k < 3) blocks[0][k] += delta;
        if (k >= 3 && k < 9) blocks[1][k - 3] += delta;
        if (k == 9) blocks[2][0] += delta;
        calib::MagParams p;
        p.offset = Eigen::Vector3d(blocks[0][0], blocks[0][1], blocks[0][2]);
        p.matrix = SymmetricFromUpper(blocks[1].data());
        p.field = blocks[2][0];
        calib::MagNormalEquations c;
        calib::AccumulateMagNormalEquations(points, p, 0.3, loss, false, nullptr, &c, nullptr);
        return c.cost;
      };
      const double step = 1e-6;
      const double numeric = (cost_at(step) - cost_at(-step)) / (2 * step);
      EXPECT_NEAR(2 * ne.g(k), numeric, 1e-5 * (1 + std::fabs(numeric)))
          << "loss " << calib::RobustLossName(loss.kind) << " parameter " << k;
    }
  }
}

// With many far outliers (Cauchy terms of 9 log(1e11) each) the cost is still the plain sum of
// Ceres' CauchyLoss over the samples.
TEST(MagSolver, CauchyCostOverManyFarOutliersIsTheSumOfCeresLosses) {
  std::mt19937_64 rng(43);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(3, 4, 5);
  auto points = EllipsoidPoints(v, w, 40, 301, 0.3, &rng);
  for (size_t i = 0; i < points.size(); i += 3) points[i] += Eigen::Vector3d(3e5, -2e5, 1e5);
  calib::MagParams at;
  at.offset = v;
  at.matrix = w;
  at.field = 40.0;
  const double sum = CeresCauchyCost(points, v, w);
  calib::MagNormalEquations ne;
  calib::AccumulateMagNormalEquations(points, at, 0.3, calib::RobustLoss::Cauchy(3.0), true,
                                      nullptr, &ne, nullptr);
  EXPECT_GT(sum, 100 * 9 * 20);  // the outliers dominate: ~100 of them at 9 log(1e11) each
  EXPECT_NEAR(ne.cost, sum, 1e-12 * sum);
  EXPECT_TRUE(ne.finite);
}

// The solver reaches the truth on noise-free points from a perturbed start, in few iterations
// (Gauss-Newton on a zero-residual problem converges quadratically), with det W = 1 kept.
TEST(MagSolver, NoiseFreeFitRecoversTruth) {
  std::mt19937_64 rng(23);
  const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.05, 1.25}, &rng);
  const Eigen::Vector3d v_true(-33, 12, 27);
  const double b_true = 41;
  const auto points = EllipsoidPoints(v_true, w_true, b_true, 200, 0.0, &rng);
  calib::MagParams p;
  p.offset = v_true + Eigen::Vector3d(2, -1, 1.5);
  p.field = 44;
  calib::MagSolverOptions o;
  o.decrement_stop = 1e-9;
  std::vector<double> distances;
  calib::MagSolverSummary summary;
  ASSERT_TRUE(calib::SolveMagModel(points, calib::MagModel::kEllipsoid, 0.3,
                                   calib::RobustLoss::Cauchy(3.0), o, &p, &distances, &summary)
                  .ok());
  EXPECT_TRUE(summary.converged) << summary.message;
  EXPECT_LE(summary.iterations, 15);
  EXPECT_LT((p.offset - v_true).norm(), 1e-8);
  EXPECT_LT((p.matrix - w_true).norm(), 1e-10);
  EXPECT_NEAR(p.field, b_true, 1e-8);
  EXPECT_NEAR(p.matrix.determinant(), 1.0, 1e-12);
  ASSERT_EQ(distances.size(), points.size());
  for (double d : distances) EXPECT_LT(std::fabs(d), 1e-8);
}

// The diagonal and hard-iron models stay in their families (W diagonal, W = I).
TEST(MagSolver, KeepsTheModelsFamily) {
  std::mt19937_64 rng(29);
  const Eigen::Matrix3d w_diag = Eigen::Vector3d(1.1, 0.95, 1.0 / (1.1 * 0.95)).asDiagonal();
  const auto points = EllipsoidPoints(Eigen::Vector3d(4, 5, 6), w_diag, 40, 300, 0.1, &rng);
  for (calib::MagModel m : {calib::MagModel::kDiagonal, calib::MagModel::kHardIron}) {
    calib::MagParams p;
    p.offset = Eigen::Vector3d(3, 6, 5);
    p.field = 38;
    std::vector<double> distances;
    calib::MagSolverSummary summary;
    ASSERT_TRUE(calib::SolveMagModel(points, m, 0.1, calib::RobustLoss::None(),
                                     calib::MagSolverOptions(), &p, &distances, &summary)
                    .ok());
    EXPECT_TRUE(summary.converged) << summary.message;
    const Eigen::Matrix3d off = p.matrix - Eigen::Matrix3d(p.matrix.diagonal().asDiagonal());
    EXPECT_LT(off.norm(), 1e-12);
    if (m == calib::MagModel::kHardIron) {
      EXPECT_LT((p.matrix - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    } else {  // the diagonal model describes these data: it finds them
      EXPECT_LT((p.matrix - w_diag).norm(), 0.01);
      EXPECT_LT((p.offset - Eigen::Vector3d(4, 5, 6)).norm(), 0.05);
    }
  }
}

TEST(MagAccelDipResidual, AutodiffMatchesNumericDifferentiation) {
  std::mt19937_64 rng(29);
  std::normal_distribution<double> n01(0.0, 1.0);
  ceres::QuaternionManifold quaternion;
  const std::vector<const ceres::Manifold*> manifolds = {&quaternion, nullptr};
  for (int k = 0; k < 10; ++k) {
    const Eigen::Vector3d g = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    const Eigen::Vector3d u = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    std::unique_ptr<ceres::CostFunction> cost(MagAccelDipResidual::Create(g, u, 0.01));
    Eigen::Vector4d q(n01(rng), n01(rng), n01(rng), n01(rng));
    q.normalize();
    double dip = 0.9;
    const double* params[2] = {q.data(), &dip};
    ceres::NumericDiffOptions nd;
    ceres::GradientChecker checker(cost.get(), &manifolds, nd);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(params, 1e-6, &results)) << results.error_log;
    ExpectJacobiansMatch(*cost, {{q(0), q(1), q(2), q(3)}, {dip}}, 1e-6);
  }
}

TEST(MagAccelDipResidual, ZeroForTheTrueRotationAndDip) {
  const double dip = 1.05;  // rad
  const Eigen::Vector3d field_earth(0, std::cos(dip), -std::sin(dip));
  const Eigen::Quaterniond q_accel_mag(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, -1).normalized()));
  std::mt19937_64 rng(31);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int k = 0; k < 10; ++k) {
    const Eigen::Quaterniond q_earth_accel =
        Eigen::Quaterniond(n01(rng), n01(rng), n01(rng), n01(rng)).normalized();
    const Eigen::Vector3d g_hat = q_earth_accel.conjugate() * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d u_hat = q_accel_mag.conjugate() * (q_earth_accel.conjugate() * field_earth);
    const MagAccelDipResidual r(g_hat, u_hat, 1.0);
    const double q[4] = {q_accel_mag.w(), q_accel_mag.x(), q_accel_mag.y(), q_accel_mag.z()};
    double e;
    ASSERT_TRUE(r(q, &dip, &e));
    EXPECT_NEAR(e, 0.0, 1e-12);
  }
}

}  // namespace
}  // namespace trimlab::problems
