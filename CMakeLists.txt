cmake_minimum_required(VERSION 3.25)
project(epsqc VERSION 0.1.0 LANGUAGES CXX)

# epsqc: end-of-line quality checker for electric power steering units.
# Layout: core/ (physics, numerics, traces; no HTTP, no SQL), db/ (SQLite), server/ (the
# epsqc executable: CLI and daemon, wiring core and db), tests/, profiles/, deploy/.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(EPSQC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(EPSQC_BUILD_TESTS "Build the test suite" ON)
option(EPSQC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(EPSQC_FUZZ "Also build the libFuzzer targets of tests/fuzz/ (clang; implies EPSQC_SANITIZE)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

add_compile_options(-Wall -Wextra -Wpedantic)
if(EPSQC_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "EPSQC_FUZZ needs clang (libFuzzer): the debug preset uses clang++-16")
  endif()
  set(EPSQC_SANITIZE ON)
endif()
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  # Boost 1.74's Asio looks for co_await on clang only through libc++'s <experimental/coroutine>;
  # clang 16 has C++20 coroutines and libstdc++ 12 their <coroutine>, which Asio then uses
  # (BOOST_ASIO_HAS_STD_COROUTINE, found through __GNUC__).
  add_compile_definitions(BOOST_ASIO_HAS_CO_AWAIT=1)
endif()
if(EPSQC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(EPSQC_SANITIZE_BUILD)  # fewer fixed-size kernels (core/sim/state_count.hpp)
endif()

# The sanitizer build keeps the preset's -O1 for core/ (the simulations and fits the tests run
# would be ~10x slower at -O0) and compiles the I/O code of db/, server/ and tests/ at -O0:
# ASan and UBSan check every access either way, and -O0 halves the compile of the Beast,
# Asio-coroutine and JSON templates that dominate the CI's build time. Those directories are
# also unity builds there (set(CMAKE_UNITY_BUILD ${EPSQC_SANITIZE}) in each): a JSON or Beast
# template is compiled once per batch of files, not once per file. The release build stays one
# file at a time, so a missing include or a clash of file-local names still fails there.
if(EPSQC_FUZZ)
  # Every object is instrumented for libFuzzer's coverage; only tests/fuzz/'s targets link its
  # main (-fsanitize=fuzzer). Elsewhere the sanitizer runtime's weak hooks take the counters.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

set(EPSQC_IO_OPTIMIZE "")
set(EPSQC_TEST_OPTIMIZE "")
if(EPSQC_SANITIZE)
  set(EPSQC_IO_OPTIMIZE -O0)
  set(EPSQC_TEST_OPTIMIZE -O0)
elseif(CMAKE_BUILD_TYPE STREQUAL "Release")
  set(EPSQC_TEST_OPTIMIZE -O1)  # tests/CMakeLists.txt: the test code, not what it tests
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(muparser REQUIRED)

add_subdirectory(core)
add_subdirectory(db)
add_subdirectory(server)

if(EPSQC_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(EPSQC_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
