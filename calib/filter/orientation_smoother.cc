// Two-filter orientation smoother (calib/orientation_smoother.h, docs/filters.md "Offline
// smoother").
#include "trimlab/calib/orientation_smoother.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>

#include "trimlab/estimators/altimeter.h"
#include "trimlab/estimators/rotations.h"

namespace trimlab::calib {
namespace {

namespace oi = orientation_internal;

template <typename T>
using M6 = Eigen::Matrix<T, 6, 6>;

// The forward filter's output at one sample.
template <typename T>
OrientationEstimate<T> ForwardEstimate(const OrientationFilter<T>& f) {
  OrientationEstimate<T> e;
  e.q_earth_sensor = f.quaternion();
  e.gyro_bias = f.gyro_bias();
  e.covariance = f.covariance();
  e.flags = f.flags();
  return e;
}

// The mirrored-log filter's output in the forward's conventions: the mirrored log's gyroscope
// is -omega_m, so its bias is -b; the bias error changes sign and with it the attitude-bias
// blocks of the covariance (P -> J P J, J = diag(I3, -I3)).
template <typename T>
OrientationEstimate<T> BackwardEstimate(const OrientationFilter<T>& f) {
  OrientationEstimate<T> e = ForwardEstimate(f);
  e.gyro_bias = -e.gyro_bias;
  e.covariance.template block<3, 3>(0, 3) *= T(-1);
  e.covariance.template block<3, 3>(3, 0) *= T(-1);
  return e;
}

uint32_t CombineFlags(uint32_t f, uint32_t b) {
  const bool f_ok = (f & kOrientationInitialised) != 0;
  const bool b_ok = (b & kOrientationInitialised) != 0;
  constexpr uint32_t kEither = kOrientationInitialised | kOrientationRest | kOrientationMagUsed |
                               kOrientationMagReference;
  constexpr uint32_t kMag = kOrientationMagDisturbed | kOrientationMagRejected;
  uint32_t out = (f | b) & kEither;
  // Accelerometer gating: both initialised directions must agree.
  if (f_ok && b_ok) {
    out |= f & b & kOrientationAccelGated;
  } else {
    out |= (f_ok ? f : b_ok ? b : 0u) & kOrientationAccelGated;
  }
  // Magnetic disturbance: judged by the directions that have a field reference (before its own
  // reference a direction counts every field as disturbed); both of them must agree.
  const bool f_ref = f_ok && (f & kOrientationMagReference) != 0;
  const bool b_ref = b_ok && (b & kOrientationMagReference) != 0;
  if (f_ref && b_ref) {
    out |= f & b & kMag;
  } else if (f_ref || b_ref) {
    out |= (f_ref ? f : b) & kMag;
  } else if (f_ok && b_ok) {
    out |= f & b & kMag;
  } else {
    out |= (f_ok ? f : b_ok ? b : 0u) & kMag;
  }
  // Odd input: the forward's judgment of the sample's own data (the backward's when the forward
  // has not aligned yet).
  out |= ((f_ok || !b_ok) ? f : b) & kOrientationInvalidInput;
  return out;
}

// What one direction made of the magnetometer at a sample (kept for the other direction).
enum MagJudgment : uint8_t { kMagNotJudged = 0, kMagJudgedClean = 1, kMagJudgedDisturbed = 2 };

MagJudgment Judgment(uint32_t flags) {
  if (!(flags & kOrientationInitialised) || !(flags & kOrientationMagReference)) {
    return kMagNotJudged;
  }
  return (flags & kOrientationMagDisturbed) ? kMagJudgedDisturbed : kMagJudgedClean;
}

// One update of either direction at sample k.
//
// Timing: the filter's model takes gyroscope sample k as the rate over the step that ends at
// t[k] (the forward step from t[k-1] to t[k]). The backward step k, from t[k+1] back to t[k],
// covers the interval of sample k+1, so it takes -gyro[k+1] and dt = t[k+1] - t[k]: both
// directions integrate each sample over the same interval and share one model of the data.
// The backward's first step (k = N-1) aligns at the last sample with that sample's own rate and
// the last interval's dt, as the forward's first step takes gyro[0] and t[1] - t[0].
//
// Magnetometer (9-axis): until a direction has learned its own field reference it cannot tell a
// disturbed field (it aligns its heading on the first field it sees and uses every field of its
// first mag_new_first_time seconds). Where the other direction, with its reference, judged the
// field disturbed (`other`, may be null), this direction therefore waits with its alignment, or,
// once aligned and still without a reference, leaves the magnetometer out of that update.
// Returns false when the sample was skipped (waiting with the alignment).
template <typename T>
bool Step(const SmootherInput& in, bool marg, bool backward, size_t k, const uint8_t* other,
          OrientationFilter<T>* f) {
  const std::vector<double>& t = *in.t;
  const size_t n = t.size();
  size_t kg = k;
  double dt;
  if (backward) {
    kg = k + 1 < n ? k + 1 : k;
    dt = k + 1 < n ? t[k + 1] - t[k] : t[n - 1] - t[n - 2];
  } else {
    dt = k == 0 ? t[1] - t[0] : t[k] - t[k - 1];
  }
  bool use_mag = marg;
  if (marg && other != nullptr && other[k] == kMagJudgedDisturbed && !f->state().mag_reference) {
    if (!f->state().initialised) return false;
    use_mag = false;
  }
  const Vec3<T> g = backward ? Vec3<T>((-in.gyro[kg]).cast<T>()) : Vec3<T>(in.gyro[kg].cast<T>());
  const Vec3<T> a = in.accel[k].cast<T>();
  if (use_mag) {
    f->UpdateMarg(g, a, in.mag[k].cast<T>(), static_cast<T>(dt));
  } else {
    f->UpdateImu(g, a, static_cast<T>(dt));
  }
  return true;
}

Status CheckInput(const SmootherInput& in, const SmootherOptions& options) {
  if (in.t == nullptr) return Status::InvalidInput("smoother: no time column");
  const size_t n = in.t->size();
  if (n < 2) return Status::InvalidInput("smoother: needs at least 2 samples");
  if (!in.gyro.valid() || !in.accel.valid()) {
    return Status::InvalidInput("smoother: gyroscope and accelerometer columns are required");
  }
  if (options.marg && !in.mag.valid()) {
    return Status::InvalidInput("smoother: the 9-axis filter needs magnetometer columns");
  }
  if (in.gyro.size() != n || in.accel.size() != n || (options.marg && in.mag.size() != n)) {
    return Status::InvalidInput("smoother: columns of different lengths");
  }
  if (options.block_size == 0) return Status::InvalidInput("smoother: block size must be > 0");
  return Status::Ok();
}

// The Kalman update of the forward error state with the backward estimate as a measurement of
// M of its rows (M = 6: all; M = 5: all but the heading, row 2), R = H P_b H^T:
//   S = H P_f H^T + rho R,  K = P_f H^T S^-1,  dx = K H y,
//   P_s = (I - K H) P_f (I - K H)^T + K R K^T
//       = P_f - K (H P_f) - (K (H P_f))^T + K (H P_f H^T + R) K^T
// (Joseph form: the covariance of the fused error for this gain, whatever rho). S is solved by
// a Cholesky factorisation written out for these small fixed sizes. False when S is not
// positive definite.
template <typename T, int M>
bool MeasurementUpdate(const M6<T>& p_f, const M6<T>& p_b, const T* y, const T& rho,
                       Eigen::Matrix<T, 6, 1>* dx, M6<T>* p) {
  using std::sqrt;
  int rows[6];
  for (int i = 0, m = 0; i < 6; ++i) {
    if (M == 6 || i != 2) rows[m++] = i;
  }
  Eigen::Matrix<T, M, M> r, hph, l;
  Eigen::Matrix<T, M, 6> hp;  // H P_f
  for (int a = 0; a < M; ++a) {
    hp.row(a) = p_f.row(rows[a]);
    for (int b = 0; b < M; ++b) {
      r(a, b) = p_b(rows[a], rows[b]);
      hph(a, b) = p_f(rows[a], rows[b]);
    }
  }
  // S = L L^T.
  l.setZero();
  for (int j = 0; j < M; ++j) {
    T d = hph(j, j) + rho * r(j, j);
    for (int k = 0; k < j; ++k) d -= l(j, k) * l(j, k);
    if (!(d > T(0))) return false;
    l(j, j) = sqrt(d);
    for (int i = j + 1; i < M; ++i) {
      T v = hph(i, j) + rho * r(i, j);
      for (int k = 0; k < j; ++k) v -= l(i, k) * l(j, k);
      l(i, j) = v / l(j, j);
    }
  }
  // K^T = S^-1 H P_f: forward then backward substitution, column by column.
  Eigen::Matrix<T, M, 6> kt = hp;
  for (int c = 0; c < 6; ++c) {
    for (int i = 0; i < M; ++i) {
      T v = kt(i, c);
      for (int k = 0; k < i; ++k) v -= l(i, k) * kt(k, c);
      kt(i, c) = v / l(i, i);
    }
    for (int i = M - 1; i >= 0; --i) {
      T v = kt(i, c);
      for (int k = i + 1; k < M; ++k) v -= l(k, i) * kt(k, c);
      kt(i, c) = v / l(i, i);
    }
  }
  Eigen::Matrix<T, M, 1> z;
  for (int a = 0; a < M; ++a) z[a] = y[rows[a]];
  *dx = kt.transpose() * z;
  const M6<T> khp = kt.transpose() * hp;
  const Eigen::Matrix<T, M, M> s_r = hph + r;
  const M6<T> q = p_f - khp - khp.transpose() + kt.transpose() * (s_r * kt);
  *p = T(0.5) * (q + q.transpose());
  return true;
}

// The settling ramp of one direction: its information enters the fusion with the weight
// w = 3 x^2 - 2 x^3, x = elapsed / settle clamped to [0, 1] (0 at its alignment, 1 after
// `settle` seconds, smooth at both ends). NaN elapsed (not aligned yet) gives 0.
double SettleWeight(double elapsed, double settle) {
  if (!(elapsed >= 0.0)) return 0.0;
  if (!(settle > 0.0) || elapsed >= settle) return 1.0;
  const double x = elapsed / settle;
  return x * x * (3.0 - 2.0 * x);
}

template <typename T>
double SettleTime(const OrientationFilterParams<T>& params, const SmootherOptions& options) {
  if (options.settle_time_s >= 0.0) return options.settle_time_s;
  return std::max(1.0, 4.0 * static_cast<double>(params.accel_filter_tau));
}

}  // namespace

template <typename T>
OrientationEstimate<T> FuseOrientationEstimates(const OrientationEstimate<T>& forward,
                                                const OrientationEstimate<T>& backward,
                                                bool shared_heading, T forward_weight,
                                                T backward_weight) {
  const bool f_ok = (forward.flags & kOrientationInitialised) != 0 && forward_weight >= T(0);
  const bool b_ok = (backward.flags & kOrientationInitialised) != 0 && backward_weight > T(0);
  OrientationEstimate<T> out = f_ok || !b_ok ? forward : backward;
  out.flags = CombineFlags(forward.flags, backward.flags);
  if (!f_ok || !b_ok) return out;

  // The backward estimate relative to the forward one, in the forward's earth frame.
  Quat<T> d = oi::Mul(backward.q_earth_sensor, QuatConjugate(forward.q_earth_sensor));
  M6<T> p_b = backward.covariance;
  if (!shared_heading) {
    // Turn the backward frame about up so that the difference has no heading part: with the
    // twist t = normalize(d_w, 0, 0, d_z), t^-1 (x) d is a rotation about a horizontal axis.
    using std::sqrt;
    const T tn = sqrt(d[0] * d[0] + d[3] * d[3]);
    if (tn > T(1e-9)) {
      const Quat<T> twist_inv(d[0] / tn, T(0), T(0), -d[3] / tn);
      d = oi::Mul(twist_inv, d);
      const Eigen::Matrix<T, 3, 3> r = oi::ToMatrix(twist_inv);
      p_b.template block<3, 3>(0, 0) = r * p_b.template block<3, 3>(0, 0) * r.transpose();
      p_b.template block<3, 3>(0, 3) = r * p_b.template block<3, 3>(0, 3);
      p_b.template block<3, 3>(3, 0) = p_b.template block<3, 3>(0, 3).transpose();
    }
  }
  const Vec3<T> y_theta = QuatToRotationVector(d);
  const Vec3<T> y_bias = backward.gyro_bias - forward.gyro_bias;
  T y[6];
  for (int i = 0; i < 3; ++i) {
    y[i] = y_theta[i];
    y[3 + i] = y_bias[i];
  }

  // Gain for the weighted informations P_f / w_f and P_b / w_b:
  //   K = P_f H^T (H P_f H^T + rho H P_b H^T)^-1,  rho = w_f / w_b.
  const T rho = forward_weight / backward_weight;
  Eigen::Matrix<T, 6, 1> dx;
  M6<T> p;
  const bool ok = shared_heading ? MeasurementUpdate<T, 6>(forward.covariance, p_b, y, rho, &dx, &p)
                                 : MeasurementUpdate<T, 5>(forward.covariance, p_b, y, rho, &dx, &p);
  if (!ok) return out;
  if (!dx.allFinite() || !p.allFinite()) return out;
  out.q_earth_sensor = oi::Normalized(
      oi::Mul(oi::ExpRotationVector<T>(Vec3<T>(dx.template head<3>())), forward.q_earth_sensor));
  out.gyro_bias = forward.gyro_bias + dx.template tail<3>();
  out.covariance = p;
  return out;
}

template <typename T>
Status SmoothOrientation(const SmootherInput& input, const OrientationFilterParams<T>& params,
                         const SmootherOptions& options, const SmootherSink<T>& sink) {
  TRIMLAB_RETURN_IF_ERROR(CheckInput(input, options));
  const std::vector<double>& t = *input.t;
  const size_t n = t.size();
  const size_t block = options.block_size;
  const double settle = SettleTime(params, options);
  const size_t num_blocks = (n + block - 1) / block;
  const bool marg = options.marg;

  // 9-axis: a plain forward pass first, for its judgment of the magnetic field at every sample
  // (used by the backward filter before it has its own field reference, near the end of the log).
  std::vector<uint8_t> judged_forward, judged_backward;
  if (marg) {
    judged_forward.resize(n);
    judged_backward.resize(n);
    OrientationFilter<T> f(params, static_cast<T>(t[1] - t[0]));
    for (size_t i = 0; i < n; ++i) {
      (void)Step(input, marg, false, i, static_cast<const uint8_t*>(nullptr), &f);
      judged_forward[i] = Judgment(f.flags());
    }
  }
  const uint8_t* for_backward = marg ? judged_forward.data() : nullptr;
  const uint8_t* for_forward = marg ? judged_backward.data() : nullptr;

  // Backward pass: a copy of the filter before the top sample of every block (checkpoints); the
  // estimates of block 0, the last one reached, are kept directly.
  const T dt_last = static_cast<T>(t[n - 1] - t[n - 2]);
  std::vector<OrientationFilter<T>> checkpoints(num_blocks);
  std::vector<OrientationEstimate<T>> backward(std::min(block, n));
  double t_backward_start = NAN;  // the backward filter's alignment
  {
    OrientationFilter<T> f(params, dt_last);
    for (size_t k = n; k-- > 0;) {
      if (k + 1 == n || (k + 1) % block == 0) checkpoints[k / block] = f;
      const bool updated = Step(input, marg, true, k, for_backward, &f);
      if (std::isnan(t_backward_start) && (f.flags() & kOrientationInitialised)) {
        t_backward_start = t[k];
      }
      if (marg) judged_backward[k] = updated ? Judgment(f.flags()) : kMagNotJudged;
      if (k < block) backward[k] = updated ? BackwardEstimate(f) : OrientationEstimate<T>();
    }
  }

  // Forward pass, block by block, regenerating each block's backward estimates from its
  // checkpoint (the filter is deterministic, so the regenerated values are the first pass's).
  const T dt0 = static_cast<T>(t[1] - t[0]);
  OrientationFilter<T> forward(params, dt0);
  double t_forward_start = NAN;
  SmoothedSample<T> sample;
  for (size_t b = 0; b < num_blocks; ++b) {
    const size_t lo = b * block, hi = std::min(n, lo + block);
    if (b > 0) {
      OrientationFilter<T> f = checkpoints[b];
      for (size_t k = hi; k-- > lo;) {
        const bool updated = Step(input, marg, true, k, for_backward, &f);
        backward[k - lo] = updated ? BackwardEstimate(f) : OrientationEstimate<T>();
      }
    }
    for (size_t i = lo; i < hi; ++i) {
      const bool updated = Step(input, marg, false, i, for_forward, &forward);
      if (std::isnan(t_forward_start) && (forward.flags() & kOrientationInitialised)) {
        t_forward_start = t[i];
      }
      sample.index = i;
      sample.forward = updated ? ForwardEstimate(forward) : OrientationEstimate<T>();
      sample.backward = backward[i - lo];
      sample.forward_weight = static_cast<T>(SettleWeight(t[i] - t_forward_start, settle));
      sample.backward_weight = static_cast<T>(SettleWeight(t_backward_start - t[i], settle));
      sample.smoothed = FuseOrientationEstimates(sample.forward, sample.backward, marg,
                                                 sample.forward_weight, sample.backward_weight);
      sink(sample);
    }
  }
  return Status::Ok();
}

std::vector<double> SmoothAltitude(const std::vector<double>& accel_up,
                                   const std::vector<double>& pressure, double dt) {
  const size_t n = std::min(accel_up.size(), pressure.size());
  std::vector<double> out(n, 0.0);
  if (n == 0) return out;
  using Kf = VerticalKalmanFilter<double>;
  const VerticalKfParams<double> params;
  // Backward: the same filter over the mirrored log; altitude and bias keep their sign in
  // mirrored time, the velocity flips. As for the gyroscope, the step from t[k+1] back to t[k]
  // takes the acceleration sample of that interval in the forward model (k + 1).
  std::vector<Eigen::Vector3d> xb(n);
  std::vector<Eigen::Matrix3d> pb(n);
  {
    Kf f(params, dt);
    for (size_t k = n; k-- > 0;) {
      if (k + 1 < n) f.Predict(accel_up[k + 1]);
      (void)f.UpdatePressure(pressure[k]);
      xb[k] = f.state().x;
      pb[k] = f.state().p;
      xb[k][1] = -xb[k][1];
      pb[k].row(1) *= -1.0;
      pb[k].col(1) *= -1.0;
    }
  }
  Kf f(params, dt);
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) f.Predict(accel_up[i]);
    (void)f.UpdatePressure(pressure[i]);
    const Kf::State& s = f.state();
    out[i] = s.x[0];
    if (!s.initialized) continue;
    const Eigen::Matrix3d sum = s.p + pb[i];
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(sum);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) continue;
    const Eigen::Vector3d dx = s.p * ldlt.solve(xb[i] - s.x);
    if (dx.allFinite()) out[i] = s.x[0] + dx[0];
  }
  return out;
}

template OrientationEstimate<float> FuseOrientationEstimates<float>(
    const OrientationEstimate<float>&, const OrientationEstimate<float>&, bool, float, float);
template OrientationEstimate<double> FuseOrientationEstimates<double>(
    const OrientationEstimate<double>&, const OrientationEstimate<double>&, bool, double, double);
template Status SmoothOrientation<float>(const SmootherInput&, const OrientationFilterParams<float>&,
                                         const SmootherOptions&, const SmootherSink<float>&);
template Status SmoothOrientation<double>(const SmootherInput&,
                                          const OrientationFilterParams<double>&,
                                          const SmootherOptions&, const SmootherSink<double>&);

}  // namespace trimlab::calib
