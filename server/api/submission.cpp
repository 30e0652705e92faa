#include "server/api/submission.hpp"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/common/bounded_json.hpp"
#include "core/common/error.hpp"
#include "core/common/text.hpp"
#include "core/model/profile.hpp"
#include "core/model/units.hpp"
#include "server/api/app.hpp"

namespace epsqc::api {
namespace {

using nlohmann::json;

[[noreturn]] void Invalid(const std::string& field, const std::string& message) {
  throw ApiError(http::status::unprocessable_entity, "invalid_trace", field + ": " + message,
                 field);
}

// Identifiers end up in file names, reports and logs: printable, no control characters, short.
void CheckIdentifier(const std::string& field, const std::string& value, bool required) {
  if (value.empty()) {
    if (required) Invalid(field, "is required (a non-empty string)");
    return;
  }
  if (value.size() > 128) Invalid(field, "is longer than 128 characters");
  if (const auto at = FindControlCharacter(value); at != std::string::npos) {
    Invalid(field, ControlCharacterProblem(value, at));
  }
}

std::string StringField(const json& body, const std::string& name, bool required) {
  if (!body.contains(name) || body[name].is_null()) {
    if (required) Invalid(name, "is required (a non-empty string)");
    return "";
  }
  if (!body[name].is_string()) Invalid(name, "must be a string");
  const std::string value = body[name].get<std::string>();
  CheckIdentifier(name, value, required);
  return value;
}

void Finish(Submission& s) {
  if (s.line.empty()) s.line = LineOfStation(s.station);
  s.trace.set_meta("test", s.test);
  s.trace.set_meta("serial", s.serial);
  s.trace.set_meta("station", s.station);
  s.trace.set_meta("profile", s.profile);
  s.trace.set_meta("line", s.line);
}

// JSON has no NaN or Infinity, but many JSON writers (Python's json.dumps among them) emit
// them bare. Quoting them lets the validation below name the sample (422) instead of the
// parser failing on the whole body (400). Only tokens outside strings are touched.
std::optional<std::string> QuoteNonFinite(const std::string& body) {
  std::string out;
  bool in_string = false, changed = false;
  for (std::size_t i = 0; i < body.size(); ++i) {
    const char c = body[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < body.size()) {
        out += body[++i];
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') in_string = true;
    bool quoted = false;
    for (const std::string_view token : {"-Infinity", "Infinity", "NaN"}) {
      if (!quoted && body.compare(i, token.size(), token) == 0) {
        out.append("\"").append(token).append("\"");
        i += token.size() - 1;
        quoted = changed = true;
      }
    }
    if (!quoted) out += c;
  }
  if (!changed) return std::nullopt;
  return out;
}

// The shape of a submission: {"channels": {"t": [...], ...}} is 3 levels deep, and its
// samples are at most kMaxSamplesPerTest a channel; room for 6 channels (t, T_in, T_tb,
// theta_sw and two more) and the metadata. The parsed document stays under ~40 MB.
constexpr JsonLimits kSubmissionJsonLimits{
    .max_depth = 8, .max_values = 6 * kMaxSamplesPerTest + 1000, .max_string = 4096};

[[noreturn]] void TooComplex(const JsonLimitError& e) {
  throw ApiError(http::status::bad_request, "json_limit", e.what(),
                 e.field().empty() ? "body" : e.field());
}

Submission FromJson(const Request& request) {
  json body;
  try {
    body = ParseBoundedJson(request.body(), kSubmissionJsonLimits);
  } catch (const JsonLimitError& e) {
    TooComplex(e);
  } catch (const json::parse_error& e) {
    const auto quoted = QuoteNonFinite(request.body());
    if (quoted && json::accept(*quoted)) {
      try {
        body = ParseBoundedJson(*quoted, kSubmissionJsonLimits);
      } catch (const JsonLimitError& limit) {
        TooComplex(limit);
      }
    } else {
      throw ApiError(http::status::bad_request, "malformed_json",
                     std::string("the body is not valid JSON: ") + e.what(), "body");
    }
  }
  if (!body.is_object()) {
    throw ApiError(http::status::bad_request, "malformed_json", "the body must be a JSON object",
                   "body");
  }
  Submission s;
  s.serial = StringField(body, "serial", true);
  s.station = StringField(body, "station", true);
  s.profile = StringField(body, "profile", true);
  s.test = StringField(body, "test", true);
  s.line = StringField(body, "line", false);
  if (const std::string key = StringField(body, "idempotency_key", false); !key.empty()) {
    s.idempotency_key = key;
  }
  if (const std::string at = StringField(body, "measured_at", false); !at.empty()) {
    s.measured_at = times::ParseIsoTime(at);
    if (!s.measured_at) {
      Invalid("measured_at",
              "'" + at + "' is not an ISO-8601 time with a zone, e.g. " + "2026-12-14T07:12:00Z");
    }
  }
  // A reference, never a copy of an untrusted value (the ternary with a temporary would copy).
  static const json kNoUnits = json::object();
  const json& units = body.contains("units") ? body["units"] : kNoUnits;
  if (!units.is_object()) Invalid("units", "must be an object {channel: unit}");
  if (!body.contains("channels") || !body["channels"].is_object()) {
    Invalid("channels", "is required: an object {channel: [samples]} with at least t");
  }
  const json& channels = body["channels"];
  if (!channels.contains("t")) Invalid("channels.t", "is required (the sample times)");
  for (const auto& [name, unit] : units.items()) {
    if (!channels.contains(name)) Invalid("units." + name, "names no channel of the trace");
    if (!unit.is_string()) Invalid("units." + name, "must be a string such as \"deg\"");
  }
  // t first, then the other channels in the order sent.
  std::vector<std::string> order = {"t"};
  for (const auto& [name, samples] : channels.items()) {
    if (name != "t") order.push_back(name);
  }
  std::size_t n = 0;
  for (const std::string& name : order) {
    const std::string field = "channels." + name;
    if (!FindChannel(name)) {
      Invalid(field,
              "is not a channel of the model (docs/model.md §6: t, T_in, T_tb, theta_sw, ...)");
    }
    const json& samples = channels[name];
    if (!samples.is_array()) Invalid(field, "must be an array of numbers");
    if (name == "t") {
      n = samples.size();
    } else if (samples.size() != n) {
      Invalid(field, "has " + std::to_string(samples.size()) + " samples but t has " +
                         std::to_string(n) + " (ragged channels)");
    }
    const std::string unit = units.contains(name) ? units[name].get<std::string>() : "";
    // ToSiFactor names the unit's problem ("unit 'mm' is a length, but theta_sw is an angle").
    double factor = 1;
    try {
      factor = ToSiFactor(name, unit, "", "units." + name);
    } catch (const InputError& e) {
      Invalid("units." + name, e.problem());
    }
    std::vector<double> values(samples.size());
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const json& v = samples[k];
      if (v.is_string() && (v == "NaN" || v == "Infinity" || v == "-Infinity")) {
        Invalid(field + "[" + std::to_string(k) + "]",
                "is " + v.get<std::string>() + ": every sample must be a finite number");
      }
      if (!v.is_number()) {
        Invalid(field + "[" + std::to_string(k) + "]",
                "is " + std::string(v.type_name()) + ", not a number");
      }
      values[k] = factor * v.get<double>();
      if (!std::isfinite(values[k])) {
        Invalid(field + "[" + std::to_string(k) + "]", "is not a finite number");
      }
      if (name == "t" && k > 0 && !(values[k] > values[k - 1])) {
        Invalid(field + "[" + std::to_string(k) + "]",
                "t must increase strictly: " + std::to_string(values[k]) + " s follows " +
                    std::to_string(values[k - 1]) + " s");
      }
    }
    s.trace.channel_names.push_back(name);
    s.trace.columns.push_back(std::move(values));
  }
  if (n == 0) Invalid("channels.t", "has no samples");
  Finish(s);
  return s;
}

Submission FromCsv(const Request& request) {
  Submission s;
  try {
    s.trace = ParseTraceCsv(request.body(), "body");
  } catch (const InputError& e) {
    // ParseTraceCsv tells structure (no header, a non-numeric cell) from content problems only
    // by its message; both are the station's to fix, and the location says where.
    throw ApiError(http::status::unprocessable_entity, "invalid_trace", e.what(), e.location());
  }
  auto meta = [&](const std::string& key, bool required) {
    const std::string value = s.trace.meta(key).value_or("");
    CheckIdentifier("# " + key, value, required);
    return value;
  };
  s.serial = meta("serial", true);
  s.station = meta("station", true);
  s.profile = meta("profile", true);
  s.test = meta("test", true);
  s.line = meta("line", false);
  if (const std::string key = meta("idempotency_key", false); !key.empty()) {
    s.idempotency_key = key;
  }
  if (const std::string at = meta("measured_at", false); !at.empty()) {
    s.measured_at = times::ParseIsoTime(at);
    if (!s.measured_at)
      Invalid("# measured_at", "'" + at + "' is not an ISO-8601 time with a zone");
  }
  Finish(s);
  return s;
}

}  // namespace

std::string LineOfStation(const std::string& station) {
  const auto dash = station.find('-');
  return dash == std::string::npos ? station : station.substr(0, dash);
}

Submission ParseSubmission(const Request& request) {
  std::string type(Header(request, http::field::content_type));
  for (char& c : type) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (type.find("application/json") == 0 || type.empty()) return FromJson(request);
  if (type.find("text/csv") == 0) return FromCsv(request);
  throw ApiError(http::status::unsupported_media_type, "unsupported_media_type",
                 "a measurement is application/json or text/csv, not " + type, "Content-Type");
}

}  // namespace epsqc::api
