// Compile check for the firmware configuration of the runtime (not a test executable): includes
// every estimators header and instantiates the float versions, so a build with
//   g++ -std=c++17 -fno-exceptions -fno-rtti -I<eigen> -Iestimators/include -c firmware_compile.cc
// proves the runtime needs neither exceptions nor RTTI. Nothing here runs.
#include "trimlab/estimators/altimeter.h"
#include "trimlab/estimators/ecompass.h"
#include "trimlab/estimators/euler.h"
#include "trimlab/estimators/rotations.h"
#include "trimlab/estimators/trim.h"
#include "trimlab/estimators/trim_blob.h"
#include "trimlab/estimators/virtual_gyro.h"
#include "trimlab/estimators/wahba.h"

namespace trimlab {

template struct SensorTrim<float>;
template struct TrimBundle<float>;
template struct WahbaAccumulator<float>;
template struct WahbaSolution<float>;
template class VirtualGyro<float>;
template class VerticalKalmanFilter<float>;

// Calls every free function template once with float so each body is compiled.
float FirmwareCompileCheck(const float* in, float* out) {
  const Vec3<float> a(in[0], in[1], in[2]);
  const Vec3<float> m(in[3], in[4], in[5]);
  const Vec3<float> w(in[6], in[7], in[8]);
  const float dt = in[9];

  // rotations.h
  Quat<float> q = QuatFromTwoVectors(a, m);
  q = QuatMultiply(q, QuatConjugate(QuatNormalized(q)));
  q = QuatCanonical(QuatIntegrate(q, w, dt));
  const Mat3<float> r = QuatToRotationMatrix(q) * RotationVectorToMatrix(w) * Skew(a);
  Vec3<float> v = QuatRotate(RotationMatrixToQuat(r), a) + QuatToRotationVector(q) +
                  RotationMatrixToRotationVector(r) + VeeAntisymmetric(r);
  q = AngleAxisToQuat(a.normalized(), dt);
  q = FromEigenQuaternion(ToEigenQuaternion(q));
  float acc = QuatAngularDistance(q, QuatIdentity<float>());

  // euler.h
  for (int o = 0; o < kNumEulerOrders; ++o) {
    const EulerOrder order = static_cast<EulerOrder>(o);
    bool lock = false;
    v += RotationMatrixToEuler(EulerToRotationMatrix(v, order), order, &lock);
    v += QuatToEuler(EulerToQuat(v, order), order);
    acc += EulerOrderName(order)[0] + (lock ? 1.0f : 0.0f);
  }
  EulerOrder parsed;
  if (ParseEulerOrder("zyx", &parsed)) acc += 1.0f;

  // ecompass.h
  const EcompassAngles<float> e = Ecompass(a, m);
  Mat3<float> r_am;
  if (AccelMagRotationMatrix(a, m, &r_am)) acc += r_am(0, 0);
  Quat<float> q_am;
  if (AccelMagQuat(a, m, &q_am)) acc += q_am[0];
  acc += RotationMatrixToEcompass(EcompassToRotationMatrix(e.heading, e.pitch, e.roll)).heading;
  acc += EcompassToQuat(e.heading, e.pitch, e.roll)[0] + MagneticDip(a, m);

  // wahba.h
  VectorPair<float> pairs[2];
  pairs[0].v_sensor = a;
  pairs[0].v_earth = Vec3<float>::UnitZ();
  pairs[1].v_sensor = m;
  pairs[1].v_earth = Vec3<float>::UnitY();
  WahbaAccumulator<float> wa;
  wa.Add(pairs, 2);
  for (int method = 0; method < 3; ++method) {
    const WahbaSolution<float> s = SolveWahba(wa, static_cast<WahbaMethod>(method));
    acc += s.q_earth_sensor[0] + s.covariance(0, 0) + WahbaMethodName(static_cast<WahbaMethod>(method))[0];
  }
  acc += SolveWahba(pairs, 2, WahbaMethod::kQuest).loss + WahbaLoss(wa, q);
  acc += WahbaResidual(q, a, m, 1.0f).x() + CovarianceSensorToEarth(q, r)(0, 0);

  // virtual_gyro.h
  VirtualGyro<float> vg(VirtualGyroParams<float>(), dt);
  vg.UpdateAccelMag(a, m);
  vg.UpdateWithDt(q, dt);
  acc += vg.rate().x() + VirtualGyroRate(q, q_am, dt, false).x();

  // altimeter.h
  VerticalKalmanFilter<float> kf(VerticalKfParams<float>(), dt);
  kf.Predict(VerticalAcceleration(q, a));
  kf.UpdatePressure(in[10]);
  acc += kf.altitude() + AltitudeToPressure(in[11]) + SeaLevelPressureFromAltitude(in[10], in[11]);

  // trim.h
  TrimBundle<float> trim;
  out[0] = trim.accelerometer.Apply(a, in[12]).x();
  out[1] = v.x();

  // trim_blob.h
  TrimBlobContents blob;
  if (ReadTrimBlob(reinterpret_cast<const uint8_t*>(in + 13), 64, &blob) == TrimBlobError::kOk) {
    out[2] = blob.trims.magnetometer.Apply(m).x();
    // The filter-parameter section decodes into the filter's own Params<float>.
    const OrientationFilterParams<float>& fp = blob.filter_params;
    out[3] = fp.accel_noise + static_cast<float>(blob.filter_param_count);
    uint8_t rebuilt[160];
    TrimBlobWriter writer(rebuilt, sizeof(rebuilt));
    if (writer.AddFilterParams(fp) && writer.Finish() > 0) out[4] = rebuilt[12];
  }
  return acc;
}

}  // namespace trimlab
