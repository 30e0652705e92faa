// A station's JSON submission (server/api/submission.cpp) on arbitrary bytes: a submission or
// an ApiError naming the field, nothing else (the first byte picks JSON or CSV).
#include <cstddef>
#include <cstdint>
#include <string>

#include "server/api/http_types.hpp"
#include "server/api/submission.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  epsqc::api::Request request{boost::beast::http::verb::post, "/api/v1/measurements", 11};
  request.set(boost::beast::http::field::content_type,
              data[0] % 2 ? "text/csv" : "application/json");
  request.body().assign(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    const epsqc::api::Submission s = epsqc::api::ParseSubmission(request);
    if (s.serial.empty() || s.trace.columns.empty()) __builtin_trap();
  } catch (const epsqc::api::ApiError&) {
  }
  return 0;
}
