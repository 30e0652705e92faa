#pragma once
/// The request and response types of the API: Beast's HTTP messages with string bodies. The API
/// is a pure function from a Request to a Response (App::Handle); only server/http/ touches
/// sockets, so every route is testable without a network.

#include <boost/beast/http.hpp>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace epsqc::api {

namespace http = boost::beast::http;
using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

/// Beast (Boost 1.74) has its own string_view; this one is the standard one.
inline std::string_view Sv(boost::beast::string_view s) { return {s.data(), s.size()}; }
/// A header of a message, as std::string_view (empty if absent).
template <class Message>
std::string_view Header(const Message& m, http::field f) {
  return Sv(m[f]);
}
/// A header by name (one Beast has no field constant for, e.g. Sec-Fetch-Site).
template <class Message>
std::string_view Header(const Message& m, std::string_view name) {
  return Sv(m[boost::beast::string_view(name.data(), name.size())]);
}

/// An error the API answers with `{"error": {"code", "message", "field"}}` and `status`.
/// `code` is a stable machine-readable word ("invalid_trace", "unknown_profile"), `field` the
/// JSON field, query parameter or CSV location at fault (empty if none).
class ApiError : public std::runtime_error {
 public:
  ApiError(http::status status, std::string code, const std::string& message,
           std::string field = "")
      : std::runtime_error(message),
        status_(status),
        code_(std::move(code)),
        field_(std::move(field)) {}
  http::status status() const { return status_; }
  const std::string& code() const { return code_; }
  const std::string& field() const { return field_; }
  /// The answer also says `Retry-After: seconds` (a 429 or 503 the client should retry).
  ApiError& RetryAfter(int seconds) {
    retry_after_ = seconds;
    return *this;
  }
  int retry_after() const { return retry_after_; }

 private:
  http::status status_;
  std::string code_, field_;
  int retry_after_ = 0;
};

/// The query string of a target, decoded (`a=1&b=x%20y`); a repeated key keeps its last value.
/// Throws ApiError 400 for a malformed percent escape.
std::map<std::string, std::string> ParseQuery(std::string_view target);
/// The path of a target, without the query string.
std::string_view PathOf(std::string_view target);
/// Decodes %XX escapes (and '+' as a space if `plus_is_space`); nothing on a malformed escape.
std::optional<std::string> PercentDecode(std::string_view text, bool plus_is_space);

}  // namespace epsqc::api
