#include "trimlab/calib/capture_trim.h"

#include <nlohmann/json.hpp>

#include "trimlab/calib/trim_file.h"

namespace trimlab::calib {

Status LoadTrimBundle(const std::string& path, TrimBundle<double>* bundle) {
  nlohmann::json trim;
  TRIMLAB_RETURN_IF_ERROR(LoadTrimFile(path, &trim));
  return TrimBundleFromJson(trim, path, bundle);
}

Status ApplyTrimToCapture(const TrimBundle<double>& bundle, const std::string& trim_name,
                          Capture* capture, std::vector<std::string>* notes) {
  struct Item {
    const SensorTrim<double>* trim;
    char prefix;
    const char* section;
    const char* unit;
  };
  const Item items[] = {{&bundle.accelerometer, 'a', "accelerometer", "m/s^2"},
                        {&bundle.gyroscope, 'g', "gyroscope", "rad/s"},
                        {&bundle.magnetometer, 'm', "magnetometer", "uT"}};
  // Check everything first so that an error leaves the capture untouched.
  for (const Item& item : items) {
    if (!item.trim->present || !capture->HasTriad(item.prefix)) continue;
    if (item.trim->temp_order > 0 && !capture->Has("temp")) {
      return Status::InvalidInput(trim_name + ": the " + item.section +
                                  " trim has temperature terms but " + capture->source +
                                  " has no 'temp' column");
    }
  }
  const bool has_temp = capture->Has("temp");
  const size_t n = capture->num_samples();
  for (const Item& item : items) {
    if (!item.trim->present) continue;
    if (!capture->HasTriad(item.prefix)) {
      if (notes) {
        notes->push_back(std::string("trim section '") + item.section +
                         "' not used: the capture has no " + item.prefix + "x " + item.prefix +
                         "y " + item.prefix + "z columns");
      }
      continue;
    }
    const std::string names[3] = {std::string(1, item.prefix) + "x", std::string(1, item.prefix) + "y",
                                  std::string(1, item.prefix) + "z"};
    std::vector<double> out[3];
    for (auto& o : out) o.resize(n);
    const Triad raw = capture->GetTriad(item.prefix);
    const std::vector<double>* temp = has_temp ? &capture->Column("temp") : nullptr;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d c = item.trim->Apply(raw[i], temp ? (*temp)[i] : 0.0);
      for (int k = 0; k < 3; ++k) out[k][i] = c[k];
    }
    for (int k = 0; k < 3; ++k) capture->SetColumn(names[k], std::move(out[k]), item.unit);
    if (notes) notes->push_back(std::string(item.section) + " calibrated with " + trim_name);
  }
  return Status::Ok();
}

}  // namespace trimlab::calib
