// Runs the installed 9-axis orientation filter on a still, level device; exits non-zero when the
// tilt it reports is not level or the heading is not the one the field implies.
#include <cmath>
#include <cstdio>

#include "trimlab/estimators/orientation_filter.h"

int main() {
  trimlab::OrientationFilter<float> filter;  // default parameters, 100 Hz nominal
  const Eigen::Vector3f gyro(0, 0, 0), accel(0, 0, 9.81f), mag(0, 20, -40);  // ENU: field north
  for (int i = 0; i < 500; ++i) filter.UpdateMarg(gyro, accel, mag, 0.01f);
  const Eigen::Matrix3f r = filter.rotation_earth_sensor();
  // The sensor's z axis stays up and its y axis points north (the field's horizontal part).
  if (!(r(2, 2) > 0.9999f) || !(r(1, 1) > 0.9999f)) {
    std::printf("runtime consumer: unexpected orientation\n");
    return 1;
  }
  std::printf("runtime consumer ok\n");
  return 0;
}
