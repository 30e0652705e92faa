# core: physics, numerics, traces and profiles. Knows nothing of HTTP or SQL.
add_library(epsqc_core STATIC
  bounded_json.cpp
  check.cpp
  effect_registry.cpp
  effects/coulomb.cpp
  effects/expression.cpp
  effects/load_dependent_friction.cpp
  effects/lugre_worm.cpp
  effects/motor_cogging.cpp
  effects/rack_backlash.cpp
  effects/sensors.cpp
  excitation.cpp
  lab/compare.cpp
  lab/diagnose.cpp
  lab/evaluation.cpp
  lab/fit.cpp
  lab/fit_profile.cpp
  lab/history.cpp
  lab/measurements.cpp
  lab/screening.cpp
  lab/signatures.cpp
  model.cpp
  profile.cpp
  simulator.cpp
  teach_in.cpp
  trace.cpp
  units.cpp
)
target_include_directories(epsqc_core PUBLIC ${PROJECT_SOURCE_DIR})
# NLopt (Debian libnlopt-cxx-dev): the lab's bounded derivative-free local searches (BOBYQA).
find_package(NLopt REQUIRED CONFIG)
set(NLOPT_LIBRARIES NLopt::nlopt)
target_link_libraries(epsqc_core PUBLIC Eigen3::Eigen Boost::headers nlohmann_json::nlohmann_json
                                 PRIVATE muparser::muparser ${NLOPT_LIBRARIES})

# The headers almost every file of core parses: precompiled once, not 30 times (build time).
target_precompile_headers(epsqc_core PRIVATE <nlohmann/json.hpp> <Eigen/Core> <map> <string>
                                             <vector> <memory> <functional>)

# The libFuzzer build's coverage hooks (every comparison a call, -fsanitize=fuzzer-no-link) stay
# out of the integrators and the lab: no fuzz target steers through them, and there they made the
# sanitizer tests of the diagnosis 2x slower.
if(EPSQC_FUZZ)
  set_source_files_properties(simulator.cpp lab/compare.cpp lab/diagnose.cpp lab/evaluation.cpp
                              lab/fit.cpp lab/fit_profile.cpp lab/history.cpp lab/measurements.cpp
                              lab/screening.cpp lab/signatures.cpp
                              PROPERTIES COMPILE_OPTIONS
                              -fno-sanitize-coverage=inline-8bit-counters,indirect-calls,trace-cmp,pc-table)
endif()
