// Uses the installed headers and libraries; exits non-zero if anything disagrees.
#include <cmath>
#include <cstdio>

#include "trimlab/estimators/trim.h"
#include "trimlab/calib/trim_file.h"
#include "trimlab/datasets/csv.h"

int main() {
  trimlab::SensorTrim<float> trim;
  trim.present = true;
  trim.offset = Eigen::Vector3f(1, 2, 3);
  trim.matrix = 2.0f * Eigen::Matrix3f::Identity();
  const Eigen::Vector3f c = trim.Apply(Eigen::Vector3f(2, 3, 4));
  if (std::fabs(c.x() - 2.0f) > 1e-6f) return 1;
  trimlab::Capture cap;
  if (!trimlab::ParseCaptureCsv("t,ax\n0,1\n1,2\n", "inline", {}, &cap).ok()) return 2;
  if (cap.num_samples() != 2) return 3;
  const auto doc = trimlab::calib::NewTrim();
  if (!trimlab::calib::ValidateTrim(doc, "inline").ok()) return 4;
  std::printf("consumer ok\n");
  return 0;
}
