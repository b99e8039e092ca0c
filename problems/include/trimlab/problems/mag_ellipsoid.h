// Magnetometer ellipsoid fit: residuals and the manifold of W (docs/mag-calibration.md).
//
// Model (trimlab/estimators/mag_model.h): raw = W^-1 h + V + noise, |h| = B, W symmetric
// positive definite with det W = 1, trim calibrated = W (raw - V).
//
// Parameter blocks, in this order everywhere:
//   offset  V  [3]  units of raw
//   matrix  W  [6]  upper triangle row by row [w00 w01 w02 w11 w12 w22], on
//                   SymmetricUnitDetManifold (tangent 5, or 2 for the diagonal model); held
//                   constant at the identity for the hard-iron model
//   field   B  [1]  units of raw
//
// Residual of one sample (MagEllipsoidDistance): the first-order orthogonal distance from the
// reading to the ellipsoid, r = (|y| - B) |y| / |W y| with y = W (raw - V), whitened by the noise
// standard deviation sigma: e = r / sigma. Under isotropic Gaussian noise of deviation sigma on
// raw this makes the fit maximum-likelihood to first order in sigma (the nuisance directions of
// the true field drop out: only the normal component of the noise changes the distance).
//
// Three cost functions with that residual:
//   MagEllipsoidResidual        one sample, templated, autodiff (the reference; tests, small
//                               problems)
//   MagEllipsoidBatchCost       all samples in one residual block (N residuals) with the analytic
//                               Jacobian and the robust loss applied per sample inside it
//   MagEllipsoidCompressedCost  the same problem compressed to 11 residuals whose squared norm
//                               and gradient equal the batch cost's, with the reweighted
//                               Gauss-Newton matrix (what calib/ solves with; see its comment)
// The batch forms exist for speed: one block instead of N removes Ceres' per-block overhead and
// autodiff's dual numbers, and the compressed form removes Ceres' O(N) work per evaluation
// (copies, validity checks, manifold products, J'J) so only the one fused pass over the samples
// remains. A ceres::LossFunction acts on a whole residual block, so with one block the per-sample
// loss has to live in the cost function: each whitened residual x is replaced by
//   phi(x) = sign(x) sqrt(rho(x^2)),
// whose sum of squares is exactly sum rho(x_i^2) (Ceres' HuberLoss / CauchyLoss conventions), and
// the Jacobian by phi'(x) dx/dparams. Gauss-Newton on phi has the same minimiser as Ceres'
// robustified problem.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <ceres/autodiff_cost_function.h>
#include <ceres/cost_function.h>
#include <ceres/manifold.h>

#include "trimlab/estimators/mag_model.h"

namespace trimlab::problems {

// ---- per-sample robust transform ----------------------------------------------------------------

enum class RobustKind { kNone, kHuber, kCauchy };

// phi(x) and phi'(x) for a whitened residual x and loss scale c (in units of sigma):
//   none:   phi = x
//   huber:  rho(s) = s (s <= c^2), 2 c sqrt(s) - c^2 (s > c^2)
//   cauchy: rho(s) = c^2 log(1 + s / c^2)
inline void RobustTransform(RobustKind kind, double c, double x, double* phi, double* dphi_dx) {
  *phi = x;
  *dphi_dx = 1.0;
  switch (kind) {
    case RobustKind::kNone:
      return;
    case RobustKind::kHuber: {
      const double ax = std::fabs(x);
      if (ax <= c) return;
      const double root = std::sqrt(2.0 * c * ax - c * c);
      *phi = x < 0 ? -root : root;
      *dphi_dx = c / root;
      return;
    }
    case RobustKind::kCauchy: {
      const double q = x * x / (c * c);
      if (q < 1e-8) {  // series: phi = x (1 - q/4 + ...), phi' = 1 - 3q/4 + ...
        *phi = x * (1.0 - 0.25 * q);
        *dphi_dx = 1.0 - 0.75 * q;
        return;
      }
      const double root = c * std::sqrt(std::log1p(q));
      *phi = x < 0 ? -root : root;
      *dphi_dx = x / ((1.0 + q) * *phi);
      return;
    }
  }
}

// ---- one sample, autodiff ----------------------------------------------------------------------

class MagEllipsoidResidual {
 public:
  MagEllipsoidResidual(const Eigen::Vector3d& raw, double sigma)
      : raw_(raw), inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* offset, const T* w_upper, const T* field, T* residual) const {
    const Eigen::Map<const MagVec3<T>> v(offset);
    const MagMat3<T> w = SymmetricFromUpper(w_upper);
    residual[0] = MagEllipsoidDistance<T>(raw_.cast<T>(), v, w, field[0]) * T(inv_sigma_);
    return true;
  }

  // Residual size 1; parameter blocks offset [3], matrix [6], field [1].
  static ceres::CostFunction* Create(const Eigen::Vector3d& raw, double sigma) {
    return new ceres::AutoDiffCostFunction<MagEllipsoidResidual, 1, 3, 6, 1>(
        new MagEllipsoidResidual(raw, sigma));
  }

 private:
  const Eigen::Vector3d raw_;
  const double inv_sigma_;
};

// ---- all samples, analytic Jacobian --------------------------------------------------------------
//
// Derivation (per sample; a = raw - V, y = W a, z = W y, w = W z, v = W w, rho = |y|,
// zeta = |z|, r = (rho - B) rho / zeta):
//   dr = (2 rho - B) / zeta * d rho  -  r / zeta * d zeta  -  rho / zeta * dB
//   d rho  = y . dy / rho,           d zeta = z . dz / zeta
//   offset:  dy = -W dV, dz = -W^2 dV  =>  d rho/dV = -z / rho,  d zeta/dV = -v / zeta
//   matrix:  dy = E a, dz = E y + W E a for the symmetric basis matrix E of entry (k, l), so
//            d rho/dw_kl  = sym(y, a)_kl / rho,  d zeta/dw_kl = (sym(z, y)_kl + sym(w, a)_kl) / zeta
//            with sym(p, q)_kl = p_k q_l + p_l q_k (k != l) and p_k q_k (k == l).
//
// The samples are kept as structure-of-arrays and processed one SIMD packet at a time (Eigen's
// packet primitives: SSE2/AVX/NEON as the build targets, plain doubles without vectorization), so
// every operation, including sqrt, division and the logarithm of the Cauchy loss, runs on whole
// packets with its temporaries in registers. The result equals MagEllipsoidDistance evaluated
// sample by sample (tests check both).
class MagEllipsoidSamples {
 public:
  using Packet = Eigen::internal::packet_traits<double>::type;
  static constexpr int kLanes = Eigen::internal::packet_traits<double>::size;

  // Copies the samples as structure of arrays, padded to whole packets with the last sample.
  explicit MagEllipsoidSamples(const std::vector<Eigen::Vector3d>& samples)
      : n_(static_cast<int>(samples.size())),
        padded_((n_ + kLanes - 1) / kLanes * kLanes),
        soa_(3 * static_cast<size_t>(padded_)) {
    for (int i = 0; i < padded_; ++i) {
      const Eigen::Vector3d& x = samples[static_cast<size_t>(std::min(i, n_ - 1))];
      for (int k = 0; k < 3; ++k) soa_[static_cast<size_t>(k * padded_ + i)] = x(k);
    }
  }

  int size() const { return n_; }
  int padded_size() const { return padded_; }

  // The parameters broadcast to packets once per evaluation.
  struct Params {
    Packet v[3], w[6], field, inv_sigma, c, inv_c2, two_c, c2;
    RobustKind kind;
    Params(const double* v_in, const double* w_in, double field_in, double inv_sigma_in,
           RobustKind kind_in, double c_in)
        : kind(kind_in) {
      using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
      for (int k = 0; k < 3; ++k) v[k] = pset1<Packet>(v_in[k]);
      for (int k = 0; k < 6; ++k) w[k] = pset1<Packet>(w_in[k]);
      field = pset1<Packet>(field_in);
      inv_sigma = pset1<Packet>(inv_sigma_in);
      c = pset1<Packet>(c_in);
      inv_c2 = pset1<Packet>(1.0 / (c_in * c_in));
      two_c = pset1<Packet>(2.0 * c_in);
      c2 = pset1<Packet>(c_in * c_in);
    }
  };

  // The geometry of one packet of samples starting at `base` (a multiple of kLanes): a = raw - V,
  // y = W a, z = W y, rho = |y|, zeta = |z|, the plain distance r (units of raw) and d = 1 / (rho
  // zeta). A reading exactly at the centre (zz = 0) has no direction: r = -B without a derivative
  // (MagEllipsoidDistance); `centre` marks those lanes.
  struct PacketGeometry {
    Packet a0, a1, a2, y0, y1, y2, z0, z1, z2, rho, zeta, d, inv_zeta, r, centre;
  };
  EIGEN_ALWAYS_INLINE void Geometry(int base, const Params& p, PacketGeometry* s) const {
    using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
    const Packet* w = p.w;
    s->a0 = psub(ploadu<Packet>(soa_.data() + base), p.v[0]);
    s->a1 = psub(ploadu<Packet>(soa_.data() + padded_ + base), p.v[1]);
    s->a2 = psub(ploadu<Packet>(soa_.data() + 2 * padded_ + base), p.v[2]);
    s->y0 = padd(padd(pmul(w[0], s->a0), pmul(w[1], s->a1)), pmul(w[2], s->a2));
    s->y1 = padd(padd(pmul(w[1], s->a0), pmul(w[3], s->a1)), pmul(w[4], s->a2));
    s->y2 = padd(padd(pmul(w[2], s->a0), pmul(w[4], s->a1)), pmul(w[5], s->a2));
    s->z0 = padd(padd(pmul(w[0], s->y0), pmul(w[1], s->y1)), pmul(w[2], s->y2));
    s->z1 = padd(padd(pmul(w[1], s->y0), pmul(w[3], s->y1)), pmul(w[4], s->y2));
    s->z2 = padd(padd(pmul(w[2], s->y0), pmul(w[4], s->y1)), pmul(w[5], s->y2));
    const Packet zz = padd(padd(pmul(s->z0, s->z0), pmul(s->z1, s->z1)), pmul(s->z2, s->z2));
    s->rho = psqrt(padd(padd(pmul(s->y0, s->y0), pmul(s->y1, s->y1)), pmul(s->y2, s->y2)));
    const Packet zero = pzero(zz), one = pset1<Packet>(1.0), tiny = pset1<Packet>(1e-300);
    s->centre = pcmp_le(zz, zero);
    // One division serves both 1/zeta and 1/rho: d = 1 / (rho zeta).
    s->zeta = psqrt(zz);
    s->d = pdiv(one, pmax(pmul(s->rho, s->zeta), tiny));
    s->inv_zeta = pmul(s->rho, s->d);
    s->r = pselect(s->centre, pnegate(p.field),
                   pmul(pmul(psub(s->rho, p.field), s->rho), s->inv_zeta));
  }

  // jac = g dr/dparams in the 10 ambient parameters [V0 V1 V2 w00 w01 w02 w11 w12 w22 B] (zero
  // at the centre but for B).
  EIGEN_ALWAYS_INLINE void Derivatives(const PacketGeometry& s, const Params& p, const Packet& g,
                                       Packet* jac) const {
    using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
    const Packet* w = p.w;
    const Packet zero = pzero(g), one = pset1<Packet>(1.0);
    const Packet valid = pselect(s.centre, zero, one);
    const Packet inv_rho = pmul(s.zeta, s.d);
    // c_rho multiplies y.dy and c_zeta multiplies z.dz (see the derivation above).
    const Packet c_rho =
        pmul(valid, pmul(pmul(g, psub(padd(s.rho, s.rho), p.field)), pmul(s.inv_zeta, inv_rho)));
    const Packet c_zeta = pmul(valid, pnegate(pmul(pmul(g, s.r), pmul(s.inv_zeta, s.inv_zeta))));
    jac[9] = pselect(s.centre, pnegate(g), pnegate(pmul(pmul(g, s.rho), s.inv_zeta)));
    const Packet wz0 = padd(padd(pmul(w[0], s.z0), pmul(w[1], s.z1)), pmul(w[2], s.z2));
    const Packet wz1 = padd(padd(pmul(w[1], s.z0), pmul(w[3], s.z1)), pmul(w[4], s.z2));
    const Packet wz2 = padd(padd(pmul(w[2], s.z0), pmul(w[4], s.z1)), pmul(w[5], s.z2));
    const Packet v0 = padd(padd(pmul(w[0], wz0), pmul(w[1], wz1)), pmul(w[2], wz2));
    const Packet v1 = padd(padd(pmul(w[1], wz0), pmul(w[3], wz1)), pmul(w[4], wz2));
    const Packet v2 = padd(padd(pmul(w[2], wz0), pmul(w[4], wz1)), pmul(w[5], wz2));
    jac[0] = pnegate(padd(pmul(c_rho, s.z0), pmul(c_zeta, v0)));
    jac[1] = pnegate(padd(pmul(c_rho, s.z1), pmul(c_zeta, v1)));
    jac[2] = pnegate(padd(pmul(c_rho, s.z2), pmul(c_zeta, v2)));
    // c_rho * y and c_zeta * W z pair with a; c_zeta * z pairs with y.
    const Packet p0 = padd(pmul(c_rho, s.y0), pmul(c_zeta, wz0));
    const Packet p1 = padd(pmul(c_rho, s.y1), pmul(c_zeta, wz1));
    const Packet p2 = padd(pmul(c_rho, s.y2), pmul(c_zeta, wz2));
    const Packet q0 = pmul(c_zeta, s.z0), q1 = pmul(c_zeta, s.z1), q2 = pmul(c_zeta, s.z2);
    jac[3] = padd(pmul(p0, s.a0), pmul(q0, s.y0));
    jac[4] = padd(padd(pmul(p0, s.a1), pmul(p1, s.a0)), padd(pmul(q0, s.y1), pmul(q1, s.y0)));
    jac[5] = padd(padd(pmul(p0, s.a2), pmul(p2, s.a0)), padd(pmul(q0, s.y2), pmul(q2, s.y0)));
    jac[6] = padd(pmul(p1, s.a1), pmul(q1, s.y1));
    jac[7] = padd(padd(pmul(p1, s.a2), pmul(p2, s.a1)), padd(pmul(q1, s.y2), pmul(q2, s.y1)));
    jac[8] = padd(pmul(p2, s.a2), pmul(q2, s.y2));
  }

  // One packet: whitened, robustified residuals phi, plain distances r (units of raw) and with
  // kJacobian the derivatives of phi in the 10 ambient parameters.
  template <bool kJacobian>
  EIGEN_ALWAYS_INLINE void EvaluatePacket(int base, const Params& p, Packet* phi, Packet* distance,
                                          Packet* jac) const {
    using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
    PacketGeometry s;
    Geometry(base, p, &s);
    *distance = s.r;
    const Packet x = pmul(s.r, p.inv_sigma);
    const Packet zero = pzero(x), one = pset1<Packet>(1.0), tiny = pset1<Packet>(1e-300);
    Packet dphi = one;
    *phi = x;
    switch (p.kind) {
      case RobustKind::kNone:
        break;
      case RobustKind::kHuber: {
        const Packet ax = pabs(x);
        const Packet inside = pcmp_le(ax, p.c);
        const Packet root = psqrt(pmax(psub(pmul(p.two_c, ax), p.c2), p.c2));
        *phi = pselect(inside, x, pselect(pcmp_lt(x, zero), pnegate(root), root));
        if (kJacobian) dphi = pselect(inside, one, pdiv(p.c, root));
        break;
      }
      case RobustKind::kCauchy: {
        // log1p(q): its series below q = 1e-3 (truncation q^5 / 5 < 2e-16 relative), log(1 + q)
        // above (the rounding of 1 + q costs at most 1.1e-13 relative there).
        // phi' = x / ((1 + q) phi) = |x| / ((1 + q) root) -> 1 as x -> 0.
        const Packet q = pmul(pmul(x, x), p.inv_c2);
        const Packet u = padd(one, q);
        const Packet series = pmul(q, psub(one, pmul(q, psub(pset1<Packet>(0.5),
                                                            pmul(q, psub(pset1<Packet>(1.0 / 3.0),
                                                                         pmul(q, pset1<Packet>(0.25))))))));
        const Packet log1p_q = pselect(pcmp_lt(q, pset1<Packet>(1e-3)), series, plog(u));
        const Packet root = pmul(p.c, psqrt(log1p_q));
        *phi = pselect(pcmp_lt(x, zero), pnegate(root), root);
        if (kJacobian) {
          dphi = pselect(pcmp_eq(root, zero), one, pdiv(pabs(x), pmul(u, pmax(root, tiny))));
        }
        break;
      }
    }
    if (!kJacobian) return;
    Derivatives(s, p, pmul(dphi, p.inv_sigma), jac);  // d phi / d r times dr / dparams
  }

  // One packet in the weighted form the compressed cost accumulates (no square root of the loss,
  // no logarithm): the whitened residual x = r / sigma, the plain distance r, the loss term rho(x^2)
  // as an additive part `add` (none, Huber) or a factor `factor` whose logarithm times c^2 is the
  // term (Cauchy: 1 + x^2 / c^2; 1 for the others), and with kJacobian dx/dparams, the gradient
  // weight omega = rho'(s) (s = x^2: d rho / dparams = 2 omega x dx/dparams) and the curvature
  // weight omega_h = rho'(s) + 2 s rho''(s) where that is positive, else rho'(s) (Ceres' own
  // robust correction for a scalar residual: the Gauss-Newton matrix is exact in the loss).
  template <bool kJacobian>
  EIGEN_ALWAYS_INLINE void EvaluateWeighted(int base, const Params& p, Packet* x, Packet* distance,
                                            Packet* add, Packet* factor, Packet* omega,
                                            Packet* omega_h, Packet* jac) const {
    using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
    PacketGeometry s;
    Geometry(base, p, &s);
    *distance = s.r;
    *x = pmul(s.r, p.inv_sigma);
    const Packet one = pset1<Packet>(1.0);
    const Packet x2 = pmul(*x, *x);
    *factor = one;
    *add = x2;
    *omega = one;
    *omega_h = one;
    switch (p.kind) {
      case RobustKind::kNone:
        break;
      case RobustKind::kHuber: {
        // Outside, rho' + 2 s rho'' = 0: the curvature weight is rho'.
        const Packet ax = pabs(*x);
        const Packet inside = pcmp_le(ax, p.c);
        *add = pselect(inside, x2, psub(pmul(p.two_c, ax), p.c2));
        if (kJacobian) *omega = *omega_h = pselect(inside, one, pdiv(p.c, pmax(ax, p.c)));
        break;
      }
      case RobustKind::kCauchy: {
        // rho' = 1 / (1 + q), rho' + 2 s rho'' = (1 - q) / (1 + q)^2 with q = s / c^2.
        const Packet q = pmul(x2, p.inv_c2);
        *add = pzero(x2);
        *factor = padd(one, q);
        if (kJacobian) {
          *omega = pdiv(one, *factor);
          *omega_h = pselect(pcmp_lt(q, one), pmul(psub(one, q), pmul(*omega, *omega)), *omega);
        }
        break;
      }
    }
    if (kJacobian) Derivatives(s, p, p.inv_sigma, jac);
  }

  // Unwhitened, plain residuals r (the orthogonal distances, units of raw) of every sample.
  void Distances(const double* v, const double* wu, double field, double* out) const {
    const Params p(v, wu, field, 1.0, RobustKind::kNone, 1.0);
    PacketGeometry s;
    alignas(64) double lanes[kLanes];
    for (int base = 0; base < n_; base += kLanes) {
      Geometry(base, p, &s);
      Eigen::internal::pstoreu(lanes, s.r);
      const int m = std::min(kLanes, n_ - base);
      for (int i = 0; i < m; ++i) out[base + i] = lanes[i];
    }
  }

 private:
  const int n_;
  const int padded_;
  std::vector<double> soa_;  // x (padded), then y, then z
};

// N residuals (one per sample), analytic Jacobian.
class MagEllipsoidBatchCost : public ceres::CostFunction {
 public:
  using Packet = MagEllipsoidSamples::Packet;
  static constexpr int kLanes = MagEllipsoidSamples::kLanes;

  // The samples are copied. sigma: noise standard deviation (units of raw) that whitens the
  // residuals; scale: the robust loss scale in units of sigma.
  MagEllipsoidBatchCost(const std::vector<Eigen::Vector3d>* samples, double sigma,
                        RobustKind kind = RobustKind::kNone, double scale = 3.0)
      : MagEllipsoidBatchCost(std::make_unique<MagEllipsoidSamples>(*samples), nullptr, sigma, kind,
                              scale) {}
  // Shares `samples`, which must outlive the cost function.
  MagEllipsoidBatchCost(const MagEllipsoidSamples* samples, double sigma,
                        RobustKind kind = RobustKind::kNone, double scale = 3.0)
      : MagEllipsoidBatchCost(nullptr, samples, sigma, kind, scale) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int n = samples_.size();
    const bool want_v = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want_w = jacobians != nullptr && jacobians[1] != nullptr;
    const bool want_b = jacobians != nullptr && jacobians[2] != nullptr;
    const MagEllipsoidSamples::Params p(parameters[0], parameters[1], parameters[2][0],
                                        inv_sigma_, kind_, scale_);
    Packet phi, dist, jac[10];
    alignas(64) double lanes[11][kLanes];
    for (int base = 0; base < n; base += kLanes) {
      const int m = std::min(kLanes, n - base);
      if (want_v || want_w || want_b) {
        samples_.EvaluatePacket<true>(base, p, &phi, &dist, jac);
        for (int k = 0; k < 10; ++k) Eigen::internal::pstoreu(lanes[k + 1], jac[k]);
      } else {
        samples_.EvaluatePacket<false>(base, p, &phi, &dist, nullptr);
      }
      Eigen::internal::pstoreu(lanes[0], phi);
      for (int i = 0; i < m; ++i) {
        const int row = base + i;
        residuals[row] = lanes[0][i];
        if (want_v) {
          for (int k = 0; k < 3; ++k) jacobians[0][3 * row + k] = lanes[1 + k][i];
        }
        if (want_w) {
          for (int k = 0; k < 6; ++k) jacobians[1][6 * row + k] = lanes[4 + k][i];
        }
        if (want_b) jacobians[2][row] = lanes[10][i];
      }
    }
    return true;
  }

  static ceres::CostFunction* Create(const std::vector<Eigen::Vector3d>* samples, double sigma,
                                     RobustKind kind = RobustKind::kNone, double scale = 3.0) {
    return new MagEllipsoidBatchCost(samples, sigma, kind, scale);
  }

 private:
  // Owned samples, or `shared` when given.
  MagEllipsoidBatchCost(std::unique_ptr<const MagEllipsoidSamples> owned,
                        const MagEllipsoidSamples* shared, double sigma, RobustKind kind,
                        double scale)
      : owned_(std::move(owned)),
        samples_(shared != nullptr ? *shared : *owned_),
        inv_sigma_(1.0 / sigma),
        kind_(kind),
        scale_(scale) {
    set_num_residuals(samples_.size());
    mutable_parameter_block_sizes()->assign({3, 6, 1});
  }

  const std::unique_ptr<const MagEllipsoidSamples> owned_;
  const MagEllipsoidSamples& samples_;
  const double inv_sigma_;
  const RobustKind kind_;
  const double scale_;
};

// The batch problem compressed to 11 residuals. With the N whitened residuals x_i, their
// ambient Jacobian rows j_i = dx_i/dparams (N x 10) and the loss rho, one pass accumulates
//
//   |e|^2 = sum rho(x_i^2),   g = sum omega_i x_i j_i,   H = sum omega_h,i j_i j_i',
//
// with the loss weight omega = rho'(s) and the curvature weight omega_h = rho'(s) + 2 s rho''(s)
// where positive, else rho'(s) (s = x^2; both 1 without a loss). g is exactly the batch cost's
// J'e (the robustified residual phi_i = sign(x_i) sqrt(rho(x_i^2)) has phi_i phi_i' = omega_i x_i),
// and H is the Gauss-Newton matrix with Ceres' robust correction (without a loss: J'J). With
// H = R'R (the symmetric square root on the range of H) it returns
//
//   e' = [R^-T g ; sqrt(|e|^2 - |R^-T g|^2)],   J' = [R ; 0].
//
// Then |e'|^2 = |e|^2, J''J' = H and J''e' = g: Ceres sees the batch cost's value and gradient,
// so the minimiser is the same, and the Gauss-Newton matrix H; without a loss the
// Levenberg-Marquardt steps and ceres::Covariance are exactly the batch problem's. (For a robust
// loss the weighted H needs neither the square root nor the logarithm per sample that phi's own
// J'J = sum phi_i'^2 j_i j_i' takes; the Cauchy cost sums c^2 log(1 + x^2 / c^2) as c^2 times the
// logarithm of the product of the factors.) J' is the Gauss-Newton factor, not the derivative of
// e' (R and g move with the parameters), so a numeric Jacobian check does not apply to it; the
// tests compare cost, gradient and H with their definitions instead. Evaluations without a
// Jacobian (Ceres' trust-region candidates, where only the cost is used) skip the Jacobian pass
// and return e' = [|e|, 0, ..., 0], the same norm.
//
// Each evaluation with a Jacobian also keeps a snapshot (parameters, H, g, |e|^2 and every
// sample's plain distance), which Ceres only requests at the points it accepts: calib/ reads it to
// stop on the Newton decrement and to reuse the final distances.
//
// Hessian reuse (reuse_hessian_decrement > 0): when the previous Jacobian evaluation found the
// point within sqrt(reuse_hessian_decrement) standard deviations of the optimum (Newton decrement
// g' H^-1 g, which is |R^-T g|^2), the next one keeps that H and its factor and accumulates only
// g and |e|^2. The gradient stays exact, so the optimum is the same; only the Gauss-Newton matrix
// is the one from a point a fraction of a standard deviation away (a chord step). A fresh H is
// computed at least every other evaluation.
class MagEllipsoidCompressedCost : public ceres::CostFunction {
 public:
  struct Snapshot {
    bool valid = false;
    double v[3] = {0, 0, 0};
    double w[6] = {1, 0, 0, 1, 0, 1};
    double b = 0;
    Eigen::Matrix<double, 10, 10> h = Eigen::Matrix<double, 10, 10>::Zero();  // J'J (ambient)
    Eigen::Matrix<double, 10, 1> g = Eigen::Matrix<double, 10, 1>::Zero();    // J'e
    double ee = 0;                                                            // |e|^2
    std::vector<double> distances;                                            // units of raw
  };
  const Snapshot& last_jacobian_evaluation() const { return snapshot_; }

  using Packet = MagEllipsoidSamples::Packet;
  static constexpr int kLanes = MagEllipsoidSamples::kLanes;
  static constexpr int kResiduals = 11;

  MagEllipsoidCompressedCost(const std::vector<Eigen::Vector3d>* samples, double sigma,
                             RobustKind kind = RobustKind::kNone, double scale = 3.0,
                             double reuse_hessian_decrement = 0.0)
      : MagEllipsoidCompressedCost(std::make_unique<MagEllipsoidSamples>(*samples), nullptr, sigma,
                                   kind, scale, reuse_hessian_decrement) {}
  // Shares `samples`, which must outlive the cost function.
  MagEllipsoidCompressedCost(const MagEllipsoidSamples* samples, double sigma,
                             RobustKind kind = RobustKind::kNone, double scale = 3.0,
                             double reuse_hessian_decrement = 0.0)
      : MagEllipsoidCompressedCost(nullptr, samples, sigma, kind, scale, reuse_hessian_decrement) {}
  // Whether the last Jacobian evaluation reused the previous H.
  bool last_reused_hessian() const { return reused_; }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    using namespace Eigen::internal;  // NOLINT: Eigen's packet primitives
    const int n = samples_.size();
    const bool want = jacobians != nullptr &&
                      (jacobians[0] != nullptr || jacobians[1] != nullptr || jacobians[2] != nullptr);
    const MagEllipsoidSamples::Params p(parameters[0], parameters[1], parameters[2][0],
                                        inv_sigma_, kind_, scale_);
    Packet x, dist, add, factor, omega, omega_h, jac[10];
    // Packet accumulators: the additive loss terms, the product of the Cauchy factors (kept as
    // mantissa and exponent so it cannot overflow), g = J'e (10) and the lower triangle of
    // H = J'J (55).
    const Packet zero = pset1<Packet>(0.0), one = pset1<Packet>(1.0);
    // A factor above 2^120 (a sample beyond 1e18 loss scales) counts as 2^120: eight factors
    // multiply into the mantissa between renormalisations, and the cost of such a sample is
    // constant anyway.
    const Packet factor_cap = pset1<Packet>(std::ldexp(1.0, 120));
    Packet acc_add = zero, acc_prod = one, acc_exp = zero, acc_g[10], acc_h[55];
    for (auto& a : acc_g) a = zero;
    for (auto& a : acc_h) a = zero;
    alignas(64) double lanes[kLanes];
    if (want) snapshot_.distances.resize(static_cast<size_t>(n));
    // The last packet may hold padding (copies of the last sample): its lanes are masked out.
    alignas(64) double mask_lanes[kLanes];
    for (int i = 0; i < kLanes; ++i) mask_lanes[i] = i < n - (samples_.padded_size() - kLanes) ? 1.0 : 0.0;
    const Packet last_mask = ploadu<Packet>(mask_lanes);
    // Reuse needs |e|^2 well above the ~10 the model can explain (true for noisy data), so that
    // |R^-T g|^2 <= |e|^2 holds with the previous factor too.
    const bool reuse = want && reuse_decrement_ > 0 && have_factor_ && !reused_ &&
                       last_decrement_ <= reuse_decrement_ && last_ee_ >= 100.0;
    int packets = 0;
    for (int base = 0; base < n; base += kLanes, ++packets) {
      const bool last = base + kLanes >= samples_.padded_size();
      if ((packets & 7) == 7) {
        Packet e;
        acc_prod = pfrexp(acc_prod, e);
        acc_exp = padd(acc_exp, e);
      }
      if (!want) {
        samples_.EvaluateWeighted<false>(base, p, &x, &dist, &add, &factor, &omega, &omega_h,
                                         nullptr);
        if (last) {
          add = pmul(add, last_mask);
          factor = pselect(pcmp_eq(last_mask, zero), one, factor);
        }
        acc_add = padd(acc_add, add);
        acc_prod = pmul(acc_prod, pmin(factor, factor_cap));
        continue;
      }
      samples_.EvaluateWeighted<true>(base, p, &x, &dist, &add, &factor, &omega, &omega_h, jac);
      pstoreu(lanes, dist);
      const int m = std::min(kLanes, n - base);
      for (int i = 0; i < m; ++i) snapshot_.distances[static_cast<size_t>(base + i)] = lanes[i];
      if (last) {
        add = pmul(add, last_mask);
        factor = pselect(pcmp_eq(last_mask, zero), one, factor);
        omega = pmul(omega, last_mask);
        omega_h = pmul(omega_h, last_mask);
      }
      acc_add = padd(acc_add, add);
      acc_prod = pmul(acc_prod, pmin(factor, factor_cap));
      // g += omega x dx, H += omega_h dx dx'.
      const Packet gx = pmul(omega, x);
      if (reuse) {
#pragma GCC unroll 10
        for (int k = 0; k < 10; ++k) acc_g[k] = padd(acc_g[k], pmul(jac[k], gx));
        continue;
      }
      Packet wj[10];
#pragma GCC unroll 10
      for (int k = 0; k < 10; ++k) wj[k] = pmul(omega_h, jac[k]);
      // Fully unrolled so the accumulators' indices are constants (about 3x fewer instructions).
#pragma GCC unroll 10
      for (int k = 0; k < 10; ++k) {
        acc_g[k] = padd(acc_g[k], pmul(jac[k], gx));
#pragma GCC unroll 10
        for (int l = 0; l <= k; ++l) {
          acc_h[k * (k + 1) / 2 + l] = padd(acc_h[k * (k + 1) / 2 + l], pmul(wj[k], jac[l]));
        }
      }
    }
    double ee = predux(acc_add);
    if (kind_ == RobustKind::kCauchy) {
      // rho = c^2 log(1 + x^2 / c^2), summed as c^2 log of the product.
      alignas(64) double mant[kLanes], expo[kLanes];
      pstoreu(mant, acc_prod);
      pstoreu(expo, acc_exp);
      double log_sum = 0;
      for (int i = 0; i < kLanes; ++i) log_sum += std::log(mant[i]) + expo[i] * 0.6931471805599453;
      ee += scale_ * scale_ * log_sum;
    }
    Eigen::Matrix<double, 10, 10> h;
    Eigen::Matrix<double, 10, 1> g;
    if (want) {
      int e = 0;
      for (int k = 0; k < 10; ++k) {
        g(k) = predux(acc_g[k]);
        if (reuse) continue;
        for (int l = 0; l <= k; ++l, ++e) h(k, l) = h(l, k) = predux(acc_h[e]);
      }
      if (reuse) h = snapshot_.h;
    }
    for (int k = 0; k < kResiduals; ++k) residuals[k] = 0;
    if (!want) {
      residuals[0] = std::sqrt(ee);
      return std::isfinite(ee);
    }
    snapshot_.valid = true;
    std::copy(parameters[0], parameters[0] + 3, snapshot_.v);
    std::copy(parameters[1], parameters[1] + 6, snapshot_.w);
    snapshot_.b = parameters[2][0];
    snapshot_.h = h;
    snapshot_.g = g;
    snapshot_.ee = ee;
    if (!reuse) {
      // h = r' r and top = factor_ g, with factor_ = r^-T on the range of h. h is singular: the
      // residual does not change under W -> s W, B -> s B (a direction the det W = 1 manifold
      // removes), the null vector n = [0 0 0 w B]. The Cholesky factor of h + alpha n n', alpha
      // 1e-10 of h's scale, serves as r (it changes the tangent-space matrix by 1e-10 relative;
      // g is orthogonal to n, so top is unaffected). Data that leave another direction
      // undetermined make that not positive definite: then r is the symmetric square root of h
      // with its null space dropped.
      Eigen::Matrix<double, 10, 1> n_scale;
      n_scale << 0, 0, 0, parameters[1][0], parameters[1][1], parameters[1][2], parameters[1][3],
          parameters[1][4], parameters[1][5], parameters[2][0];
      const double alpha = 1e-10 * h.trace() / std::max(n_scale.squaredNorm(), 1e-300);
      const Eigen::LLT<Eigen::Matrix<double, 10, 10>> llt(h + alpha * n_scale * n_scale.transpose());
      bool chol = llt.info() == Eigen::Success;
      if (chol) {
        const auto& l = llt.matrixLLT();
        const double min_pivot = l.diagonal().minCoeff(), max_pivot = l.diagonal().maxCoeff();
        chol = min_pivot > 1e-7 * max_pivot;  // pivot ratio squared: condition below ~1e14
      }
      if (chol) {
        r_ = llt.matrixU();
        factor_.setIdentity();
        llt.matrixL().solveInPlace(factor_);
      } else {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 10, 10>> eig(h);
        const Eigen::Matrix<double, 10, 1> lambda = eig.eigenvalues().cwiseMax(0.0);
        const double floor = 1e-10 * lambda.maxCoeff();
        Eigen::Matrix<double, 10, 1> sqrt_l, inv_sqrt;
        for (int k = 0; k < 10; ++k) {
          const bool kept = lambda(k) > floor;
          sqrt_l(k) = kept ? std::sqrt(lambda(k)) : 0.0;
          inv_sqrt(k) = kept ? 1.0 / sqrt_l(k) : 0.0;
        }
        r_ = sqrt_l.asDiagonal() * eig.eigenvectors().transpose();
        factor_ = inv_sqrt.asDiagonal() * eig.eigenvectors().transpose();
      }
      have_factor_ = r_.allFinite() && factor_.allFinite();
      last_ee_ = ee;
    }
    reused_ = reuse;
    const Eigen::Matrix<double, 10, 10>& r = r_;
    Eigen::Matrix<double, 10, 1> top = factor_ * g;
    last_decrement_ = top.squaredNorm();
    if (top.squaredNorm() > ee) top *= std::sqrt(ee / top.squaredNorm());  // keeps |e'| = |e|
    for (int k = 0; k < 10; ++k) residuals[k] = top(k);
    residuals[10] = std::sqrt(std::max(0.0, ee - top.squaredNorm()));
    const int offsets[3] = {0, 3, 9};
    const int sizes[3] = {3, 6, 1};
    for (int b = 0; b < 3; ++b) {
      if (jacobians[b] == nullptr) continue;
      for (int row = 0; row < kResiduals; ++row) {
        for (int col = 0; col < sizes[b]; ++col) {
          jacobians[b][row * sizes[b] + col] = row < 10 ? r(row, offsets[b] + col) : 0.0;
        }
      }
    }
    return top.allFinite() && r.allFinite() && std::isfinite(ee);
  }

 private:
  // Owned samples, or `shared` when given.
  MagEllipsoidCompressedCost(std::unique_ptr<const MagEllipsoidSamples> owned,
                             const MagEllipsoidSamples* shared, double sigma, RobustKind kind,
                             double scale, double reuse_hessian_decrement)
      : owned_(std::move(owned)),
        samples_(shared != nullptr ? *shared : *owned_),
        inv_sigma_(1.0 / sigma),
        kind_(kind),
        scale_(scale),
        reuse_decrement_(reuse_hessian_decrement) {
    set_num_residuals(kResiduals);
    mutable_parameter_block_sizes()->assign({3, 6, 1});
  }

  const std::unique_ptr<const MagEllipsoidSamples> owned_;
  const MagEllipsoidSamples& samples_;
  const double inv_sigma_;
  const RobustKind kind_;
  const double scale_;
  const double reuse_decrement_;
  // Single-threaded use (one residual block, one evaluator): the snapshot and the factor of the
  // last Jacobian evaluation.
  mutable Snapshot snapshot_;
  mutable Eigen::Matrix<double, 10, 10> r_ = Eigen::Matrix<double, 10, 10>::Zero();
  mutable Eigen::Matrix<double, 10, 10> factor_ = Eigen::Matrix<double, 10, 10>::Zero();
  mutable bool have_factor_ = false;
  mutable bool reused_ = false;
  mutable double last_decrement_ = 0;
  mutable double last_ee_ = 0;
};

// ---- the manifold of W -------------------------------------------------------------------------
//
// Symmetric positive-definite 3x3 matrices with unit determinant, stored as the upper triangle
// (ambient size 6). The chart is the one in trimlab/estimators/mag_model.h:
// Plus(X, delta) = L exp(S(delta)) L^T, X = L L^T. Tangent size 5 (full) or 2 (diagonal
// matrices only: the "diagonal" model). At delta = 0 the derivative of Plus is
// d/d delta_k = L E_k L^T, and Minus' derivative in y at y = x maps an ambient change dY to
// <L^-1 dY L^-T, E_k>; the two are inverse on the tangent space.
class SymmetricUnitDetManifold : public ceres::Manifold {
 public:
  explicit SymmetricUnitDetManifold(bool diagonal_only = false)
      : tangent_size_(diagonal_only ? 2 : 5) {}

  int AmbientSize() const override { return 6; }
  int TangentSize() const override { return tangent_size_; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    return UnitDetSpdPlus(x, delta, tangent_size_, x_plus_delta);
  }

  // Row-major 6 x TangentSize().
  bool PlusJacobian(const double* x, double* jacobian) const override {
    Eigen::Matrix3d l;
    if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
    for (int k = 0; k < tangent_size_; ++k) {
      double unit[5] = {0, 0, 0, 0, 0};
      unit[k] = 1.0;
      const Eigen::Matrix3d d = l * SymmetricTracelessFromTangent(unit, tangent_size_) *
                                l.transpose();
      double upper[6];
      UpperFromSymmetric<double>(d, upper);
      for (int a = 0; a < 6; ++a) jacobian[a * tangent_size_ + k] = upper[a];
    }
    return true;
  }

  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    return UnitDetSpdMinus(y, x, tangent_size_, y_minus_x);
  }

  // Row-major TangentSize() x 6.
  bool MinusJacobian(const double* x, double* jacobian) const override {
    Eigen::Matrix3d l;
    if (!Cholesky3(SymmetricFromUpper(x), &l)) return false;
    const Eigen::Matrix3d l_inv = l.inverse();
    for (int a = 0; a < 6; ++a) {
      double unit[6] = {0, 0, 0, 0, 0, 0};
      unit[a] = 1.0;
      const Eigen::Matrix3d m = l_inv * SymmetricFromUpper(unit) * l_inv.transpose();
      double delta[5];
      TangentFromSymmetric<double>(m, tangent_size_, delta);
      for (int k = 0; k < tangent_size_; ++k) jacobian[k * 6 + a] = delta[k];
    }
    return true;
  }

 private:
  const int tangent_size_;
};

}  // namespace trimlab::problems
