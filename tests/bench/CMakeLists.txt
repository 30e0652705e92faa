find_package(benchmark REQUIRED)
add_executable(epsqc_bench check_bench.cpp lab_bench.cpp simulate_bench.cpp)
target_link_libraries(epsqc_bench PRIVATE epsqc_core benchmark::benchmark)
target_compile_definitions(epsqc_bench PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
