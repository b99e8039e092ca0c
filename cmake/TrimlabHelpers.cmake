# trimlab_add_test_suite(NAME <name> SOURCES <files...> LIBS <targets...>)
# One GoogleTest executable per area; each TEST is registered with ctest through discovery.
function(trimlab_add_test_suite)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;LIBS" ${ARGN})
  if(NOT ARG_SOURCES)
    return()
  endif()
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main trimlab_warnings)
  target_compile_definitions(${ARG_NAME} PRIVATE
    TRIMLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TRIMLAB_BINARY_DIR="${PROJECT_BINARY_DIR}")
  # Shared test helpers (tests/common/: per-test temporary directories).
  target_include_directories(${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 600
                       WORKING_DIRECTORY ${PROJECT_BINARY_DIR})
endfunction()

# trimlab_glob(<var> <patterns...>): sorted source glob, re-checked at build time.
macro(trimlab_glob var)
  file(GLOB ${var} CONFIGURE_DEPENDS ${ARGN})
  list(SORT ${var})
endmacro()
