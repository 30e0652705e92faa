# The tests mirror the source tree: core/ (the physics and the lab on the real pipeline), db/
# (the store on real SQLite files), server/ (times, the shift calendar and report), e2e/ (the
# real `epsqc` binary in child processes: the CLI, the daemon over real HTTP(S), a headless
# browser), with support/ for what they share, bench/ (benchmarks, load and hostile tools, the
# scorecard) and fuzz/ (libFuzzer targets, sanitizer build).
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

# epsqc_add_test(<target> SOURCES <file>... LIBS <lib>... [RUNS_BINARY] [OWN_MAIN] [POSTGRES]
#                [FILTER <gtest filter>] [PROPERTIES <ctest properties>...])
# One GoogleTest executable whose tests ctest discovers. Every test knows the source tree
# (EPSQC_SOURCE_DIR) and the reference data (EPSQC_TEST_DATA_DIR); RUNS_BINARY: it runs the real
# `epsqc` (EPSQC_BINARY, built first); OWN_MAIN: the file has its own main(); POSTGRES: it uses
# the run's shared PostgreSQL server (support/test_postgres.hpp: TestPostgres(), FreshDatabase):
# linked with epsqc_test_postgres, each test case FIXTURES_REQUIRED Postgres (so do not pass
# another FIXTURES_REQUIRED in PROPERTIES: the last one would win).
function(epsqc_add_test target)
  cmake_parse_arguments(T "RUNS_BINARY;OWN_MAIN;POSTGRES" "FILTER" "SOURCES;LIBS;PROPERTIES" ${ARGN})
  if(T_POSTGRES)
    list(APPEND T_LIBS epsqc_test_postgres)
    list(APPEND T_PROPERTIES FIXTURES_REQUIRED Postgres)
  endif()
  add_executable(${target} ${T_SOURCES})
  if(T_OWN_MAIN)
    target_link_libraries(${target} PRIVATE ${T_LIBS} GTest::gtest)
  else()
    target_link_libraries(${target} PRIVATE ${T_LIBS} GTest::gtest_main)
  endif()
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${target} PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               EPSQC_TEST_DATA_DIR="${EPSQC_TEST_DATA_DIR}")
  if(T_RUNS_BINARY)
    target_compile_definitions(${target} PRIVATE EPSQC_BINARY="$<TARGET_FILE:epsqc>")
    add_dependencies(${target} epsqc)
  endif()
  if(NOT T_FILTER)
    set(T_FILTER "*")
  endif()
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 TEST_FILTER ${T_FILTER}
                       PROPERTIES ${T_PROPERTIES})
endfunction()

# One PostgreSQL server for the whole run (support/postgres_ctl.cpp), shared by the test
# processes of the POSTGRES tests: ctest runs PostgresStart before the first of them (also when
# -R selects only some) and PostgresStop after the last. A missing PostgreSQL fails
# PostgresStart, and ctest then reports the tests that need it as not run: a failure, not a skip.
set(EPSQC_TEST_POSTGRES_STATE ${CMAKE_CURRENT_BINARY_DIR}/postgres)
add_subdirectory(support)
add_test(NAME PostgresStart COMMAND epsqc_test_postgres_ctl start ${EPSQC_TEST_POSTGRES_STATE})
add_test(NAME PostgresStop COMMAND epsqc_test_postgres_ctl stop ${EPSQC_TEST_POSTGRES_STATE})
set_tests_properties(PostgresStart PROPERTIES FIXTURES_SETUP Postgres TIMEOUT 180)
set_tests_properties(PostgresStop PROPERTIES FIXTURES_CLEANUP Postgres TIMEOUT 180)
add_subdirectory(core)
add_subdirectory(db)
add_subdirectory(server)
add_subdirectory(e2e)

# The console in a real browser (tests/browser/console.test.mjs): Debian's chromium driven by
# puppeteer-core, axe-core's checks, screenshots of every page in build/<preset>/tests/browser/
# screens. In the release build only: its daemon's diagnosis under the sanitizers would take
# minutes, and the daemon's hostile-input tests already run there. A missing chromium, node or
# driver fails it.
if(NOT EPSQC_SANITIZE)
  find_program(EPSQC_NODE node REQUIRED)
  add_test(NAME BrowserConsole
           COMMAND ${EPSQC_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/console.test.mjs
                   --epsqc $<TARGET_FILE:epsqc> --source ${PROJECT_SOURCE_DIR}
                   --out ${CMAKE_CURRENT_BINARY_DIR}/browser/screens)
  # Its daemon runs the diagnosis on both cores: nothing else at the same time.
  set_tests_properties(BrowserConsole PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()
