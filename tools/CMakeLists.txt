# The trimlab CLI: one thin source file per subcommand (cmd_*.cc), registered in commands.cc.
trimlab_glob(TRIMLAB_TOOL_SOURCES *.cc)
add_executable(trimlab ${TRIMLAB_TOOL_SOURCES})
target_link_libraries(trimlab PRIVATE trimlab::calib trimlab::datasets gflags glog::glog trimlab_warnings)
target_compile_definitions(trimlab PRIVATE TRIMLAB_VERSION="${PROJECT_VERSION}")
install(TARGETS trimlab EXPORT trimlabWorkbenchTargets)
