# A downstream tool using the installed workbench libraries through find_package; like the
# runtime consumer it declares C++ alone, and it resolves neither Ceres nor HDF5.
cmake_minimum_required(VERSION 3.16)
project(trimlab_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(trimlab 0.1 REQUIRED COMPONENTS estimators datasets trim calib)
if(TARGET Ceres::ceres OR TARGET hdf5::hdf5)
  message(FATAL_ERROR "find_package(trimlab COMPONENTS trim calib) pulled in Ceres or HDF5")
endif()
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE trimlab::estimators trimlab::trim trimlab::calib)
