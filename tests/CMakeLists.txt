include(GoogleTest)
set(EPSQC_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)
# The benchmarks measure: they keep the build type's optimisation (-O3), unlike the test code.
if(EPSQC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
# The test code itself drives the pipeline, which is in the libraries (-O3 in the release build):
# -O1 here takes ~30 % off the compile of the gtest, Beast and JSON templates; -O0 in the
# sanitizer build (top CMakeLists.txt).
add_compile_options(${EPSQC_TEST_OPTIMIZE})
set(CMAKE_UNITY_BUILD ${EPSQC_SANITIZE})

# Unit and physics tests on the real pipeline (core library).
add_executable(epsqc_tests
  effects_test.cpp
  linear_exact_test.cpp
  model_test.cpp
  reference_test.cpp
  robustness_test.cpp
  signatures_test.cpp
  simulator_test.cpp
  trace_test.cpp
)
target_link_libraries(epsqc_tests PRIVATE epsqc_core GTest::gtest_main GTest::gmock)
target_precompile_headers(epsqc_tests PRIVATE <gtest/gtest.h> <nlohmann/json.hpp> <Eigen/Core>)
target_compile_definitions(epsqc_tests PRIVATE EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}"
                                               EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(epsqc_tests DISCOVERY_TIMEOUT 60)

# The stepping loop must not allocate: its own binary, which counts operator new.
add_executable(epsqc_alloc_tests alloc_test.cpp)
target_link_libraries(epsqc_alloc_tests PRIVATE epsqc_core GTest::gtest)
# Its own operator new and delete pair malloc and free; gcc's -O1 cannot see that and warns.
target_compile_options(epsqc_alloc_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-mismatched-new-delete>)
target_compile_definitions(epsqc_alloc_tests PRIVATE EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}"
                                                     EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(epsqc_alloc_tests DISCOVERY_TIMEOUT 60)

# The CLI as a user runs it: the real binary in a child process.
add_executable(epsqc_cli_tests cli_test.cpp)
target_link_libraries(epsqc_cli_tests PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json)
target_include_directories(epsqc_cli_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(epsqc_cli_tests PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>"
                                                     EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}"
                                                     EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(epsqc_cli_tests epsqc)
gtest_discover_tests(epsqc_cli_tests DISCOVERY_TIMEOUT 60)

if(EPSQC_BUILD_BENCHMARKS)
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
endif()

# The model lab on the real pipeline: synthetic units (tests/lab_util.hpp) through compare.
add_executable(epsqc_lab_tests check_test.cpp compare_test.cpp fit_test.cpp teach_in_test.cpp)
target_link_libraries(epsqc_lab_tests PRIVATE epsqc_core GTest::gtest_main)
target_precompile_headers(epsqc_lab_tests PRIVATE <gtest/gtest.h> <nlohmann/json.hpp> <Eigen/Core>)
target_compile_definitions(epsqc_lab_tests PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                   EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
gtest_discover_tests(epsqc_lab_tests DISCOVERY_TIMEOUT 60)

# COST: the tests that take tens of seconds (the diagnoses, the scorecard's units) start first,
# so a fresh clone's ctest (no timings recorded yet) does not end on one long test alone.
# The diagnosis on data with hidden effects: ~5 s a case in release, ~2 min under ASan+UBSan.
# The sanitizer build runs one case of the matrix (the same code path as every other) and the
# lab CLI tests that do not diagnose; the release build runs everything.
add_executable(epsqc_diagnose_tests diagnose_test.cpp)
target_link_libraries(epsqc_diagnose_tests PRIVATE epsqc_core GTest::gtest_main)
target_compile_definitions(epsqc_diagnose_tests PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                        EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
if(EPSQC_SANITIZE)
  set(EPSQC_DIAGNOSE_FILTER "EveryLibraryEffect/HiddenEffectTest.*/column_coulomb_small:DiagnoseTest.ADeadline*")
  set(EPSQC_LAB_CLI_FILTER "-LabCliTest.DiagnoseJson*:LabCliTest.ApplyBest*:LabCliTest.DiagnoseHtml*:LabCliTest.UntilAdequate*")
else()
  set(EPSQC_DIAGNOSE_FILTER "*")
  set(EPSQC_LAB_CLI_FILTER "*")
endif()
gtest_discover_tests(epsqc_diagnose_tests DISCOVERY_TIMEOUT 60 TEST_FILTER ${EPSQC_DIAGNOSE_FILTER}
                     PROPERTIES TIMEOUT 600 COST 50)

# `epsqc compare` as a user runs it, and its HTML report in a headless browser.
add_executable(epsqc_compare_cli_tests compare_cli_test.cpp)
target_link_libraries(epsqc_compare_cli_tests PRIVATE epsqc_core GTest::gtest_main)
target_compile_definitions(epsqc_compare_cli_tests PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>"
                                                           EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(epsqc_compare_cli_tests epsqc)
gtest_discover_tests(epsqc_compare_cli_tests DISCOVERY_TIMEOUT 60)

# `epsqc diagnose`, `fit` and `history` as a user runs them, and their HTML reports in a browser.
add_executable(epsqc_lab_cli_tests lab_cli_test.cpp)
target_link_libraries(epsqc_lab_cli_tests PRIVATE epsqc_core GTest::gtest_main)
target_compile_definitions(epsqc_lab_cli_tests PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>"
                                                       EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                       EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
add_dependencies(epsqc_lab_cli_tests epsqc)
gtest_discover_tests(epsqc_lab_cli_tests DISCOVERY_TIMEOUT 60 TEST_FILTER ${EPSQC_LAB_CLI_FILTER}
                     PROPERTIES TIMEOUT 300 COST 50)

# The db layer (db/) on :memory: and on files, and `epsqc token`/`epsqc backup` as a user runs
# them (the real binary in a child process).
add_executable(epsqc_db_tests db_test.cpp db_cli_test.cpp)
target_link_libraries(epsqc_db_tests PRIVATE epsqc_db GTest::gtest_main)
target_compile_definitions(epsqc_db_tests PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>"
                                                  EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(epsqc_db_tests epsqc)
gtest_discover_tests(epsqc_db_tests DISCOVERY_TIMEOUT 60)

# The daemon as stations and people meet it: `epsqc serve` in a child process on 127.0.0.1 with
# a temporary SQLite file, spoken to over real HTTP(S) with a Beast client.
find_package(OpenSSL REQUIRED)
add_executable(epsqc_server_tests server_test.cpp hostile_test.cpp)
target_link_libraries(epsqc_server_tests PRIVATE epsqc_core epsqc_db GTest::gtest_main Boost::headers
                                                 OpenSSL::SSL OpenSSL::Crypto)
target_compile_definitions(epsqc_server_tests PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>"
                                                      EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                      EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
add_dependencies(epsqc_server_tests epsqc)
if(EPSQC_SANITIZE)
  set(EPSQC_SERVER_FILTER "-ServerTest.ADiagnoseJob*")
else()
  set(EPSQC_SERVER_FILTER "*")
endif()
gtest_discover_tests(epsqc_server_tests DISCOVERY_TIMEOUT 60 TEST_FILTER ${EPSQC_SERVER_FILTER}
                     PROPERTIES TIMEOUT 300)

# The shift report (server/report/) and times (server/time/): ISO-8601 at the edges, IANA time
# zones against glibc, the shift calendar, the report's counts on a real SQLite store, and its
# page in a headless browser.
add_executable(epsqc_report_tests server/report/shift_calendar_test.cpp
                                  server/report/shift_report_test.cpp
                                  server/time/iso_time_test.cpp server/time/time_zone_test.cpp)
target_link_libraries(epsqc_report_tests PRIVATE epsqc_report epsqc_time epsqc_db GTest::gtest_main)
gtest_discover_tests(epsqc_report_tests DISCOVERY_TIMEOUT 60)
