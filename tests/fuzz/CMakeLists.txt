# libFuzzer targets (clang 16, built by the `debug` preset beside the tests: ASan + UBSan, the
# libraries instrumented with -fsanitize=fuzzer-no-link by the top CMakeLists.txt). Each reads bytes a station, a client or
# a file could send through one parser of epsqc and must never crash, leak or hang; bad input
# may only end as the parser's documented error. deploy/test.sh runs each for a bounded time
# from its seed corpus in tests/fuzz/corpus/NAME/ and replays tests/fuzz/regressions/NAME/.
foreach(target trace_csv submission profile expression http trace_codec)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${target} PRIVATE epsqc_core)
endforeach()
target_link_libraries(fuzz_submission PRIVATE epsqc_api)
target_link_libraries(fuzz_http PRIVATE epsqc_api)
target_link_libraries(fuzz_trace_codec PRIVATE epsqc_db)
target_compile_definitions(fuzz_http PRIVATE EPSQC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
