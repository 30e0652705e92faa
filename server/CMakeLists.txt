# server: the epsqc executable (CLI now, the daemon later); wires core (and db) together.
find_package(CLI11 REQUIRED)

# Web assets (uPlot) from npm, embedded into the binary so HTML reports open offline.
set(EPSQC_UPLOT_DIR ${CMAKE_CURRENT_SOURCE_DIR}/web/node_modules/uplot/dist)
set(EPSQC_UPLOT_JS ${EPSQC_UPLOT_DIR}/uPlot.iife.min.js)
set(EPSQC_UPLOT_CSS ${EPSQC_UPLOT_DIR}/uPlot.min.css)
foreach(asset ${EPSQC_UPLOT_JS} ${EPSQC_UPLOT_CSS})
  if(NOT EXISTS ${asset})
    message(FATAL_ERROR "${asset} is missing: the web assets are not installed. "
                        "Run deploy/setup.sh (it runs npm ci in server/web).")
  endif()
endforeach()
set(EPSQC_ASSETS_CPP ${CMAKE_CURRENT_BINARY_DIR}/report_assets.cpp)
add_custom_command(
  OUTPUT ${EPSQC_ASSETS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EPSQC_ASSETS_CPP} -DJS=${EPSQC_UPLOT_JS}
          -DCSS=${EPSQC_UPLOT_CSS} -P ${CMAKE_CURRENT_SOURCE_DIR}/report/embed_assets.cmake
  DEPENDS ${EPSQC_UPLOT_JS} ${EPSQC_UPLOT_CSS} ${CMAKE_CURRENT_SOURCE_DIR}/report/embed_assets.cmake
  COMMENT "Embedding uPlot into the report library"
  VERBATIM)

# report: self-contained HTML documents (sections, tables, uPlot charts); knows no CLI.
add_library(epsqc_report STATIC report/html.cpp report/compare_report.cpp report/lab_report.cpp ${EPSQC_ASSETS_CPP})
target_link_libraries(epsqc_report PUBLIC epsqc_core)

add_executable(epsqc cli/main.cpp cli/check.cpp cli/compare.cpp cli/db_commands.cpp cli/lab.cpp cli/simulate.cpp cli/teach_in.cpp)
target_link_libraries(epsqc PRIVATE epsqc_core epsqc_db epsqc_report CLI11::CLI11)
set_target_properties(epsqc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
