#include "core/model/history.hpp"

#include <cmath>
#include <limits>

#include "core/common/error.hpp"

namespace epsqc {
namespace {

using nlohmann::json;

std::string Field(const std::string& where, const std::string& key) { return where + "." + key; }

[[noreturn]] void Fail(const std::string& source, const std::string& where,
                       const std::string& what) {
  throw InputError(source, "field " + where, what);
}

std::string OptionalString(const json& j, const char* key, const std::string& source,
                           const std::string& where) {
  if (!j.contains(key)) return "";
  if (!j[key].is_string()) Fail(source, Field(where, key), "must be a string");
  return j[key].get<std::string>();
}

// A finite number >= 0 (an RMS or a noise level, SI).
double Level(const json& j, const std::string& source, const std::string& where) {
  if (!j.is_number() || !std::isfinite(j.get<double>()) || j.get<double>() < 0) {
    Fail(source, where, "must be a finite number >= 0 (SI), got " + j.dump());
  }
  return j.get<double>();
}

std::map<std::string, double> Levels(const json& j, const std::string& source,
                                     const std::string& where) {
  if (!j.is_object()) Fail(source, where, "must be an object of channel: number");
  std::map<std::string, double> out;
  for (const auto& [channel, value] : j.items()) {
    out[channel] = Level(value, source, Field(where, channel));
  }
  return out;
}

}  // namespace

std::vector<HistoryEntry> ParseHistory(const json& h, const std::string& source) {
  if (!h.is_array()) Fail(source, "history", "must be an array of versions");
  std::vector<HistoryEntry> out;
  for (std::size_t k = 0; k < h.size(); ++k) {
    const std::string where = "history[" + std::to_string(k) + "]";
    const json& j = h[k];
    if (!j.is_object()) {
      Fail(source, where, "malformed version entry (needs version and error): not an object");
    }
    HistoryEntry e;
    if (!j.contains("version") || !j["version"].is_number_integer()) {
      Fail(source, Field(where, "version"),
           "malformed version entry (needs version and error): version must be a whole number");
    }
    const auto version = j["version"].get<std::int64_t>();
    const int previous = out.empty() ? 0 : out.back().version;
    if (version <= previous || version > std::numeric_limits<int>::max()) {
      Fail(source, Field(where, "version"),
           "versions must increase, got " + std::to_string(version) + " after " +
               std::to_string(previous));
    }
    e.version = static_cast<int>(version);
    e.change = OptionalString(j, "change", source, where);
    e.date = OptionalString(j, "date", source, where);
    if (j.contains("model")) {
      if (!j["model"].is_object()) Fail(source, Field(where, "model"), "must be an object");
      e.model = j["model"];
    } else {
      e.model = json::object();
    }
    if (j.contains("traces")) {
      if (!j["traces"].is_array()) Fail(source, Field(where, "traces"), "must be an array");
      for (std::size_t t = 0; t < j["traces"].size(); ++t) {
        if (!j["traces"][t].is_string()) {
          Fail(source, Field(where, "traces[" + std::to_string(t) + "]"), "must be a string");
        }
        e.traces.push_back(j["traces"][t].get<std::string>());
      }
    }
    if (j.contains("noise")) e.noise = Levels(j["noise"], source, Field(where, "noise"));
    if (!j.contains("error")) {
      Fail(source, Field(where, "error"), "malformed version entry (needs version and error)");
    }
    const json& error = j["error"];
    if (!error.is_object()) Fail(source, Field(where, "error"), "must be an object of tests");
    for (const auto& [test, channels] : error.items()) {
      e.error[test] = Levels(channels, source, Field(Field(where, "error"), test));
    }
    out.push_back(std::move(e));
  }
  return out;
}

json HistoryToJson(const std::vector<HistoryEntry>& history) {
  json out = json::array();
  for (const HistoryEntry& e : history) {
    out.push_back({{"version", e.version},
                   {"change", e.change},
                   {"date", e.date},
                   {"model", e.model},
                   {"traces", e.traces},
                   {"noise", e.noise},
                   {"error", e.error}});
  }
  return out;
}

}  // namespace epsqc
