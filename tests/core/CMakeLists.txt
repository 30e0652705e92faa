# core/ on the real pipeline: the model, the effects, traces, the simulator against independent
# references, identification, the EOL verdict and the lab (synthetic units: support/lab_util.hpp).
epsqc_add_test(epsqc_tests
  SOURCES model/model_test.cpp effects/effects_test.cpp trace/trace_test.cpp robustness_test.cpp
          sim/simulator_test.cpp sim/reference_test.cpp sim/linear_exact_test.cpp
          lab/signatures_test.cpp
  LIBS epsqc_core GTest::gmock)
target_precompile_headers(epsqc_tests PRIVATE <gtest/gtest.h> <nlohmann/json.hpp> <Eigen/Core>)

# The stepping loop must not allocate: its own binary, which counts operator new.
epsqc_add_test(epsqc_alloc_tests SOURCES sim/alloc_test.cpp LIBS epsqc_core OWN_MAIN)
# Its own operator new and delete pair malloc and free; gcc's -O1 cannot see that and warns.
target_compile_options(epsqc_alloc_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-mismatched-new-delete>)

# Identification, the EOL check and teach-in, compare and its overlays, on synthetic units.
epsqc_add_test(epsqc_lab_tests
  SOURCES ident/fit_test.cpp eol/check_test.cpp eol/teach_in_test.cpp eol/envelope_view_test.cpp
          eol/unit_verdict_test.cpp eol/unit_causes_test.cpp
          lab/compare_test.cpp lab/overlay_test.cpp
  LIBS epsqc_core)
target_precompile_headers(epsqc_lab_tests PRIVATE <gtest/gtest.h> <nlohmann/json.hpp> <Eigen/Core>)

# COST: the tests that take tens of seconds (the diagnoses, the scorecard's units) start first,
# so a fresh clone's ctest (no timings recorded yet) does not end on one long test alone.
# The diagnosis on data with hidden effects: ~5 s a case in release, ~2 min under ASan+UBSan.
# The sanitizer build runs one case of the matrix (the same code path as every other); the
# release build runs everything.
if(EPSQC_SANITIZE)
  set(filter "EveryLibraryEffect/HiddenEffectTest.*/column_coulomb_small:DiagnoseTest.ADeadline*")
else()
  set(filter "*")
endif()
epsqc_add_test(epsqc_diagnose_tests SOURCES lab/diagnose_test.cpp LIBS epsqc_core
               FILTER ${filter} PROPERTIES TIMEOUT 600 COST 50)

# Statistical process control (core/spc): the run rules, the I-MR limits, the capability.
epsqc_add_test(epsqc_spc_tests SOURCES spc/spc_test.cpp LIBS epsqc_core)
