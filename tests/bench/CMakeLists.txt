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

# epsqc_bombs: the worst request of each hostile class against a running `epsqc serve`, with
# its answer time, /healthz meanwhile and the daemon's peak RSS (deploy/bombs.sh runs it).
find_package(Boost REQUIRED)
add_executable(epsqc_bombs bombs.cpp)
target_link_libraries(epsqc_bombs PRIVATE epsqc_core CLI11::CLI11 Threads::Threads Boost::headers)
target_compile_definitions(epsqc_bombs PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# epsqc_scorecard: the diagnosis on a randomized, seeded matrix of synthetic units, judged
# against the hidden truth (docs/scorecard.md). A benchmark tool: it reports times, never asserts
# them; tests/CMakeLists.txt runs its ci subset.
add_executable(epsqc_scorecard scorecard.cpp)
target_link_libraries(epsqc_scorecard PRIVATE epsqc_core CLI11::CLI11)
target_compile_definitions(epsqc_scorecard PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                   EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
