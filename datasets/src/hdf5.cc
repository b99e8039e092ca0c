#include "trimlab/datasets/hdf5.h"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include "trimlab/datasets/atomic_file.h"

namespace trimlab {
namespace {

// Closes an HDF5 handle on scope exit.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

struct Dataset {
  std::string name;
  size_t rows = 0, cols = 0;
  std::vector<double> data;  // row-major
};

herr_t CollectName(hid_t, const char* name, const H5L_info_t*, void* out) {
  static_cast<std::vector<std::string>*>(out)->push_back(name);
  return 0;
}

Status ReadDataset(hid_t file, const std::string& path, const std::string& name, Dataset* ds) {
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.ok()) return Status::InvalidInput(path + ": cannot open dataset '" + name + "'");
  Handle space(H5Dget_space(set.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 1 || rank > 2) {
    return Status::InvalidInput(path + ": dataset '" + name + "' has rank " +
                                std::to_string(rank) + ", expected an N or N x k array");
  }
  hsize_t dims[2] = {0, 1};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  ds->name = name;
  ds->rows = dims[0];
  ds->cols = rank == 2 ? dims[1] : 1;
  if (ds->rows > (size_t(1) << 28) / std::max<size_t>(ds->cols, 1)) {
    return Status::InvalidInput(path + ": dataset '" + name + "' is too large (" +
                                std::to_string(ds->rows) + " x " + std::to_string(ds->cols) + ")");
  }
  ds->data.resize(ds->rows * ds->cols);
  if (ds->data.empty()) return Status::Ok();
  if (H5Dread(set.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, ds->data.data()) < 0) {
    return Status::InvalidInput(path + ": dataset '" + name + "' is not numeric");
  }
  return Status::Ok();
}

bool IsNumericDataset(hid_t file, const std::string& name) {
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!set.ok()) return false;
  Handle type(H5Dget_type(set.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  return cls == H5T_INTEGER || cls == H5T_FLOAT || cls == H5T_ENUM;
}

}  // namespace

Status ReadCaptureHdf5(const std::string& path, Capture* capture) {
  TRIMLAB_RETURN_IF_ERROR(CheckRegularInputFile(path));  // a FIFO would block H5Fis_hdf5
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors come back as Status, not printed
  if (H5Fis_hdf5(path.c_str()) <= 0) {
    return Status::InvalidInput(path + ": not an HDF5 file (or cannot be opened)");
  }
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) return Status::InvalidInput(path + ": cannot open HDF5 file");
  RegisterInputCapture(path);

  std::vector<std::string> names;
  H5Literate(file.get(), H5_INDEX_NAME, H5_ITER_NATIVE, nullptr, CollectName, &names);

  std::vector<Dataset> sets;
  for (const auto& n : names) {
    if (!IsNumericDataset(file.get(), n)) continue;
    Dataset ds;
    TRIMLAB_RETURN_IF_ERROR(ReadDataset(file.get(), path, n, &ds));
    sets.push_back(std::move(ds));
  }
  size_t rows = 0;
  std::string rows_from;
  for (const auto& ds : sets) {
    if (ds.name != "imu_acc" && ds.name != "imu_gyr" && ds.name != "imu_mag") continue;
    if (rows != 0 && ds.rows != rows) {
      return Status::InvalidInput(path + ": sensor datasets differ in length ('" + rows_from +
                                  "' has " + std::to_string(rows) + " rows, '" + ds.name +
                                  "' has " + std::to_string(ds.rows) + ")");
    }
    rows = ds.rows;
    rows_from = ds.name;
  }
  if (rows == 0) {
    return Status::InvalidInput(path +
                                ": no sensor dataset (imu_acc, imu_gyr or imu_mag N x 3) found");
  }

  double rate = 0.0;
  if (H5Aexists(file.get(), "sampling_rate") > 0) {
    Handle attr(H5Aopen(file.get(), "sampling_rate", H5P_DEFAULT), H5Aclose);
    Handle space(H5Aget_space(attr.get()), H5Sclose);
    Handle type(H5Aget_type(attr.get()), H5Tclose);
    const H5T_class_t cls = H5Tget_class(type.get());
    if (H5Sget_simple_extent_npoints(space.get()) != 1 || (cls != H5T_FLOAT && cls != H5T_INTEGER)) {
      return Status::InvalidInput(path + ": root attribute 'sampling_rate' must be one number");
    }
    if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &rate) < 0) rate = 0.0;
  }

  static const std::map<std::string, std::vector<std::string>> kNames = {
      {"imu_acc", {"ax", "ay", "az"}},
      {"imu_gyr", {"gx", "gy", "gz"}},
      {"imu_mag", {"mx", "my", "mz"}},
      {"opt_quat", {"ref_qw", "ref_qx", "ref_qy", "ref_qz"}},
      {"opt_pos", {"ref_px", "ref_py", "ref_pz"}},
  };
  Capture out;
  out.source = path;
  std::vector<double> t;
  for (const auto& ds : sets) {
    if ((ds.name == "t" || ds.name == "time") && ds.cols == 1 && ds.rows == rows) t = ds.data;
  }
  if (t.empty()) {
    if (!(rate > 0.0) || !std::isfinite(rate)) {
      return Status::InvalidInput(path +
                                  ": no time dataset and no positive root attribute 'sampling_rate'");
    }
    t.resize(rows);
    for (size_t i = 0; i < rows; ++i) t[i] = double(i) / rate;
  }
  for (size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      return Status::InvalidInput(path + ": time sample " + std::to_string(i) + " is not finite");
    }
    if (i > 0 && !(t[i] > t[i - 1])) {
      return Status::InvalidInput(path + ": time does not increase at sample " + std::to_string(i));
    }
  }
  out.SetColumn("t", std::move(t));
  for (const auto& ds : sets) {
    if (ds.name == "t" || ds.name == "time") continue;
    if (ds.rows != rows) continue;  // not per-sample data
    auto it = kNames.find(ds.name);
    const bool sensor = ds.name.rfind("imu_", 0) == 0 && it != kNames.end();
    if (it != kNames.end() && it->second.size() != ds.cols) {
      return Status::InvalidInput(path + ": dataset '" + ds.name + "' has " +
                                  std::to_string(ds.cols) + " columns, expected " +
                                  std::to_string(it->second.size()));
    }
    for (size_t c = 0; c < ds.cols; ++c) {
      std::string col = it != kNames.end() ? it->second[c]
                        : ds.cols == 1     ? ds.name
                                           : ds.name + "_" + std::to_string(c);
      std::vector<double> v(rows);
      for (size_t r = 0; r < rows; ++r) {
        v[r] = ds.data[r * ds.cols + c];
        if (sensor && !std::isfinite(v[r])) {
          return Status::InvalidInput(path + ": dataset '" + ds.name + "' row " +
                                      std::to_string(r) + " column " + std::to_string(c) +
                                      " is not finite");
        }
      }
      out.SetColumn(col, std::move(v));
    }
  }
  *capture = std::move(out);
  return Status::Ok();
}

}  // namespace trimlab
