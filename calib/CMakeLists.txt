# The workbench libraries under calib/, split by what they need:
#   trimlab::trim    calib/trim/    trim files, blob and C-header export, converters, filter
#                                   parameters, "load a capture and apply a trim"
#                                   (estimators, datasets, nlohmann-json; no Ceres)
#   trimlab::report  calib/report/  the one HTML report module (vendored plotly.js; no Ceres)
#   trimlab::calib   calib/<pipeline>/ one folder per pipeline (mag, imu, align, filter, ...),
#                                   each following calib/include/trimlab/calib/pipeline.h;
#                                   Ceres, glog and problems/ are PRIVATE.
# Public headers of each library sit in <folder>/include/trimlab/calib/, so includes read
# "trimlab/calib/<header>.h" whichever library holds them.

function(trimlab_workbench_library target folder)
  add_library(${target} SHARED ${ARGN})
  string(REPLACE "trimlab_" "" export_name ${target})
  add_library(trimlab::${export_name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${export_name})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/${folder}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${target} PRIVATE $<BUILD_INTERFACE:trimlab_warnings>)
  target_compile_definitions(${target} PRIVATE TRIMLAB_VERSION="${PROJECT_VERSION}")
  install(TARGETS ${target} EXPORT trimlabWorkbenchTargets)
  install(DIRECTORY ${folder}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()

# ---- trimlab::trim ----------------------------------------------------------------------------
trimlab_glob(TRIMLAB_TRIM_SOURCES trim/*.cc)
trimlab_workbench_library(trimlab_trim trim ${TRIMLAB_TRIM_SOURCES})
target_link_libraries(trimlab_trim PUBLIC trimlab::estimators trimlab::datasets
                                          nlohmann_json::nlohmann_json)

# ---- trimlab::report --------------------------------------------------------------------------
# The report module inlines the vendored plotly.js into every HTML report. The script becomes a C++
# source of raw string pieces at build time, regenerated whenever the .js (or the script) changes.
set(TRIMLAB_PLOTLY_JS ${PROJECT_SOURCE_DIR}/third_party/plotly/plotly-cartesian.min.js)
set(TRIMLAB_REPORT_ASSETS_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/generated/report_assets_plotly.cc)
add_custom_command(
  OUTPUT ${TRIMLAB_REPORT_ASSETS_SOURCE}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/generated
  COMMAND ${CMAKE_COMMAND} -DINPUT=${TRIMLAB_PLOTLY_JS} -DOUTPUT=${TRIMLAB_REPORT_ASSETS_SOURCE}
          -DHEADER=report_assets.h -DNAMESPACE=trimlab::calib::report_assets -DSYMBOL=kPlotlyJs
          -DFORBID=</script -P ${PROJECT_SOURCE_DIR}/cmake/EmbedTextFile.cmake
  DEPENDS ${TRIMLAB_PLOTLY_JS} ${PROJECT_SOURCE_DIR}/cmake/EmbedTextFile.cmake
  COMMENT "Embedding third_party/plotly/plotly-cartesian.min.js for HTML reports"
  VERBATIM)
trimlab_glob(TRIMLAB_REPORT_SOURCES report/*.cc)
trimlab_workbench_library(trimlab_report report ${TRIMLAB_REPORT_SOURCES} ${TRIMLAB_REPORT_ASSETS_SOURCE})
target_include_directories(trimlab_report PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/report)
target_link_libraries(trimlab_report PUBLIC trimlab::datasets PRIVATE nlohmann_json::nlohmann_json)

# ---- trimlab::calib: one folder per pipeline ----------------------------------------------------
set(TRIMLAB_PIPELINES mag imu align filter tune)
set(TRIMLAB_CALIB_SOURCES)
foreach(p ${TRIMLAB_PIPELINES})
  trimlab_glob(sources ${p}/*.cc)
  list(APPEND TRIMLAB_CALIB_SOURCES ${sources})
endforeach()
trimlab_glob(common_sources common/*.cc)
trimlab_workbench_library(trimlab_calib . ${TRIMLAB_CALIB_SOURCES} ${common_sources})
# calib/common/: the contract's shared pieces (checks, robust loss onto Ceres, static detector).
target_include_directories(trimlab_calib PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/common)
foreach(p ${TRIMLAB_PIPELINES})
  target_include_directories(trimlab_calib PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/${p}/include>)
  install(DIRECTORY ${p}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
target_link_libraries(trimlab_calib PUBLIC trimlab::trim trimlab::report trimlab::datasets
                                           trimlab::estimators
                                    PRIVATE trimlab::problems Ceres::ceres glog::glog
                                            nlohmann_json::nlohmann_json)
# The magnetometer solver's per-sample kernel (plain loops over samples stored as arrays) vectorises
# only when square roots need not set errno and floating-point operations may be assumed not to
# trap; neither changes a result (no reassociation, no fast-math).
set_source_files_properties(mag/mag_solver.cc PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
