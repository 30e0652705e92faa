#include "core/common/bounded_json.hpp"

#include <vector>

namespace epsqc {

nlohmann::json ParseBoundedJson(std::string_view text, const JsonLimits& limits) {
  using nlohmann::json;
  std::size_t values = 0;
  // keys[d]: the last key read in the object at depth d (d = 0 is the document itself), for
  // the field path of an error. Never longer than max_depth.
  std::vector<std::string> keys;
  auto path = [&keys](std::size_t depth) {
    std::string out;
    for (std::size_t d = 0; d < depth && d < keys.size(); ++d) {
      if (keys[d].empty()) continue;
      out += (out.empty() ? "" : ".") + keys[d];
    }
    return out;
  };
  const json::parser_callback_t check = [&](int depth, json::parse_event_t event,
                                            json& parsed) -> bool {
    const auto d = static_cast<std::size_t>(depth);
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        // `depth` counts the containers already open: this one is level depth + 1.
        if (depth + 1 > limits.max_depth) {
          throw JsonLimitError(path(d), "nested deeper than " + std::to_string(limits.max_depth) +
                                            " levels of arrays and objects");
        }
        if (++values > limits.max_values) {
          throw JsonLimitError(path(d), "more than " + std::to_string(limits.max_values) +
                                            " values in the document");
        }
        if (keys.size() < d + 1) keys.resize(d + 1);
        keys[d].clear();
        break;
      case json::parse_event_t::key: {
        const std::string& key = parsed.get_ref<const std::string&>();
        if (key.size() > limits.max_string) {
          throw JsonLimitError(
              path(d), "a key is longer than " + std::to_string(limits.max_string) + " bytes");
        }
        // Inside an object at level d the key belongs to entry d - 1 of the path.
        if (d >= 1 && keys.size() >= d) keys[d - 1] = key;
        break;
      }
      case json::parse_event_t::value:
        if (++values > limits.max_values) {
          throw JsonLimitError(path(d), "more than " + std::to_string(limits.max_values) +
                                            " values in the document");
        }
        if (parsed.is_string() && parsed.get_ref<const std::string&>().size() > limits.max_string) {
          throw JsonLimitError(
              path(d), "a string is longer than " + std::to_string(limits.max_string) + " bytes");
        }
        break;
      default:
        break;
    }
    return true;
  };
  std::size_t depth_now = 0;  // containers open at the last event, for an overflow's path
  const json::parser_callback_t track = [&](int depth, json::parse_event_t event,
                                            json& parsed) -> bool {
    depth_now = static_cast<std::size_t>(depth) + (event == json::parse_event_t::object_start ||
                                                           event == json::parse_event_t::array_start
                                                       ? 1
                                                       : 0);
    return check(depth, event, parsed);
  };
  try {
    return json::parse(text.begin(), text.end(), track);
  } catch (const json::out_of_range& e) {
    // nlohmann refuses a number no double holds (1e400) with out_of_range.406 while parsing:
    // as malformed as JSON can be while well-formed, and named where it stands.
    if (e.id != 406) throw;
    throw JsonLimitError(path(depth_now),
                         "a number outside the range of a double (" +
                             std::string(e.what()).substr(std::string(e.what()).find("parsing")) +
                             ")");
  }
}

}  // namespace epsqc
