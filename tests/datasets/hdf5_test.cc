// HDF5 reader: BROAD-style layout (one N x 3 dataset per sensor, root attribute sampling_rate).
#include "trimlab/datasets/hdf5.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <sys/stat.h>

#include <cmath>
#include <cstdio>

#include "common/temp_dir.h"

namespace trimlab {
namespace {

void WriteMatrix(hid_t file, const char* name, const std::vector<double>& data, hsize_t rows,
                 hsize_t cols) {
  hsize_t dims[2] = {rows, cols};
  hid_t space = H5Screate_simple(cols == 1 ? 1 : 2, dims, nullptr);
  hid_t set = H5Dcreate2(file, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
  H5Dclose(set);
  H5Sclose(space);
}

std::string MakeFile(const std::string& name, bool with_rate, bool with_nan_in_acc) {
  const std::string path = trimlab::testing::TempPath(name);
  hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const hsize_t n = 50;
  std::vector<double> acc(n * 3), gyr(n * 3), quat(n * 4), move(n);
  for (hsize_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      acc[i * 3 + c] = i + 0.1 * c;
      gyr[i * 3 + c] = -double(i) - 0.1 * c;
    }
    quat[i * 4] = 1.0;
    quat[i * 4 + 1] = i < 5 ? NAN : 0.0;
    move[i] = i % 2;
  }
  if (with_nan_in_acc) acc[7] = NAN;
  WriteMatrix(file, "imu_acc", acc, n, 3);
  WriteMatrix(file, "imu_gyr", gyr, n, 3);
  WriteMatrix(file, "opt_quat", quat, n, 4);
  WriteMatrix(file, "movement", move, n, 1);
  if (with_rate) {
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t attr = H5Acreate2(file, "sampling_rate", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT);
    const double rate = 200.0;
    H5Awrite(attr, H5T_NATIVE_DOUBLE, &rate);
    H5Aclose(attr);
    H5Sclose(space);
  }
  H5Fclose(file);
  return path;
}

TEST(Hdf5Reader, ReadsBroadLayout) {
  const std::string path = MakeFile("hdf5_ok.h5", true, false);
  Capture cap;
  ASSERT_TRUE(ReadCaptureHdf5(path, &cap).ok());
  ASSERT_EQ(cap.num_samples(), 50u);
  EXPECT_NEAR(cap.SampleRateHz(), 200.0, 1e-9);
  EXPECT_DOUBLE_EQ(cap.Column("ay")[10], 10.1);
  EXPECT_DOUBLE_EQ(cap.Column("gz")[3], -3.2);
  EXPECT_TRUE(std::isnan(cap.Column("ref_qx")[2]));  // reference NaNs are kept as they are
  EXPECT_DOUBLE_EQ(cap.Column("movement")[3], 1.0);
  EXPECT_FALSE(cap.Has("mx"));
  std::remove(path.c_str());
}

TEST(Hdf5Reader, ErrorsNameTheProblem) {
  Capture cap;
  const std::string no_rate = MakeFile("hdf5_norate.h5", false, false);
  Status s = ReadCaptureHdf5(no_rate, &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("sampling_rate"), std::string::npos) << s.message();

  const std::string nan = MakeFile("hdf5_nan.h5", true, true);
  s = ReadCaptureHdf5(nan, &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("imu_acc"), std::string::npos) << s.message();

  const std::string text = trimlab::testing::TempPath("not_hdf5.h5");
  FILE* f = std::fopen(text.c_str(), "w");
  std::fputs("t,ax\n0,1\n", f);
  std::fclose(f);
  s = ReadCaptureHdf5(text, &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not an HDF5 file"), std::string::npos) << s.message();
  for (const auto& p : {no_rate, nan, text}) std::remove(p.c_str());
}


TEST(Hdf5Reader, FifoAndDirectoryAreRefusedWithoutOpening) {
  // Opening a FIFO for reading would block until a writer comes; the reader checks first.
  const std::string fifo = trimlab::testing::TempPath("x.h5");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
  Capture cap;
  Status s = ReadCaptureHdf5(fifo, &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(fifo + ": is a device, FIFO or socket"), std::string::npos)
      << s.message();
  s = ReadCaptureHdf5(trimlab::testing::TestTempDir(), &cap);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("is a directory"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace trimlab
