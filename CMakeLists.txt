cmake_minimum_required(VERSION 3.16)
project(trimlab VERSION 0.1.0 LANGUAGES C CXX)

# ---- options -------------------------------------------------------------------------------
option(TRIMLAB_BUILD_WORKBENCH "Build the workbench (problems, datasets, calib, tools); needs Ceres, glog, gflags" ON)
option(TRIMLAB_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TRIMLAB_BUILD_BENCH "Build the benchmarks and accuracy programs" ON)
option(TRIMLAB_WERROR "Treat compiler warnings as errors" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(TRIMLAB_CCACHE ccache)
if(TRIMLAB_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${TRIMLAB_CCACHE})
endif()

# Sanitizer build type: ASan + UBSan, Eigen matrices start as NaN so uninitialised use shows.
set(CMAKE_CXX_FLAGS_SANITIZE
    "-O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined -DEIGEN_INITIALIZE_MATRICES_BY_NAN"
    CACHE STRING "Flags for the Sanitize build type")
set(CMAKE_EXE_LINKER_FLAGS_SANITIZE "-fsanitize=address,undefined" CACHE STRING "")
set(CMAKE_SHARED_LINKER_FLAGS_SANITIZE "-fsanitize=address,undefined" CACHE STRING "")

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# Warnings for trimlab's own targets (added per target through trimlab_warnings()).
add_library(trimlab_warnings INTERFACE)
target_compile_options(trimlab_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unused-parameter
                                                  $<$<BOOL:${TRIMLAB_WERROR}>:-Werror>)

include(GNUInstallDirs)
# The workbench libraries are shared; an installed `trimlab` finds them beside it.
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(TrimlabHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_subdirectory(estimators)

if(TRIMLAB_BUILD_WORKBENCH)
  find_package(Ceres 2.1 REQUIRED)
  find_package(gflags REQUIRED)
  find_package(glog REQUIRED)
  find_package(nlohmann_json 3 REQUIRED)
  find_package(HDF5 REQUIRED COMPONENTS C)
  add_subdirectory(problems)
  add_subdirectory(datasets)
  add_subdirectory(calib)
  add_subdirectory(tools)
endif()

if(TRIMLAB_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()

if(TRIMLAB_BUILD_BENCH AND TRIMLAB_BUILD_WORKBENCH)
  add_subdirectory(bench)
endif()

# ---- install and package config ---------------------------------------------------------------
# Three export sets, so a consumer resolves only what it asks for (docs/install.md):
#   estimators  the header-only runtime: Eigen alone;
#   problems    Ceres cost functors (an INTERFACE target): Ceres;
#   workbench   datasets, trim, report, calib and the CLI: shared libraries whose Ceres, glog,
#               gflags and HDF5 stay private, so a consumer needs only Eigen and nlohmann-json.
set(TRIMLAB_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/trimlab)
install(EXPORT trimlabEstimatorsTargets NAMESPACE trimlab:: DESTINATION ${TRIMLAB_CMAKE_DIR})
if(TRIMLAB_BUILD_WORKBENCH)
  install(EXPORT trimlabProblemsTargets NAMESPACE trimlab:: DESTINATION ${TRIMLAB_CMAKE_DIR})
  install(EXPORT trimlabWorkbenchTargets NAMESPACE trimlab:: DESTINATION ${TRIMLAB_CMAKE_DIR})
endif()
configure_package_config_file(cmake/trimlabConfig.cmake.in
                              ${CMAKE_CURRENT_BINARY_DIR}/trimlabConfig.cmake
                              INSTALL_DESTINATION ${TRIMLAB_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/trimlabConfigVersion.cmake
                                 COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/trimlabConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/trimlabConfigVersion.cmake
        DESTINATION ${TRIMLAB_CMAKE_DIR})
