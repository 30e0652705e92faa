# core: physics, numerics, traces and profiles. Knows nothing of HTTP or SQL. One concept per
# folder; a folder includes only those above it in this list:
#   common/   errors, number formatting, bounded JSON parsing
#   model/    parameters, units, excitations, the model, tolerance bands, the model history,
#             profiles (docs/model.md)
#   effects/  the effect interface, its registry, one file per library effect
#   trace/    a trace and its CSV codec
#   sim/      the right-hand side, the integrators and a simulation
#   ident/    measurements, evaluation, fits, screening: identification, shared by eol and lab
#   eol/      the end-of-line verdict (the bands against the model, check) and teach-in
#   lab/      signatures, compare, diagnose, the model history (docs/model-lab.md)
#   spc/      statistical process control of stored metrics: I-MR chart, run rules, Cp/Cpk
#             (docs/spc.md); depends on common/ only
# One arrow goes up: model/ builds its effects through the registry of effects/.
# The effects: the registry and one file per built-in effect, all compiled (a new effect is its
# file and one line in effects/registry.cpp, nothing here).
file(GLOB effect_sources CONFIGURE_DEPENDS effects/*.cpp)
add_library(epsqc_core STATIC
  common/bounded_json.cpp
  common/utf8.cpp
  model/units.cpp
  model/excitation.cpp
  model/model.cpp
  model/bands.cpp
  model/history.cpp
  model/profile.cpp
  ${effect_sources}
  trace/trace.cpp
  sim/dynamics.cpp
  sim/run.cpp
  sim/rk4.cpp
  sim/adaptive.cpp
  sim/simulator.cpp
  ident/measurements.cpp
  ident/evaluation.cpp
  ident/fit.cpp
  ident/fit_profile.cpp
  ident/screening.cpp
  eol/check.cpp
  eol/unit_verdict.cpp
  eol/unit_causes.cpp
  eol/teach_in.cpp
  lab/signatures.cpp
  lab/compare.cpp
  lab/history.cpp
  lab/diagnose.cpp
  spc/spc.cpp
  lab/overlay.cpp
)
target_include_directories(epsqc_core PUBLIC ${PROJECT_SOURCE_DIR})
# NLopt (Debian libnlopt-cxx-dev): the lab's bounded derivative-free local searches (BOBYQA).
find_package(NLopt REQUIRED CONFIG)
set(NLOPT_LIBRARIES NLopt::nlopt)
# fmt (Debian libfmt-dev): the text tables and messages of teach-in, fit, compare, diagnose, history.
find_package(fmt REQUIRED)
target_link_libraries(epsqc_core PUBLIC Eigen3::Eigen Boost::headers nlohmann_json::nlohmann_json
                                 PRIVATE muparser::muparser ${NLOPT_LIBRARIES} fmt::fmt)

# The headers almost every file of core parses: precompiled once, not 30 times (build time).
target_precompile_headers(epsqc_core PRIVATE <nlohmann/json.hpp> <Eigen/Core> <map> <string>
                                             <vector> <memory> <functional>)

# The libFuzzer build's coverage hooks (every comparison a call, -fsanitize=fuzzer-no-link) stay
# out of the integrators and the lab: no fuzz target steers through them, and there they made the
# sanitizer tests of the diagnosis 2x slower.
if(EPSQC_FUZZ)
  set_source_files_properties(sim/dynamics.cpp sim/run.cpp sim/rk4.cpp sim/adaptive.cpp
                              sim/simulator.cpp lab/compare.cpp lab/diagnose.cpp ident/evaluation.cpp
                              ident/fit.cpp ident/fit_profile.cpp lab/history.cpp ident/measurements.cpp
                              ident/screening.cpp lab/signatures.cpp
                              PROPERTIES COMPILE_OPTIONS
                              -fno-sanitize-coverage=inline-8bit-counters,indirect-calls,trace-cmp,pc-table)
endif()
