# What the tests share. The HTTP client (Boost.Beast, TLS by OpenSSL) is compiled once here:
# a test file that includes Beast takes ~20 s more to compile.
find_package(OpenSSL REQUIRED)
add_library(epsqc_test_http STATIC http_client.cpp)
target_include_directories(epsqc_test_http PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(epsqc_test_http PUBLIC GTest::gtest nlohmann_json::nlohmann_json
                                      PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto)
# A real PostgreSQL server for the tests (postgres_server.hpp: initdb + pg_ctl of Debian's
# postgresql-15, libpq for its databases), and the run-wide one of the ctest fixture Postgres
# (postgres_ctl.cpp; test_postgres.hpp reads what it wrote in EPSQC_TEST_POSTGRES_STATE).
find_package(PkgConfig REQUIRED)
pkg_check_modules(EPSQC_TEST_LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_library(epsqc_test_postgres STATIC postgres_server.cpp)
target_include_directories(epsqc_test_postgres PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(epsqc_test_postgres PUBLIC PkgConfig::EPSQC_TEST_LIBPQ)
target_compile_definitions(epsqc_test_postgres
                           PUBLIC EPSQC_TEST_POSTGRES_STATE="${EPSQC_TEST_POSTGRES_STATE}")
add_executable(epsqc_test_postgres_ctl postgres_ctl.cpp)
target_link_libraries(epsqc_test_postgres_ctl PRIVATE epsqc_test_postgres)
