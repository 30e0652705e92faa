find_package(benchmark REQUIRED)
add_executable(epsqc_bench check_bench.cpp lab_bench.cpp simulate_bench.cpp)
target_link_libraries(epsqc_bench PRIVATE epsqc_core benchmark::benchmark)
target_compile_definitions(epsqc_bench PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               EPSQC_BINARY="$<TARGET_FILE:epsqc>")
add_dependencies(epsqc_bench epsqc)  # BM_SimulateChirpProcess runs the real binary

# epsqc_units_bench: the units search (Store::SearchUnits) on a real SQLite file of 100 000
# units, one page per search (README.md, Speed).
add_executable(epsqc_units_bench units_bench.cpp)
target_link_libraries(epsqc_units_bench PRIVATE epsqc_db benchmark::benchmark)

# epsqc_trace_codec_bench: encode/decode speed and blob sizes of the stored trace encodings
# (db/trace_codec.hpp) on the paper profile's chirp and pulse as a station sends them.
add_executable(epsqc_trace_codec_bench trace_codec_bench.cpp)
target_link_libraries(epsqc_trace_codec_bench PRIVATE epsqc_db benchmark::benchmark)
target_compile_definitions(epsqc_trace_codec_bench PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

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
# them; its ci subset and the units it once got wrong are ctests (below).
add_executable(epsqc_scorecard scorecard.cpp)
target_link_libraries(epsqc_scorecard PRIVATE epsqc_core CLI11::CLI11)
target_compile_definitions(epsqc_scorecard PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                   EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")

# The diagnosis scorecard's ci subset (docs/scorecard.md): the first unit of each class at a
# fixed seed, judged against the hidden truth; passes only if every unit is right. Seed 1's
# outside unit is one the library cannot stand in for (a rack centring spring), so all five
# classes are judged. Alone (RUN_SERIAL) and with a generous deadline: what it tests is the
# answer, not the time (times are the scorecard's report, never asserted).
add_test(NAME ScorecardCiSubset
         COMMAND epsqc_scorecard --seed 1 --subset ci --deadline 120 --unit-timeout 500)
set_tests_properties(ScorecardCiSubset PROPERTIES RUN_SERIAL TRUE TIMEOUT 1500 COST 100)
# Units the full scorecard diagnosed wrong until a fix made them right, kept as they were
# drawn (docs/scorecard.md), each a ctest ScorecardFoundUnits<seed>: the units at that seed,
# judged like the ci subset.
function(epsqc_found_units seed)
  add_test(NAME ScorecardFoundUnits${seed}
           COMMAND epsqc_scorecard --seed ${seed} --unit ${ARGN} --deadline 120
                   --unit-timeout 500)
  set_tests_properties(ScorecardFoundUnits${seed} PROPERTIES TIMEOUT 1500 COST 100)
endfunction()
# A column friction with a wide backlash whose look-ahead pair was ranked by a stale chi2
# (seed 4711), a cogging torque on a load-dependent friction whose joint refit stopped at
# 1.37x the noise (seed 6021 pair-01), and two weak cogging torques (0.67 and 0.71 mN*m, order
# 7) whose phase wells the scans stepped over, found at orders 14 and 9 until the phase
# continuation (seed 6021 single-05, seed 9004).
epsqc_found_units(4711 pair-03)
epsqc_found_units(6021 pair-01 single-05)
epsqc_found_units(9004 single-14)
# Pairs whose round 1 read `unexplained` until the look-ahead searched again under the held
# second (docs/model-lab.md): a weak cogging under a load-dependent friction (the cogging's
# order searched again, pair-01) and under a theta_sw gain (the gain, a first, fitted again
# under the held cogging, pair-08), seed 8128; a strong cogging on a rack friction (the
# second's full order search on top of the first), seed 9006.
epsqc_found_units(8128 pair-01 pair-08)
epsqc_found_units(9006 pair-12)
# Wide backlash gaps whose whole-test chi2 is a comb in b (the continuation's dense scan from
# the last valley, docs/model-lab.md): alone (seed 9005 single-33, left on a tooth at 1.27x),
# and with a rack friction or a theta_sw gain, found first (seed 9007 pair-03, pair-12: the
# look-ahead fits the candidate that explains most of the early part too).
epsqc_found_units(9005 single-33)
epsqc_found_units(9007 pair-03 pair-12)
# A narrow backlash fitted 6.5 % low without a small theta_sw gain, which on top of it stayed
# at 3x the noise until the held dead zone's continuation ran again (seed 9008 pair-01).
epsqc_found_units(9008 pair-01)
