# trimlab::problems — Ceres residual functors and manifolds, one header per physical model.
add_library(trimlab_problems INTERFACE)
add_library(trimlab::problems ALIAS trimlab_problems)
set_target_properties(trimlab_problems PROPERTIES EXPORT_NAME problems)
target_include_directories(trimlab_problems INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(trimlab_problems INTERFACE trimlab::estimators Ceres::ceres)
install(TARGETS trimlab_problems EXPORT trimlabProblemsTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
