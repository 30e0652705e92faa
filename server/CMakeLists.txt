# server: the epsqc executable (CLI now, the daemon later); wires core (and db) together.
find_package(CLI11 REQUIRED)
add_executable(epsqc cli/main.cpp cli/lab.cpp cli/simulate.cpp)
target_link_libraries(epsqc PRIVATE epsqc_core CLI11::CLI11)
set_target_properties(epsqc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
