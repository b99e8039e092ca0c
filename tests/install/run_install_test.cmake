# Installs the built project into a scratch prefix, then configures, builds and runs the consumer
# projects against it with find_package(trimlab): the runtime consumer (COMPONENTS estimators,
# Eigen only) always, the workbench consumer when the workbench was built. Both declare
# LANGUAGES CXX alone.
# Arguments: SOURCE_DIR, BINARY_DIR, WORK_DIR, GENERATOR, WORKBENCH.
file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BINARY_DIR} --prefix ${prefix}
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "install into ${prefix} failed (${rc})")
endif()

function(build_and_run name)
  set(build ${WORK_DIR}/${name})
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/install/${name} -B ${build}
                          -G ${GENERATOR} -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_BUILD_TYPE=Release
                  RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "configuring ${name} against ${prefix} failed")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${build} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "building ${name} failed")
  endif()
  execute_process(COMMAND ${build}/${name} RESULT_VARIABLE rc OUTPUT_VARIABLE out)
  message(STATUS "${out}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${name} failed (${rc})")
  endif()
endfunction()

build_and_run(runtime_consumer)
if(WORKBENCH)
  build_and_run(consumer)
endif()
