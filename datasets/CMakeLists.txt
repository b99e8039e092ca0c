# trimlab::datasets — captures, CSV/HDF5 I/O, the simulator.
trimlab_glob(TRIMLAB_DATASETS_SOURCES src/*.cc sim/*.cc)
add_library(trimlab_datasets SHARED ${TRIMLAB_DATASETS_SOURCES})
add_library(trimlab::datasets ALIAS trimlab_datasets)
set_target_properties(trimlab_datasets PROPERTIES EXPORT_NAME datasets)
target_include_directories(trimlab_datasets PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(trimlab_datasets PUBLIC trimlab::estimators nlohmann_json::nlohmann_json
                                       PRIVATE glog::glog hdf5::hdf5 $<BUILD_INTERFACE:trimlab_warnings>)
install(TARGETS trimlab_datasets EXPORT trimlabWorkbenchTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
