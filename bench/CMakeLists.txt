# Benchmarks (Google Benchmark) and accuracy programs. Each bench/<name>.cc becomes bin/bench_<name>.
find_package(benchmark REQUIRED)
trimlab_glob(TRIMLAB_BENCH_SOURCES *.cc)
foreach(src ${TRIMLAB_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(bench_${name} ${src})
  target_link_libraries(bench_${name} PRIVATE trimlab::calib trimlab::problems trimlab::datasets benchmark::benchmark gflags trimlab_warnings)
endforeach()
