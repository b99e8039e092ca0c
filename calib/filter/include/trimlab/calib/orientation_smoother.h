// Offline orientation: a two-filter (forward-backward) smoother over a whole log, built on the
// runtime filter of estimators/orientation_filter.h. Design and derivation: docs/filters.md,
// "Offline smoother".
//
//   forward  : the runtime OrientationFilter over the log as recorded (what `trimlab fuse`
//              writes without --offline);
//   backward : the same filter over the mirrored log: samples in reverse order, the gyroscope
//              negated; the filter's model takes gyro[k] as the rate over [t[k-1], t[k]], so the
//              backward step from t[k+1] to t[k] takes -gyro[k+1] and dt = t[k+1] - t[k];
//   fusion   : at each sample the backward estimate, turned into the forward's conventions (the
//              true bias of the mirrored log is -b, so its bias and the attitude-bias covariance
//              change sign), is a measurement of the forward's error state
//                y = [Log(q_b (x) q_f^-1); b_b - b_f] = H x + v,  v ~ N(0, H P_b H^T),
//              and one Kalman update gives the smoothed state and covariance:
//                K = P_f H^T (H (P_f + P_b) H^T)^-1,  dx = K y,  P_s = P_f - K H P_f,
//                q_s = Exp(dx_theta) (x) q_f,  b_s = b_f + dx_b.
//              9-axis: H = I6 (both directions share magnetic north). 6-axis: each direction's
//              heading lives in its own arbitrary frame, so the backward heading is dropped
//              (H selects tilt and bias, 5 rows) after turning the backward estimate about up
//              onto the forward's heading; the smoothed heading is the forward's, corrected
//              through its correlation with the better-known bias.
// Ends of the log: each direction aligns itself from its own first sample, and its start-up
// transients (the accelerometer low-pass settling from one sample, the first heading, a bias
// still unknown) are larger than its covariance says. Each direction's information therefore
// enters with a settling weight w that ramps smoothly from 0 at its alignment to 1 after
// settle_time_s (gain K = P_f H^T (H P_f H^T + (w_f / w_b) H P_b H^T)^-1); the smoothed
// covariance is the Joseph form for that gain, P_s = (I - K H) P_f (I - K H)^T + K H P_b H^T K^T,
// so it stays the covariance of the estimate actually formed. Near the start the converged
// backward filter carries the estimate, near the end the forward one.
//
// Magnetometer (9-axis): before a direction has learned its own field reference it cannot tell a
// disturbed field: it aligns its heading on the first field it sees and uses every field of its
// first mag_new_first_time seconds. The smoother therefore first runs a plain forward pass for its
// judgment of the field at every sample; each direction then waits with its alignment, or, once
// aligned and still without a reference, leaves the magnetometer out of an update (UpdateImu),
// where the other direction, with its reference, judged the field disturbed. A log that starts or
// ends next to a magnet thus gets its heading from the clean part of the log.
//
// Memory: the backward pass keeps a copy of the filter every `block_size` samples (checkpoints)
// and regenerates one block at a time while the forward pass runs, so a log of N samples needs
// O(N / block_size + block_size) storage besides the input, at the cost of running the backward
// filter twice, plus 2 bytes per sample for the magnetometer judgments (9-axis). The sink
// receives the samples in time order.
//
// Templated on the scalar of the filter (float, double); the inputs are read as double.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/status.h"
#include "trimlab/estimators/orientation_filter.h"

namespace trimlab::calib {

// One attitude estimate at one sample.
template <typename T>
struct OrientationEstimate {
  Eigen::Matrix<T, 4, 1> q_earth_sensor = Eigen::Matrix<T, 4, 1>(T(1), T(0), T(0), T(0));
  Eigen::Matrix<T, 3, 1> gyro_bias = Eigen::Matrix<T, 3, 1>::Zero();  // rad/s, sensor frame
  // Error covariance of [dtheta (rad, earth frame, q_true = Exp(dtheta) (x) q), db (rad/s)].
  Eigen::Matrix<T, 6, 6> covariance = Eigen::Matrix<T, 6, 6>::Zero();
  uint32_t flags = 0;  // OrientationFlag bits
};

// What the smoother hands over for each sample.
template <typename T>
struct SmoothedSample {
  size_t index = 0;
  OrientationEstimate<T> smoothed;
  // The forward filter at this sample: the runtime filter over the log (what `trimlab fuse`
  // writes), except near a 9-axis start in a disturbed field (see "Magnetometer" above).
  // Before its alignment: a default estimate without kOrientationInitialised.
  OrientationEstimate<T> forward;
  // The backward filter at this sample in the forward's conventions (bias sign, covariance);
  // in 6-axis mode its heading frame is its own (set by its alignment at the last sample).
  OrientationEstimate<T> backward;
  // The settling weights of the two directions at this sample (0 ... 1).
  T forward_weight = T(1);
  T backward_weight = T(1);
};

// The capture columns the smoother reads, all of one length (mag only with `marg`).
struct SmootherInput {
  const std::vector<double>* t = nullptr;  // s, increasing
  Triad gyro;                              // rad/s
  Triad accel;                             // m/s^2
  Triad mag;                               // uT (any unit matching mag_noise)
};

struct SmootherOptions {
  bool marg = true;          // 9-axis (UpdateMarg) or 6-axis (UpdateImu)
  size_t block_size = 4096;  // backward checkpoint spacing, samples (> 0)
  // Settling time of each direction after its alignment, s; negative: from the filter's
  // parameters, max(1 s, 4 accel_filter_tau) (the accelerometer low-pass settles in a few tau);
  // 0: no ramp (the plain two-filter smoother).
  double settle_time_s = -1.0;
};

template <typename T>
using SmootherSink = std::function<void(const SmoothedSample<T>&)>;

// Runs forward, backward and fusion over the input and calls `sink` once per sample, in time
// order. kInvalidInput for missing or mismatched columns, fewer than 2 samples or a zero block
// size. Odd sample values (non-finite, zero vectors, non-increasing t) are not errors: the
// filters flag them (kOrientationInvalidInput), as in the forward mode. Cost: four filter passes
// (9-axis; three for 6-axis) and one 6x6 fusion per sample.
template <typename T>
Status SmoothOrientation(const SmootherInput& input, const OrientationFilterParams<T>& params,
                         const SmootherOptions& options, const SmootherSink<T>& sink);

// The fusion of one sample (docs/filters.md, "Offline smoother"). `backward` is in the forward's
// conventions (as in SmoothedSample). `shared_heading`: both headings refer to the same frame
// (9-axis); otherwise (6-axis) the backward heading is dropped. The weights scale each
// direction's information (settling ramp; 1 and 1: the optimal fusion of two independent
// estimates). A direction without kOrientationInitialised, or a zero backward weight,
// contributes nothing; a zero forward weight takes the backward estimate (in 6-axis mode with
// the forward's heading). Flags: kOrientationInvalidInput from the forward (it judges the
// sample's own data; the backward's before the forward has aligned); initialised, rest, mag
// used and mag reference when either direction has them; accel gated when both initialised
// directions agree; mag disturbed and mag rejected when both directions that have a field
// reference agree (one with a reference decides alone; without any, as the filters flag it).
// Each direction detects a disturbance late at its own trailing edge, so the agreement trims
// both lags.
template <typename T>
OrientationEstimate<T> FuseOrientationEstimates(const OrientationEstimate<T>& forward,
                                                const OrientationEstimate<T>& backward,
                                                bool shared_heading, T forward_weight = T(1),
                                                T backward_weight = T(1));

// A smoothed barometric altitude: the altimeter of estimators/altimeter.h run forward and over
// the mirrored log (vertical velocity changes sign, acceleration and bias do not), the two
// [altitude, velocity, bias] estimates fused by their covariances at each sample. `accel_up` is
// the vertical acceleration (m/s^2, up, gravity removed) per sample, `pressure` in Pa; `dt` the
// nominal prediction step (s). Returns the altitude (m) per sample.
std::vector<double> SmoothAltitude(const std::vector<double>& accel_up,
                                   const std::vector<double>& pressure, double dt);

}  // namespace trimlab::calib
