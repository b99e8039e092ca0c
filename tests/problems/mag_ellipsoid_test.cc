// Magnetometer ellipsoid residuals and the symmetric unit-determinant manifold: Jacobians against
// numeric differentiation, manifold invariants, the batch cost against the per-sample reference.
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

// The analytic batch Jacobian against numeric differentiation of the same Evaluate, for every
// loss, at parameters off the optimum (so robust weights below 1 are exercised), plus one outlier.
TEST(MagEllipsoidBatchCost, AnalyticJacobianMatchesNumericDifferentiation) {
  std::mt19937_64 rng(17);
  for (RobustKind kind : {RobustKind::kNone, RobustKind::kHuber, RobustKind::kCauchy}) {
    const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
    const Eigen::Vector3d v_true(10, -25, 38);
    auto points = EllipsoidPoints(v_true, w_true, 45, 40, 0.3, &rng);
    points.push_back(v_true + Eigen::Vector3d(40, 20, 0));  // an outlier
    MagEllipsoidBatchCost cost(&points, 0.3, kind, 3.0);
    const Eigen::Vector3d v = v_true + Eigen::Vector3d(0.4, -0.2, 0.3);
    ExpectJacobiansMatch(cost, Blocks(v, SpdUnitDet({0.9, 1.0, 1.1}, &rng), 45.3), 1e-6);
    // Through the manifold, at a well-conditioned point.
    Eigen::Matrix<double, 6, 1> w6 = Upper(WellConditionedW());
    Eigen::Vector3d vv = v;
    double b = 45.3;
    const SymmetricUnitDetManifold manifold(false);
    const std::vector<const ceres::Manifold*> manifolds = {nullptr, &manifold, nullptr};
    ceres::NumericDiffOptions nd;
    // The checker differentiates with Ridders' method from a 1e-2 relative step by default, which
    // straddles the Huber corner (phi'' jumps there); start it from a small step.
    nd.ridders_relative_initial_step_size = 1e-5;
    ceres::GradientChecker checker(&cost, &manifolds, nd);
    ceres::GradientChecker::ProbeResults results;
    const double* params[3] = {vv.data(), w6.data(), &b};
    EXPECT_TRUE(checker.Probe(params, 1e-4, &results))
        << "loss " << static_cast<int>(kind) << "\n" << results.error_log;
  }
}

// Batch residuals equal the per-sample reference, and the robust transform's squares equal
// Ceres' HuberLoss / CauchyLoss of the squared whitened residual.
TEST(MagEllipsoidBatchCost, AgreesWithPerSampleResidualsAndCeresLosses) {
  std::mt19937_64 rng(19);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(5, 6, -7);
  const double sigma = 0.3, scale = 3.0;
  auto points = EllipsoidPoints(v, w, 30, 25, 1.5, &rng);
  Eigen::Matrix<double, 6, 1> w6 = Upper(w);
  double b = 30.2;
  const double* params[3] = {v.data(), w6.data(), &b};
  MagEllipsoidBatchCost plain(&points, sigma, RobustKind::kNone);
  std::vector<double> r_plain(points.size());
  ASSERT_TRUE(plain.Evaluate(params, r_plain.data(), nullptr));
  const ceres::HuberLoss huber(scale);
  const ceres::CauchyLoss cauchy(scale);
  MagEllipsoidBatchCost hub(&points, sigma, RobustKind::kHuber, scale);
  MagEllipsoidBatchCost cau(&points, sigma, RobustKind::kCauchy, scale);
  std::vector<double> r_hub(points.size()), r_cau(points.size());
  ASSERT_TRUE(hub.Evaluate(params, r_hub.data(), nullptr));
  ASSERT_TRUE(cau.Evaluate(params, r_cau.data(), nullptr));
  for (size_t i = 0; i < points.size(); ++i) {
    std::unique_ptr<ceres::CostFunction> one(MagEllipsoidResidual::Create(points[i], sigma));
    double r1;
    ASSERT_TRUE(one->Evaluate(params, &r1, nullptr));
    EXPECT_NEAR(r_plain[i], r1, 1e-12 * (1 + std::fabs(r1)));
    double rho[3];
    huber.Evaluate(r1 * r1, rho);
    EXPECT_NEAR(r_hub[i] * r_hub[i], rho[0], 1e-10 * (1 + rho[0]));
    EXPECT_EQ(std::signbit(r_hub[i]), std::signbit(r1));
    cauchy.Evaluate(r1 * r1, rho);
    EXPECT_NEAR(r_cau[i] * r_cau[i], rho[0], 1e-10 * (1 + rho[0]));
  }
}

// The compressed cost (11 residuals) has the batch cost's squared norm and gradient J'e, with and
// without a Jacobian, and the reweighted Gauss-Newton matrix, for every loss, and for sample
// counts that are not whole SIMD packets.
TEST(MagEllipsoidCompressedCost, MatchesTheBatchCostsNormalEquations) {
  std::mt19937_64 rng(37);
  for (RobustKind kind : {RobustKind::kNone, RobustKind::kHuber, RobustKind::kCauchy}) {
    for (int n : {1, 7, 40}) {
      const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.0, 1.25}, &rng);
      const Eigen::Vector3d v_true(10, -25, 38);
      auto points = EllipsoidPoints(v_true, w_true, 45, n, 0.3, &rng);
      points.back() += Eigen::Vector3d(30, -20, 10);  // one outlier
      MagEllipsoidBatchCost batch(&points, 0.3, kind, 3.0);
      MagEllipsoidCompressedCost compressed(&points, 0.3, kind, 3.0);
      const auto blocks = Blocks(v_true + Eigen::Vector3d(0.5, -0.3, 0.2),
                                 SpdUnitDet({0.9, 1.0, 1.1}, &rng), 45.4);
      const auto jb = UserJacobians(batch, blocks);
      const auto jc = UserJacobians(compressed, blocks);
      std::vector<const double*> ptr;
      for (auto& b : blocks) ptr.push_back(b.data());
      std::vector<double> eb(points.size()), ec(11), ec_plain(11);
      ASSERT_TRUE(batch.Evaluate(ptr.data(), eb.data(), nullptr));
      ASSERT_TRUE(compressed.Evaluate(ptr.data(), ec_plain.data(), nullptr));
      double* jac[3];
      std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> js;
      for (auto& b : blocks) js.emplace_back(11, b.size());
      for (int k = 0; k < 3; ++k) jac[k] = js[k].data();
      ASSERT_TRUE(compressed.Evaluate(ptr.data(), ec.data(), jac));
      const Eigen::Map<const Eigen::VectorXd> e_b(eb.data(), eb.size());
      const Eigen::Map<const Eigen::VectorXd> e_c(ec.data(), 11), e_cp(ec_plain.data(), 11);
      EXPECT_NEAR(e_c.squaredNorm(), e_b.squaredNorm(), 1e-10 * e_b.squaredNorm());
      EXPECT_NEAR(e_cp.squaredNorm(), e_b.squaredNorm(), 1e-10 * e_b.squaredNorm());
      Eigen::MatrixXd full_b(points.size(), 10), full_c(11, 10);
      full_b << jb[0], jb[1], jb[2];
      full_c << jc[0], jc[1], jc[2];
      // The Gauss-Newton matrix is the reweighted one, sum omega_i j_i j_i' with the plain
      // whitened residuals x_i, their Jacobian rows j_i and omega = rho' + 2 s rho'' (s = x^2)
      // where positive, else rho'; without a loss it is the batch cost's J'J.
      MagEllipsoidBatchCost plain(&points, 0.3, RobustKind::kNone, 3.0);
      const auto jp = UserJacobians(plain, blocks);
      std::vector<double> xp(points.size());
      ASSERT_TRUE(plain.Evaluate(ptr.data(), xp.data(), nullptr));
      Eigen::MatrixXd full_p(points.size(), 10);
      full_p << jp[0], jp[1], jp[2];
      Eigen::MatrixXd h_w = Eigen::MatrixXd::Zero(10, 10);
      for (size_t i = 0; i < points.size(); ++i) {
        const double ax = std::fabs(xp[i]);
        const double q = xp[i] * xp[i] / 9.0;
        const double omega = kind == RobustKind::kNone    ? 1.0
                             : kind == RobustKind::kHuber ? (ax <= 3.0 ? 1.0 : 3.0 / ax)
                             : q < 1                      ? (1 - q) / ((1 + q) * (1 + q))
                                                          : 1.0 / (1.0 + q);
        h_w += omega * full_p.row(static_cast<Eigen::Index>(i)).transpose() *
               full_p.row(static_cast<Eigen::Index>(i));
      }
      const Eigen::MatrixXd h_c = full_c.transpose() * full_c;
      EXPECT_LT((h_c - h_w).norm(), 1e-9 * h_w.norm()) << "loss " << static_cast<int>(kind) << " n " << n;
      if (kind == RobustKind::kNone) {
        EXPECT_LT((h_c - full_b.transpose() * full_b).norm(), 1e-9 * h_w.norm());
      }
      const Eigen::VectorXd g_b = full_b.transpose() * e_b, g_c = full_c.transpose() * e_c;
      EXPECT_LT((g_c - g_b).norm(), 1e-9 * (1 + g_b.norm()));
      // The snapshot keeps the plain distances of every sample.
      const auto& snap = compressed.last_jacobian_evaluation();
      ASSERT_TRUE(snap.valid);
      ASSERT_EQ(snap.distances.size(), points.size());
      for (size_t i = 0; i < points.size(); ++i) {
        EXPECT_NEAR(snap.distances[i],
                    MagEllipsoidDistance<double>(points[i], Eigen::Vector3d(blocks[0].data()),
                                                 SymmetricFromUpper(blocks[1].data()), blocks[2][0]),
                    1e-12 * 45);
      }
    }
  }
}

// The Cauchy cost is summed as the logarithm of a product of the factors 1 + x^2 / c^2; with
// many far outliers (factors ~1e11 each) over many packets it still equals the batch cost's sum.
TEST(MagEllipsoidCompressedCost, CauchyCostOverManyFarOutliersMatchesTheBatchCost) {
  std::mt19937_64 rng(43);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(3, 4, 5);
  auto points = EllipsoidPoints(v, w, 40, 301, 0.3, &rng);
  for (size_t i = 0; i < points.size(); i += 3) points[i] += Eigen::Vector3d(3e5, -2e5, 1e5);
  MagEllipsoidBatchCost batch(&points, 0.3, RobustKind::kCauchy, 3.0);
  MagEllipsoidCompressedCost compressed(&points, 0.3, RobustKind::kCauchy, 3.0);
  const auto blocks = Blocks(v, w, 40.0);
  std::vector<const double*> ptr;
  for (auto& b : blocks) ptr.push_back(b.data());
  std::vector<double> eb(points.size()), ec(11);
  ASSERT_TRUE(batch.Evaluate(ptr.data(), eb.data(), nullptr));
  ASSERT_TRUE(compressed.Evaluate(ptr.data(), ec.data(), nullptr));
  const double cost_b = Eigen::Map<const Eigen::VectorXd>(eb.data(), eb.size()).squaredNorm();
  const double cost_c = Eigen::Map<const Eigen::VectorXd>(ec.data(), 11).squaredNorm();
  EXPECT_GT(cost_b, 100 * 9 * 20);  // the outliers dominate: ~100 of them at 9 log(1e11) each
  EXPECT_NEAR(cost_c, cost_b, 1e-12 * cost_b);
}

// With Hessian reuse the gradient stays exact (up to its part along H's null direction, which
// the det W = 1 manifold removes) while J'J is the previous point's.
TEST(MagEllipsoidCompressedCost, HessianReuseKeepsTheGradientExact) {
  std::mt19937_64 rng(41);
  const Eigen::Matrix3d w = SpdUnitDet({0.85, 1.0, 1.2}, &rng);
  const Eigen::Vector3d v(3, 4, 5);
  const auto points = EllipsoidPoints(v, w, 40, 400, 0.3, &rng);  // |e|^2 ~ 400: reuse allowed
  MagEllipsoidBatchCost batch(&points, 0.3, RobustKind::kCauchy, 3.0);
  MagEllipsoidCompressedCost reuse(&points, 0.3, RobustKind::kCauchy, 3.0, 1e9);
  const auto at0 = Blocks(v, w, 40.0);
  const auto at1 = Blocks(v + Eigen::Vector3d(0.01, 0, 0), w, 40.0);
  UserJacobians(reuse, at0);
  EXPECT_FALSE(reuse.last_reused_hessian());
  const auto jb = UserJacobians(batch, at1);
  std::vector<const double*> ptr;
  for (auto& b : at1) ptr.push_back(b.data());
  std::vector<double> eb(points.size()), ec(11);
  ASSERT_TRUE(batch.Evaluate(ptr.data(), eb.data(), nullptr));
  double* jac[3];
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> js;
  for (auto& b : at1) js.emplace_back(11, b.size());
  for (int k = 0; k < 3; ++k) jac[k] = js[k].data();
  ASSERT_TRUE(reuse.Evaluate(ptr.data(), ec.data(), jac));
  EXPECT_TRUE(reuse.last_reused_hessian());
  Eigen::MatrixXd full_b(points.size(), 10), full_c(11, 10);
  full_b << jb[0], jb[1], jb[2];
  full_c << js[0], js[1], js[2];
  const Eigen::VectorXd g_b = full_b.transpose() * Eigen::Map<const Eigen::VectorXd>(eb.data(), eb.size());
  const Eigen::VectorXd g_c = full_c.transpose() * Eigen::Map<const Eigen::VectorXd>(ec.data(), 11);
  // In the tangent space of the manifold (what Ceres uses): P' g.
  const SymmetricUnitDetManifold manifold(false);
  Eigen::Matrix<double, 6, 5, Eigen::RowMajor> plus;
  ASSERT_TRUE(manifold.PlusJacobian(at1[1].data(), plus.data()));
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(10, 9);
  p.topLeftCorner(3, 3).setIdentity();
  p.block(3, 3, 6, 5) = plus;
  p(9, 8) = 1;
  const Eigen::VectorXd gt_b = p.transpose() * g_b, gt_c = p.transpose() * g_c;
  EXPECT_LT((gt_c - gt_b).norm(), 1e-4 * (1 + gt_b.norm()));
  // A fresh H follows a reused one.
  UserJacobians(reuse, at0);
  EXPECT_FALSE(reuse.last_reused_hessian());
}

TEST(RobustTransform, DerivativeMatchesFiniteDifferences) {
  for (RobustKind kind : {RobustKind::kHuber, RobustKind::kCauchy}) {
    for (double x : {-40.0, -3.5, -1e-5, 0.0, 2e-5, 0.7, 2.9, 3.1, 12.0}) {
      double phi, d;
      RobustTransform(kind, 3.0, x, &phi, &d);
      const double h = 1e-6;
      double p1, p0, tmp;
      RobustTransform(kind, 3.0, x + h, &p1, &tmp);
      RobustTransform(kind, 3.0, x - h, &p0, &tmp);
      EXPECT_NEAR(d, (p1 - p0) / (2 * h), 1e-6) << "x " << x;
    }
  }
}

// The batch cost solves to the truth on noise-free points from a perturbed start, in few
// iterations (Gauss-Newton on a zero-residual problem converges quadratically).
TEST(MagEllipsoidBatchCost, NoiseFreeFitRecoversTruth) {
  std::mt19937_64 rng(23);
  const Eigen::Matrix3d w_true = SpdUnitDet({0.8, 1.05, 1.25}, &rng);
  const Eigen::Vector3d v_true(-33, 12, 27);
  const double b_true = 41;
  const auto points = EllipsoidPoints(v_true, w_true, b_true, 200, 0.0, &rng);
  MagEllipsoidBatchCost cost(&points, 0.3, RobustKind::kCauchy, 3.0);
  Eigen::Vector3d v = v_true + Eigen::Vector3d(2, -1, 1.5);
  Eigen::Matrix<double, 6, 1> w6 = Upper(Eigen::Matrix3d::Identity());
  double b = 44;
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  SymmetricUnitDetManifold manifold(false);
  problem.AddResidualBlock(&cost, nullptr, v.data(), w6.data(), &b);
  problem.SetManifold(w6.data(), &manifold);
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  o.function_tolerance = 1e-16;
  o.parameter_tolerance = 1e-14;
  o.gradient_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);
  EXPECT_LT((v - v_true).norm(), 1e-8);
  EXPECT_LT((SymmetricFromUpper(w6.data()) - w_true).norm(), 1e-10);
  EXPECT_NEAR(b, b_true, 1e-8);
  EXPECT_NEAR(SymmetricFromUpper(w6.data()).determinant(), 1.0, 1e-12);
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
