find_package(benchmark REQUIRED)
add_executable(epsqc_bench check_bench.cpp lab_bench.cpp simulate_bench.cpp)
target_link_libraries(epsqc_bench PRIVATE epsqc_core benchmark::benchmark)
target_compile_definitions(epsqc_bench PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# epsqc_load: N keep-alive connections sending station submissions to a running `epsqc serve`
# (deploy/load.sh runs it end to end). A client only: it links core for the trace reader.
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
add_executable(epsqc_load load.cpp)
target_link_libraries(epsqc_load PRIVATE epsqc_core CLI11::CLI11 Threads::Threads)
