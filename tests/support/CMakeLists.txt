# What the tests share. The HTTP client (Boost.Beast, TLS by OpenSSL) is compiled once here:
# a test file that includes Beast takes ~20 s more to compile.
find_package(OpenSSL REQUIRED)
add_library(epsqc_test_http STATIC http_client.cpp)
target_include_directories(epsqc_test_http PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(epsqc_test_http PUBLIC GTest::gtest nlohmann_json::nlohmann_json
                                      PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto)
