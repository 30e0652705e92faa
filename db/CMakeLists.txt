# db: SQLite or PostgreSQL storage (profiles, measurements, results, tokens, audit log). Knows nothing of HTTP;
# uses core/ only for Trace.
find_package(SQLite3 REQUIRED)
add_compile_options(${EPSQC_IO_OPTIMIZE})  # -O0 in the sanitizer build (top CMakeLists.txt)
set(CMAKE_UNITY_BUILD ${EPSQC_SANITIZE})
find_package(OpenSSL REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)  # Debian libpq-dev: the PostgreSQL backend
find_package(ZLIB REQUIRED)  # trace_codec.cpp: deflate of stored traces (zlib1g-dev)

add_library(epsqc_db STATIC copy.cpp crypto.cpp database.cpp jobs.cpp postgres.cpp schema.cpp
                            sqlite.cpp store.cpp trace_codec.cpp units.cpp)
target_link_libraries(epsqc_db PUBLIC epsqc_core nlohmann_json::nlohmann_json
                               PRIVATE SQLite::SQLite3 PkgConfig::LIBPQ OpenSSL::Crypto ZLIB::ZLIB)
