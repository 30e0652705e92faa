# server: the epsqc executable (CLI now, the daemon later); wires core (and db) together.
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)  # Debian libfmt-dev: the report tables and numbers
add_compile_options(${EPSQC_IO_OPTIMIZE})  # -O0 in the sanitizer build (top CMakeLists.txt)
set(CMAKE_UNITY_BUILD ${EPSQC_SANITIZE})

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

# The plant console (server/web/console/: its page, script and style; uPlot from npm), embedded
# the same way: GET / and /console/NAME serve them (server/api/routes/console.cpp).
set(EPSQC_CONSOLE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/web/console)
set(EPSQC_CONSOLE_FILES
  "index.html|${EPSQC_CONSOLE_DIR}/index.html"
  "app.js|${EPSQC_CONSOLE_DIR}/app.js"
  "app.css|${EPSQC_CONSOLE_DIR}/app.css"
  "uplot.js|${EPSQC_UPLOT_JS}"
  "uplot.css|${EPSQC_UPLOT_CSS}")
set(EPSQC_CONSOLE_DEPENDS)
foreach(entry ${EPSQC_CONSOLE_FILES})
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 1 path)
  list(APPEND EPSQC_CONSOLE_DEPENDS ${path})
endforeach()
set(EPSQC_CONSOLE_CPP ${CMAKE_CURRENT_BINARY_DIR}/console_assets.cpp)
add_custom_command(
  OUTPUT ${EPSQC_CONSOLE_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EPSQC_CONSOLE_CPP} "-DFILES=${EPSQC_CONSOLE_FILES}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/report/embed_console.cmake
  DEPENDS ${EPSQC_CONSOLE_DEPENDS} ${CMAKE_CURRENT_SOURCE_DIR}/report/embed_console.cmake
  COMMENT "Embedding the console's files"
  VERBATIM)

# time: ISO-8601 times at the edges and IANA time zones (Howard Hinnant's date, reading the
# system's tzdata). zone_rules.cpp is the one file that includes date's headers and is compiled
# as C++17: date 3.0.1's POSIX-rule zone (ptz.h) does not compile as C++20 (server/time/
# zone_rules.hpp).
find_package(date REQUIRED CONFIG)
add_library(epsqc_time STATIC time/iso_time.cpp time/time_zone.cpp time/zone_rules.cpp)
target_link_libraries(epsqc_time PUBLIC epsqc_core PRIVATE date::date-tz)
set_source_files_properties(time/zone_rules.cpp PROPERTIES COMPILE_OPTIONS -std=c++17
                                                           SKIP_UNITY_BUILD_INCLUSION ON)

# report: self-contained HTML documents (sections, tables, uPlot charts); knows no CLI.
# The shift report (calendar, counts, page) and its exports (CSV, Q-DAS DFQ) also read the db
# layer's result rows (db::ResultRow) and the plant's time zone.
add_library(epsqc_report STATIC report/html.cpp report/compare_report.cpp report/lab_report.cpp
                                report/shift_calendar.cpp report/shift_report.cpp
                                report/shift_page.cpp report/shift_export.cpp
                                report/console_assets.cpp ${EPSQC_ASSETS_CPP} ${EPSQC_CONSOLE_CPP})
target_link_libraries(epsqc_report PUBLIC epsqc_core epsqc_db epsqc_time PRIVATE fmt::fmt)

# api: the HTTP API as a pure function from request to response (routes, roles, errors,
# metrics, lab jobs); knows no socket. http: the Beast/Asio server around it.
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)  # TLS (Asio SSL)
add_library(epsqc_api STATIC
  api/app.cpp
  api/benchmark_cache.cpp
  api/http_types.cpp
  api/lab_jobs.cpp
  api/reevaluation.cpp
  api/metrics.cpp
  api/routes/console.cpp
  api/routes/lab.cpp
  api/routes/measurements.cpp
  api/routes/operations.cpp
  api/routes/profiles.cpp
  api/routes/reports.cpp
  api/routes/spc.cpp
  api/submission.cpp
  api/unit_causes.cpp
)
target_link_libraries(epsqc_api PUBLIC epsqc_core epsqc_db epsqc_report epsqc_time Boost::headers
                                       Threads::Threads)
# Its route files each define Submit, List, ... in an anonymous namespace: no unity build.
set_target_properties(epsqc_api PROPERTIES UNITY_BUILD OFF)
# Beast and nlohmann_json dominate every route file's compile: precompiled once per target.
target_precompile_headers(epsqc_api PRIVATE <boost/beast/http.hpp> <nlohmann/json.hpp>
                                            <map> <string> <vector> <memory>)
target_precompile_headers(epsqc_report PRIVATE <nlohmann/json.hpp> <map> <string> <vector>)

# The default profile, embedded so `epsqc serve` can seed an empty database anywhere.
set(EPSQC_DEFAULT_PROFILE ${PROJECT_SOURCE_DIR}/profiles/sp-eps-paper.json)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${EPSQC_DEFAULT_PROFILE})
file(READ ${EPSQC_DEFAULT_PROFILE} EPSQC_DEFAULT_PROFILE_TEXT)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/default_profile.cpp.in
     "namespace epsqc::cli {\nextern const char* const kDefaultProfileJson;\n"
     "const char* const kDefaultProfileJson = R\"epsqc_profile(@EPSQC_DEFAULT_PROFILE_TEXT@)epsqc_profile\";\n}\n")
configure_file(${CMAKE_CURRENT_BINARY_DIR}/default_profile.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/default_profile.cpp @ONLY)

add_executable(epsqc cli/main.cpp cli/serve.cpp http/server.cpp
               ${CMAKE_CURRENT_BINARY_DIR}/default_profile.cpp cli/check.cpp cli/compare.cpp cli/db_commands.cpp cli/lab.cpp cli/migrate.cpp cli/simulate.cpp cli/teach_in.cpp)
target_link_libraries(epsqc PRIVATE epsqc_core epsqc_db epsqc_report epsqc_api CLI11::CLI11
                                    OpenSSL::SSL OpenSSL::Crypto)
target_precompile_headers(epsqc PRIVATE <CLI/CLI.hpp> <nlohmann/json.hpp> <map> <string> <vector>)
set_target_properties(epsqc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
