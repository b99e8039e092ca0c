# trimlab::estimators — the runtime library shared with production firmware.
# Header-only, C++17, Eigen only; builds with -fno-exceptions -fno-rtti, for float, without heap use
# in update paths. Never include Ceres, glog, gflags or any workbench header from here.
add_library(trimlab_estimators INTERFACE)
add_library(trimlab::estimators ALIAS trimlab_estimators)
set_target_properties(trimlab_estimators PROPERTIES EXPORT_NAME estimators)
target_include_directories(trimlab_estimators INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(trimlab_estimators INTERFACE Eigen3::Eigen)
target_compile_features(trimlab_estimators INTERFACE cxx_std_17)
install(TARGETS trimlab_estimators EXPORT trimlabEstimatorsTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
