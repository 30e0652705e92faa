#pragma once
/// Parsing untrusted JSON (a station's submission, a profile draft, a lab job, a file) without
/// ever building a document deeper or larger than its use can need. The limits are checked
/// while nlohmann's parser runs (its parser callback sees every container and value as it is
/// opened), so a body nested 10^6 deep stops at level 33 having built 32 levels: no recursive
/// copy, dump or destruction of the untrusted value ever runs, and the error copies nothing of
/// it.

#include <cstddef>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <string_view>

namespace epsqc {

/// How deep and how large an untrusted JSON document may be.
struct JsonLimits {
  /// Arrays and objects nested in each other (the document itself is level 1). A submission
  /// needs 3 ({"channels": {"t": [...]}}), a profile 6.
  int max_depth = 32;
  /// Values in the whole document: every number, string, literal, array and object (keys not
  /// counted). Bounds the parsed document's memory (~16 bytes a value, plus its strings).
  std::size_t max_values = 100000;
  /// Bytes of one string or key.
  std::size_t max_string = 64 * 1024;
};

/// The document is well-formed as far as it was read but exceeds a limit of JsonLimits.
/// `field()` is the path of the place where it did ("channels.t", "" for the top level).
class JsonLimitError : public std::runtime_error {
 public:
  JsonLimitError(std::string field, std::string problem)
      : std::runtime_error((field.empty() ? std::string("the document") : "field " + field) + ": " +
                           problem),
        field_(std::move(field)),
        problem_(std::move(problem)) {}
  const std::string& field() const { return field_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string field_, problem_;
};

/// Parses `text` within `limits`. Throws nlohmann::json::parse_error (malformed, with its byte
/// offset) or JsonLimitError (too deep, too many values, a string too long).
nlohmann::json ParseBoundedJson(std::string_view text, const JsonLimits& limits = {});

}  // namespace epsqc
